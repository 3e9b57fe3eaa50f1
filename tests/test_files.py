"""Tests of igl_slicer.files: output-target rules, '-' for stdout, and interrupted output sets.

The interrupt tests run a child process that commits output sets of three ~2 MB files in a loop,
each set tagged with its generation, over an existing good set; the child is killed with SIGTERM,
SIGINT or SIGKILL at a random moment. Afterwards every file must hold the same complete generation.
After SIGTERM/SIGINT this holds as left (no journal, no temporary file); after SIGKILL it holds once
:func:`recover` has rolled a leftover journal forward, which the protocol requires.
"""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from igl_slicer.errors import OutputPathError, SlicerInputError
from igl_slicer import files as atomic
from igl_slicer.files import OutputSet, atomic_write_bytes, atomic_write_text, recover

posix_only = pytest.mark.skipif(os.name != "posix", reason="FIFOs, signals and devices are POSIX")


def leftovers(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if n.endswith((atomic.TMP_SUFFIX, atomic.JOURNAL_SUFFIX)))


# ================================================================= single files
def test_write_creates_folder_keeps_mode_and_leaves_no_temp(tmp_path):
    target = tmp_path / "sub" / "out.json"
    assert atomic_write_text(target, "one\n") == target.resolve()
    assert target.read_text() == "one\n"
    os.chmod(target, 0o640)
    atomic_write_bytes(target, lambda fh: fh.write(b"two\n"))  # a writer callback
    assert target.read_bytes() == b"two\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # an existing file keeps its mode
    assert leftovers(target.parent) == []


@posix_only
def test_fifo_target_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match=r"pipe.json: is a named pipe \(FIFO\), not a regular file"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # untouched
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_character_device_is_refused(device):
    if not os.path.exists(device) or not stat.S_ISCHR(os.stat(device).st_mode):
        pytest.skip(f"{device} is not a character device here")
    with pytest.raises(OutputPathError, match="character device"):
        atomic_write_bytes(device, b"x")
    assert stat.S_ISCHR(os.stat(device).st_mode)


def test_directory_socket_loop_and_file_as_folder_are_refused(tmp_path):
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(OutputPathError, match="is a directory"):
        atomic_write_text(tmp_path / "dir.json", "x")
    if hasattr(socket, "AF_UNIX") and len(str(tmp_path / "s.sock")) < 100:
        with socket.socket(socket.AF_UNIX) as s:
            s.bind(str(tmp_path / "s.sock"))
            with pytest.raises(OutputPathError, match="is a socket"):
                atomic_write_text(tmp_path / "s.sock", "x")
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    with pytest.raises(OutputPathError, match="symbolic links"):
        atomic_write_text(tmp_path / "a", "x")
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputPathError, match="not a folder"):
        atomic_write_text(tmp_path / "file" / "out.json", "x")
    with pytest.raises(OutputPathError, match="empty"):
        atomic_write_text("", "x")
    assert issubclass(OutputPathError, SlicerInputError) and issubclass(OutputPathError, ValueError)


def test_symlink_is_written_through(tmp_path):
    real = tmp_path / "real" / "out.json"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "link.json"
    os.symlink(real, link)
    assert atomic_write_text(link, "new") == real.resolve()
    assert os.path.islink(link) and real.read_text() == "new"  # the link stays, its target is replaced
    assert leftovers(real.parent) == [] and leftovers(tmp_path) == []
    dangling = tmp_path / "dangling.json"
    os.symlink(tmp_path / "real" / "created.json", dangling)
    atomic_write_text(dangling, "made")
    assert (tmp_path / "real" / "created.json").read_text() == "made"
    os.symlink(tmp_path / "real", tmp_path / "dirlink")
    with pytest.raises(OutputPathError, match="is a directory"):  # a link to a folder is a folder
        atomic_write_text(tmp_path / "dirlink", "x")


def test_dash_writes_to_stdout(capfdbinary):
    assert atomic_write_bytes("-", b"to stdout\n") == "-"
    assert atomic_write_text("-", "caf\u00e9\n") == "-"
    assert capfdbinary.readouterr().out == b"to stdout\ncaf\xc3\xa9\n"


def test_dash_with_replaced_text_stdout(capsys):
    atomic_write_text("-", "text sink\n")
    assert capsys.readouterr().out == "text sink\n"


def test_os_errors_name_the_users_path(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    target.write_text("old")

    def full(fh):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match=r"cannot write .*out\.json: No space left on device") as err:
        atomic_write_bytes(target, full)
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(target)
    assert ".igl-tmp" not in str(err.value)
    assert target.read_text() == "old" and leftovers(tmp_path) == []
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(OutputPathError, match=r"ro/out.json: cannot be written \(Permission denied\)"):
            atomic_write_text(ro / "out.json", "x")


# ================================================================= output sets
def test_output_set_commits_together_and_discards_on_error(tmp_path):
    with OutputSet(tmp_path) as out:
        out.add(tmp_path / "a.json", b"A1")
        out.add_text(tmp_path / "b.csv", "B1")
        out.add(tmp_path / "c.txt", lambda fh: fh.write(b"C1"))
        assert not (tmp_path / "a.json").exists()  # nothing visible before the commit
    assert [p.name for p in out.committed] == ["a.json", "b.csv", "c.txt"]
    assert (tmp_path / "a.json").read_bytes() == b"A1" and (tmp_path / "b.csv").read_text() == "B1"
    with pytest.raises(RuntimeError, match="boom"):
        with OutputSet() as out:
            out.add(tmp_path / "a.json", b"A2")
            out.add(tmp_path / "c.txt", b"C2")
            raise RuntimeError("boom")
    assert (tmp_path / "a.json").read_bytes() == b"A1" and (tmp_path / "c.txt").read_bytes() == b"C1"
    assert leftovers(tmp_path) == []


def test_output_set_refuses_stdout_special_targets_and_duplicates(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    with OutputSet() as out:
        with pytest.raises(OutputPathError, match="standard output"):
            out.add("-", b"x")
        with pytest.raises(OutputPathError, match="FIFO"):
            out.add(tmp_path / "fifo", b"x")
        out.add(tmp_path / "a", b"x")
        with pytest.raises(OutputPathError, match="added twice"):
            out.add(tmp_path / "." / "a", b"y")
    assert (tmp_path / "a").read_bytes() == b"x"
    with pytest.raises(RuntimeError, match="inside"):
        OutputSet().add(tmp_path / "b", b"x")


def test_signal_handlers_are_restored(tmp_path):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    with OutputSet() as out:
        assert signal.getsignal(signal.SIGTERM) != before[signal.SIGTERM]
        out.add(tmp_path / "a", b"x")
    assert {s: signal.getsignal(s) for s in before} == before


@posix_only
def test_an_ignored_signal_stays_ignored_in_an_output_set(tmp_path):
    """A run started with nohup or in a script's background ignores SIGINT: the set must not turn it
    into KeyboardInterrupt."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with OutputSet() as out:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            out.add(tmp_path / "a", b"x")
        assert (tmp_path / "a").read_bytes() == b"x"
    finally:
        signal.signal(signal.SIGINT, before)


def test_recover_rolls_a_journal_forward_and_removes_dead_temps(tmp_path):
    """A journal left by a killed process: two of three renames were done."""
    for name in "abc":
        (tmp_path / name).write_text("old")
    dead = 2**22 + 12345  # above the default pid_max, so no such process
    tmps = [tmp_path / f".{n}.{dead}.xyz{atomic.TMP_SUFFIX}" for n in "abc"]
    for tmp in tmps:
        tmp.write_text("new")
    journal = tmp_path / f"{atomic.JOURNAL_PREFIX}{dead}.beef{atomic.JOURNAL_SUFFIX}"
    moves = [[str(t), str(tmp_path / n)] for t, n in zip(tmps, "abc")]
    journal.write_text(json.dumps({"format": atomic.JOURNAL_FORMAT, "pid": dead, "moves": moves}))
    os.replace(tmps[0], tmp_path / "a")
    os.replace(tmps[1], tmp_path / "b")
    orphan = tmp_path / f".x.{dead}.abc{atomic.TMP_SUFFIX}"  # prepared, never journaled
    orphan.write_text("junk")
    live = tmp_path / f".y.{os.getpid()}.abc{atomic.TMP_SUFFIX}"  # a live writer's: kept
    live.write_text("busy")
    assert recover(tmp_path / "a") == [tmp_path / "c"]  # a file names its folder
    assert [(tmp_path / n).read_text() for n in "abc"] == ["new"] * 3
    assert leftovers(tmp_path) == [live.name]
    assert recover(tmp_path) == [] and recover(tmp_path / "missing" / "x") == []


# ================================================================= interrupted runs
CHILD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from igl_slicer.files import OutputSet

    folder, size = Path(sys.argv[1]), int(sys.argv[2])
    def content(gen, k):
        head = f"gen {gen} file {k}\\n".encode()
        return head + bytes([65 + (gen + k) % 26]) * size + f"\\nend {gen}\\n".encode()
    gen = 1
    print("ready", flush=True)
    while True:
        with OutputSet(folder) as out:
            for k in range(3):
                out.add(folder / f"out{k}.dat", content(gen, k))
        gen += 1
    """
)


def read_generation(folder: Path) -> int:
    """The generation all three files hold; fails on a mix or a partial file."""
    gens = set()
    for k in range(3):
        data = (folder / f"out{k}.dat").read_bytes()
        head, _, rest = data.partition(b"\n")
        word, gen, _, k_read = head.split()
        gen = int(gen)
        assert word == b"gen" and int(k_read) == k
        assert rest.endswith(f"\nend {gen}\n".encode()), f"out{k}.dat is partial"
        assert len(rest) == SIZE + len(f"\nend {gen}\n"), f"out{k}.dat has the wrong size"
        gens.add(gen)
    assert len(gens) == 1, f"a mix of generations {sorted(gens)}"
    return gens.pop()


SIZE = 2_000_000
SEEDS = range(4)


@posix_only
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT", "SIGKILL"])
def test_interrupted_output_set_leaves_old_or_new_set(tmp_path, signame, seed, as_from_a_terminal):
    for k in range(3):  # the good old set: generation 0
        payload = f"gen 0 file {k}\n".encode() + bytes([65 + k % 26]) * SIZE + b"\nend 0\n"
        (tmp_path / f"out{k}.dat").write_bytes(payload)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(atomic.__file__).parents[1])] + sys.path))
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path), str(SIZE)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, preexec_fn=as_from_a_terminal,
    )  # fmt: skip
    try:
        assert child.stdout.readline() == b"ready\n"
        time.sleep(random.Random(f"{signame}{seed}").uniform(0.0, 0.5))
        child.send_signal(getattr(signal, signame))
        child.wait(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stdout.close()
        child.stderr.close()
    if signame == "SIGKILL":
        assert child.returncode == -signal.SIGKILL
        recover(tmp_path)  # the protocol: a leftover journal is rolled forward
    else:
        expected = {"SIGTERM": {143, -signal.SIGTERM}, "SIGINT": {1, -signal.SIGINT}}[signame]
        assert child.returncode in expected  # SystemExit(143) / KeyboardInterrupt, or between sets
    assert leftovers(tmp_path) == []  # after SIGTERM/SIGINT without any recovery
    read_generation(tmp_path)


def test_an_output_set_writes_into_one_folder(tmp_path):
    with OutputSet() as out:
        out.add(tmp_path / "a", b"a")
        with pytest.raises(OutputPathError, match="an output set writes into one folder"):
            out.add(tmp_path / "sub" / "b", b"b")
    assert (tmp_path / "a").read_bytes() == b"a" and not (tmp_path / "sub" / "b").exists()


def test_journal_is_recovered_by_the_next_set_and_live_journals_are_kept(tmp_path):
    dead = 2**22 + 54321
    tmp_b = tmp_path / f".b.{dead}.q{atomic.TMP_SUFFIX}"
    tmp_b.write_text("new")
    (tmp_path / "a").write_text("new")  # renamed before the kill
    (tmp_path / "b").write_text("old")
    moves = [[str(tmp_path / f".a.{dead}.q{atomic.TMP_SUFFIX}"), str(tmp_path / "a")], [str(tmp_b), str(tmp_path / "b")]]
    journal = tmp_path / f"{atomic.JOURNAL_PREFIX}{dead}.cafe{atomic.JOURNAL_SUFFIX}"
    journal.write_text(json.dumps({"format": atomic.JOURNAL_FORMAT, "pid": dead, "moves": moves}))
    mine = tmp_path / f"{atomic.JOURNAL_PREFIX}{os.getpid()}.cafe{atomic.JOURNAL_SUFFIX}"
    mine.write_text("{}")  # a live process's journal is left alone
    with OutputSet() as out:
        out.add(tmp_path / "c", b"c")  # recovers the folder before writing
        assert not journal.exists() and (tmp_path / "b").read_text() == "new"
    assert leftovers(tmp_path) == [mine.name] and (tmp_path / "c").read_bytes() == b"c"


def test_atomic_write_gives_the_usual_file_mode(tmp_path):
    umask = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "m.json", "{}")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    atomic_write_text(target, "good")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(target, "bad")
    assert target.read_text() == "good"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temp file left


# ------------------------------------------------------------------------------ input files
def _input_readers(mesh_dir):
    """(what, read(path), error class) for every input file besides the mesh."""
    from igl_slicer.boundaries import classify_boundaries
    from igl_slicer.config import SliceConfig
    from igl_slicer.errors import BoundaryError, ConfigError, SlicesFileError
    from igl_slicer.examples import tube
    from igl_slicer.mesh import Mesh
    from igl_slicer.slices import read_slices
    from igl_slicer.toolpath import load_printer

    s = tube(n_around=16)
    m = Mesh(s.V, s.F)
    return [
        ("config", SliceConfig.from_toml, ConfigError),
        ("printer profile", load_printer, ConfigError),
        ("boundary", lambda p: classify_boundaries(m, boundary_files=(p, "")), BoundaryError),
        ("slices", read_slices, SlicesFileError),
    ]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_input_files_that_are_not_regular_files_are_refused_at_once(tmp_path):
    """A FIFO would block the read forever and /dev/zero never ends: every input file (config,
    printer profile, boundary list, slices file) is refused by type, as a mesh file is."""
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for what, read, error in _input_readers(tmp_path):
        with pytest.raises(error, match=rf"pipe.toml: is a named pipe \(FIFO\), not a regular {what} file"):
            read(fifo)
        if os.path.exists("/dev/zero"):
            with pytest.raises(error, match=rf"/dev/zero: is a character device, not a regular {what} file"):
                read("/dev/zero")
        with pytest.raises(error, match=rf"no such file \(the {what} file does not exist\)"):
            read(tmp_path / "missing.json")


def test_a_config_too_large_or_with_a_byte_order_mark_is_named(tmp_path):
    from igl_slicer.config import MAX_CONFIG_BYTES, SliceConfig
    from igl_slicer.errors import ConfigError

    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:  # sparse: the size is what matters
        fh.truncate(MAX_CONFIG_BYTES + 1)
    with pytest.raises(ConfigError, match=rf"big.toml: holds {MAX_CONFIG_BYTES + 1} bytes or more, more than a config file can"):
        SliceConfig.from_toml(big)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf[levels]\nlayer_height_mm = 10\n")
    with pytest.raises(ConfigError, match="byte-order mark.*save it as UTF-8 without BOM"):
        SliceConfig.from_toml(bom)
    bom.write_bytes(b"[levels]\nlayer_height_mm = 10\n")
    assert SliceConfig.from_toml(bom).levels.layer_height_mm == 10.0

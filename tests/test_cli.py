"""The igl-slicer command line: info, slice, errors."""

import json
import os
import re
import subprocess
import sys

import jsonschema
import numpy as np
import pytest

from igl_slicer.cli import main
from igl_slicer.examples import example_path
from igl_slicer.examples import branch
from igl_slicer.slices import schema


@pytest.fixture
def branch_file(tmp_path):
    s = branch(target_vertices=2500)
    path = tmp_path / "branch.npz"
    np.savez(path, V=s.V, F=s.F)
    return path


def test_info_json(branch_file, capsys):
    assert main(["info", str(branch_file), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in ("vertices", "faces", "components", "genus", "euler_characteristic", "loops", "repairs", "critical_points"):
        assert key in info
    assert info["genus"] == 0 and info["components"] == 1 and info["euler_characteristic"] == -1
    assert sorted(loop["side"] for loop in info["loops"]) == ["lower", "upper", "upper"]
    cp = info["critical_points"]
    assert len(cp["saddles"]) == 1 and cp["euler_balance"] == info["euler_characteristic"]
    assert set(cp["saddles"][0]) >= {"vertex", "position", "multiplicity", "confidence"}


def test_info_takes_the_geodesic_backend_and_a_config(branch_file, tmp_path, capsys):
    """The settings info reports under are slice's: --geodesic and --config reach the loop and saddle rules."""
    assert main(["info", str(branch_file), "--json", "--geodesic", "dijkstra"]) == 0
    dij = json.loads(capsys.readouterr().out)
    assert sorted(loop["side"] for loop in dij["loops"]) == ["lower", "upper", "upper"]
    assert len(dij["critical_points"]["saddles"]) == 1
    upper = [loop["id"] for loop in dij["loops"] if loop["side"] == "upper"]
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'axis = "z"\n[boundaries]\nlower_ids = [{upper[0]}]\n[geodesic]\nbackend = "dijkstra"\n')
    assert main(["info", str(branch_file), "--json", "--config", str(cfg)]) == 0
    loops = {loop["id"]: loop for loop in json.loads(capsys.readouterr().out)["loops"]}
    assert loops[upper[0]]["side"] == "lower" and loops[upper[0]]["rule"] == "override"
    cfg.write_text('[geodesic]\nbackend = "magic"\n')
    assert main(["info", str(branch_file), "--config", str(cfg)]) == 2
    assert "geodesic" in capsys.readouterr().err


def test_a_closed_reader_stops_the_output_quietly(branch_file):
    """``igl-slicer info part | head -1`` when head has left: exit 141 (SIGPIPE), nothing on stderr."""
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written
    try:
        done = subprocess.run([sys.executable, "-m", "igl_slicer.cli", "info", str(branch_file)], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert done.returncode == 141 and done.stderr == ""


def test_info_text(branch_file, capsys):
    assert main(["info", str(branch_file)]) == 0
    out = capsys.readouterr().out
    assert "boundary loops" in out and "saddles" in out


def test_slice_writes_a_valid_file(branch_file, tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["slice", str(branch_file), "--layer-height", "25", "--samples", "40", "-q", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    jsonschema.validate(data, schema())
    assert data["layer_height"] == 25.0 and all(c["closed"] for layer in data["layers"] for c in layer["curves"])
    assert "wrote" in capsys.readouterr().out


def test_slice_shows_the_setup_and_the_levels_unless_quiet(branch_file, tmp_path, capsys):
    """Without -q the heat method's factorisations and the levels each have a progress bar on stderr."""
    argv = ["slice", str(branch_file), "--geodesic", "heat", "--layer-height", "25", "--samples", "40",
            "--out", str(tmp_path / "s.json")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert re.search(r"geodesic setup \(\w[\w ]* done\): 100%", err) and "layers: 100%" in err
    assert main(argv + ["-q"]) == 0
    assert "geodesic setup" not in capsys.readouterr().err


def test_progress_on_a_log_file_is_a_few_frames_not_one_per_level(branch_file, tmp_path, capsys):
    """stderr that is not a terminal (a log file, a cluster job) gets each bar drawn when it opens
    and when it closes, not once per level (here about 50 levels)."""
    argv = ["slice", str(branch_file), "--geodesic", "dijkstra", "--layer-height", "4", "--samples", "40",
            "--out", str(tmp_path / "s.json")]
    assert main(argv) == 0
    captured = capsys.readouterr()
    frames = [f for f in captured.err.replace("\r", "\n").splitlines() if f.startswith("layers:")]
    layers = int(re.search(r": (\d+) full \+ \d+ partial layers", captured.out).group(1))
    assert layers > 40 and 1 <= len(frames) <= 3 and "100%" in frames[-1], (layers, frames)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["info", "{missing}"], "no such file"),
        (["slice", "{mesh}", "--alpha", "3", "-q"], "alpha"),
        (["slice", "{mesh}", "--units", "furlong", "-q"], "units"),
        (["info", "{mesh}", "--axis", "w"], "axis"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(branch_file, tmp_path, capsys, argv, match):
    argv = [a.format(missing=tmp_path / "nope.obj", mesh=branch_file) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("igl-slicer: error:") and match in err


def test_failed_slice_leaves_the_old_output(tmp_path):
    out = tmp_path / "s.json"
    out.write_text("previous")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 4\n")
    assert main(["slice", str(bad), "-q", "--out", str(out)]) == 2
    assert out.read_text() == "previous"


@pytest.mark.skipif(not example_path().exists(), reason="the shipped example is not built")
def test_console_script_on_the_shipped_example():
    proc = subprocess.run([sys.executable, "-m", "igl_slicer.cli", "info", "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["genus"] >= 5 and len(info["loops"]) >= 4


def test_numpy_submodules_no_command_uses_stay_unloaded_until_used(branch_file):
    """scipy's namespace probe (hasattr over dir(numpy)) would import numpy.f2py, numpy.testing...
    The command line leaves them lazy: not run by a slice, and the real module on first use."""
    code = (
        "import sys, contextlib, io\n"
        "import igl_slicer.cli as cli\n"
        f"code = cli.main(['info', {str(branch_file)!r}])\n"
        "import numpy\n"
        "lazy = [n for n in cli.LAZY_NUMPY if type(sys.modules.get('numpy.' + n)).__name__ == '_LazyModule']\n"
        "print(code, 'scipy.sparse' in sys.modules, ','.join(lazy))\n"
        "print(numpy.random.default_rng(0).integers(10, 11), type(numpy.random).__name__)\n"
    )
    import os
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    first, second = out.stdout.splitlines()[-2:]
    code, scipy_loaded, lazy = first.split(" ")
    assert code == "0" and scipy_loaded == "True"
    assert {"f2py", "testing"} <= set(lazy.split(",")), lazy  # the two costly ones (ma is used by a dependency)
    assert second == "10 module"  # used: a real module, which works


def test_cli_start_up_imports_no_heavy_libraries():
    """``import igl_slicer.cli`` and ``--help`` stay cheap: no scipy, libigl, pymeshlab or tqdm (deferred imports)."""
    code = (
        "import sys, contextlib, io\n"
        "import igl_slicer.cli as cli\n"
        "cli.build_parser()\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        cli.main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'igl', 'pymeshlab', 'tqdm'))\n"
        "print(','.join(heavy))\n"
    )
    import os
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])  # this checkout's igl_slicer first
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == ""


def test_slice_with_the_default_heat_geodesics_takes_a_face_with_collinear_corners(tmp_path, capsys):
    """One face whose corners are collinear to rounding (MeshLab keeps it: its area is not exactly 0)
    made the default `slice` end in a std::bad_alloc traceback after 80 s in libigl's setup; the heat
    method's scipy library mollifies it, and the layers run from the lower loop to the upper one."""
    from test_geodesics import capped_tube

    mesh, _, _ = capped_tube()
    part = tmp_path / "capped.npz"
    np.savez(part, V=mesh.V, F=mesh.F)
    out = tmp_path / "capped.json"
    assert main(["slice", str(part), "-q", "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    doc = json.loads(out.read_text())
    layers = [layer for layer in doc["layers"] if not layer.get("partial")]
    z = [np.asarray(layer["curves"][0]["points"])[:, 2] for layer in (layers[0], layers[-1])]
    assert np.ptp(z[0]) < 1e-9 and np.ptp(z[1]) < 1e-9  # the interfaces: the tube's two flat loops
    assert z[1][0] - z[0][0] == pytest.approx(np.ptp(mesh.V[:, 2]))

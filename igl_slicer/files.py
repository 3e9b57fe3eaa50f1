"""Atomic output files, and sets of files that are replaced together.

A writer never leaves a partial file and never replaces a good file with a bad one. One file is
written to a temporary file in the target's folder, flushed to disk (``fsync``) and renamed over the
target (:func:`atomic_write_bytes`). Several files that belong together (slices JSON, toolpath CSV,
summary) go through an :class:`OutputSet`, so that an interrupted run leaves either the complete old
set or the complete new set, never a mix.

Output targets
--------------
``-``
    Standard output, for single outputs only (:func:`atomic_write_bytes`): written and flushed
    directly, no temporary file. An :class:`OutputSet` refuses it.
A missing file
    Created, with its folder (``mode 0o666 & ~umask``).
An existing regular file
    Replaced; it keeps its permission bits.
A symlink
    Written *through*: the link is resolved (``os.path.realpath``) and its final target is replaced
    atomically, in the target's folder; the link itself stays a link. A dangling link creates its
    target. A symlink loop is an :class:`~igl_slicer.errors.OutputPathError`.
A directory, FIFO, socket or device (``/dev/null``, ``/dev/full``)
    Refused with :class:`~igl_slicer.errors.OutputPathError` before anything is written: renaming
    over them would fail or replace a device node, and writing into a FIFO blocks.

Other write failures (disk full, I/O error) are re-raised as :class:`OSError` with the original
``errno`` and a message and ``filename`` naming the user's path, never the temporary file. The
temporary file is removed.

Commit protocol of an :class:`OutputSet`
-----------------------------------------
The files of one set live in one folder (after resolving symlinks), with their temporary files and
the journal. That keeps recovery local: :func:`recover` on the folder sees every journal that
names a temporary file there, so it never deletes a temporary file a journal still needs.
Renaming is atomic for one file, not for several, so a set is committed in four steps:

1. **Prepare.** Each output is written to ``.<name>.<pid>.<random>.igl-tmp`` next to its (resolved)
   target and fsynced, when it is added. Nothing visible has changed yet.
2. **Journal.** A journal ``.igl_slicer-commit.<pid>.<random>.journal`` listing every
   ``temporary -> target`` pair (JSON, format ``igl_slicer.commit/1``) is written atomically to the
   set's folder and the folder is fsynced. This is the commit point: from here the new set *will*
   be installed.
3. **Rename** each temporary file over its target; fsync the folders.
4. **Remove** the journal; fsync its folder.

A crash before step 2 leaves the old set and, after ``SIGKILL`` only, some temporary files. A crash
during step 3 leaves a journal, which :func:`recover` *rolls forward*: it renames the temporary files
that still exist over their targets (a missing one was renamed already) and removes the journal.
Recovery runs automatically

* when an :class:`OutputSet` is entered (for the folder given as ``folder=``) and before its first
  output is written (for the set's folder);
* when :func:`recover` is called; the CLI should call ``recover(output_path)`` (a file or a folder)
  before it reads or writes outputs, e.g. before ``evaluate`` reads a slices file.

:func:`recover` also removes temporary files left by processes that no longer run; it skips the
journals and temporary files of a live process (a set being written by a concurrent run).

Interruptions
-------------
While an :class:`OutputSet` is open in the main thread, ``SIGTERM`` is converted into
``SystemExit(143)`` and ``SIGINT`` into :class:`KeyboardInterrupt`, so that ``finally`` blocks run
and the temporary files are removed; the previous handlers are restored when the set closes. Steps
2 to 4 and the cleanup are a critical section: a signal that arrives there is recorded, not raised,
so it cannot split the renames, and it is raised again (``signal.raise_signal``) after the set
closed, for the restored handler. Only ``SIGKILL`` (or a power cut) can stop a commit midway; then
:func:`recover` completes it. A signal the process ignores (a job started with ``nohup`` or in the
background of a script ignores SIGINT) stays ignored.
"""

from __future__ import annotations

import errno
import json
import os
import secrets
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from .errors import OutputPathError

JOURNAL_FORMAT = "igl_slicer.commit/1"
TMP_SUFFIX = ".igl-tmp"
JOURNAL_PREFIX = ".igl_slicer-commit."
JOURNAL_SUFFIX = ".journal"
STDOUT = "-"

#: errno values that mean "this path cannot be written", reported as OutputPathError.
_PATH_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR, errno.ELOOP, errno.ENAMETOOLONG}

#: A writer callback: called with a binary file object, writes the content to it.
Writer = Callable[[BinaryIO], object]


# ====================================================================== input files
def read_regular_file(path, what: str, error: type[Exception], max_bytes: int | None = None) -> bytes:
    """The bytes of the input file ``path``, refusing anything but a regular file (symlinks to one
    are followed) with ``error`` (a named error class), ``what`` naming the file in messages.

    A FIFO would block the read forever and a device (``/dev/zero``) never ends, so the type is
    checked with ``os.stat`` before opening and again with ``os.fstat`` on the descriptor, which is
    opened non-blocking (so a FIFO swapped in between cannot block either). With ``max_bytes``, a
    larger file (by its size, or by what it turns out to hold) is refused before it fills memory.
    """
    path = Path(path)

    def refuse(err: OSError):
        if err.errno == errno.ENOENT:
            return error(f"{path}: no such file (the {what} file does not exist); check the path")
        if err.errno == errno.ELOOP:
            return error(f"{path}: too many levels of symbolic links (a symlink loop?); point it at the {what} file")
        if err.errno == errno.ENOTDIR:
            return error(f"{path}: a component of the path is not a folder; check the path")
        return error(f"{path}: cannot be read ({err.strerror or err}); check its permissions")

    def check(st: os.stat_result) -> None:
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: is {_kind(st.st_mode)}, not a regular {what} file; give the path of a {what} "
                        f"file (to read from a pipe, save the {what} to a file first)")
        if max_bytes is not None and st.st_size > max_bytes:
            too_big(st.st_size)

    def too_big(size: int):
        raise error(f"{path}: holds {size} bytes or more, more than a {what} file can ({max_bytes} bytes); "
                    "check the path")

    try:
        check(os.stat(path))
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as err:
        raise refuse(err) from None
    try:
        check(os.fstat(fd))
        chunks, size = [], 0
        while chunk := os.read(fd, 1 << 24):
            chunks.append(chunk)
            size += len(chunk)
            if max_bytes is not None and size > max_bytes:  # it grew since the stat
                too_big(size)
        return b"".join(chunks)
    except OSError as err:
        raise refuse(err) from None
    finally:
        os.close(fd)


# ====================================================================== target rules
def _kind(mode: int) -> str:
    for test, what in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return what
    return "not a regular file"


def resolve_target(path) -> Path:
    """The file that writing ``path`` replaces: symlinks resolved, type checked.

    Parameters
    ----------
    path : str or os.PathLike
        The user's output path (not ``-``).

    Returns
    -------
    Path
        Absolute path of the regular file (existing or to be created) behind ``path``.

    Raises
    ------
    OutputPathError
        ``path`` is (or links to) a directory, FIFO, socket or device, is a symlink loop, or its
        folder is a file.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise OutputPathError(f"the output path must be a file name (a str or Path), got {type(path).__name__} {path!r:.40}")
    user = Path(path)
    if str(path) == "":
        raise OutputPathError("the output path is empty; give a file name (or - for standard output)")
    if str(path).endswith(("/", os.sep)):  # Path() drops the slash: 'new/' would become a file 'new'
        raise OutputPathError(f"{path}: names a folder (it ends with a slash); give a file name in it")
    try:
        st = os.stat(user)  # follows symlinks
    except FileNotFoundError:
        st = None
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise OutputPathError(f"{user}: too many levels of symbolic links (a symlink loop); point it at a file") from None
        if err.errno == errno.ENOTDIR:
            raise OutputPathError(f"{user}: a component of the path is a file, not a folder; check the path") from None
        raise OutputPathError(f"{user}: cannot be inspected ({err.strerror}); check the path and permissions") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputPathError(
            f"{user}: is {_kind(st.st_mode)}, not a regular file; outputs are written atomically by "
            "replacing a file: give a file path (or - for standard output)"
        )
    real = Path(os.path.realpath(user))
    parent = real.parent
    if parent.exists() and not parent.is_dir():
        raise OutputPathError(f"{user}: its folder {parent} is a file, not a folder; choose another path")
    return real


def check_writable(folder) -> None:
    """Raise :class:`OutputPathError` unless files can be created in ``folder``, or, if it does not
    exist yet (writing creates it), in its nearest existing ancestor. Probed by creating (and at
    once removing) an empty temporary file, which also catches what permission bits do not tell
    (a read-only mount, ``/proc``, running as root)."""
    folder = Path(folder)
    home = folder
    while not home.is_dir() and home != home.parent:
        if home.exists():  # a file where a folder should be
            raise OutputPathError(f"the output folder {folder} cannot be created: {home} is a file")
        home = home.parent
    try:
        fd, probe = tempfile.mkstemp(dir=home, prefix=f".igl_slicer-probe.{os.getpid()}.", suffix=TMP_SUFFIX)
    except OSError as err:
        why = err.strerror if not isinstance(err, FileNotFoundError) else "it takes no new files, like /proc"
        made = "" if home == folder else f" (the folder {home}, where {folder} would be created)"
        raise OutputPathError(f"the output folder {folder} is not writable{made}: {why}; choose a writable "
                              "folder") from None
    os.close(fd)
    _unlink(Path(probe))


def _user_error(err: OSError, user) -> OSError:
    """``err`` re-raised with the user's path instead of the temporary file."""
    what = err.strerror or str(err)
    if err.errno in _PATH_ERRNOS:
        return OutputPathError(f"{user}: cannot be written ({what}); choose a writable path")
    new = OSError(err.errno, f"cannot write {user}: {what}", str(user))
    return new


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems cannot fsync a folder; the rename is still atomic
    finally:
        os.close(fd)


def _new_mode(target: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _create_temp(target: Path, user) -> tuple[int, Path]:
    """An empty temp file ``.<name>.<pid>.<random>.igl-tmp`` next to ``target``: (descriptor, path)."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=TMP_SUFFIX, dir=target.parent)
    except OSError as err:
        raise _user_error(err, user) from None
    return fd, Path(tmp)


def _fill_temp(fd: int, tmp: Path, target: Path, data: bytes | Writer, user) -> Path:
    """Write ``data`` (bytes or a writer callback) through ``fd`` and fsync; on failure remove ``tmp``."""
    try:
        os.fchmod(fd, _new_mode(target))  # mkstemp makes 0600
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as err:
        _unlink(tmp)
        if isinstance(err, OSError):
            raise _user_error(err, user) from None
        raise
    return tmp


def _write_temp(target: Path, data: bytes | Writer, user) -> Path:
    """Write ``data`` to a fsynced temp file next to ``target``; return its path."""
    fd, tmp = _create_temp(target, user)
    return _fill_temp(fd, tmp, target, data, user)


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


# ====================================================================== single files
def atomic_write_bytes(path, data: bytes | Writer) -> Path | str:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    Parameters
    ----------
    path : str or os.PathLike
        Output file, or ``"-"`` for standard output (written directly, no temp file). See the
        module docstring for symlinks and special files.
    data : bytes or callable
        The content, or ``writer(fh)`` writing to a binary file object.

    Returns
    -------
    Path or str
        The resolved file written, or ``"-"``.

    Raises
    ------
    OutputPathError
        The target is a directory, FIFO, socket, device or symlink loop, or is not writable.
    OSError
        Another write failure (disk full, I/O error); the message names ``path``.
    """
    if str(path) == STDOUT:
        return _write_stdout(data)
    target = resolve_target(path)
    tmp = _write_temp(target, data, path)
    try:
        os.replace(tmp, target)
    except OSError as err:
        _unlink(tmp)
        raise _user_error(err, path) from None
    _fsync_dir(target.parent)
    return target


def atomic_write_text(path, text: str) -> Path | str:
    """:func:`atomic_write_bytes` of ``text`` encoded as UTF-8."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _write_stdout(data: bytes | Writer) -> str:
    out = getattr(sys.stdout, "buffer", None)
    try:
        if out is None:  # a text-only stream (e.g. replaced in tests)
            out = _TextSink(sys.stdout)
        if callable(data):
            data(out)
        else:
            out.write(data)
        out.flush()
    except OSError as err:  # a closed pipe (head), a full disk behind a redirect
        raise OSError(err.errno, f"cannot write to standard output (-): {err.strerror or err}", STDOUT) from None
    return STDOUT


class _TextSink:
    def __init__(self, stream):
        self.stream = stream

    def write(self, data: bytes) -> int:
        self.stream.write(bytes(data).decode("utf-8", errors="replace"))
        return len(data)

    def flush(self) -> None:
        self.stream.flush()


# ====================================================================== recovery
def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def _pid_of(name: str) -> int | None:
    """The pid in ``.<name>.<pid>.<random>.igl-tmp`` or ``.igl_slicer-commit.<pid>.<random>.journal``."""
    parts = name.split(".")
    if name.startswith(JOURNAL_PREFIX):
        field = parts[2] if len(parts) > 2 else ""
    else:
        field = parts[-3] if len(parts) >= 4 else ""
    return int(field) if field.isdigit() else None


def _read_journal(path: Path) -> list[tuple[Path, Path]] | None:
    try:
        doc = json.loads(path.read_text())
        if doc.get("format") != JOURNAL_FORMAT:
            return None
        return [(Path(tmp), Path(target)) for tmp, target in doc["moves"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _roll_forward(moves: list[tuple[Path, Path]]) -> list[Path]:
    done = []
    for tmp, target in moves:
        try:
            os.replace(tmp, target)
            done.append(target)
        except FileNotFoundError:
            pass  # renamed before the interruption
    for folder in {t.parent for _, t in moves}:
        _fsync_dir(folder)
    return done


def recover(folder) -> list[Path]:
    """Complete the output sets an interrupted run left in ``folder``.

    Rolls every leftover journal forward (renames its remaining temporary files over their targets,
    then removes the journal) and removes temporary files of processes that no longer run. Journals
    and temporary files of live processes are left alone. Cheap when there is nothing to do: one
    directory listing. Call it before reading or writing outputs in ``folder``.

    Parameters
    ----------
    folder : str or os.PathLike
        A folder, or a file (its folder is recovered). A missing folder is fine.

    Returns
    -------
    list of Path
        The targets that recovery installed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        folder = folder.parent
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    installed: list[Path] = []
    journals = sorted(
        (n for n in names if n.startswith(JOURNAL_PREFIX) and n.endswith(JOURNAL_SUFFIX)),
        key=lambda n: _mtime(folder / n),
    )
    for name in journals:
        pid = _pid_of(name)
        if pid is not None and _alive(pid):
            continue
        path = folder / name
        moves = _read_journal(path)
        if moves is not None:
            installed += _roll_forward(moves)
        _unlink(path)  # an unreadable journal was never complete: its rename never happened
        _fsync_dir(folder)
    for name in names:
        if name.startswith(".") and name.endswith(TMP_SUFFIX):
            pid = _pid_of(name)
            if pid is not None and not _alive(pid):
                _unlink(folder / name)
    return installed


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


# ====================================================================== signals
_SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGINT", None)) if s is not None)


def _exception_for(signum: int) -> BaseException:
    if signum == getattr(signal, "SIGINT", None):
        return KeyboardInterrupt()
    return SystemExit(128 + signum)


# ====================================================================== output sets
class OutputSet:
    """Several outputs replaced together: all new files, or (after an interruption) all old files.

    Use as a context manager::

        with OutputSet() as out:
            out.add("run/slices.json", json_bytes)
            out.add("run/toolpath.csv", lambda fh: write_csv(fh))
        # here both files are installed; on an exception neither is

    Outputs are written to temporary files as they are added; the set is committed when the
    ``with`` block ends without an exception, and discarded (temporary files removed) otherwise.
    See the module docstring for the commit protocol and the signal handling.

    Parameters
    ----------
    folder : str or os.PathLike, optional
        A folder to :func:`recover` on entry (the outputs' folders are recovered anyway before
        their first file is written).
    handle_signals : bool
        Convert SIGTERM/SIGINT into exceptions while the set is open (main thread only).
    """

    def __init__(self, folder=None, *, handle_signals: bool = True):
        self.folder = folder
        self.handle_signals = handle_signals
        self._pending: dict[Path, tuple[Path, object]] = {}  # target -> (temp file, user path)
        self._recovered: set[Path] = set()
        self._old_handlers: dict[int, object] = {}
        self._critical = False  # journal, renames, cleanup: signals are deferred, not raised
        self._deferred: list[int] = []
        self._journaled: set[Path] = set()  # temp files a journal lists: recover() needs them
        self._open = False
        self.committed: list[Path] = []

    # ----------------------------------------------------------------- context
    def __enter__(self) -> OutputSet:
        if self._open:
            raise RuntimeError("this OutputSet is already open")
        self._open = True
        if self.handle_signals and threading.current_thread() is threading.main_thread():
            for sig in _SIGNALS:
                if signal.getsignal(sig) is not signal.SIG_IGN:  # an ignored signal stays ignored
                    self._old_handlers[sig] = signal.signal(sig, self._on_signal)
        if self.folder is not None:
            self._recover_once(Path(self.folder) if Path(self.folder).is_dir() else Path(self.folder).parent)
        return self

    def _on_signal(self, signum, _frame):
        if self._critical:
            self._deferred.append(signum)  # delivered again once the set is closed
            return
        raise _exception_for(signum)

    def __exit__(self, exc_type, exc, tb) -> None:
        self._critical = True
        try:
            if exc_type is None:
                self.commit()
        finally:
            self.discard()
            self._open = False
            for sig, old in self._old_handlers.items():
                signal.signal(sig, old if old is not None else signal.SIG_DFL)
            self._old_handlers.clear()
            self._critical = False
            deferred, self._deferred = self._deferred, []
            for sig in dict.fromkeys(deferred):  # to the restored handler, after cleanup
                signal.raise_signal(sig)

    # ----------------------------------------------------------------- building
    def _recover_once(self, folder: Path) -> None:
        if folder not in self._recovered:
            self._recovered.add(folder)
            recover(folder)

    def add(self, path, data: bytes | Writer) -> Path:
        """Write one output of the set to a temporary file next to its target.

        Parameters
        ----------
        path : str or os.PathLike
            The target (not ``-``); symlinks are written through (module docstring).
        data : bytes or callable
            The content, or ``writer(fh)`` writing to a binary file object.

        Returns
        -------
        Path
            The resolved target.

        Raises
        ------
        OutputPathError
            Special or unwritable target, ``-``, or a target added twice.
        OSError
            Another write failure; the message names ``path``.
        """
        if not self._open:
            raise RuntimeError("add outputs inside 'with OutputSet() as out:'")
        if str(path) == STDOUT:
            raise OutputPathError("an output set cannot write to standard output (-); give file paths")
        target = resolve_target(path)
        folders = {t.parent for t in self._pending}
        if folders and target.parent not in folders:
            raise OutputPathError(
                f"{path}: an output set writes into one folder, {folders.pop()}, but this file is in "
                f"{target.parent}; write the files of one set side by side (or use one set per folder)"
            )
        if target in self._pending:
            raise OutputPathError(f"{path}: added twice to the same output set (as {target}); give each output its own path")
        self._recover_once(target.parent)
        with self._deferring():  # the temp file is registered before a signal can strike
            fd, tmp = _create_temp(target, path)
            self._pending[target] = (tmp, path)
        try:
            _fill_temp(fd, tmp, target, data, path)
        except BaseException:
            del self._pending[target]
            raise
        return target

    @contextmanager
    def _deferring(self):
        """A short critical section: SIGTERM/SIGINT are recorded, then raised when it ends."""
        outer, self._critical = self._critical, True
        try:
            yield
        finally:
            self._critical = outer
        if not outer and self._deferred:
            raise _exception_for(self._deferred.pop(0))

    def add_text(self, path, text: str) -> Path:
        """:meth:`add` of ``text`` encoded as UTF-8."""
        return self.add(path, text.encode("utf-8"))

    # ----------------------------------------------------------------- commit
    def commit(self) -> list[Path]:
        """Install every added output (journal, renames, journal removed). Called by ``__exit__``."""
        moves = [(tmp, target) for target, (tmp, _) in self._pending.items() if tmp is not None]
        if not moves:
            return []
        critical, self._critical = self._critical, True
        try:
            home = moves[0][1].parent  # all targets share it (add() checks)
            journal = home / f"{JOURNAL_PREFIX}{os.getpid()}.{secrets.token_hex(4)}{JOURNAL_SUFFIX}"
            doc = {"format": JOURNAL_FORMAT, "pid": os.getpid(), "moves": [[str(a), str(b)] for a, b in moves]}
            jtmp = _write_temp(journal, json.dumps(doc, allow_nan=False).encode(), self._pending[moves[0][1]][1])
            try:
                os.replace(jtmp, journal)
            except OSError as err:
                _unlink(jtmp)
                raise _user_error(err, self._pending[moves[0][1]][1]) from None
            _fsync_dir(home)
            # committed: from here on the new set is installed, now or by recover()
            self._journaled = {tmp for tmp, _ in moves}
            for tmp, target in moves:
                user = self._pending[target][1]
                try:
                    os.replace(tmp, target)
                except OSError as err:
                    raise OSError(
                        err.errno,
                        f"cannot install {user}: {err.strerror or err}; the journal {journal} lists the "
                        "remaining files: fix the cause, then run igl_slicer.files.recover on its folder",
                        str(user),
                    ) from None
                self._pending[target] = (None, user)
            for folder in {t.parent for _, t in moves}:
                _fsync_dir(folder)
            _unlink(journal)
            _fsync_dir(home)
            self._journaled = set()
        finally:
            self._critical = critical
        self.committed = [t for _, t in moves]
        return self.committed

    def discard(self) -> None:
        """Remove the temporary files of outputs not committed."""
        for tmp, _user in self._pending.values():
            if tmp is not None and tmp not in self._journaled:
                _unlink(tmp)
        self._pending.clear()

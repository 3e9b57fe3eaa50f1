"""``igl-slicer``: the command line. Progress bars and messages live here, never in the kernels.

One module per command (``info``, ``slice``, ``evaluate``, ...), each with ``add_parser(subparsers)``
and ``run(args) -> exit code``; :mod:`._common` holds the options several commands share. Bad input
(any :class:`~igl_slicer.errors.SlicerInputError`) and a file-system error (``OSError``: disk full,
I/O error; the message names the user's path) are one line on stderr and exit code 2. Ctrl-C
(``SIGINT``) is one line and exit code 130, ``SIGTERM`` one line and 143; outputs being written are
discarded (``igl_slicer.files.OutputSet``), so the previous files stay as they were.

Start-up time. ``igl-slicer --help`` and a small part must not wait for libraries they do not use
(numpy, scipy, libigl, pymeshlab, plotting), so the command modules import the library inside
``run`` and import what an option needs (the report, the exporters) only when it is given. Such
imports carry the comment ``# deferred: start-up time``; nowhere else does the package import
inside a function. scipy 1.17 builds its array-API namespace with ``hasattr(numpy, name)`` over
``dir(numpy)``, which imports every lazy numpy submodule (f2py alone is 50 ms) although nothing
here uses them: :func:`defer_numpy_submodules` puts lazy modules in their place first.
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import os
import signal
import sys
import threading

from ..errors import SlicerInputError
from . import batch, evaluate, export, info, report, slicing
from ._common import normalise_argv, value_options

#: the commands, in the order ``--help`` lists them
COMMANDS = (info, slicing, evaluate, export, report, batch)


class _Parser(argparse.ArgumentParser):
    """argparse with the command line's error form: one line on stderr, exit status 2 (argparse
    prints its whole usage block first; the usage stays one ``--help`` away)."""

    def error(self, message: str):
        self.exit(2, f"igl-slicer: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="igl-slicer", description="Non-planar slicing of high-genus surface meshes.")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress of the library")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(func=command.run)
    return p


#: exit status of a run stopped by SIGTERM (128 + 15), as igl_slicer.files raises it
EXIT_SIGTERM = 128 + getattr(signal, "SIGTERM", 15)
#: exit status of a run stopped by Ctrl-C (128 + SIGINT)
EXIT_SIGINT = 128 + getattr(signal, "SIGINT", 2)
#: exit status when standard output was closed by its reader (128 + SIGPIPE)
EXIT_SIGPIPE = 128 + getattr(signal, "SIGPIPE", 13)


def _on_sigterm(signum, _frame):
    raise SystemExit(EXIT_SIGTERM)


def os_error_line(err: OSError) -> str:
    """``<strerror>: <path>`` of a file-system error (files.py puts the user's path in it)."""
    what = err.strerror or str(err)
    where = err.filename if err.filename is not None else ""
    return f"{what}: {where}" if where and str(where) not in what else what


#: numpy submodules no command uses, which scipy's namespace probe would import (about 50 ms)
LAZY_NUMPY = ("f2py", "testing", "ma", "polynomial", "random", "ctypeslib", "char", "rec")


def defer_numpy_submodules(names=LAZY_NUMPY) -> None:
    """Make the numpy submodules ``names`` that are not imported yet lazy modules
    (``importlib.util.LazyLoader``): bound as numpy's attributes, they run on first attribute
    access, so a probe by ``hasattr`` costs nothing and a real use gets the real module."""
    numpy = sys.modules.get("numpy")
    if numpy is None:
        return
    for name in names:
        full = f"numpy.{name}"
        if full in sys.modules:
            continue
        try:
            spec = importlib.util.find_spec(full)
            if spec is None or spec.loader is None:
                continue
            spec.loader = importlib.util.LazyLoader(spec.loader)
            module = importlib.util.module_from_spec(spec)
            sys.modules[full] = module
            spec.loader.exec_module(module)
        except (ImportError, AttributeError, ValueError):  # another numpy: leave it to import as it does
            sys.modules.pop(full, None)
            continue
        setattr(numpy, name, module)  # numpy.__getattr__ would import it again, and recurse


def main(argv=None) -> int:
    defer_numpy_submodules()
    parser = build_parser()
    argv = normalise_argv(list(sys.argv[1:] if argv is None else argv), value_options(parser))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(levelname)s %(name)s: %(message)s")
    old = None
    if (threading.current_thread() is threading.main_thread() and hasattr(signal, "SIGTERM")
            and signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN):  # an ignored SIGTERM stays ignored
        old = signal.signal(signal.SIGTERM, _on_sigterm)  # SIGTERM -> SystemExit(143): finally blocks run
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that left shows here, not in the interpreter's shutdown
        return code
    except SlicerInputError as err:
        print(f"igl-slicer: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader left (igl-slicer info | head): stop quietly, as a shell tool does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_SIGPIPE
    except OSError as err:
        print(f"igl-slicer: error: {os_error_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("igl-slicer: interrupted (SIGINT)", file=sys.stderr)
        return EXIT_SIGINT
    except SystemExit as err:
        if err.code != EXIT_SIGTERM:
            raise
        print("igl-slicer: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_SIGTERM
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)

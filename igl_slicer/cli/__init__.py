"""``igl-slicer``: the command line. Progress bars and messages live here, never in the kernels.

One module per command (``info``, ``slice``, ``evaluate``, ...), each with ``add_parser(subparsers)``
and ``run(args) -> exit code``; :mod:`._common` holds the options several commands share. Bad input
(any :class:`~igl_slicer.errors.SlicerInputError`) is one line on stderr and exit code 2.

Start-up rule (deferred imports). ``igl-slicer --help`` and the parser of every command must stay
cheap: building the parser imports only the standard library, :mod:`igl_slicer.config` and
:mod:`igl_slicer.errors` (numpy at most). A command module therefore imports the library modules
it *runs* (slicer, intake, metrics, export, slices, examples ... and through them scipy, libigl,
pymeshlab) and tqdm inside its ``run(args)``, not at module level, and ``_common`` does the same
in the helpers that load or slice. These function-level imports are optional/deferred imports for
start-up time only, never a way around an import cycle: the import contracts
(``lint-imports``) see them like any other import and must stay KEPT. A test
(``tests/test_cli.py``) checks that ``import igl_slicer.cli`` and ``--help`` load none of scipy,
libigl, pymeshlab or tqdm.
"""

from __future__ import annotations

import argparse
import logging
import sys

from ..errors import SlicerInputError
from . import evaluate, info, slicing

#: the commands, in the order ``--help`` lists them
COMMANDS = (info, slicing, evaluate)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="igl-slicer", description="Non-planar slicing of high-genus surface meshes.")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress of the library")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(func=command.run)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except SlicerInputError as err:
        print(f"igl-slicer: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"igl-slicer: error: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1

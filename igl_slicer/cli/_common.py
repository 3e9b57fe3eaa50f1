"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import numpy as np

from ..config import SliceConfig, cli_options
from ..errors import ConfigError, OutputPathError
from ..examples import example_path
from ..files import STDOUT, OutputSet, Writer, atomic_write_bytes, recover, resolve_target
from ..intake import load_mesh
from ..mesh import Mesh

#: ``--axis -z`` (a value that looks like a flag): rewritten to ``--axis=-z`` before parsing
_SIGNED_AXIS = re.compile(r"^-[xyzXYZ]$")


def _is_negative_number(text: str) -> bool:
    """``-1``, ``-1e5``, ``-inf``, ``-nan``: a value, not a flag (argparse knows only ``-1``/``-1.5``)."""
    if not text.startswith("-"):
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def value_options(parser: argparse.ArgumentParser) -> set[str]:
    """The long options of ``parser`` and its sub-commands that take a value."""
    out: set[str] = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings and action.nargs != 0:
                out.update(o for o in action.option_strings if o.startswith("--"))
    return out


def normalise_argv(argv: list[str], takes_value: set[str] | None = None) -> list[str]:
    """Join an option and a value that looks like a flag: ``--axis -z`` -> ``--axis=-z``,
    ``--layer-height -inf`` -> ``--layer-height=-inf`` (for the options in ``takes_value``),
    so that argparse reads the value instead of an unknown option. ``--`` ends the rewriting."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--":
            out += argv[i:]
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if nxt is not None and ((a == "--axis" and _SIGNED_AXIS.match(nxt))
                                or (takes_value is not None and a in takes_value and _is_negative_number(nxt))):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def parse_axis(text: str):
    """``x``/``-z``/``0,0,1`` -> what :class:`~igl_slicer.config.SliceConfig` takes as ``axis``."""
    if "," in text:
        try:
            return tuple(float(x) for x in text.split(","))
        except ValueError:
            raise ConfigError(f"--axis {text!r}: give x, y, z or three numbers such as 0,0,1") from None
    return text


def add_mesh_arguments(q: argparse.ArgumentParser, axis_default: str | None) -> None:
    q.add_argument("mesh", nargs="?", help="OBJ/STL/PLY/OFF/NPZ mesh (default: the shipped example)")
    q.add_argument("--units", default="mm", help="units of the mesh coordinates (default mm)")
    q.add_argument("--axis", default=axis_default, help="build axis: x, y, z or a vector 0,0,1")
    q.add_argument("--keep-largest", action="store_true", help="keep the largest connected component")
    add_weld_argument(q)


def add_weld_argument(q: argparse.ArgumentParser) -> None:
    """``--weld-tolerance T``: merge vertices closer than T (mesh units) on load."""
    q.add_argument("--weld-tolerance", type=float, default=None, metavar="T",
                   help="merge vertices closer than T mesh units (an unwelded seam); default: exact duplicates only")


def load(args) -> Mesh:
    source = args.mesh if args.mesh is not None else example_path()
    return load_mesh(source, units=args.units, keep_largest=args.keep_largest,
                     weld_tolerance=getattr(args, "weld_tolerance", None))


def _dest(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_")


def add_slice_arguments(q: argparse.ArgumentParser) -> None:
    """The slicing options of ``slice`` (and of commands that slice many parts).

    Flags, types, choices, defaults and help come from the settings' metadata in
    :mod:`igl_slicer.config` (:func:`~igl_slicer.config.cli_options`).
    """
    for opt in cli_options():
        q.add_argument(opt.flag, dest=_dest(opt.flag), type=opt.type, choices=opt.choices, default=None,
                       help=opt.help.replace("%", "%%") + f" [{opt.key}]")
    q.add_argument("--config", help="TOML configuration file")


def config_from(args) -> SliceConfig:
    """The configuration: the TOML file (if any), then the command-line options over it."""
    cfg = SliceConfig.from_toml(args.config) if args.config else SliceConfig()
    changes = {}
    if args.axis is not None:
        changes["axis"] = parse_axis(args.axis)
    for opt in cli_options():
        value = getattr(args, _dest(opt.flag))
        if value is not None:
            changes[opt.key] = value
    return cfg.replace(**changes) if changes else cfg


def jsonable(x):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


# ====================================================================== outputs
def finite_json(x):
    """``x`` with every non-finite float replaced by ``None`` (JSON ``null``), numpy made plain."""
    if isinstance(x, dict):
        return {k: finite_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return finite_json(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def json_bytes(obj, *, indent: int | None = 1) -> bytes:
    """``obj`` as JSON bytes, never ``NaN``/``Infinity`` (non-finite floats become ``null``)."""
    return (json.dumps(finite_json(obj), indent=indent, allow_nan=False) + "\n").encode("utf-8")


class Outputs:
    """The files one command run writes, installed together or not at all (one :class:`OutputSet`).

    Commands *collect* ``(path, bytes or writer)`` pairs while they compute and *commit* once at
    the end; a failure anywhere before the commit (bad input, an exception, Ctrl-C) leaves every
    old file as it was, and the commit installs all new files or, when interrupted, leaves the
    complete old set (``igl_slicer.files`` rolls a half-done commit forward on the next run).

    ::

        outputs = Outputs()
        outputs.expect(args.out, args.gcode)      # check the targets before any work
        ...                                       # compute
        outputs.add(args.out, slices_json(s))     # bytes ...
        outputs.add(args.gcode, lambda fh: write_gcode(fh, s))   # ... or a writer(fh)
        outputs.add_json(args.report, summary)   # JSON, non-finite values as null
        written = outputs.commit()

    Every target lives in one folder (an :class:`OutputSet` rule; a target elsewhere is an
    :class:`~igl_slicer.errors.OutputPathError` naming both). ``None`` paths are skipped, so an
    optional flag can be passed as is. ``-`` (standard output) is refused with other outputs: it cannot be part of an
    all-or-nothing set, unless it is the run's only output (then it is written directly).
    """

    def __init__(self) -> None:
        self._items: list[tuple[str, bytes | Writer]] = []
        self._targets: dict[Path, str] = {}

    def expect(self, *paths) -> None:
        """Check targets early (before slicing): special files, ``-``, duplicates, folders;
        and :func:`~igl_slicer.files.recover` their folders (an interrupted earlier run)."""
        for path in paths:
            if path is not None:
                self._target(path)

    def _target(self, path) -> Path | str:
        user = str(path)
        if user == STDOUT or STDOUT in self._targets.values():
            if self._targets and set(self._targets.values()) != {user}:
                raise OutputPathError("'-' (standard output) can only be the one output of a run: its files are "
                                      "installed together, and standard output cannot wait for the others; give "
                                      "file paths")
            self._targets[STDOUT] = STDOUT
            return STDOUT
        target = resolve_target(user)
        other = self._targets.get(target)
        if other is not None and other != user:
            raise OutputPathError(f"{user} and {other} are the same file; give each output its own path")
        folders = {t.parent for t in self._targets if t != STDOUT}
        if folders and target.parent not in folders:
            (home,) = folders
            raise OutputPathError(f"{user}: the outputs of one run are written side by side, in {home}, "
                                  f"but this file is in {target.parent}; put them in one folder")
        if target not in self._targets:
            recover(target.parent)
        self._targets[target] = user
        return target

    def add(self, path, data: bytes | Writer) -> None:
        """Collect one output: ``bytes``, or ``writer(fh)`` writing to a binary file. ``None`` skips."""
        if path is None:
            return
        self._target(path)
        if any(p == str(path) for p, _ in self._items):
            raise OutputPathError(f"{path}: written twice by one run; give each output its own path")
        self._items.append((str(path), data))

    def add_text(self, path, text: str) -> None:
        """:meth:`add` of UTF-8 text."""
        self.add(path, text.encode("utf-8"))

    def add_json(self, path, obj, *, indent: int | None = 1) -> None:
        """:meth:`add` of ``obj`` as JSON (:func:`json_bytes`: never ``NaN``/``Infinity``)."""
        self.add(path, json_bytes(obj, indent=indent))

    @property
    def paths(self) -> list[str]:
        """The collected paths, in the order added."""
        return [p for p, _ in self._items]

    def commit(self) -> list[Path]:
        """Write every collected output through one :class:`OutputSet`; return the targets."""
        if not self._items:
            return []
        if self._items[0][0] == STDOUT:  # the only output (see _target)
            atomic_write_bytes(STDOUT, self._items[0][1])
            return []
        folder = next(iter(self._targets)).parent
        with OutputSet(folder) as out:
            for path, data in self._items:
                out.add(path, data)
        return list(out.committed)

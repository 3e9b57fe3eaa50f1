"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..config import SliceConfig, cli_options
from ..errors import ConfigError, OutputPathError
from ..files import STDOUT, OutputSet, Writer, atomic_write_bytes, check_writable, recover, resolve_target

if TYPE_CHECKING:
    from ..mesh import Mesh

#: ``--axis -z`` or ``--axis -0.5,0,0.87`` (values that look like flags): rewritten to ``--axis=...`` before parsing
_SIGNED_AXIS = re.compile(r"^-([xyzXYZ]|[^,]*,[^,]*,[^,]*)$")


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


def add_weld_argument(q: argparse.ArgumentParser, default: str = "exact duplicates only") -> None:
    """``--weld-tolerance T``: merge vertices closer than T (mesh units) on load."""
    q.add_argument("--weld-tolerance", type=float, default=None, metavar="T",
                   help=f"merge vertices closer than T mesh units (an unwelded seam); default: {default}")


def add_sliced_mesh_arguments(q: argparse.ArgumentParser) -> None:
    """How a command that reads a slices file reads its mesh: ``--keep-largest`` and
    ``--weld-tolerance`` as the slice run had them (the file records them) unless given, and
    ``--force`` to use a mesh the slices do not lie on."""
    q.add_argument("--keep-largest", action="store_true", default=None,
                   help="keep the largest connected component (default: as the slices file records)")
    add_weld_argument(q, "as the slices file records")
    q.add_argument("--force", action="store_true",
                   help="go on even when the slices' points do not lie on this mesh (another part, moved)")


def load_sliced(args, slices) -> Mesh:
    """The mesh ``args.mesh`` read the way ``slices`` were made (:func:`igl_slicer.intake.load_sliced_mesh`),
    checked to be the sliced one (:func:`igl_slicer.metrics.check_pairing`: a
    :class:`~igl_slicer.errors.PairingError` unless ``--force``; its warnings go to stderr)."""
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..intake import load_sliced_mesh
    from ..metrics import check_pairing

    mesh = load_sliced_mesh(args.mesh, slices, keep_largest=args.keep_largest, weld_tolerance=args.weld_tolerance)
    for note in check_pairing(slices, mesh, getattr(args, "layer_height", None), force=args.force):
        print(f"igl-slicer: warning: {note}", file=sys.stderr)
    return mesh


def add_boundary_arguments(q: argparse.ArgumentParser) -> None:
    """Overrides of the interface loops (ids as ``igl-slicer info`` shows them)."""
    q.add_argument("--lower", metavar="IDS", help="comma-separated loop ids to make lower interfaces")
    q.add_argument("--upper", metavar="IDS", help="comma-separated loop ids to make upper interfaces")
    q.add_argument("--boundaries", nargs=2, metavar=("LOW.json", "HIGH.json"),
                   help="compas_slicer boundary files: JSON lists of the lower / upper loops' vertex indices")


def parse_ids(text: str, flag: str) -> tuple[int, ...]:
    """``"0,3"`` -> ``(0, 3)``."""
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"{flag} {text!r}: give loop ids separated by commas, such as 0,3") from None


def boundary_changes(args) -> dict:
    """``SliceConfig.replace`` keys for the boundary options given on the command line."""
    changes = {}
    if getattr(args, "lower", None) is not None:
        changes["boundaries.lower_ids"] = parse_ids(args.lower, "--lower")
    if getattr(args, "upper", None) is not None:
        changes["boundaries.upper_ids"] = parse_ids(args.upper, "--upper")
    if getattr(args, "boundaries", None):
        changes["boundaries.boundary_files"] = tuple(args.boundaries)
    return changes


def shipped_example() -> Path:
    """The path of the shipped example mesh (what a command reads when given no mesh)."""
    from ..examples import example_path  # deferred: start-up time (the examples import pymeshlab)

    return example_path()


def load(args) -> Mesh:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..intake import load_mesh

    source = args.mesh if args.mesh is not None else shipped_example()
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
    q.add_argument("--no-partial-layers", action="store_true",
                   help="only the controller's full layers (the paper's), no partial layers in wide gaps")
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
    changes.update(boundary_changes(args))
    if getattr(args, "no_partial_layers", False):
        changes["partial.enabled"] = False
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


def check_layer_height(h: float | None) -> float | None:
    """``--layer-height`` of the commands that read a slices file: None (the file's) or a positive finite number of mm."""
    if h is not None and not (math.isfinite(h) and h > 0):
        raise ConfigError(f"--layer-height must be a positive finite number of mm, got {h!r}")
    return h


def input_files(args) -> list:
    """The files a command's arguments name for reading (mesh, slices, config, printer, boundary files)."""
    named = [getattr(args, k, None) for k in ("mesh", "slices", "config", "printer")]
    return named + list(getattr(args, "boundaries", None) or ())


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
        self._inputs: dict[Path, str] = {}

    def inputs(self, *paths) -> None:
        """The files the run reads (``None`` skipped): no output may replace one of them."""
        for path in paths:
            if path is None or str(path) in ("", STDOUT):
                continue
            real = Path(os.path.realpath(path))
            self._inputs.setdefault(real, str(path))
            user = self._targets.get(real)
            if user is not None:
                self._refuse_input(user, str(path))

    @staticmethod
    def _refuse_input(user: str, source: str) -> None:
        raise OutputPathError(f"{user}: is also an input of this run ({source}); writing it would destroy the "
                              "input: give the output another path")

    def expect(self, *paths) -> None:
        """Check targets early (before slicing): special files, ``-``, duplicates, inputs, folders
        (that they exist and are writable); and :func:`~igl_slicer.files.recover` their folders (an
        interrupted earlier run)."""
        seen: dict[Path | str, str] = {}
        for path in paths:
            if path is not None:
                target = self._target(path)
                if target in seen and target != STDOUT:
                    raise OutputPathError(f"{path} and {seen[target]} are the same file; give each output its own path")
                seen[target] = str(path)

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
        if target in self._inputs:
            self._refuse_input(user, self._inputs[target])
        folders = {t.parent for t in self._targets if t != STDOUT}
        if folders and target.parent not in folders:
            (home,) = folders
            raise OutputPathError(f"{user}: the outputs of one run are written side by side, in {home}, "
                                  f"but this file is in {target.parent}; put them in one folder")
        if not folders:
            check_writable(target.parent)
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


def add_export_arguments(q: argparse.ArgumentParser) -> None:
    """Toolpath outputs and organisation options (``slice`` and ``export``)."""
    g = q.add_argument_group("toolpath exports (docs/toolpath_formats.md)")
    g.add_argument("--printpoints", metavar="P.json", help="compas_slicer print points JSON")
    g.add_argument("--nested", action="store_true", help="print points in compas_slicer's layer_i/path_j form")
    g.add_argument("--gcode", metavar="P.gcode", help="non-planar Marlin G-code (mm)")
    g.add_argument("--robot-csv", metavar="P.csv", help="robot targets CSV (frames, quaternions, KUKA ABC)")
    g.add_argument("--out-units", default="mm", help="length unit of the robot CSV (default mm)")
    g.add_argument("--printer", metavar="profile.toml", help="printer profile for the G-code (default: 0.4 mm nozzle)")
    g.add_argument("--spacing", type=float, metavar="MM", help="print point spacing in mm (default: the layer height)")
    g.add_argument("--order", choices=["layers", "branches"], help="print layer by layer (default) or branch-wise")
    g.add_argument("--direction", choices=["ccw", "cw"], help="curve direction (default ccw: g x n)")
    g.add_argument("--seam-angle", type=float, metavar="DEG", help="side of the seams across the axis (default 180)")
    g.add_argument("--clearance-height", type=float, metavar="MM", help="branch-wise: height a branch may rise (50)")
    g.add_argument("--clearance-radius", type=float, metavar="MM", help="travels clear printed points within it")
    g.add_argument("--lift", type=float, metavar="MM", help="travel height above printed points (default 2 h)")
    g.add_argument("--speed", type=float, metavar="MM_S", help="reference print speed at the target layer height (30)")
    g.add_argument("--speed-mode", choices=["section", "flow"],
                   help="constant bead section (default) or constant speed")
    g.add_argument("--max-tilt", type=float, metavar="DEG", help="largest tool-axis tilt from the build axis (45)")
    g.add_argument("--nozzle-cone", type=float, metavar="DEG",
                   help="half-angle of the nozzle's body above its tip, for the points flagged under printed "
                        "material (45; slimmer nozzles less)")


#: export option -> ToolpathOptions field
_EXPORT_OPTIONS = {
    "spacing": "spacing_mm", "order": "order", "direction": "direction", "seam_angle": "seam_angle_deg",
    "clearance_height": "clearance_height_mm", "clearance_radius": "clearance_radius_mm", "lift": "lift_mm",
    "speed": "speed_mm_s", "speed_mode": "speed_mode", "max_tilt": "max_tilt_deg", "nozzle_cone": "nozzle_cone_deg",
}


def wants_export(args) -> bool:
    return bool(args.printpoints or args.gcode or args.robot_csv)


def export_targets(args) -> tuple:
    """The toolpath files the arguments ask for (None where not asked)."""
    return args.printpoints, args.gcode, args.robot_csv


def export_settings(args):
    """``(ToolpathOptions, printer profile or None)`` of the export options, checked (a bad value,
    unit or profile fails here, before any slicing); ``(None, None)`` when nothing is exported."""
    if not wants_export(args):
        return None, None
    from ..toolpath import ToolpathOptions, load_printer  # deferred: start-up time
    from ..mesh import UNIT_MM

    opts = {field: getattr(args, name) for name, field in _EXPORT_OPTIONS.items() if getattr(args, name) is not None}
    if args.out_units not in UNIT_MM:
        raise ConfigError(f"--out-units {args.out_units!r}: the robot CSV's length unit is one of {', '.join(UNIT_MM)}")
    return ToolpathOptions(**opts), (load_printer(args.printer) if args.gcode else None)


def collect_exports(slices, mesh, args, outputs: Outputs):
    """Organise ``slices`` once and add the toolpath files the arguments ask for to ``outputs``;
    returns the toolpath (None when nothing is exported)."""
    if not wants_export(args):
        return None
    from ..toolpath import gcode_text, organize, robot_csv  # deferred: start-up time
    from ..toolpath.printpoints import printpoints_json

    options, profile = export_settings(args)
    toolpath = organize(slices, mesh, options, layer_height_mm=getattr(args, "layer_height", None))
    if args.printpoints:
        outputs.add_text(args.printpoints, printpoints_json(toolpath, nested=args.nested) + "\n")
    if args.gcode:
        outputs.add_text(args.gcode, gcode_text(toolpath, profile))
    if args.robot_csv:
        outputs.add_text(args.robot_csv, robot_csv(toolpath, args.out_units))
    return toolpath

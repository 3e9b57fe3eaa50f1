"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse

import numpy as np

from ..config import SliceConfig, cli_options
from ..errors import ConfigError
from ..examples import example_path
from ..export import ToolpathOptions, export
from ..intake import load_mesh
from ..mesh import Mesh, mm_per_unit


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


def load(args) -> Mesh:
    source = args.mesh if args.mesh is not None else example_path()
    return load_mesh(source, units=args.units, keep_largest=args.keep_largest)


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


#: export option -> ToolpathOptions field
_EXPORT_OPTIONS = {
    "spacing": "spacing_mm", "order": "order", "direction": "direction", "seam_angle": "seam_angle_deg",
    "clearance_height": "clearance_height_mm", "clearance_radius": "clearance_radius_mm", "lift": "lift_mm",
    "speed": "speed_mm_s", "speed_mode": "speed_mode", "max_tilt": "max_tilt_deg",
}


def wants_export(args) -> bool:
    return bool(args.printpoints or args.gcode or args.robot_csv)


def write_exports(slices, mesh, args) -> list:
    """Write the toolpath files the arguments ask for; returns the paths written (maybe none)."""
    if not wants_export(args):
        return []
    opts = {field: getattr(args, name) for name, field in _EXPORT_OPTIONS.items() if getattr(args, name) is not None}
    mm_per_unit(args.out_units)  # validates the unit before any work
    _, written = export(slices, mesh, printpoints=args.printpoints, gcode=args.gcode, robot=args.robot_csv,
                        options=ToolpathOptions(**opts), printer=args.printer, nested=args.nested,
                        out_units=args.out_units)
    return written

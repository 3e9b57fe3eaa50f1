"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse

import numpy as np

from ..config import SliceConfig, cli_options
from ..errors import ConfigError
from ..examples import example_path
from ..intake import load_mesh
from ..mesh import Mesh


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
    return cfg.replace(**changes) if changes else cfg


def jsonable(x):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")

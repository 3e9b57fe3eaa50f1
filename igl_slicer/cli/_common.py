"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse

import numpy as np

from ..config import SliceConfig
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


def load(args) -> Mesh:
    source = args.mesh if args.mesh is not None else example_path()
    return load_mesh(source, units=args.units, keep_largest=args.keep_largest)


def add_slice_arguments(q: argparse.ArgumentParser) -> None:
    """The slicing options of ``slice`` (and of commands that slice many parts)."""
    q.add_argument("--layer-height", type=float, help="target layer height in mm (default 15)")
    q.add_argument("--method", choices=["conformal", "paper", "planar", "upper", "lower", "both"])
    q.add_argument("--geodesic", choices=["heat", "dijkstra", "exact"])
    q.add_argument("--alpha", type=float, help="controller blend in [0, 1] (default 0.5)")
    q.add_argument("--samples", type=int, help="points per curve (default 200)")
    q.add_argument("--no-partial-layers", action="store_true",
                   help="only the controller's full layers (the paper's), no partial layers in wide gaps")
    q.add_argument("--config", help="TOML configuration file")


def config_from(args) -> SliceConfig:
    """The configuration: the TOML file (if any), then the command-line options over it."""
    cfg = SliceConfig.from_toml(args.config) if args.config else SliceConfig()
    changes = {}
    if args.axis is not None:
        changes["axis"] = parse_axis(args.axis)
    if args.geodesic is not None:
        changes["geodesic"] = args.geodesic
    if args.method is not None:
        changes["field.method"] = args.method
    if args.layer_height is not None:
        changes["levels.layer_height_mm"] = args.layer_height
    if args.alpha is not None:
        changes["levels.alpha"] = args.alpha
    if args.samples is not None:
        changes["curves.samples"] = args.samples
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

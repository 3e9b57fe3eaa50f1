"""Options and steps shared by several commands."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

import numpy as np

from ..config import SliceConfig, cli_options
from ..errors import ConfigError

if TYPE_CHECKING:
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
    from ..examples import example_path  # deferred: start-up time (see the package docstring)
    from ..intake import load_mesh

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
    return cfg.replace(**changes) if changes else cfg


def jsonable(x):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")

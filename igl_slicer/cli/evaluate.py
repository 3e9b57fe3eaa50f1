"""``igl-slicer evaluate``: the paper's metrics and more for a slices file on its mesh."""

from __future__ import annotations

import json

from ..errors import ConfigError
from ._common import parse_axis


def add_parser(sub):
    q = sub.add_parser("evaluate", help="evaluate a slices file: h_eff, gradients, conformance, coverage")
    q.add_argument("slices", help="slices JSON (igl-slicer slice, or any file of layers of curves of points)")
    q.add_argument("mesh", help="the mesh that was sliced")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--axis", default=None, help="build axis for classifying the interface loops (default: the file's)")
    q.add_argument("--layer-height", type=float, default=None, help="target layer height in mm (default: the file's)")
    q.add_argument("--json", metavar="OUT", help="also write the summary as JSON (atomically)")
    return q


def run(args) -> int:
    # deferred: start-up time (see the package docstring)
    from ..files import atomic_write_text
    from ..intake import load_mesh
    from ..metrics import evaluate, format_table
    from ..slices import read_slices

    slices = read_slices(args.slices)
    units = args.units if args.units is not None else slices.units
    if units != slices.units:
        raise ConfigError(
            f"{args.slices!r} is in {slices.units!r} but --units says {units!r}; omit --units to use the "
            "slices file's units"
        )
    mesh = load_mesh(args.mesh, units=units)
    axis = parse_axis(args.axis) if args.axis is not None else None
    summary = evaluate(slices, mesh, args.layer_height, axis=axis).summary()
    print(format_table(summary))
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0

"""``igl-slicer evaluate``: the paper's metrics and more for a slices file on its mesh."""

from __future__ import annotations

import sys

from ..errors import ConfigError, SlicesFileError
from ..files import recover
from ._common import (
    Outputs, add_sliced_mesh_arguments, check_layer_height, input_files, json_bytes, load_sliced, parse_axis,
)


def add_parser(sub):
    q = sub.add_parser("evaluate", help="evaluate a slices file: h_eff, gradients, conformance, coverage")
    q.add_argument("slices", help="slices JSON (igl-slicer slice, or any file of layers of curves of points)")
    q.add_argument("mesh", help="the mesh that was sliced")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--axis", default=None, help="build axis for classifying the interface loops (default: the file's)")
    q.add_argument("--layer-height", type=float, default=None, help="target layer height in mm (default: the file's)")
    q.add_argument("--json", metavar="OUT", help="also write the summary as JSON (atomically; - for stdout)")
    add_sliced_mesh_arguments(q)
    return q


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..metrics import evaluate, format_table
    from ..slices import read_slices

    outputs = Outputs()
    outputs.inputs(*input_files(args))
    if args.json and args.json != "-":
        outputs.expect(args.json)
    recover(args.slices)  # an interrupted slice run may have left its set half installed
    slices = read_slices(args.slices)
    units = args.units if args.units is not None else slices.units
    if units != slices.units:
        raise ConfigError(
            f"{args.slices!r} is in {slices.units!r} but --units says {units!r}; omit --units to use the "
            "slices file's units"
        )
    check_layer_height(args.layer_height)
    if not slices.curves:
        raise SlicesFileError(f"{args.slices!r} has {len(slices.layers)} layer(s) but no curves: nothing to evaluate")
    if args.layer_height is None and not slices.layer_height_mm == slices.layer_height_mm:  # NaN: not in the file
        raise ConfigError(f"{args.slices!r} does not give its layer height; pass --layer-height (mm)")
    mesh = load_sliced(args, slices)
    axis = parse_axis(args.axis) if args.axis is not None else None
    summary = evaluate(slices, mesh, args.layer_height, axis=axis).summary()
    print(format_table(summary))
    if args.json == "-":
        sys.stdout.write(json_bytes(summary).decode("utf-8"))
    elif args.json:
        outputs.add(args.json, json_bytes(summary))
        outputs.commit()
        print(f"wrote {args.json}")
    return 0

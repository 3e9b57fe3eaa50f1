"""``igl-slicer export``: toolpath files from a slices file, without slicing again."""

from __future__ import annotations

from ..errors import ConfigError
from ._common import (
    Outputs, add_export_arguments, add_sliced_mesh_arguments, check_layer_height, collect_exports, export_targets,
    input_files, load_sliced, wants_export,
)


def add_parser(sub):
    q = sub.add_parser("export", help="write print points JSON, G-code or robot CSV from a slices file")
    q.add_argument("slices", help="slices JSON (igl-slicer slice)")
    q.add_argument("mesh", nargs="?", help="the sliced mesh (needed when curves carry no normals)")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--layer-height", type=float, default=None,
                   help="layer height in mm, for spacing, lifts and bead sizes (default: the file's)")
    add_sliced_mesh_arguments(q)
    add_export_arguments(q)
    return q


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..slices import read_slices

    if not wants_export(args):
        raise ConfigError("nothing to export: give --printpoints P.json, --gcode P.gcode and/or --robot-csv P.csv")
    check_layer_height(args.layer_height)
    slices = read_slices(args.slices)
    units = args.units if args.units is not None else slices.units
    if units != slices.units:
        raise ConfigError(f"{args.slices!r} is in {slices.units!r} but --units says {units!r}; omit --units")
    outputs = Outputs()
    outputs.inputs(*input_files(args))
    outputs.expect(*export_targets(args))  # refused targets fail before any work
    mesh = load_sliced(args, slices) if args.mesh else None
    collect_exports(slices, mesh, args, outputs)
    outputs.commit()
    print("wrote " + ", ".join(outputs.paths))
    return 0

"""``igl-slicer slice``: slice a mesh into non-planar layers (slices JSON, optional toolpath)."""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from ..examples import example_path
from ..export.toolpath import plan_toolpath, printpoints_csv
from ..mesh import mm_per_unit
from ..model import Slices
from ..slicer import Slicer, mesh_record
from ..slices import slices_json
from ._common import Outputs, add_mesh_arguments, add_slice_arguments, config_from, load


def add_parser(sub):
    q = sub.add_parser("slice", help="slice a mesh into non-planar layers (JSON)")
    add_mesh_arguments(q, None)
    add_slice_arguments(q)
    q.add_argument("--out", help="output slices JSON (default <mesh>_slices.json)")
    q.add_argument("--printpoints", help="also write the seam-aligned toolpath as CSV (one row per print point)")
    q.add_argument("--force", action="store_true",
                   help="slice even when the part and the layer height make fewer than 3 or more than 1e5 layers")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return q


def default_out(args) -> Path:
    """``<mesh stem>_slices.json`` in the current folder."""
    source = Path(args.mesh) if args.mesh is not None else example_path()
    return Path(f"{source.stem}_slices.json")


def printpoints_bytes(slices: Slices) -> bytes:
    """The seam-aligned toolpath CSV of ``slices`` (as :func:`write_printpoints_csv` writes it)."""
    planned = plan_toolpath(slices.layers, axis=slices.axis)
    h = slices.layer_height_mm / mm_per_unit(slices.units)
    return printpoints_csv(planned, slices.units, h).encode("utf-8")


def collect_outputs(args, result, outputs: Outputs, out: Path) -> None:
    """Every file of this run, in one set (add an export here: ``outputs.add(path, bytes or writer)``)."""
    outputs.add(out, slices_json(result.slices))
    if args.printpoints:
        outputs.add(args.printpoints, printpoints_bytes(result.slices))


def run(args) -> int:
    cfg = config_from(args)  # bad settings (--layer-height inf) fail here, before anything is read or written
    out = Path(args.out) if args.out else default_out(args)
    outputs = Outputs()
    outputs.expect(out, args.printpoints)  # refused targets fail before slicing; recovers their folder
    say = sys.stderr if str(out) == "-" else sys.stdout  # the slices JSON may go to standard output
    mesh = load(args)
    repairs = mesh_record(mesh)["repairs"]
    if repairs:
        print(f"{mesh.name}: intake repaired {', '.join(f'{v} {k}' for k, v in repairs.items())}; "
              "counts and face indices in the output refer to the repaired mesh", file=say)
    bar = tqdm(total=1.0, desc="layers", unit="field", file=sys.stderr, disable=args.quiet,
               bar_format="{l_bar}{bar}| tau {n:.3f}/1 [{elapsed}]")

    def progress(index: int, tau: float) -> None:
        bar.n = tau
        bar.set_postfix_str(f"layer {index}", refresh=False)
        bar.refresh()

    try:
        result = Slicer(mesh, cfg).slice(on_level=progress, force=args.force)
    finally:
        bar.close()
    collect_outputs(args, result, outputs, out)
    outputs.commit()
    s = result.summary()
    print(f"{mesh.name}: {s['layers']} layers, {s['curves']} curves "
          f"({s['closed_fraction']:.1%} closed, {s['open_curves']} open), {s['saddles']} saddles, "
          f"path {s['path_length']:.1f} {mesh.units}", file=say)
    print("time per stage: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items()), file=say)
    print("wrote " + " and ".join(outputs.paths), file=say)
    return 0

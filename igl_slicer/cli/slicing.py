"""``igl-slicer slice``: slice a mesh into non-planar layers (slices JSON, optional toolpath)."""

from __future__ import annotations

import sys
from pathlib import Path

from ._common import add_mesh_arguments, add_slice_arguments, config_from, load


def add_parser(sub):
    q = sub.add_parser("slice", help="slice a mesh into non-planar layers (JSON)")
    add_mesh_arguments(q, None)
    add_slice_arguments(q)
    q.add_argument("--out", help="output slices JSON (default <mesh>_slices.json)")
    q.add_argument("--printpoints", help="also write the seam-aligned toolpath as CSV (one row per print point)")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return q


def run(args) -> int:
    # deferred: start-up time (see the package docstring)
    from tqdm import tqdm

    from ..slicer import Slicer

    cfg = config_from(args)
    mesh = load(args)
    out = Path(args.out) if args.out else Path(f"{Path(mesh.name).stem}_slices.json")
    bar = tqdm(total=1.0, desc="layers", unit="field", file=sys.stderr, disable=args.quiet,
               bar_format="{l_bar}{bar}| tau {n:.3f}/1 [{elapsed}]")

    def progress(index: int, tau: float) -> None:
        bar.n = tau
        bar.set_postfix_str(f"layer {index}", refresh=False)
        bar.refresh()

    try:
        result = Slicer(mesh, cfg).slice(on_level=progress)
    finally:
        bar.close()
    result.save(out)
    if args.printpoints:
        from ..export.toolpath import write_printpoints_csv  # only when asked for

        write_printpoints_csv(result.slices, args.printpoints)
    s = result.summary()
    print(f"{mesh.name}: {s['layers']} layers, {s['curves']} curves "
          f"({s['closed_fraction']:.1%} closed, {s['open_curves']} open), {s['saddles']} saddles, "
          f"path {s['path_length']:.1f} {mesh.units}")
    print("time per stage: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items()))
    print(f"wrote {out}" + (f" and {args.printpoints}" if args.printpoints else ""))
    return 0

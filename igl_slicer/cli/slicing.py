"""``igl-slicer slice``: slice a mesh into non-planar layers (slices JSON, optional toolpath exports)."""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from ..report import require_matplotlib, require_plotly
from ..slicer import Slicer
from ._common import add_export_arguments, add_mesh_arguments, add_slice_arguments, config_from, load, write_exports


def add_parser(sub):
    q = sub.add_parser("slice", help="slice a mesh into non-planar layers (JSON)")
    add_mesh_arguments(q, None)
    add_slice_arguments(q)
    q.add_argument("--out", help="output slices JSON (default <mesh>_slices.json)")
    q.add_argument("--report", metavar="HTML", help="also write the self-contained HTML report (needs plotly)")
    q.add_argument("--plot", metavar="PNG", help="also write a PNG picture of the layers (needs matplotlib)")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_export_arguments(q)
    return q


def run(args) -> int:
    cfg = config_from(args)
    if args.report:
        require_plotly()  # fail before the slicing, not after it
    if args.plot:
        require_matplotlib()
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
    written = write_exports(result.slices, mesh, args)
    for loop in result.boundaries.loops:
        if loop.middle_range and loop.rule != "override":
            print(f"igl-slicer: warning: loop {loop.id} lies in the middle of the build range; the {loop.rule} rule made "
                  f"it {loop.side} (margin {loop.margin:.3g} {loop.margin_unit}); check it with `igl-slicer info` or set it with "
                  f"--lower/--upper {loop.id}", file=sys.stderr)
    pictures = [p for p in (args.report, args.plot) if p]
    if pictures:
        evaluation = result.evaluate()
        if args.report:
            result.report(args.report, evaluation=evaluation)
        if args.plot:
            result.plot(args.plot, evaluation=evaluation)
    s = result.summary()
    print(f"{mesh.name}: {s['layers']} layers, {s['curves']} curves "
          f"({s['closed_fraction']:.1%} closed, {s['open_curves']} open), {s['saddles']} saddles, "
          f"path {s['path_length']:.1f} {mesh.units}")
    print("time per stage: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items()))
    print(f"wrote {out}" + "".join(f", {p}" for p in (*written, *pictures)))
    return 0

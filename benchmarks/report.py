"""Size and time of the pictures: the HTML report and the PNG, on the shipped example and a big truss.

Slices each part (time not counted), evaluates it, then times :func:`igl_slicer.report.html_report`
and :func:`igl_slicer.report.write_png` and records the file sizes and what the display budget
kept. Results go to ``benchmarks/results/report.json`` (and are quoted in ``report.md``).
Measures only; asserts nothing.

    python benchmarks/report.py                  # the example (~15k vertices) and a ~300k-vertex truss
    python benchmarks/report.py --sizes 80000    # other truss sizes instead of 300k
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def measure(name: str, mesh, workdir: Path) -> dict:
    import numpy as np

    from igl_slicer import report
    from igl_slicer.slicer import Slicer

    t = time.perf_counter()
    result = Slicer(mesh).slice()
    t_slice = time.perf_counter() - t
    t = time.perf_counter()
    evaluation = result.evaluate()
    t_eval = time.perf_counter() - t
    options = dict(boundaries=result.boundaries, saddles=result.critical.saddles, evaluation=evaluation)
    t = time.perf_counter()
    page = report.html_report(result.slices, mesh, **options)
    t_html = time.perf_counter() - t
    html_path = workdir / f"{name}.html"
    html_path.write_text(page, encoding="utf-8")
    fig = report.figure(result.slices, mesh, **options)
    t = time.perf_counter()
    png = report.write_png(result.slices, mesh, workdir / f"{name}.png", **options)
    t_png = time.perf_counter() - t
    n_points = sum(c.n_points for c in result.slices.curves)
    return {
        "part": name,
        "vertices": mesh.n_vertices,
        "faces": mesh.n_faces,
        "layers": len(result.layers),
        "curves": len(result.slices.curves),
        "layer_points": n_points,
        "mesh_faces_shown": len(fig.data[0].i),
        "layer_points_shown": int(sum(np.isfinite(np.asarray(t.x, dtype=float)).sum() for t in fig.data
                                      if t.name in ("layers", "partial layers"))),
        "display_note": fig.layout.meta["note"],
        "html_mb": html_path.stat().st_size / 1e6,
        "png_kb": png.stat().st_size / 1e3,
        "slice_s": t_slice,
        "evaluate_s": t_eval,
        "html_s": t_html,
        "png_s": t_png,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="*", default=[300_000], help="truss target vertex counts")
    p.add_argument("--out", type=Path, default=RESULTS / "report.json")
    args = p.parse_args(argv)

    from igl_slicer.examples import load_example, truss_segment
    from igl_slicer.mesh import Mesh

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        rows.append(measure("example", load_example(), work))
        print(json.dumps(rows[-1]))
        for size in args.sizes:
            s = truss_segment(target_vertices=size)
            rows.append(measure(f"truss_{size}", Mesh(s.V, s.F, units="mm", name=f"truss_{size}"), work))
            print(json.dumps(rows[-1]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""End-to-end pipeline benchmark: load -> slice -> JSON, per stage and in total, with peak memory.

Every configuration runs in a fresh subprocess so its peak resident memory (``ru_maxrss``) is its
own. Results go to ``benchmarks/results/pipeline.{json,md}``. Measures only; asserts nothing.

    python benchmarks/pipeline.py                       # ~20k, ~80k, ~300k vertices, all backends
    python benchmarks/pipeline.py --sizes 20000 --backends heat dijkstra
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"

#: the exact backend is skipped above this size (one exact query takes ~30 s at 80k vertices)
EXACT_MAX_VERTICES = 40_000


def run_one(size: int, backend: str, workdir: Path) -> dict:
    """Generate a truss segment, then time load -> slice -> write in this process."""
    import numpy as np

    from igl_slicer.config import SliceConfig
    from igl_slicer.examples import truss_segment
    from igl_slicer.intake import load_mesh
    from igl_slicer.slicer import slice_mesh

    shape = truss_segment(genus=6, target_vertices=size, tilt_lower_deg=8.0, stagger=60.0, seed=1)
    path = workdir / f"truss_{size}.npz"
    np.savez(path, V=shape.V, F=shape.F)
    t0 = time.perf_counter()
    mesh = load_mesh(path, units="mm")
    t_load = time.perf_counter() - t0
    result = slice_mesh(mesh, config=SliceConfig(geodesic=backend))
    t1 = time.perf_counter()
    result.save(workdir / f"truss_{size}_{backend}.json")
    t_write = time.perf_counter() - t1
    stages = {"load": t_load, **result.timings, "write_json": t_write}
    stages["total"] = t_load + result.timings["total"] + t_write
    s = result.summary()
    return {
        "size_target": size,
        "vertices": mesh.n_vertices,
        "faces": mesh.n_faces,
        "backend": backend,
        "layers": s["layers"],
        "curves": s["curves"],
        "closed_fraction": s["closed_fraction"],
        "saddles": s["saddles"],
        "stages_s": stages,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[20_000, 80_000, 300_000])
    p.add_argument("--backends", nargs="+", default=["heat", "dijkstra", "exact"])
    p.add_argument("--child", nargs=2, metavar=("SIZE", "BACKEND"), help=argparse.SUPPRESS)
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)

    if args.child:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(run_one(int(args.child[0]), args.child[1], Path(tmp))))
        return 0

    rows = []
    for size in args.sizes:
        for backend in args.backends:
            if backend == "exact" and size > EXACT_MAX_VERTICES:
                rows.append({"size_target": size, "backend": backend, "skipped": f"exact above {EXACT_MAX_VERTICES} vertices"})
                continue
            print(f"[pipeline] {size} vertices, {backend} ...", file=sys.stderr, flush=True)
            proc = subprocess.run([sys.executable, __file__, "--child", str(size), backend],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                rows.append({"size_target": size, "backend": backend, "error": proc.stderr.strip().splitlines()[-1:]})
                continue
            rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pipeline.json").write_text(json.dumps(rows, indent=1) + "\n")
    (args.out / "pipeline.md").write_text(to_markdown(rows))
    print(to_markdown(rows))
    return 0


def to_markdown(rows: list[dict]) -> str:
    stages = ["load", "geodesic_setup", "boundaries", "critical_points", "field", "levels_and_curves", "write_json", "total"]
    head = "| vertices | backend | layers | curves | closed | " + " | ".join(stages) + " | peak MB |\n"
    head += "|" + "---|" * (6 + len(stages)) + "\n"
    lines = []
    for r in rows:
        if "stages_s" not in r:
            lines.append(f"| ~{r['size_target']} | {r['backend']} | {r.get('skipped') or r.get('error')} |")
            continue
        t = r["stages_s"]
        lines.append(
            f"| {r['vertices']} | {r['backend']} | {r['layers']} | {r['curves']} | {r['closed_fraction']:.3f} | "
            + " | ".join(f"{t.get(s, 0.0):.2f}" for s in stages)
            + f" | {r['peak_rss_mb']:.0f} |"
        )
    note = ("\nTimes in seconds (2-core machine, warm caches, one run each); peak MB is the process's "
            "maximum resident set size, including the Python interpreter and libraries (~150 MB).\n")
    return "# Pipeline benchmark\n\n" + head + "\n".join(lines) + "\n" + note


if __name__ == "__main__":
    sys.exit(main())

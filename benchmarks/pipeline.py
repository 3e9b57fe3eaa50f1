"""End-to-end pipeline benchmark: load -> slice -> JSON, per stage and in total, with peak memory.

Every configuration runs in a fresh subprocess so its peak resident memory (``ru_maxrss``) is its
own. Results go to ``benchmarks/results/pipeline.{json,md}``. Measures only; asserts nothing.

    python benchmarks/pipeline.py                       # ~30k, ~100k, ~300k vertices, all backends
    python benchmarks/pipeline.py --sizes 30000 --backends heat dijkstra

Besides the stages, every run reports its CPU seconds, the geodesic solver's setup and the
wall / CPU time spent inside its queries (``geodesic_queries``, part of the boundaries, critical
points and field stages), so the geodesic share of a run is visible; the markdown ends with the
scaling ratio t(largest) / t(smallest) per backend.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"

#: the exact backend is skipped above this size (one exact query takes ~30 s at 80k vertices)
EXACT_MAX_VERTICES = 40_000


class _TimedQueries:
    """A solver proxy that adds up the wall and CPU time of its queries."""

    def __init__(self, solver):
        self._solver = solver
        self.name, self.mesh = solver.name, solver.mesh
        self.wall = self.cpu = 0.0
        self.sets = 0

    def _timed(self, fn, n):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        self.wall += time.perf_counter() - w
        self.cpu += time.process_time() - c
        self.sets += n
        return out

    def distance(self, sources, max_distance=None):
        return self._timed(lambda: self._solver.distance(sources, max_distance=max_distance), 1)

    def distances(self, source_sets, max_distance=None):
        return self._timed(lambda: self._solver.distances(source_sets, max_distance=max_distance), len(source_sets))


def run_one(size: int, backend: str, workdir: Path) -> dict:
    """Generate a truss segment, then time load -> slice -> write in this process."""
    import numpy as np

    from igl_slicer.config import SliceConfig
    from igl_slicer.geodesics import make_solver
    from igl_slicer.examples import truss_segment
    from igl_slicer.intake import load_mesh
    from igl_slicer.slicer import Slicer

    shape = truss_segment(genus=6, target_vertices=size, tilt_lower_deg=8.0, stagger=60.0, seed=1)
    path = workdir / f"truss_{size}.npz"
    np.savez(path, V=shape.V, F=shape.F)
    t0, c0 = time.perf_counter(), time.process_time()
    mesh = load_mesh(path, units="mm")
    t_load = time.perf_counter() - t0
    t1 = time.perf_counter()
    solver = _TimedQueries(make_solver(mesh, backend))
    t_setup = time.perf_counter() - t1
    result = Slicer(mesh, SliceConfig(geodesic=backend), solver=solver).slice()
    t1 = time.perf_counter()
    result.save(workdir / f"truss_{size}_{backend}.json")
    t_write = time.perf_counter() - t1
    stages = {"load": t_load, **result.timings, "write_json": t_write}
    stages["geodesic_setup"] = t_setup
    stages["geodesic_queries"] = solver.wall
    stages["total"] = t_load + t_setup + result.timings["total"] + t_write
    cpu_total = time.process_time() - c0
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
        "cpu_total_s": cpu_total,
        "geodesic_query_sets": solver.sets,
        "geodesic_queries_cpu_s": solver.cpu,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "load_average": os.getloadavg()[0],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[30_000, 100_000, 300_000])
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
    stages = ["load", "geodesic_setup", "boundaries", "critical_points", "field", "levels_and_curves", "write_json",
              "total", "geodesic_queries"]
    head = ("| vertices | backend | layers | curves | closed | " + " | ".join(stages)
            + " | CPU total | query sets | peak MB |\n")
    head += "|" + "---|" * (8 + len(stages)) + "\n"
    lines = []
    for r in rows:
        if "stages_s" not in r:
            lines.append(f"| ~{r['size_target']} | {r['backend']} | {r.get('skipped') or r.get('error')} |")
            continue
        t = r["stages_s"]
        lines.append(
            f"| {r['vertices']} | {r['backend']} | {r['layers']} | {r['curves']} | {r['closed_fraction']:.3f} | "
            + " | ".join(f"{t.get(s, 0.0):.2f}" for s in stages)
            + f" | {r.get('cpu_total_s', float('nan')):.2f} | {r.get('geodesic_query_sets', '-')} | {r['peak_rss_mb']:.0f} |"
        )
    ratios = []
    for backend in dict.fromkeys(r["backend"] for r in rows):
        done = sorted((r["vertices"], r) for r in rows if r["backend"] == backend and "stages_s" in r)
        if len(done) >= 2:
            (n0, a), (n1, b) = done[0], done[-1]
            wall = b["stages_s"]["total"] / a["stages_s"]["total"]
            cpu = b.get("cpu_total_s", float("nan")) / a.get("cpu_total_s", float("nan"))
            ratios.append(f"* {backend}: t({n1}) / t({n0}) = {wall:.1f} wall, {cpu:.1f} CPU "
                          f"({n1 / n0:.1f}x the vertices)")
    note = ("\nTimes in wall seconds (2-core machine, warm caches, one run each) except CPU total (CPU seconds of "
            "the whole run, the more stable number on a shared machine); geodesic_setup is the solver's "
            "construction and geodesic_queries the time inside its queries (already part of boundaries, "
            "critical_points and field); total = load + geodesic_setup + the slicer's stages + write_json. "
            "peak MB is the process's maximum resident set size, including the Python interpreter and "
            "libraries (~150 MB).\n")
    if ratios:
        note += "\nScaling (total):\n\n" + "\n".join(ratios) + "\n"
    return "# Pipeline benchmark\n\n" + head + "\n".join(lines) + "\n" + note


if __name__ == "__main__":
    sys.exit(main())

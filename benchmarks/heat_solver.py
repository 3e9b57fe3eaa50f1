"""Heat method linear solvers: libigl against our scipy implementation (direct / AMG Poisson step).

For every size and configuration a subprocess builds the solver on an analytic mesh of
``benchmarks/geodesics.py`` (irregular cylinder queried from its bottom ring, truth the height;
irregular sphere queried from one vertex, truth the great-circle angle), runs the query
``--repeats`` times, and reports setup and query time (wall and CPU), mean / max relative error
and the peak resident memory of the subprocess (``ru_maxrss``) with its resident set before the
solver was built. A truss segment is compared with the exact backend as well (lower boundary loop
and one mid-height vertex as sources), because the meshes with boundary are where libigl's
Neumann/Dirichlet averaging and our Neumann-only heat step could differ.

    python benchmarks/heat_solver.py              # 30k, 100k, 300k (about 10 min on 2 cores)
    python benchmarks/heat_solver.py --quick      # 5k, 20k

Results: ``benchmarks/results/heat_solver.json`` and ``heat_solver_run.md`` (the tables);
the discussion is in ``heat_solver.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))

#: label -> HeatSolver options
CONFIGS = {
    "igl": dict(library="igl"),
    "scipy direct": dict(library="scipy", linear_solver="direct"),
    "scipy amg": dict(library="scipy", linear_solver="amg", tol=1e-6),
}
KINDS = ("cylinder-irregular", "sphere-irregular")


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _timed(fn):
    c, w = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _truss_mesh(n: int):
    from igl_slicer.examples import truss_segment
    import tempfile

    from igl_slicer.intake import load_mesh

    shape = truss_segment(genus=6, target_vertices=n, tilt_lower_deg=8.0, stagger=60.0, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "truss.npz"
        np.savez(path, V=shape.V, F=shape.F)
        return load_mesh(path, units="mm")


def child(kind: str, size: int, label: str, repeats: int) -> dict:
    from geodesics import make_case, relative_error

    from igl_slicer.geodesics import make_solver
    from igl_slicer.mesh import Mesh

    stages: list[tuple[str, float]] = []
    t0 = time.perf_counter()
    if kind == "truss":
        from igl_slicer.boundaries import classify_boundaries

        mesh = _truss_mesh(size)
        ref = make_solver(mesh, "exact")
        b = classify_boundaries(mesh)
        mid = int(np.argmin(np.abs(mesh.V[:, 2] - np.median(mesh.V[:, 2]))))
        cases = [("lower loops", b.lower), ("one vertex", np.array([mid]))]
        truths = [ref.distance(s) for _, s in cases]
        del ref
    else:
        V, F, src, truth = make_case(kind, size)
        mesh = Mesh(V, F)
        cases, truths = [("query", src)], [truth]
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    solver, wall, cpu = _timed(lambda: make_solver(
        mesh, "heat", **CONFIGS[label], progress=lambda st, f: stages.append((st, round(time.perf_counter() - t0, 2)))))
    row = {"kind": kind, "size_target": size, "vertices": mesh.n_vertices, "config": label,
           "setup_wall_s": wall, "setup_cpu_s": cpu, "rss_before_mb": rss0, "stages": stages, "cases": []}
    for (what, src), truth in zip(cases, truths):
        best = None
        for _ in range(repeats):
            d, w, c = _timed(lambda: solver.distance(src))
            best = (w, c) if best is None or w < best[0] else best
        err = relative_error(d, truth, src)
        row["cases"].append({"sources": what, "query_wall_s": best[0], "query_cpu_s": best[1],
                             "mean_rel_error": float(err.mean()), "max_rel_error": float(err.max())})
    part = solver._parts[0].solver
    if hasattr(part, "_poisson"):
        row["factor_nnz"] = part._heat.nnz + part._poisson.nnz
        if hasattr(part._poisson, "iterations"):
            row["cg_iterations"] = part._poisson.iterations[-1]
    row["peak_mb"] = _peak_mb()
    row["load"] = os.getloadavg()[0]
    return row


def to_markdown(rows: list[dict], meta: dict) -> str:
    out = ["# Heat solver benchmark (tables)", "",
           f"Run {meta['date']}, {meta['cpus']} cores, load average {meta['load_start']:.1f} at the start and "
           f"{meta['load_end']:.1f} at the end; {meta['seconds']:.0f} s. Times: wall / CPU seconds (the machine is "
           "shared: CPU is the more stable number). Query: best of the repeats. Memory: peak resident set of "
           "the subprocess, and in brackets its resident set before the solver was built (interpreter, "
           "libraries, mesh).", "",
           "| mesh | vertices | config | setup s | sources | query s | mean err | max err | peak MB (base) | nnz of factors |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['kind']} | ~{r['size_target']} | {r['config']} | failed: {r['error']} | | | | | | |")
            continue
        for i, c in enumerate(r["cases"]):
            head = (f"| {r['kind']} | {r['vertices']} | {r['config']} | {r['setup_wall_s']:.2f} / {r['setup_cpu_s']:.2f} "
                    if i == 0 else "| | | | ")
            tail = (f"| {r['peak_mb']:.0f} ({r['rss_before_mb']:.0f}) | "
                    f"{r.get('factor_nnz', 0) / 1e6:.1f}M |" if i == 0 else "| | |")
            out.append(head + f"| {c['sources']} | {c['query_wall_s']:.3f} / {c['query_cpu_s']:.3f} | "
                       f"{100 * c['mean_rel_error']:.3f} % | {100 * c['max_rel_error']:.1f} % " + tail)
    out += ["", "Setup stages (wall seconds since the setup started, as reported to the progress callback):", ""]
    for r in rows:
        if r.get("stages"):
            out.append(f"* {r['kind']} {r['vertices']} {r['config']}: " + ", ".join(f"{s} {t}" for s, t in r["stages"]))
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--sizes", type=int, nargs="+")
    p.add_argument("--configs", nargs="+", choices=list(CONFIGS), default=list(CONFIGS))
    p.add_argument("--kinds", nargs="+", default=list(KINDS) + ["truss"])
    p.add_argument("--truss-size", type=int, default=20_000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        kind, size, label, repeats = args.child
        print(json.dumps(child(kind, int(size), label, int(repeats))), flush=True)
        return 0
    sizes = args.sizes or ([5_000, 20_000] if args.quick else [30_000, 100_000, 300_000])
    t0 = time.perf_counter()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(), "load_start": os.getloadavg()[0]}
    rows = []
    jobs = [(k, s) for s in sizes for k in args.kinds if k != "truss"]
    if "truss" in args.kinds:
        jobs.append(("truss", 5_000 if args.quick else args.truss_size))
    for kind, size in jobs:
        for label in args.configs:
            print(f"[heat_solver] {kind} ~{size} {label}", file=sys.stderr, flush=True)
            proc = subprocess.run([sys.executable, __file__, "--child", kind, str(size), label, str(args.repeats)],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                rows.append({"kind": kind, "size_target": size, "config": label,
                             "error": (proc.stderr.strip().splitlines() or ["?"])[-1]})
            else:
                rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            print("   ", json.dumps(rows[-1])[:300], file=sys.stderr, flush=True)
    meta.update(load_end=os.getloadavg()[0], seconds=time.perf_counter() - t0)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "heat_solver.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (args.out / "heat_solver_run.md").write_text(to_markdown(rows, meta))
    print(to_markdown(rows, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Batch slicing of a beam: 8 truss segments on 1 and on 2 local worker processes.

The beam is 8 segments of :func:`igl_slicer.examples.truss_segment` with genus 2-6, tilted
interfaces (up to 10 deg) and 5k-15k vertices, written once to ``.npz`` files (cached in the work
folder). Each run slices all segments with :func:`igl_slicer.batch.slice_many` (default settings,
print-point CSV export, metrics) into a fresh output folder, on a fresh ``LocalCluster`` of 1 or 2
worker processes (one thread each); the wall time includes starting the cluster and the workers'
imports. Then a rerun into the same folder measures the skip path (every part reused, no cluster).

Numbers reported per worker count: wall time, the sum of the tasks' own times (load, slice,
evaluate, export, commit), the speed-up over 1 worker, and the overhead per part,
``(wall - sum(task times) / workers) / parts``: cluster start-up, imports, scheduling, transfer of
the records and the summary, spread over the parts.

    python benchmarks/batch.py                 # results in benchmarks/results/batch.md
    python benchmarks/batch.py --quick         # 4 small segments, for a smoke run

Measures only; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # this checkout first

from igl_slicer.batch import slice_many  # noqa: E402
from igl_slicer.examples import truss_segment  # noqa: E402

#: (genus, tilt_lower_deg, tilt_upper_deg, target_vertices) of the 8 segments, bottom to top
SEGMENTS = [
    (2, 0.0, 5.0, 5000),
    (3, 5.0, -5.0, 7000),
    (4, -5.0, 10.0, 9000),
    (5, 10.0, 0.0, 11000),
    (6, 0.0, -10.0, 15000),
    (5, -10.0, 5.0, 13000),
    (4, 5.0, 0.0, 10000),
    (3, 0.0, 0.0, 8000),
]


def make_parts(work: Path, quick: bool) -> list[Path]:
    work.mkdir(parents=True, exist_ok=True)
    segs = SEGMENTS[:4] if quick else SEGMENTS
    paths = []
    for i, (g, tl, tu, n) in enumerate(segs):
        n = 3000 if quick else n
        p = work / f"seg{i + 1:02d}_g{g}_{n}.npz"
        if not p.exists():
            t = time.perf_counter()
            s = truss_segment(genus=g, tilt_lower_deg=tl, tilt_upper_deg=tu, target_vertices=n, seed=i)
            np.savez(p, V=s.V, F=s.F)
            print(f"made {p.name}: {len(s.V)} vertices, {time.perf_counter() - t:.1f} s", file=sys.stderr)
        paths.append(p)
    return paths


def run(parts, out: Path, jobs: int) -> dict:
    if out.exists():
        shutil.rmtree(out)
    load0 = os.getloadavg()[0]
    t = time.perf_counter()
    s = slice_many(parts, out, jobs=jobs,
                   progress=lambda d, n, r: print(f"  {jobs} worker(s): {d}/{n} {r['part']} {r['status']}",
                                                  file=sys.stderr))
    wall = time.perf_counter() - t
    load1 = os.getloadavg()[0]
    tasks = sum(r["time_s"] for r in s.rows)
    t = time.perf_counter()
    again = slice_many(parts, out, jobs=jobs)
    rerun = time.perf_counter() - t
    return {"jobs": jobs, "wall_s": wall, "task_sum_s": tasks, "slice_sum_s": sum(r["slice_s"] or 0 for r in s.rows),
            "cpu_sum_s": sum(r.get("cpu_s") or 0 for r in s.rows), "load": (load0, load1),
            "overhead_per_part_s": (wall - tasks / jobs) / len(s.rows), "failed": s.failed,
            "rerun_s": rerun, "rerun_reused": again.reused, "rows": s.rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "igl_slicer_batch_bench"),
                    help="scratch folder for the parts (cached) and the outputs")
    ap.add_argument("--out", default=str(HERE / "results" / "batch.md"))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    work = Path(args.work)
    parts = make_parts(work / "parts", args.quick)
    results = [run(parts, work / f"out{j}", j) for j in (1, 2)]
    one = results[0]["wall_s"]
    rows = results[0]["rows"]
    lines = [
        "# Batch slicing: one beam of 8 truss segments, 1 vs 2 local worker processes",
        "",
        f"`python benchmarks/batch.py{' --quick' if args.quick else ''}` on {platform.node()} "
        f"({os.cpu_count()} CPUs, Python {platform.python_version()}); default settings (heat geodesics, "
        "15 mm layers, 200 samples), slices JSON + print-point CSV + metrics per segment. Wall time includes "
        "starting the LocalCluster and the workers' imports.",
        "",
        "| segment | vertices | genus | layers | task time (s) | of which slicing (s) | task CPU (s) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['part']} | {r['vertices']} | {r['genus']} | {r['layers']} | {r['time_s']:.1f} | "
                     f"{r['slice_s']:.1f} | {r['cpu_s']:.1f} |")
    lines += [
        "",
        "| workers | wall (s) | sum of task times (s) | sum of task CPU (s) | speed-up | overhead per part (s) | "
        "rerun, all reused (s) | load avg before/after | failed |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        lines.append(f"| {r['jobs']} | {r['wall_s']:.1f} | {r['task_sum_s']:.1f} | {r['cpu_sum_s']:.1f} | "
                     f"{one / r['wall_s']:.2f} | {r['overhead_per_part_s']:.2f} | {r['rerun_s']:.2f} ({r['rerun_reused']} reused) | "
                     f"{r['load'][0]:.1f} / {r['load'][1]:.1f} | {r['failed']} |")
    lines += [
        "",
        "Overhead per part = (wall - sum of task times / workers) / parts: cluster start-up, worker imports, "
        "scheduling, records and summary. The rerun finds every stamp up to date and starts no cluster. "
        "Task CPU is the worker process's CPU time during the task: far below the task's wall time means the "
        "machine was shared (see the load average; this VM has 2 CPUs), and the speed-up measures the share "
        "of the machine the workers got, not the batch's scaling.",
        "",
    ]
    Path(args.out).write_text("\n".join(lines))
    Path(args.out).with_suffix(".json").write_text(json.dumps(
        [{k: v for k, v in r.items() if k != "rows"} | {"rows": [{k: v for k, v in x.items() if k != "interfaces"}
                                                                  for x in r["rows"]]} for r in results], indent=1))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""End-to-end pipeline benchmark: the command line as a user runs it, and load -> slice -> JSON per stage.

Part 1 (whole processes, ``igl-slicer`` from this checkout): ``igl-slicer --help``; ``igl-slicer
slice`` of a ~30k-vertex truss segment with the Dijkstra and the heat geodesics, with the default
partial layers and with ``--no-partial-layers`` (the paper's full layers only); the same with
Dijkstra at ~300k vertices (the ratio t(300k) / t(30k) shows how the pipeline scales); and
``igl-slicer slice`` of the shipped example at 1800 samples per curve and ``igl-slicer evaluate``
of its slices (the paper's setting). Each is the median of ``--repeat`` runs after one warm-up run, in wall-clock seconds and in CPU seconds
(user + system of the child): the machine is shared, so the load average is recorded too, and
the CPU time is what the wall time would be on an idle machine for this mostly single-threaded
code.

Part 2 (``--sizes``/``--backends``): every configuration in a fresh subprocess, per-stage times
and peak resident memory (``ru_maxrss``). Results go to ``benchmarks/results/pipeline.{json,md}``.
Measures only; asserts nothing.

    python benchmarks/pipeline.py                        # part 1, then part 2 at ~30k and ~300k
    python benchmarks/pipeline.py --sizes 20000 --backends heat dijkstra --no-cli
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]

#: the truss segment the sizes refer to (genus 6, tilted lower interface, staggered beams)
TRUSS = dict(genus=6, tilt_lower_deg=8.0, stagger=60.0, seed=1)


def _truss_file(size: int, workdir: Path) -> tuple[Path, int]:
    import numpy as np

    from igl_slicer.examples import truss_segment

    shape = truss_segment(target_vertices=size, **TRUSS)
    path = workdir / f"truss_{size}.npz"
    np.savez(path, V=shape.V, F=shape.F)
    return path, int(shape.V.shape[0])


def _timed(cmd: list[str], cwd: Path) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one child process; raises if it fails."""
    # bytecode is cached as after an install (a PYTHONDONTWRITEBYTECODE in the caller's shell would
    # make every run recompile the package: +0.13 s)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {err.strip().splitlines()[-1:]}")
    return wall, usage.ru_utime + usage.ru_stime


def _median_run(name: str, cmd: list[str], cwd: Path, repeat: int) -> dict:
    print(f"[pipeline] {name} x{repeat} ...", file=sys.stderr, flush=True)
    _timed(cmd, cwd)  # warm-up, not counted: bytecode and the page cache as on a user's second run
    runs = [_timed(cmd, cwd) for _ in range(repeat)]
    return {
        "name": name,
        "command": " ".join(["igl-slicer", *cmd[3:]]).replace(f"{cwd}/", "").replace(f"{ROOT}/", ""),
        "runs": repeat,
        "wall_s": statistics.median(r[0] for r in runs),
        "cpu_s": statistics.median(r[1] for r in runs),
        "wall_all_s": [r[0] for r in runs],
        "cpu_all_s": [r[1] for r in runs],
    }


def cli_benchmarks(repeat: int, large: int, small: int = 30_000) -> dict:
    """Part 1: whole ``igl-slicer`` processes (see the module docstring)."""
    from igl_slicer.examples import example_path

    cli = [sys.executable, "-m", "igl_slicer.cli"]
    out: dict = {"load_average_before": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        p_small, n_small = _truss_file(small, work)
        p_large, n_large = _truss_file(large, work)
        out["vertices"] = {"small": n_small, "large": n_large}
        rows = [
            _median_run("--help", cli + ["--help"], work, repeat),
            _median_run(f"slice {n_small} dijkstra", cli + ["slice", str(p_small), "--geodesic", "dijkstra", "-q", "--out", "d.json"], work, repeat),
            _median_run(f"slice {n_small} heat", cli + ["slice", str(p_small), "--geodesic", "heat", "-q", "--out", "h.json"], work, repeat),
            _median_run(f"slice {n_small} dijkstra, full layers only",
                        cli + ["slice", str(p_small), "--geodesic", "dijkstra", "--no-partial-layers", "-q", "--out", "d0.json"], work, repeat),
            _median_run(f"slice {n_small} heat, full layers only",
                        cli + ["slice", str(p_small), "--geodesic", "heat", "--no-partial-layers", "-q", "--out", "h0.json"], work, repeat),
            _median_run(f"slice {n_large} dijkstra", cli + ["slice", str(p_large), "--geodesic", "dijkstra", "-q", "--out", "D.json"], work, max(1, repeat // 3)),
        ]
        rows.append(_median_run("slice example 1800", cli + ["slice", "--samples", "1800", "-q", "--out", "ex1800.json"],
                                work, repeat))
        out["example_1800_json_mb"] = (work / "ex1800.json").stat().st_size / 1e6
        out["slices_json_mb_small"] = (work / "d.json").stat().st_size / 1e6
        rows.append(_median_run("evaluate example 1800", cli + ["evaluate", "ex1800.json", str(example_path())], work, repeat))
    out["rows"] = rows
    small_d, large_d = rows[1], rows[5]
    out["dijkstra_ratio_wall"] = large_d["wall_s"] / small_d["wall_s"]
    out["dijkstra_ratio_cpu"] = large_d["cpu_s"] / small_d["cpu_s"]
    out["load_average_after"] = os.getloadavg()
    return out

#: the exact backend is skipped above this size (one exact query takes ~30 s at 80k vertices)
EXACT_MAX_VERTICES = 40_000


def run_one(size: int, backend: str, workdir: Path) -> dict:
    """Generate a truss segment, then time load -> slice -> write in this process."""
    from igl_slicer.config import SliceConfig
    from igl_slicer.intake import load_mesh
    from igl_slicer.slicer import slice_mesh

    path, _ = _truss_file(size, workdir)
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
    p.add_argument("--sizes", type=int, nargs="+", default=[30_000, 300_000])
    p.add_argument("--backends", nargs="+", default=["heat", "dijkstra"])
    p.add_argument("--repeat", type=int, default=3, help="runs per command-line measurement (median)")
    p.add_argument("--large", type=int, default=300_000, help="the large size of the Dijkstra ratio")
    p.add_argument("--no-cli", action="store_true", help="skip part 1 (whole command-line processes)")
    p.add_argument("--no-stages", action="store_true", help="skip part 2 (per-stage table)")
    p.add_argument("--child", nargs=2, metavar=("SIZE", "BACKEND"), help=argparse.SUPPRESS)
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)

    if args.child:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(run_one(int(args.child[0]), args.child[1], Path(tmp))))
        return 0

    machine = {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
    }
    cli = None if args.no_cli else cli_benchmarks(args.repeat, args.large)
    rows = []
    for size in [] if args.no_stages else args.sizes:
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
    (args.out / "pipeline.json").write_text(json.dumps({"machine": machine, "cli": cli, "stages": rows}, indent=1) + "\n")
    text = cli_markdown(cli, machine) + "\n" + to_markdown(rows)
    (args.out / "pipeline.md").write_text(text)
    print(text)
    return 0


def cli_markdown(cli: dict | None, machine: dict) -> str:
    head = (f"# Pipeline benchmark\n\nMachine: {machine['cpus']} cores, {machine['processor']}, "
            f"Python {machine['python']}, {machine['platform']}.\n")
    if cli is None:
        return head
    la0, la1 = cli["load_average_before"], cli["load_average_after"]
    lines = [
        head,
        f"## Command line, whole processes (median of {cli['rows'][0]['runs']})\n",
        f"Truss segments of {cli['vertices']['small']} and {cli['vertices']['large']} vertices; "
        f"the shipped example sliced at 1800 samples per curve ({cli['example_1800_json_mb']:.1f} MB "
        f"slices file; the ~30k slices file is {cli['slices_json_mb_small']:.1f} MB).",
        f"Load average (1 min) {la0[0]:.1f} before, {la1[0]:.1f} after: the machine was shared, so "
        "wall times include waiting for a core; CPU = user + system time of the process.\n",
        "| command | wall s | CPU s | runs (wall) |",
        "|---|---|---|---|",
    ]
    for r in cli["rows"]:
        lines.append(f"| `{r['command']}` | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
                     + ", ".join(f"{x:.2f}" for x in r["wall_all_s"]) + " |")
    lines.append(f"\nDijkstra t({cli['vertices']['large']}) / t({cli['vertices']['small']}): "
                 f"{cli['dijkstra_ratio_wall']:.1f} (wall), {cli['dijkstra_ratio_cpu']:.1f} (CPU).\n")
    return "\n".join(lines)


def to_markdown(rows: list[dict]) -> str:
    stages = ["load"]  # then the pipeline's own stages, in its order
    for r in rows:
        stages += [k for k in r.get("stages_s", {}) if k not in stages and k not in ("write_json", "total")]
    stages += ["write_json", "total"]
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
    if not rows:
        return ""
    return "## Per stage, in one process\n\n" + head + "\n".join(lines) + "\n" + note


if __name__ == "__main__":
    sys.exit(main())

"""Interleaved A/B timing of the command line: this checkout against another git revision.

On this shared machine the speed drifts by 10-30 % within minutes, so two benchmark runs made
one after the other do not compare. This script runs the same ``igl-slicer slice`` commands
alternately from both trees (the other one a temporary ``git worktree`` of REV), ``--rounds``
rounds after a warm-up round, and reports the medians, their ratio and whether the two trees
wrote the same bytes. Commands: the ~30k-vertex truss of ``benchmarks/pipeline.py`` with the
Dijkstra and the heat geodesics, with and without partial layers, and the shipped example at
1800 samples per curve. Results go to ``benchmarks/results/ab.{json,md}``. Measures only.

    python benchmarks/ab.py ca3594b --rounds 9
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from pipeline import TRUSS  # noqa: E402  (the same truss segment as the pipeline benchmark)

#: name -> slice arguments; MESH stands for the ~30k truss file
COMMANDS = {
    "30k, dijkstra": ["MESH", "--geodesic", "dijkstra"],
    "30k, heat": ["MESH", "--geodesic", "heat"],
    "30k, dijkstra, full layers only": ["MESH", "--geodesic", "dijkstra", "--no-partial-layers"],
    "30k, heat, full layers only": ["MESH", "--geodesic", "heat", "--no-partial-layers"],
    "example, 1800 samples": ["--samples", "1800"],
}


def _run(tree: Path, args: list[str], out: Path, cwd: Path) -> float:
    """Wall seconds of one ``igl-slicer slice`` process from ``tree``; raises if it fails."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # bytecode cached
    env["PYTHONPATH"] = str(tree)
    cmd = [sys.executable, "-m", "igl_slicer.cli", "slice", *args, "-q", "--force", "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    return wall


def compare(rev: str, rounds: int, size: int = 30_000) -> dict:
    import numpy as np

    from igl_slicer.examples import truss_segment

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        other = work / "other"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(other), rev], check=True)
        try:
            shape = truss_segment(target_vertices=size, **TRUSS)
            mesh = work / f"truss_{size}.npz"
            np.savez(mesh, V=shape.V, F=shape.F)
            trees = {"this": ROOT, "other": other}
            times = {name: {"this": [], "other": [], "same": []} for name in COMMANDS}
            for r in range(rounds + 1):  # round 0 warms both trees up (bytecode, page cache)
                print(f"[ab] round {r}/{rounds}", file=sys.stderr, flush=True)
                for name, args in COMMANDS.items():
                    args = [str(mesh) if a == "MESH" else a for a in args]
                    for label, tree in trees.items():
                        wall = _run(tree, args, work / f"{label}.json", work)
                        if r:
                            times[name][label].append(wall)
                    times[name]["same"].append(filecmp.cmp(work / "this.json", work / "other.json", shallow=False))
            rows = []
            for name, t in times.items():
                a, b = statistics.median(t["this"]), statistics.median(t["other"])
                rows.append({"command": name, "this_s": a, "other_s": b, "ratio": a / b, "same_bytes": all(t["same"]),
                             "this_all_s": t["this"], "other_all_s": t["other"]})
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=False)
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    return {"this": head, "other": rev, "rounds": rounds, "vertices": int(shape.V.shape[0]), "rows": rows,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
            "load_average_after": os.getloadavg()}


def to_markdown(res: dict) -> str:
    lines = [
        f"# Interleaved A/B: {res['this']} (this) against {res['other']}\n",
        f"Machine: {res['machine']['cpus']} cores, Python {res['machine']['python']}. Each command ran alternately "
        f"from both trees, {res['rounds']} rounds after a warm-up round; wall seconds of the whole process, "
        f"medians. The truss segment has {res['vertices']} vertices. Load average after: "
        f"{res['load_average_after'][0]:.1f}.\n",
        f"| command (`igl-slicer slice ... -q`) | this s | {res['other']} s | ratio | fastest runs (this / {res['other']}) | same bytes |",
        "|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        fast = f"{min(r['this_all_s']):.2f} / {min(r['other_all_s']):.2f}"
        lines.append(f"| {r['command']} | {r['this_s']:.2f} | {r['other_s']:.2f} | {r['ratio']:.2f} | {fast} | "
                     f"{'yes' if r['same_bytes'] else 'NO'} |")
    lines.append("\nThe machine's speed comes in bursts (single runs of one command differ by up to 30 %); the "
                 "fastest runs are the nearest to an idle machine.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev", help="the git revision to compare with (e.g. a commit before a change)")
    p.add_argument("--rounds", type=int, default=9)
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)
    res = compare(args.rev, args.rounds)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ab.json").write_text(json.dumps(res, indent=1) + "\n")
    text = to_markdown(res)
    (args.out / "ab.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

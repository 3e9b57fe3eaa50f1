"""How far the layers move when the mesh is renumbered (vertices, faces, corner rolls).

    python benchmarks/determinism.py [--seeds 2] [--out benchmarks/results/determinism.json]

For each part and configuration, the mesh is sliced as given and after random renumberings.
Curves are matched within a layer by nearest centroid (the component order may change), and two
displacements are reported, both as maxima over all curves and renumberings:

* ``pointwise``: max |p_i - q_i| over matching samples (what a toolpath sees before re-seaming);
* ``geometric``: max distance from a sample to the other curve's polyline (start-independent).

Results are written to JSON; the summary table is in benchmarks/results/determinism.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from igl_slicer import examples
from igl_slicer.config import SliceConfig
from igl_slicer.mesh import Mesh
from igl_slicer.model import closest_on_polylines
from igl_slicer.slicer import slice_mesh



def renumber(V, F, seed):
    rng = np.random.default_rng(seed)
    pv = rng.permutation(len(V))
    new_of_old = np.empty_like(pv)
    new_of_old[pv] = np.arange(len(V))
    pf = rng.permutation(len(F))
    roll = rng.integers(0, 3, len(F))
    F2 = np.take_along_axis(new_of_old[F[pf]], (np.arange(3)[None, :] + roll[:, None]) % 3, axis=1)
    return V[pv], F2


def parts():
    yield "tube 32x~21 (irregular)", examples.tube(n_around=32, irregular=True, seed=3)[:2]
    yield "branch 2k", examples.branch(target_vertices=2000)[:2]
    yield "truss genus 3, 4k", examples.truss_segment(genus=3, target_vertices=4000)[:2]
    mesh = examples.load_example()
    yield "example_truss.npz 15k", (mesh.V, mesh.F)


def displacement(a, b):
    point, geo, same = 0.0, 0.0, len(a.layers) == len(b.layers)
    for la, lb in zip(a.layers, b.layers):
        same &= len(la.curves) == len(lb.curves)
        if not lb.curves:
            continue
        cents = np.array([c.points.mean(axis=0) for c in lb.curves])
        for ca in la.curves:
            cb = lb.curves[int(np.argmin(np.linalg.norm(cents - ca.points.mean(axis=0), axis=1)))]
            if ca.points.shape == cb.points.shape:
                point = max(point, float(np.abs(ca.points - cb.points).max()))
            geo = max(geo, float(closest_on_polylines(ca.points, [cb.points])[0].max()))
    return point, geo, bool(same)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    configs = {
        "default": SliceConfig(),
        "field.method=both": SliceConfig().replace(**{"field.method": "both"}),
        "geodesic=dijkstra": SliceConfig(geodesic="dijkstra"),
    }
    rows = []
    for name, (V, F) in parts():
        V, F = np.asarray(V, np.float64), np.asarray(F, np.int64)
        diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
        for cname, cfg in configs.items():
            t = time.perf_counter()
            a = slice_mesh(Mesh(V, F), config=cfg)
            dt = time.perf_counter() - t
            worst = [0.0, 0.0]
            same = True
            for seed in range(1, args.seeds + 1):
                V2, F2 = renumber(V, F, seed)
                p, g, s = displacement(a, slice_mesh(Mesh(V2, F2), config=cfg))
                worst = [max(worst[0], p), max(worst[1], g)]
                same &= s
            rows.append({"part": name, "vertices": len(V), "config": cname, "diag_mm": diag,
                         "layers": len(a.layers), "curves": len(a.curves), "same_counts": same,
                         "pointwise_mm": worst[0], "geometric_mm": worst[1], "slice_s": dt})
            r = rows[-1]
            print(f"| {name} | {cname} | {r['layers']} / {r['curves']} | {'yes' if same else 'NO'} | "
                  f"{r['pointwise_mm']:.3g} | {r['geometric_mm']:.3g} | {r['geometric_mm'] / diag:.1e} | {dt:.2f} |",
                  flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

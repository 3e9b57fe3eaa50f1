"""Measurements behind the constants and choices of :mod:`igl_slicer.examples`.

Prints a Markdown section (pasted into ``benchmarks/results/measurements.md``): build time and
vertex count of every generator at its defaults, the cost of pymeshlab's surface-distance check in
the remeshing step, coordinate-wise against row-wise capsule evaluation, and the vertex density of
marching tetrahedra. Measures only; asserts nothing.

    python benchmarks/examples.py
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np


def _best(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _rowwise_value(fn, P):
    """The capsule union of ``fn`` evaluated on (n, 3) rows (the layout ``_Implicit`` avoids)."""
    member = {}
    for a, b, r, g in zip(fn.A, fn.B, fn.R, fn.group):
        ab = b - a
        t = np.clip((P - a) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(P - a - t[:, None] * ab, axis=1) - r
        member[g] = d if g not in member else np.minimum(member[g], d)
    f = None
    for g in sorted(member):
        d = member[g]
        if f is None:
            f = d
        else:
            h = np.maximum(fn.k - np.abs(f - d), 0.0) / fn.k
            f = np.minimum(f, d) - h * h * fn.k * 0.25
    return f


def main() -> None:
    import igl
    import pymeshlab as ml

    from igl_slicer import examples
    from igl_slicer.examples import _implicit

    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}; best of 3 unless noted.\n")
    print("| generator (defaults) | target | vertices | genus | time (s) |")
    print("|---|---|---|---|---|")
    cases = [("tube()", examples.tube, None), ("branch()", examples.branch, 5000),
             ("ladder()", examples.ladder, 6000), ("truss_segment()", examples.truss_segment, 20000),
             ("truss_segment(target_vertices=100000)",
              lambda: examples.truss_segment(target_vertices=100_000), 100_000)]
    for label, make, target in cases:
        t, s = _best(make, 1 if target and target > 50_000 else 3)
        print(f"| `{label}` | {target or '-'} | {len(s.V)} | {s.genus} | {t:.2f} |")

    seen = []
    remesh = _implicit._remesh
    _implicit._remesh = lambda V, F, edge, **kw: seen.append((V, F, edge)) or remesh(V, F, edge, **kw)
    try:
        examples.truss_segment()
    finally:
        _implicit._remesh = remesh
    V0, F0, edge = seen[0]
    print(f"\nThe remeshing step of `truss_segment()` on its input (the clipped marching-tetrahedra "
          f"surface, {len(V0)} vertices, target edge {edge:.1f} mm, 4 iterations of pymeshlab "
          "`meshing_isotropic_explicit_remeshing`):\n")
    print("| checksurfdist | time (s) |")
    print("|---|---|")
    for check in (False, True):
        def run(check=check):
            ms = ml.MeshSet()
            ms.add_mesh(ml.Mesh(vertex_matrix=V0, face_matrix=F0))
            ms.meshing_isotropic_explicit_remeshing(iterations=4, targetlen=ml.PureValue(edge),
                                                    featuredeg=89.0, checksurfdist=check)
        t, _ = _best(run)
        print(f"| {check} | {t:.2f} |")

    fn = _implicit._Implicit([[-200, 0, -100], [200, 0, -100], [-200, 0, 300]],
                             [[-200, 0, 1100], [200, 0, 1100], [200, 0, 300]], [40, 40, 30], fillet=30.0)
    P = np.random.default_rng(0).uniform([-300, -100, -150], [300, 100, 1150], (400_000, 3))
    t_col, a = _best(lambda: fn.value(P))
    t_row, b = _best(lambda: _rowwise_value(fn, P))
    print(f"\nCapsule union of 3 members at 400k random points: coordinate-wise (`_Implicit.value`) "
          f"{t_col:.3f} s, row-wise {t_row:.3f} s ({t_row / t_col:.1f}x); max difference "
          f"{np.abs(a - b).max():.1e} mm.\n")

    h = 10.0
    lo, hi = fn.bbox(pad=2.0 * h)
    shape = tuple(int(math.ceil(x)) + 1 for x in (hi - lo) / h)
    V, F = _implicit._marching_tets(_implicit._sample_grid(fn, lo, h, shape), lo, h)
    area = 0.5 * igl.doublearea(V, F).sum()
    print(f"Marching tetrahedra on that part, grid step h = {h} mm: {len(V)} vertices on "
          f"{area:.0f} mm^2, {len(V) * h * h / area:.2f} vertices per h^2 (an isotropic mesh has "
          f"2/sqrt(3) = {2 / math.sqrt(3):.2f} per edge^2).")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, no options
    main()

"""Geodesic backends: accuracy against analytic distances, cost against size, effect on slicing.

Three parts, results in ``benchmarks/results/geodesics/`` (``geodesics.json``, ``geodesics.md``,
``error_vs_size.png``, ``time_vs_size.png``):

1. *Accuracy and cost.* Four analytic meshes per size: an open cylinder of radius 1 (height 2 pi,
   as many rings as columns) queried from its bottom ring (truth: the height z), and a unit sphere
   (frequency-nu icosahedron) queried from one vertex (truth: the great-circle angle), each with a
   regular and an irregular triangulation (cylinder: every vertex jittered along the surface by up
   to 25 % of the spacing, boundary rings kept at z = 0 and z = H, each quad's diagonal flipped at
   random; sphere: vertices jittered tangentially by up to 25 % of the spacing, then about a fifth
   of the edges flipped, no two in one triangle, none that would fold one). Mean and max relative
   error over the non-source vertices, setup and query time (wall and CPU; best of ``--repeats``
   for the fast backends, one run for exact), a batch of ``--batch`` single-source queries on the
   sphere, and peak memory (``ru_maxrss`` of a subprocess per backend and size, children
   included). A query that passes ``--limit`` seconds (a batch of k queries: k times that) kills
   its subprocess; that backend is marked and not run at larger sizes. Where a query's time at the
   previous size predicts more than the limit (time ~ n^1.5), it is skipped and marked as
   predicted.
2. *Effect on slicing.* Truss segments (:func:`igl_slicer.examples.truss_segment`) sliced with every
   backend (default config: conformal field, 15 mm layers) and compared with the exact backend's
   layers. Displacement: for two layers, every point of each is measured to the other's polylines
   (:func:`igl_slicer.metrics.polyline_distance`, symmetric); max, p95 and mean over all layers,
   divided by the layer height. "same index" pairs layer i with exact layer i and needs equal layer counts;
   "same tau" pairs each layer with the exact field's iso-curves at the same level tau (extracted
   here), so it isolates the field's difference from the level planner's. Also: layer count,
   conformance and normalised-gradient statistics (:func:`igl_slicer.metrics.evaluate`), and the
   wall and CPU time spent inside the solver.
3. *Exact share.* The exact backend's time inside the solver during one slicing run, for the
   solver settings before and after the pool/truncation work (see the README section).

Run ``python benchmarks/geodesics.py`` (about 15-25 minutes on 2 cores) or ``--quick`` (about a
minute). The machine's load average is recorded with every run: wall times on a shared machine
grow with it, CPU times much less.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "geodesics"

#: backend label -> (make_solver name, options)
BACKENDS: dict[str, tuple[str, dict]] = {
    "dijkstra": ("dijkstra", {}),
    "heat": ("heat", {}),
    "heat-igl": ("heat", {"library": "igl"}),
    "heat-scipy": ("heat", {"library": "scipy"}),
    "heat-pp3d": ("heat", {"library": "potpourri3d"}),
    "exact": ("exact", {}),
}
#: accuracy kinds: (mesh, triangulation)
KINDS = ("cylinder-regular", "cylinder-irregular", "sphere-regular", "sphere-irregular")
#: honest upper bounds of the mean relative error per backend on these meshes from ~1k vertices
#: on (dijkstra: lattice anisotropy on the icosahedral sphere, about 8.5 %)
MEAN_TOLERANCE = {"dijkstra": 0.10, "heat": 0.02, "heat-igl": 0.02, "heat-scipy": 0.02, "heat-pp3d": 0.02,
                  "exact": 0.002}
#: time of one query grows about like n^SCALING (exact; the others grow slower)
SCALING = 1.5

FULL = dict(sizes=[5_000, 20_000, 80_000, 300_000], trusses=["g4-flat:12000", "g6-tilted:20000"], share=20_000,
            share_repeats=2)
QUICK = dict(sizes=[2_000, 5_000], trusses=["g4-flat:4000"], share=5_000, share_repeats=1)
#: truss configurations: name -> truss_segment keywords
TRUSSES = {
    "g4-flat": dict(genus=4, tilt_lower_deg=0.0, stagger=0.0, seed=2),
    "g6-tilted": dict(genus=6, tilt_lower_deg=8.0, stagger=60.0, seed=1),
}


# =============================================================================== meshes
def cylinder(n_target: int, irregular: bool, seed: int = 0):
    """Open cylinder, radius 1, height ~2 pi, about ``n_target`` vertices.

    :func:`igl_slicer.examples.cylinder` with ``k = round(sqrt(n_target))`` (at least 8) vertices
    per ring and ``k`` rings (square cells).

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64
    z : (n,) float64
        Height of every vertex (the distance to the bottom ring).
    """
    from igl_slicer.examples import cylinder as cylinder_grid  # here: keeps the subprocesses' baseline small

    k = max(8, int(round(np.sqrt(n_target))))
    V, F, z, _ = cylinder_grid(k, k, irregular=irregular, seed=seed)
    return V, F, z


def _icosahedron():
    p = (1 + np.sqrt(5)) / 2
    V = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p],
                  [0, -1, -p], [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], np.int64)
    return V / np.linalg.norm(V, axis=1, keepdims=True), F


def _flip_edges(V: np.ndarray, F: np.ndarray, rng) -> np.ndarray:
    """Flip a random set of interior edges, no two in one triangle (a random independent set)."""
    m = len(F)
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # half-edge c*m + f
    key = np.sort(half, axis=1)
    _, inv = np.unique(key[:, 0] * len(V) + key[:, 1], return_inverse=True)
    order = np.argsort(inv, kind="stable")
    pairs = order.reshape(-1, 2)  # closed manifold: every edge has two half-edges
    prio = rng.random(len(pairs))
    edge_of = np.empty(3 * m, np.int64)
    edge_of[pairs[:, 0]] = np.arange(len(pairs))
    edge_of[pairs[:, 1]] = np.arange(len(pairs))
    face_max = prio[edge_of.reshape(3, m)].max(axis=0)  # best edge priority per face
    f0, f1 = pairs[:, 0] % m, pairs[:, 1] % m
    chosen = (prio == face_max[f0]) & (prio == face_max[f1])
    F = F.copy()
    h0, h1 = pairs[chosen, 0], pairs[chosen, 1]
    fa, ca = h0 % m, h0 // m
    fb, cb = h1 % m, h1 // m
    a, b = F[fa, ca], F[fa, (ca + 1) % 3]  # half-edge a -> b in face fa
    c = F[fa, (ca + 2) % 3]
    d = F[fb, (cb + 2) % 3]  # face fb holds b -> a, then d
    new_a, new_b = np.column_stack([a, d, c]), np.column_stack([d, b, c])

    def outward(T):  # the sphere's outward normal at the centroid (a quad that is not convex folds)
        return np.einsum("ij,ij->i", np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), V[T].sum(axis=1)) > 0

    ok = outward(new_a) & outward(new_b)
    F[fa[ok]] = new_a[ok]
    F[fb[ok]] = new_b[ok]
    return F


def sphere(n_target: int, irregular: bool, seed: int = 0):
    """Unit sphere from a frequency-nu icosahedron (10 nu^2 + 2 vertices, nu from ``n_target``).

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64
    """
    nu = max(2, int(round(np.sqrt((n_target - 2) / 10.0))))
    V0, F0 = _icosahedron()
    ii, jj = np.meshgrid(np.arange(nu + 1), np.arange(nu + 1), indexing="ij")
    keep = ii + jj <= nu
    ii, jj = ii[keep], jj[keep]
    index = -np.ones((nu + 1, nu + 1), np.int64)
    index[ii, jj] = np.arange(ii.size)
    A, B, C = V0[F0[:, 0]], V0[F0[:, 1]], V0[F0[:, 2]]
    P = (A[:, None] + (B - A)[:, None] * (ii / nu)[None, :, None] + (C - A)[:, None] * (jj / nu)[None, :, None])
    i, j = np.meshgrid(np.arange(nu), np.arange(nu), indexing="ij")
    up = (i + j) <= nu - 1
    dn = (i + j) <= nu - 2
    T = np.vstack([np.column_stack([index[i[up], j[up]], index[i[up] + 1, j[up]], index[i[up], j[up] + 1]]),
                   np.column_stack([index[i[dn] + 1, j[dn]], index[i[dn] + 1, j[dn] + 1], index[i[dn], j[dn] + 1]])])
    per = ii.size
    Fall = (T[None] + per * np.arange(20)[:, None, None]).reshape(-1, 3)
    Pall = P.reshape(-1, 3)
    Pall = Pall / np.linalg.norm(Pall, axis=1, keepdims=True)
    key = np.round(Pall * 1e9).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    V = Pall[first[order]]
    F = rank[inv.reshape(-1)][Fall]
    if irregular:
        rng = np.random.default_rng(seed)
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        h = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())  # the spacing
        T1 = np.cross(V, np.where(np.abs(V[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]]))
        T1 /= np.linalg.norm(T1, axis=1, keepdims=True)
        T2 = np.cross(V, T1)
        u = rng.uniform(-0.25, 0.25, (len(V), 2)) * h
        V = V + u[:, :1] * T1 + u[:, 1:] * T2
        V /= np.linalg.norm(V, axis=1, keepdims=True)
        F = _flip_edges(V, F, rng)
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int64)


def make_case(kind: str, n_target: int, seed: int = 0):
    """Mesh, sources and analytic distances of one accuracy case.

    Returns
    -------
    V, F : the mesh
    sources : (s,) int64
    truth : (n,) float64
    """
    shape, tri = kind.split("-")
    irregular = tri == "irregular"
    if shape == "cylinder":
        V, F, z = cylinder(n_target, irregular, seed)
        return V, F, np.flatnonzero(z == 0.0), z
    V, F = sphere(n_target, irregular, seed)
    src = int(np.argmax(V[:, 2] + 1e-3 * V[:, 0]))  # near the north pole, deterministic
    truth = np.arccos(np.clip(V @ V[src], -1.0, 1.0))
    return V, F, np.array([src]), truth


def relative_error(d: np.ndarray, truth: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """(n - s,) |d - truth| / truth over the vertices that are not sources."""
    mask = np.ones(d.size, bool)
    mask[sources] = False
    return np.abs(d[mask] - truth[mask]) / truth[mask]


# =============================================================================== timing helpers
def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(fn):
    """(result, wall s, CPU s of this process and its finished children)."""
    c0 = time.process_time() + _children_cpu()
    w0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() + _children_cpu() - c0


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def _peak_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


class TimedSolver:
    """Wraps a solver and adds up the wall and CPU time spent inside it (pool workers included)."""

    def __init__(self, solver):
        self._solver = solver
        self.name = solver.name
        self.mesh = solver.mesh
        self.wall = 0.0
        self.cpu = 0.0
        self.calls: list[dict] = []

    def _run(self, what, n_sets, max_distance, fn):
        out, wall, cpu = timed(fn)
        self.wall += wall
        self.cpu += cpu
        truncated = max_distance is not None
        self.calls.append({"call": what, "sets": n_sets, "truncated": truncated, "wall_s": wall, "cpu_s": cpu})
        return out

    def distance(self, sources, max_distance=None):
        return self._run("distance", 1, max_distance, lambda: self._solver.distance(sources, max_distance=max_distance))

    def distances(self, source_sets, max_distance=None):
        return self._run("distances", len(source_sets), max_distance,
                         lambda: self._solver.distances(source_sets, max_distance=max_distance))


# =============================================================================== part 1: child
def _emit(obj) -> None:
    print(json.dumps(obj), flush=True)


def run_accuracy_child(backend: str, size: int, kinds: list[str], repeats: int, batch: int) -> None:
    """Measure ``backend`` on every case of ``kinds`` at ``size``; one JSON line per event."""
    from igl_slicer.geodesics import make_solver
    from igl_slicer.mesh import Mesh

    import logging

    name, options = BACKENDS[backend]
    reps = 1 if name == "exact" else repeats
    caught: list[str] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = lambda record: caught.append(record.getMessage())
    logging.getLogger("igl_slicer").addHandler(handler)
    for kind in kinds:
        caught.clear()
        V, F, src, truth = make_case(kind, size)
        mesh = Mesh(V, F)
        rss0 = _rss_mb()
        _emit({"event": "start", "kind": kind, "step": "setup"})
        solver, wall, cpu = timed(lambda: make_solver(mesh, name, **options))
        row = {"event": "result", "backend": backend, "size_target": size, "kind": kind,
               "vertices": mesh.n_vertices, "faces": mesh.n_faces, "setup_wall_s": wall, "setup_cpu_s": cpu}
        _emit({"event": "start", "kind": kind, "step": "query"})
        best = None
        for _ in range(reps):
            d, wall, cpu = timed(lambda: solver.distance(src))
            if best is None or wall < best[0]:
                best = (wall, cpu)
        err = relative_error(d, truth, src)
        row.update(query_wall_s=best[0], query_cpu_s=best[1], sources=int(src.size),
                   mean_rel_error=float(err.mean()), max_rel_error=float(err.max()),
                   finite=bool(np.isfinite(d).all()))
        if kind.startswith("sphere") and batch > 1:
            _emit({"event": "start", "kind": kind, "step": "batch", "queries": batch})
            rng = np.random.default_rng(1)
            sets = [[int(v)] for v in rng.choice(mesh.n_vertices, batch, replace=False)]
            best = None
            for _ in range(reps):
                _, wall, cpu = timed(lambda: solver.distances(sets))
                if best is None or wall < best[0]:
                    best = (wall, cpu)
            row.update(batch_sets=batch, batch_wall_s=best[0], batch_cpu_s=best[1])
        row.update(rss_before_setup_mb=rss0, peak_mb=_peak_mb(), warnings=list(caught))
        del solver
        _emit(row)


# =============================================================================== part 1: parent
def _run_child(args: list[str], limit: float) -> tuple[list[dict], dict | None]:
    """Run a child; returns its result rows and, if a step passed ``limit`` s, that step."""
    import tempfile

    err = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen([sys.executable, __file__, *args], stdout=subprocess.PIPE, stderr=err, text=True)
    lines: queue.Queue = queue.Queue()

    def pump():
        for line in proc.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    rows, current, started = [], None, time.perf_counter()
    while True:
        wait = limit - (time.perf_counter() - started) if current is not None else 3600.0
        try:
            line = lines.get(timeout=max(wait, 0.01))
        except queue.Empty:
            proc.kill()
            proc.wait()
            err.close()
            return rows, current
        if line is None:
            break
        msg = json.loads(line)
        if msg.pop("event") == "start":
            # the limit is per query: a batch of k queries may take k times as long
            current, started = msg, time.perf_counter() - limit * (1 - msg.get("queries", 1))
        else:
            rows.append(msg)
            current = None
    proc.wait()
    err.seek(0)
    tail = err.read().strip().splitlines()[-3:]
    err.close()
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child {args} failed: {' | '.join(tail)}")
    return rows, None


def accuracy_and_cost(sizes, backends, kinds, repeats, batch, limit, log) -> list[dict]:
    """Part 1 over every size and backend (one subprocess per backend and size)."""
    rows: list[dict] = []
    dropped: dict[str, str] = {}
    last: dict[tuple[str, str], tuple[int, float]] = {}  # (backend, kind) -> (vertices, slowest step s)
    for size in sizes:
        for backend in backends:
            if backend in dropped:
                rows += [{"backend": backend, "size_target": size, "kind": k, "skipped": dropped[backend]} for k in kinds]
                continue
            todo = []
            for kind in kinds:
                prev = last.get((backend, kind))
                predicted = prev[1] * (size / prev[0]) ** SCALING if prev is not None else 0.0
                if predicted > limit:
                    rows.append({"backend": backend, "size_target": size, "kind": kind,
                                 "skipped": f"predicted {predicted:.0f} s > {limit:.0f} s (from {prev[1]:.1f} s "
                                            f"at {prev[0]} vertices, time ~ n^{SCALING})"})
                else:
                    todo.append(kind)
            while todo:
                log(f"[geodesics] {backend} at ~{size} vertices: {', '.join(todo)}")
                got, timed_out = _run_child(["--child", backend, str(size), ",".join(todo), str(repeats), str(batch)],
                                            limit)
                rows += got
                for r in got:
                    last[(backend, r["kind"])] = (r["vertices"], r["query_wall_s"])
                done = {r["kind"] for r in got}
                todo = [k for k in todo if k not in done]
                if timed_out is not None:
                    what = f"{timed_out['step']} of {timed_out['kind']} passed {limit:g} s at ~{size} vertices"
                    dropped[backend] = what
                    rows.append({"backend": backend, "size_target": size, "kind": timed_out["kind"], "skipped": what})
                    todo.remove(timed_out["kind"])
    return rows


# =============================================================================== part 2: slicing
def _truss(spec: str):
    """``name:vertices`` -> (label, Mesh) of a truss segment, loaded through the intake."""
    import tempfile

    from igl_slicer.examples import truss_segment
    from igl_slicer.intake import load_mesh

    name, n = spec.split(":")
    shape = truss_segment(target_vertices=int(n), **TRUSSES[name])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.npz"
        np.savez(path, V=shape.V, F=shape.F)
        mesh = load_mesh(path, units="mm")
    return f"{name} (genus {shape.genus}, {mesh.n_vertices} v)", mesh


def slice_with(mesh, backend: str, **options):
    """Slice ``mesh`` (default config) through a timed solver of ``backend``; (result, TimedSolver)."""
    from igl_slicer.config import SliceConfig
    from igl_slicer.geodesics import make_solver
    from igl_slicer.slicer import Slicer

    name, opts = BACKENDS[backend]
    solver = TimedSolver(make_solver(mesh, name, **{**opts, **options}))
    result = Slicer(mesh, SliceConfig(geodesic=name), solver=solver).slice()
    return result, solver


def _layer_points(layer) -> np.ndarray:
    pts = [c.points[:-1] if c.closed else c.points for c in layer]
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def layer_displacement(layers_a, layers_b) -> np.ndarray:
    """Symmetric point-to-polyline distances between paired layers (all points, mesh units).

    ``layers_a[i]`` is compared with ``layers_b[i]`` (layers, or lists of :class:`~igl_slicer.model.Curve`);
    a pair where one side has curves and the other none gives ``inf``.
    """
    from igl_slicer.metrics import polyline_distance

    out = []
    for la, lb in zip(layers_a, layers_b):
        pa, pb = _layer_points(la), _layer_points(lb)
        if len(pa) == 0 and len(pb) == 0:
            continue
        if len(pa) == 0 or len(pb) == 0:
            out.append(np.array([np.inf]))
            continue
        out += [polyline_distance(pa, lb), polyline_distance(pb, la)]
    return np.concatenate(out) if out else np.zeros(0)


def _stats(d: np.ndarray, prefix: str) -> dict:
    return {f"{prefix}_max": float(d.max()), f"{prefix}_p95": float(np.percentile(d, 95)),
            f"{prefix}_mean": float(d.mean())}


def compare_with_exact(mesh, result, reference) -> dict:
    """Displacement of ``result``'s layers from the exact ``reference``'s, as fractions of h.

    Returns max / p95 / mean over every point for both pairings ("same_index" only when the layer
    counts agree, else None) and the number of paired layers whose curve counts differ.
    """
    from igl_slicer.curves import SegmentExtractor, curves_at_level
    from igl_slicer.surface import SurfaceProjector
    h = mesh.to_units(result.config.levels.layer_height_mm)
    # the full layers (iso-levels of the field); partial layers are judged by benchmarks/partial_layers.py
    mine = [layer for layer in result.layers if not layer.partial]
    ref = [layer for layer in reference.layers if not layer.partial]
    out: dict = {"layers": len(mine), "exact_layers": len(ref)}
    if len(mine) == len(ref):
        out.update(_stats(layer_displacement(mine, ref) / h, "same_index"))
        out["same_index_curve_count_differs"] = sum(len(a) != len(b) for a, b in zip(mine, ref))
    else:
        out.update(same_index_max=None, same_index_p95=None, same_index_mean=None,
                   same_index_curve_count_differs=None)
    projector = SurfaceProjector(mesh)
    extractor = SegmentExtractor(mesh, reference.field.values)
    at_tau = [curves_at_level(mesh, reference.field.values, layer.level, reference.config.curves,
                              projector=projector, extractor=extractor).curves
              for layer in mine]
    out.update(_stats(layer_displacement(mine, at_tau) / h, "same_tau"))
    out["same_tau_curve_count_differs"] = sum(len(a) != len(b) for a, b in zip(mine, at_tau))
    return out


def slicing_effect(trusses, backends, log) -> list[dict]:
    """Part 2: slice every truss with every backend and compare with exact."""
    from igl_slicer.metrics import evaluate

    rows = []
    for spec in trusses:
        label, mesh = _truss(spec)
        results = {}
        for backend in backends:
            log(f"[geodesics] slicing {label} with {backend}")
            (result, solver), wall, cpu = timed(lambda: slice_with(mesh, backend))
            s = result.evaluate().summary()
            results[backend] = result
            rows.append({
                "truss": label, "vertices": mesh.n_vertices, "backend": backend, "layers": s["layers"],
                "saddles": int(len(result.critical.saddles)), "conformance": s["conformance"],
                "open_curves": s["open_curves"],
                "ng_median_per_mm": s["normalised_gradient_median_per_mm"],
                "ng_p95_per_mm": s["normalised_gradient_p95_per_mm"],
                "ng_mean_per_mm": s["normalised_gradient_mean_per_mm"],
                "h_eff_rel_in_band": s["h_eff_rel_in_band"],
                "solver_wall_s": solver.wall, "solver_cpu_s": solver.cpu, "slice_wall_s": wall,
            })
        if "exact" in results:
            for row in rows:
                if row["truss"] == label:
                    row.update(compare_with_exact(mesh, results[row["backend"]], results["exact"]))
    return rows


# =============================================================================== part 3: exact share
#: solver settings compared for the exact share: label -> ExactSolver options
SHARE_VARIANTS = {
    "before: serial, sub-mesh if <= 60 % of faces": dict(workers=1, truncate_fraction=0.6),
    "pool of 2, sub-mesh if <= 60 %": dict(workers=2, truncate_fraction=0.6),
    "after: pool of 2, sub-mesh if <= 80 % (default)": dict(),
}


def _makespan(times: list[float], workers: int) -> float:
    """Finish time of ``times`` handed in order to the first free of ``workers``."""
    free = [0.0] * workers
    for t in times:
        i = int(np.argmin(free))
        free[i] += t
    return max(free)


def exact_share(size: int, log, repeats: int = 1) -> list[dict]:
    """Part 3: the exact backend's time inside the solver for one slicing run, per variant.

    The variants run ``repeats`` times, interleaved (the machine's load drifts); each row keeps
    every run and the fastest.
    """
    from igl_slicer.geodesics import make_solver

    label, mesh = _truss(f"g6-tilted:{size}")
    runs: dict[str, list[dict]] = {v: [] for v in SHARE_VARIANTS}
    for rep in range(repeats):
        for variant, options in SHARE_VARIANTS.items():
            log(f"[geodesics] exact share on {label}: {variant} (run {rep + 1} of {repeats})")
            load0 = os.getloadavg()[0]
            result, solver = slice_with(mesh, "exact", **options)
            saddle = [c for c in solver.calls if c["truncated"]]
            runs[variant].append({"solver_wall_s": solver.wall, "solver_cpu_s": solver.cpu, "calls": solver.calls,
                                  "saddle_wall_s": sum(c["wall_s"] for c in saddle),
                                  "saddle_cpu_s": sum(c["cpu_s"] for c in saddle),
                                  "load_before": load0, "load_after": os.getloadavg()[0]})
    rows = []
    for variant, got in runs.items():
        best = min(got, key=lambda r: r["solver_wall_s"])
        rows.append({"truss": label, "vertices": mesh.n_vertices, "variant": variant, "options": SHARE_VARIANTS[variant],
                     "saddles": int(len(result.critical.saddles)), "layers": len(result.layers),
                     "solver_wall_s": best["solver_wall_s"], "solver_cpu_s": min(r["solver_cpu_s"] for r in got),
                     "saddle_wall_s": best["saddle_wall_s"], "load_before": best["load_before"],
                     "load_after": best["load_after"], "runs": got})
    # per-saddle CPU times, serial, for the scheduling estimate (in order vs longest first)
    sad = result.critical.saddles
    R = result.field.radii
    solver = make_solver(mesh, "exact", workers=1)
    per = []
    for s, r in zip(sad, R):
        _, _, cpu = timed(lambda: solver.distance([s], max_distance=2.0 * r))
        per.append(cpu)
    lpt = [per[i] for i in np.argsort(-np.asarray(R), kind="stable")]  # the pool's order: largest radius first
    rows.append({"truss": label, "vertices": mesh.n_vertices, "variant": "scheduling estimate",
                 "saddle_cpu_s": per, "in_order_2_workers_s": _makespan(per, 2),
                 "longest_first_2_workers_s": _makespan(lpt, 2), "serial_s": float(sum(per))})
    return rows


# =============================================================================== reports
def _fmt(v, spec=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float) and not np.isfinite(v):
        return "inf"
    return format(v, spec)


def _pct(v):
    return "-" if v is None else ("0" if v == 0 else f"{100 * v:.3g} %")


def to_markdown(data: dict) -> str:
    meta = data["meta"]
    out = ["# Geodesic backends", "",
           f"Run {meta['date']} on {meta['cpus']} cores; load average {meta['load_start']:.1f} at the start, "
           f"{meta['load_end']:.1f} at the end (wall times grow with the load). Mode: {meta['mode']}.", ""]
    acc = data["accuracy"]
    if acc:
        out += ["## Accuracy and cost", "",
                "Relative error against the analytic distance over the non-source vertices; times in seconds "
                "(wall / CPU); batch = wall time per set of a batch of single-source queries.", "",
                "| mesh | vertices | backend | mean err | max err | setup s | query s | batch s/set |",
                "|---|---|---|---|---|---|---|---|"]
        notes: list[str] = []
        for r in acc:
            if "skipped" in r:
                out.append(f"| {r['kind']} | ~{r['size_target']} | {r['backend']} | skipped: {r['skipped']} | | | | |")
                continue
            batch = _fmt(r["batch_wall_s"] / r["batch_sets"]) if "batch_sets" in r else "-"
            if r.get("warnings"):
                notes.append(f"{r['kind']}, {r['vertices']} vertices, {r['backend']}: " + "; ".join(r["warnings"]))
            out.append(
                f"| {r['kind']} | {r['vertices']} | {r['backend']} | {_pct(r['mean_rel_error'])} | "
                f"{_pct(r['max_rel_error'])} | {_fmt(r['setup_wall_s'])} / {_fmt(r['setup_cpu_s'])} | "
                f"{_fmt(r['query_wall_s'])} / {_fmt(r['query_cpu_s'])} | {batch} |")
        out.append("")
        if notes:
            out += ["Warnings logged by the solvers:", ""] + [f"* {n}" for n in notes] + [""]
        peaks: dict = {}
        for r in acc:
            if "peak_mb" in r:
                cur = peaks.setdefault((r["backend"], r["size_target"]), [np.inf, 0.0])
                cur[0] = min(cur[0], r["rss_before_setup_mb"])
                cur[1] = max(cur[1], r["peak_mb"])
        if peaks:
            sizes = sorted({s for _, s in peaks})
            out += ["Peak memory per backend and size (MB): the peak resident set of the subprocess that ran the "
                    "four meshes, pool workers included; base = its resident set before the first solver was "
                    "built (interpreter, libraries, one mesh).", "",
                    "| backend | " + " | ".join(f"~{s}" for s in sizes) + " |", "|---|" + "---|" * len(sizes)]
            for b in BACKENDS:
                if any(k[0] == b for k in peaks):
                    cells = [f"{peaks[b, s][1]:.0f} (base {peaks[b, s][0]:.0f})" if (b, s) in peaks else "-"
                             for s in sizes]
                    out.append(f"| {b} | " + " | ".join(cells) + " |")
            out.append("")
    sl = data["slicing"]
    if sl:
        out += ["## Effect on slicing", "",
                "Displacement from the exact backend's layers in layer heights (max / p95 / mean over every "
                "layer point, symmetric: each layer's points to the other's polylines and back). *same index* "
                "pairs layer i with exact layer i (only when the layer counts agree); *same tau* pairs each "
                "layer with the exact field's iso-curves at the same level tau, extracted for the purpose. "
                "*differ* = paired layers with different curve counts (near saddle levels a curve splits or "
                "merges at a slightly different tau; those layers set the max). ng = normalised gradient "
                "(eq. 45, 1/mm). Solver s = wall / CPU time inside the solver.", "",
                "| truss | backend | layers | same index max / p95 / mean | differ | same tau max / p95 / mean | "
                "differ | conformance | ng median | ng p95 | solver s |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sl:
            def trio(prefix):
                if r.get(f"{prefix}_max") is None:
                    return "counts differ" if prefix == "same_index" and "same_tau_max" in r else "-"
                return " / ".join(_fmt(r[f"{prefix}_{k}"]) for k in ("max", "p95", "mean"))
            out.append(
                f"| {r['truss']} | {r['backend']} | {r['layers']} | {trio('same_index')} | "
                f"{_fmt(r.get('same_index_curve_count_differs'))} | {trio('same_tau')} | "
                f"{_fmt(r.get('same_tau_curve_count_differs'))} | {_fmt(r['conformance'], '.3f')} | "
                f"{_fmt(r['ng_median_per_mm'])} | {_fmt(r['ng_p95_per_mm'])} | "
                f"{_fmt(r['solver_wall_s'])} / {_fmt(r['solver_cpu_s'])} |")
        out.append("")
    sh = data["exact_share"]
    if sh:
        out += ["## Exact backend's share of a slicing run", "",
                "Fastest of the runs (every run's wall time in brackets); CPU: the least over the runs, pool "
                "workers included; load: the load average before and after the fastest run.", "",
                "| truss | solver settings | solver wall s | solver CPU s | saddle queries wall s | load |",
                "|---|---|---|---|---|---|"]
        for r in sh:
            if r["variant"] == "scheduling estimate":
                continue
            walls = ", ".join(f"{x['solver_wall_s']:.1f}" for x in r["runs"])
            out.append(f"| {r['truss']} | {r['variant']} | {r['solver_wall_s']:.1f} ({walls}) | {r['solver_cpu_s']:.1f} | "
                       f"{r['saddle_wall_s']:.1f} | {r['load_before']:.1f}-{r['load_after']:.1f} |")
        est = [r for r in sh if r["variant"] == "scheduling estimate"]
        if est:
            e = est[0]
            out += ["", f"Saddle queries, serial CPU {e['serial_s']:.1f} s; on 2 free workers they would finish "
                        f"after {e['in_order_2_workers_s']:.1f} s in the field's order and "
                        f"{e['longest_first_2_workers_s']:.1f} s in the pool's order, largest radius first (from the measured "
                        "per-query CPU times)."]
        out.append("")
    return "\n".join(out) + "\n"


def plot(data: dict, out: Path) -> list[str]:
    """error_vs_size.png and time_vs_size.png; returns the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in data["accuracy"] if "skipped" not in r]
    if not rows:
        return []
    backends = [b for b in BACKENDS if any(r["backend"] == b for r in rows)]
    kinds = [k for k in KINDS if any(r["kind"] == k for r in rows)]
    color = {b: f"C{i}" for i, b in enumerate(BACKENDS)}
    written = []
    fig, axes = plt.subplots(1, len(kinds), figsize=(4 * len(kinds), 3.6), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        for b in backends:
            pts = sorted((r["vertices"], r["mean_rel_error"], r["max_rel_error"]) for r in rows
                         if r["backend"] == b and r["kind"] == kind)
            pts = [p for p in pts if p[1] > 0]  # log axes: exact zeros are left out (see the table)
            if pts:
                n, mean, mx = map(np.array, zip(*pts))
                ax.loglog(n, mean, "o-", color=color[b], label=f"{b} mean")
                ax.loglog(n, np.maximum(mx, 1e-16), "x--", color=color[b], alpha=0.6, label=f"{b} max")
        ax.set_title(kind + (" (ring)" if kind.startswith("cylinder") else " (one vertex)"), fontsize=9)
        ax.set_xlabel("vertices")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("relative error")
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:  # a backend with only exact zeros on the first mesh has no line there
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    order = sorted(range(len(labels)), key=lambda i: (list(BACKENDS).index(labels[i].rsplit(" ", 1)[0]), labels[i]))
    fig.tight_layout()
    if handles:
        fig.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=7, loc="center left",
                   bbox_to_anchor=(1.0, 0.5))
    fig.savefig(out / "error_vs_size.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("error_vs_size.png")

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    panels = (("setup_wall_s", "setup (factorisation)"), ("query_wall_s", "one single-source query"),
              ("batch", "per set, batched"))
    for ax, (key, title) in zip(axes, panels):
        for b in backends:
            for kind, style in (("sphere-regular", "o-"), ("sphere-irregular", "s:")):
                pts = []
                for r in rows:
                    if r["backend"] == b and r["kind"] == kind:
                        v = r["batch_wall_s"] / r["batch_sets"] if key == "batch" and "batch_sets" in r else r.get(key)
                        if v is not None:
                            pts.append((r["vertices"], max(v, 1e-5)))  # Dijkstra's setup can be ~0
                if pts:
                    n, v = zip(*sorted(pts))
                    ax.loglog(n, v, style, color=color[b], label=f"{b} ({kind.split('-')[1]})")
        ax.set_title(title + ", sphere", fontsize=9)
        ax.set_xlabel("vertices")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("wall seconds")
    handles, labels = axes[1].get_legend_handles_labels()
    fig.tight_layout()
    if handles:
        fig.legend(handles, labels, fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.savefig(out / "time_vs_size.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("time_vs_size.png")
    return written


# =============================================================================== main
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small sizes and one small truss (about a minute)")
    p.add_argument("--sizes", type=int, nargs="+", help="vertex counts of the accuracy meshes")
    p.add_argument("--backends", nargs="+", choices=list(BACKENDS),
                   default=[b for b in BACKENDS if b not in ("heat-igl", "heat-scipy")],
                   help="heat = the default (library 'auto'); heat-igl / heat-scipy force a library")
    p.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    p.add_argument("--trusses", nargs="*", help="truss cases NAME:VERTICES for the slicing part (none: skip it)")
    p.add_argument("--share-size", type=int, help="truss size of the exact-share part (0: skip it)")
    p.add_argument("--repeats", type=int, default=3, help="best of this many runs (not for exact)")
    p.add_argument("--share-repeats", type=int, help="runs of every exact-share variant (full 2, quick 1)")
    p.add_argument("--batch", type=int, default=4, help="single-source sets per batched query")
    p.add_argument("--limit", type=float, default=120.0, help="seconds one query may take")
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--from-json", type=Path, help="only re-render the markdown and figures of a stored run")
    p.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.child:
        backend, size, kinds, repeats, batch = args.child
        run_accuracy_child(backend, int(size), kinds.split(","), int(repeats), int(batch))
        return 0

    if args.from_json:
        data = json.loads(args.from_json.read_text())
        args.out.mkdir(parents=True, exist_ok=True)
        data["meta"]["figures"] = plot(data, args.out)
        (args.out / "geodesics.md").write_text(to_markdown(data))
        return 0

    preset = QUICK if args.quick else FULL
    sizes = args.sizes or preset["sizes"]
    trusses = preset["trusses"] if args.trusses is None else args.trusses
    share = preset["share"] if args.share_size is None else args.share_size

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(), "load_start": os.getloadavg()[0],
            "mode": "quick" if args.quick else "full", "sizes": sizes, "backends": args.backends,
            "kinds": args.kinds, "trusses": trusses, "share_size": share, "limit_s": args.limit}
    data = {"meta": meta, "accuracy": [], "slicing": [], "exact_share": []}
    data["accuracy"] = accuracy_and_cost(sizes, args.backends, args.kinds, args.repeats, args.batch, args.limit, log)
    if trusses:
        data["slicing"] = slicing_effect(trusses, args.backends, log)
    if share and "exact" in args.backends:
        data["exact_share"] = exact_share(share, log, args.share_repeats or preset["share_repeats"])
    meta["load_end"] = os.getloadavg()[0]
    meta["seconds"] = time.perf_counter() - t0

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "geodesics.json").write_text(json.dumps(data, indent=1) + "\n")
    (args.out / "geodesics.md").write_text(to_markdown(data))
    meta["figures"] = plot(data, args.out)
    (args.out / "geodesics.json").write_text(json.dumps(data, indent=1) + "\n")
    log(f"[geodesics] done in {meta['seconds']:.0f} s; results in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Geodesic backends: Dijkstra, heat, exact
#
# Every distance in the pipeline (to the lower and upper cuts, from each saddle) comes from one
# geodesic solver per mesh. Three backends are available:
#
# * `dijkstra`: shortest paths along mesh *edges* (what the paper's authors use). Fast, but an
#   edge path zig-zags, so it over-estimates surface distances, by an amount that depends on
#   the directions of the edges;
# * `heat` (default): the heat method, one sparse factorisation per mesh, then two linear
#   solves per query. Smooth and close to the truth, a little off right next to the sources;
# * `exact`: exact polyhedral distances (the MMP algorithm, via pygeodesic). The reference, but
#   far slower.
#
# Part 1 measures accuracy and cost on cylinders, where the true distances are known. Part 2
# shows what the differences do to the layers. The meshes are small (a few thousand vertices)
# so that the exact backend stays quick.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display
from matplotlib.colors import LogNorm, Normalize
from matplotlib.tri import Triangulation

import igl_slicer as isl
from igl_slicer.metrics import polyline_distance  # the metrics' point-to-polyline distance, to compare layers

BACKENDS = ["dijkstra", "heat", "exact"]

# %% [markdown]
# ## 1. Accuracy and cost on a cylinder
#
# Two open cylinders of radius 50 mm and height 300 mm, 64 vertices per ring (about 4 000
# vertices): a *regular* one (aligned rings, every quad split by the same diagonal) and an
# *irregular* one (vertices jittered along the surface, diagonals flipped at random, so the
# triangulation is not Delaunay). Two queries with known answers:
#
# * **ring**: distance from the bottom ring. The truth is the height `z`. (Next to the ring
#   the distance to the nearest ring *vertex* is a bit more than `z` on the jittered mesh, so
#   errors are taken over the vertices above 10 % of the height.)
# * **single**: distance from one vertex at mid-height. The truth is the length of the
#   straight line on the unrolled cylinder, `sqrt((r Δθ)² + Δz²)`. (The polyhedral cylinder is
#   inscribed in the smooth one; the difference is below 0.05 % here.)

# %%
R, H, N_AROUND = 50.0, 300.0, 64
cylinders = {
    "regular": isl.examples.tube(radius=R, height=H, n_around=N_AROUND),
    "irregular": isl.examples.tube(radius=R, height=H, n_around=N_AROUND, irregular=True, seed=3),
}


def unrolled_distance(V, source):
    """Geodesic distance on the smooth cylinder of radius R from vertex ``source`` to all vertices."""
    theta = np.arctan2(V[:, 1], V[:, 0])
    dtheta = np.abs(np.angle(np.exp(1j * (theta - theta[source]))))
    return np.hypot(R * dtheta, V[:, 2] - V[source, 2])


def timed(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def rel_error(d, truth, mask):
    e = np.abs(d[mask] - truth[mask]) / truth[mask]
    return e.mean(), e.max()


rows = ["| mesh | backend | setup | ring query | ring error mean / max | single query | single error mean / max |",
        "|---|---|---:|---:|---:|---:|---:|"]
single_errors = {}
for name, shape in cylinders.items():
    mesh = isl.load_mesh((shape.V, shape.F), name=f"{name} cylinder")
    V = mesh.V
    ring = np.arange(N_AROUND)  # the first ring of vertices lies at z = 0
    n_along = len(V) // N_AROUND - 1
    source = (n_along // 2) * N_AROUND  # a vertex at mid-height
    truth_ring, truth_single = V[:, 2], unrolled_distance(V, source)
    far = V[:, 2] > 0.1 * H
    others = truth_single > 0
    for backend in BACKENDS:
        solver, setup = timed(lambda: isl.make_solver(mesh, backend), 1)
        repeat = 1 if backend == "exact" else 3
        d_ring, t_ring = timed(lambda: solver.distance(ring), repeat)
        d_single, t_single = timed(lambda: solver.distance([source]), repeat)
        rm, rx = rel_error(d_ring, truth_ring, far)
        sm, sx = rel_error(d_single, truth_single, others)
        rows.append(f"| {name} ({len(V)} v) | {backend} | {setup * 1e3:.1f} ms | {t_ring * 1e3:.1f} ms | "
                    f"{rm:.2%} / {rx:.2%} | {t_single * 1e3:.1f} ms | {sm:.2%} / {sx:.2%} |")
        if name == "irregular":
            single_errors[backend] = np.where(others, np.abs(d_single - truth_single) / np.maximum(truth_single, 1e-300), np.nan)
    if name == "irregular":
        irregular_mesh, irregular_source = mesh, source
display(Markdown("\n".join(rows)))

# %% [markdown]
# What the table shows: on the regular cylinder Dijkstra is exact for the ring (the vertical
# edges are the shortest paths) but far off for the single source, because every path must
# follow the edges' few directions: a diagonal staircase is up to 40 % too long. Jittering the
# mesh spreads the edge directions, which roughly halves Dijkstra's single-source error but
# makes it wrong for the ring as well. The heat method is off by about 1.5 % on average; its
# maximum errors (20-25 %) sit within a few edges of the source, where the distances are
# small. The exact backend matches the truth to the inscribed-polygon difference, at 10-100
# times the cost per query. Times are wall-clock on a shared machine: read them as orders of
# magnitude.
#
# The relative error of the single-source query on the irregular cylinder, on the unrolled
# surface (horizontal: arc length around the cylinder, vertical: height; the source is the
# white dot):

# %%
V, F = irregular_mesh.V, irregular_mesh.F
theta = np.arctan2(V[:, 1], V[:, 0])
u = R * theta
seam = np.ptp(theta[F], axis=1) > np.pi  # faces that straddle theta = +-pi
tri = Triangulation(u, V[:, 2], F[~seam])
norm = LogNorm(1e-5, 0.5)
# the notebook's own drawing of the distance errors (no report equivalent)
fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), sharey=True)
for ax, backend in zip(axes, BACKENDS):
    e = np.clip(np.nan_to_num(single_errors[backend], nan=norm.vmin), norm.vmin, norm.vmax)
    pc = ax.tripcolor(tri, e, cmap="inferno", norm=norm, shading="gouraud")
    ax.plot(u[irregular_source], V[irregular_source, 2], "o", color="w", markeredgecolor="k")
    ax.set_title(f"{backend}: mean {np.nanmean(single_errors[backend]):.2%}")
    ax.set_aspect("equal")
    ax.set_xlabel("r θ (mm)")
axes[0].set_ylabel("z (mm)")
_ = fig.colorbar(pc, ax=axes, shrink=0.8, label="relative error")

# %% [markdown]
# Dijkstra's error has a star pattern: small along the few edge directions, large between them.
# The heat method's error is small and smooth, and largest next to the source. The exact
# backend is at the level of the inscribed-polygon difference everywhere.
#
# ## 2. What the backend does to the layers
#
# A small branch (a tube that splits into two, about 2 500 vertices) is sliced three times with
# the same settings, once per backend. For every point of a layer we measure its distance to
# the **same-index layer of the exact backend** (the displacement). If a backend makes a
# different number of layers, only the common indices are compared.

# %%
shape = isl.examples.branch(target_vertices=2500)
mesh = isl.load_mesh((shape.V, shape.F), name="branch")
config = isl.SliceConfig().replace(**{"levels.layer_height_mm": 15.0, "curves.samples": 100})
results, seconds = {}, {}
for backend in BACKENDS:
    t = time.perf_counter()
    results[backend] = isl.slice_mesh(mesh, config=config.replace(geodesic=backend))
    seconds[backend] = time.perf_counter() - t
    print(f"{backend:9s} {len(results[backend].layers)} layers, {seconds[backend]:.2f} s")

reference = results["exact"].layers
h = config.levels.layer_height_mm
displacement = {}
rows = ["| backend | layers | compared | median | p95 | max |", "|---|---:|---:|---:|---:|---:|"]
for backend in ["dijkstra", "heat"]:
    layers = results[backend].layers
    n = min(len(layers), len(reference))
    pts, dist = [], []
    for k in range(n):
        P = np.concatenate([c.points for c in layers[k]])
        pts.append(P)
        dist.append(polyline_distance(P, reference[k]))
    displacement[backend] = (np.concatenate(pts), np.concatenate(dist))
    d = displacement[backend][1]
    rows.append(f"| {backend} | {len(layers)} | {n} | {np.median(d):.2f} mm | {np.percentile(d, 95):.2f} mm | "
                f"{d.max():.2f} mm ({d.max() / h:.2f} h) |")
display(Markdown("\n".join(rows)))

# %% [markdown]
# The displacement drawn on the branch (seen from the front, grey: the surface). Dijkstra's
# over-long paths shift the layers most in the arms, where the distances from the cuts are
# longest, by up to two thirds of a layer height. The heat layers stay close to the exact ones
# (median below 1 mm); their largest displacement is on the layers through the crotch, where
# the field is nearly flat around the saddle and a small difference in level moves the curve a
# long way.

# %%
V, F = mesh.V, mesh.F
vmax = max(d.max() for _, d in displacement.values())
# the notebook's own drawing: layers coloured by their displacement between backends (no report equivalent)
fig = plt.figure(figsize=(12, 7))
for i, backend in enumerate(["dijkstra", "heat"]):
    ax = fig.add_subplot(1, 2, i + 1, projection="3d")
    ax.plot_trisurf(V[:, 0], V[:, 1], V[:, 2], triangles=F, color="0.85", alpha=0.25, linewidth=0)
    ax.computed_zorder = False
    P, d = displacement[backend]
    sc = ax.scatter(*P.T, c=d, cmap="viridis", norm=Normalize(0, vmax), s=4, depthshade=False)
    ax.set_box_aspect(np.ptp(V, axis=0))
    ax.view_init(elev=10, azim=-90)
    ax.set_axis_off()
    ax.set_title(f"{backend} vs exact")
_ = fig.colorbar(sc, ax=fig.axes, shrink=0.6, label="displacement (mm)")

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
# # 02 · Critical points and the scalar field
#
# The layers are level sets of one scalar field on the surface. This notebook looks at the two
# ingredients of that field on the shipped example (a truss segment of genus 6 with tilted,
# staggered cuts):
#
# * the **saddle points** of the height function, found by discrete Morse theory: how many raw
#   candidates the detector sees, how the noise among them is removed, how confident the
#   survivors are, and the Euler balance that checks the count against the topology;
# * the **field** itself: the default `conformal` field with its layers, then all six variants
#   side by side.

# %%
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display
from matplotlib.colors import LogNorm, Normalize
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

import igl_slicer as isl
# stage-level exploration: the detector, the iso-segments and the field builder themselves
from igl_slicer.config import CriticalConfig, FieldConfig
from igl_slicer.critical import find_critical_points
from igl_slicer.curves import extract_segments_batch
from igl_slicer.field import build_field

mesh = isl.load_mesh(isl.examples.example_path(), units="mm")
V, F = mesh.V, mesh.F
mesh

# %% [markdown]
# A small drawing helper: the surface seen from the front (only the faces that look towards the
# camera are drawn, lightly shaded), optionally coloured by a per-vertex value, with lines or
# points on top.

# %%
ELEV, AZIM = 10.0, -80.0
EYE = np.array([np.cos(np.radians(ELEV)) * np.cos(np.radians(AZIM)),
                np.cos(np.radians(ELEV)) * np.sin(np.radians(AZIM)),
                np.sin(np.radians(ELEV))])
FRONT = mesh.face_normals @ EYE > 0  # faces that look towards the camera
SHADE = 0.55 + 0.45 * np.clip(mesh.face_normals[FRONT] @ EYE, 0.0, 1.0)


def show(ax, values=None, cmap="viridis", norm=None, title=""):
    """Draw the front faces of the mesh, coloured by per-vertex ``values`` (grey if None)."""
    if values is None:
        rgb = np.full((FRONT.sum(), 3), 0.85)
    else:
        norm = norm or Normalize(values.min(), values.max())
        rgb = plt.get_cmap(cmap)(norm(values[F[FRONT]].mean(axis=1)))[:, :3]
    ax.add_collection3d(Poly3DCollection(V[F[FRONT]], facecolors=rgb * SHADE[:, None], edgecolors="none"))
    ax.computed_zorder = False  # draw lines and points in the order they are added: on top
    ax.set_xlim(V[:, 0].min(), V[:, 0].max())
    ax.set_ylim(V[:, 1].min(), V[:, 1].max())
    ax.set_zlim(V[:, 2].min(), V[:, 2].max())
    ax.set_box_aspect(np.ptp(V, axis=0))
    ax.view_init(elev=ELEV, azim=AZIM)
    ax.set_axis_off()
    ax.set_title(title)


def front_lines(ax, segments, colour="k", width=0.6):
    """Draw the iso-segments (curves.Segments) that lie on front faces."""
    lines = [np.stack([s.points_a, s.points_b], axis=1)[FRONT[s.faces]] for s in segments]
    ax.add_collection3d(Line3DCollection(np.concatenate(lines), colors=colour, linewidths=width))


# %% [markdown]
# ## 1. The default field and its layers
#
# `slice_mesh` runs the whole pipeline; its result keeps what every stage produced, so nothing
# below is recomputed. The saddle-aware field (`conformal`; the default method is `both`, see
# benchmarks/results/README.md) is 0 on the lower cuts and 1 on the upper ones; the layers (black)
# are its level sets at the levels the controller chose, plus partial layers in wide gaps.

# %%
result = isl.slice_mesh(mesh, config=isl.SliceConfig().replace(**{"curves.samples": 100, "field.method": "conformal"}))
field = result.field.values
print(f"field '{result.field.method}': {len(result.layers)} layers, {len(result.critical.saddles)} saddles used")

fig = plt.figure(figsize=(6, 8))
ax = fig.add_subplot(projection="3d")
show(ax, field, title="conformal field (colour) and its layers (black)")
for curve in result.curves:
    keep = FRONT[curve.faces[:-1]]
    P = curve.points
    if keep.any():
        ax.add_collection3d(Line3DCollection(np.stack([P[:-1], P[1:]], axis=1)[keep], colors="k", linewidths=0.5))
_ = fig.colorbar(plt.cm.ScalarMappable(Normalize(0, 1), "viridis"), ax=ax, shrink=0.5, label="F")

# %% [markdown]
# ## 2. Saddles and their confidence
#
# The detector looks at the height `z` around each vertex's ring of neighbours: a saddle is a
# vertex where the neighbours go up and down at least twice around the ring (four or more sign
# changes). Each refined saddle carries a **confidence** in [0, 1]: how clearly its ring
# differences stand out against the typical difference across an edge (eq. 6-9, made
# unit-free). On this truss the saddles sit in the crotches where struts and diagonals meet the
# chords. Low confidence means a shallow saddle, e.g. where a nearly horizontal strut meets a
# chord.

# %%
crit = result.critical
rows = ["| saddle vertex | x (mm) | z (mm) | multiplicity | confidence |", "|---:|---:|---:|---:|---:|"]
for v, m, c in zip(crit.saddles, crit.multiplicity, crit.confidence):
    rows.append(f"| {v} | {V[v, 0]:.0f} | {V[v, 2]:.0f} | {m} | {c:.3f} |")
display(Markdown("\n".join(rows)))

fig = plt.figure(figsize=(6, 8))
ax = fig.add_subplot(projection="3d")
show(ax, title="refined saddles, coloured by confidence")
P = V[crit.saddles]
sc = ax.scatter(*P.T, c=crit.confidence, cmap="plasma", vmin=0, vmax=crit.confidence.max(), s=60,
                edgecolors="k", depthshade=False)
_ = fig.colorbar(sc, ax=ax, shrink=0.5, label="confidence")

# %% [markdown]
# ## 3. The adaptive epsilon
#
# The paper's classification ignores ring differences smaller than a per-vertex threshold
# `eps_v` (eq. 5): a tenth of the 10th percentile of the differences between the ring's
# neighbours, capped at 1 % of the ring's spread. It follows the local resolution and slope:
# about the same (0.1-0.2 mm) wherever the surface is steep, and up to three orders of
# magnitude smaller along the tops and bottoms of the horizontal struts, where the height
# barely changes around a ring. (The refined saddles above do not depend on it: they come from
# an exact, perturbed comparison; `eps` feeds the confidence and the paper's own
# classification.)

# %%
eps = crit.eps
print(f"eps_v (mm): min {eps.min():.2e}, median {np.median(eps):.2e}, max {eps.max():.2e}")
fig = plt.figure(figsize=(6, 8))
ax = fig.add_subplot(projection="3d")
norm = LogNorm(max(eps.min(), 1e-4), eps.max())
show(ax, np.maximum(eps, norm.vmin), cmap="magma", norm=norm, title="adaptive epsilon eps_v (log scale)")
_ = fig.colorbar(plt.cm.ScalarMappable(norm, "magma"), ax=ax, shrink=0.5, label="eps_v (mm)")

# %% [markdown]
# ## 4. From raw candidates to refined saddles
#
# The raw detector finds many more critical points than the topology needs: on the flat tops
# and bottoms of the horizontal struts the tessellation creates tiny bumps, each a maximum or
# minimum with a saddle next to it. Two steps remove them:
#
# * **persistence**: an extremum and a saddle that differ in height by less than 2 % of the
#   part's height are a noise pair and cancel each other (the extremum is dropped and the
#   saddle loses one unit of multiplicity);
# * **clustering**: saddles closer than 1.5 mean edge lengths along the surface are merged into
#   one, which keeps the summed multiplicity.
#
# To see what each step does, we also run the detector with persistence switched off.

# %%
clustered_only = find_critical_points(mesh, axis="z", config=CriticalConfig(persistence=0.0))
raw = crit.candidates
print(f"raw detector: {len(raw.vertex)} saddle candidates, {len(crit.raw_maxima)} maxima, {len(crit.raw_minima)} minima")
print(f"clustering only (persistence 0): {len(clustered_only.saddles)} saddles, "
      f"{len(clustered_only.maxima)} maxima, {len(clustered_only.minima)} minima")
print(f"default (persistence, then clustering): {len(crit.saddles)} saddles, {len(crit.maxima)} maxima, "
      f"{len(crit.minima)} minima; {len(crit.cancelled)} extremum/saddle pairs cancelled")
if len(crit.cancelled):
    print(f"persistence of the cancelled pairs: {crit.persistence.min():.2f} .. {crit.persistence.max():.2f} mm "
          f"(threshold: 2 % of the height range, {0.02 * np.ptp(V[:, 2]):.1f} mm)")

fig = plt.figure(figsize=(12, 8))
ax = fig.add_subplot(1, 2, 1, projection="3d")
show(ax, title=f"raw: {len(raw.vertex)} saddles, {len(crit.raw_maxima) + len(crit.raw_minima)} extrema")
ax.scatter(*V[crit.raw_maxima].T, marker="^", c="tab:red", s=25, depthshade=False, label="maximum")
ax.scatter(*V[crit.raw_minima].T, marker="v", c="tab:blue", s=25, depthshade=False, label="minimum")
ax.scatter(*V[raw.vertex].T, marker="x", c="k", s=25, depthshade=False, label="saddle candidate")
ax.legend(loc="lower center")
ax = fig.add_subplot(1, 2, 2, projection="3d")
show(ax, title=f"refined: {len(crit.saddles)} saddles, no extrema")
kept = crit.cluster_id >= 0
ax.scatter(*V[raw.vertex[~kept]].T, marker="x", c="0.5", s=20, depthshade=False, label="cancelled candidate")
ax.scatter(*V[crit.saddles].T, marker="o", c="tab:orange", edgecolors="k", s=60, depthshade=False,
           label="refined saddle")
ax.legend(loc="lower center")
fig.tight_layout()

# %% [markdown]
# ## 5. The Euler balance
#
# Morse theory ties the count to the topology: for the height function on this surface,
# `#maxima + #minima − Σ multiplicity(saddles) = χ = V − E + F = 2 − 2·genus − #loops`
# (when the cuts are where the height function enters and leaves the surface, as here). Every
# step above keeps the balance exactly, because each cancellation removes a +1 and a −1. The
# paper's own classification, which drops ring differences below `eps_v`, can miss sign changes
# and need not balance.

# %%
chi = mesh.euler_characteristic
paper = crit.paper
table = [
    ("raw detector", len(crit.raw_maxima), len(crit.raw_minima), int(raw.multiplicity.sum()), crit.raw_balance),
    ("clustering only", len(clustered_only.maxima), len(clustered_only.minima),
     int(clustered_only.multiplicity.sum()), clustered_only.euler_balance),
    ("refined (default)", len(crit.maxima), len(crit.minima), int(crit.multiplicity.sum()), crit.euler_balance),
    ("paper, eps-filtered (eq. 4-5)", len(paper.maxima), len(paper.minima), int(paper.multiplicity.sum()),
     paper.balance),
]
rows = [f"χ = V − E + F = {mesh.n_vertices} − {len(mesh.edges)} + {mesh.n_faces} = **{chi}** "
        f"(genus {mesh.genus}, {len(mesh.boundary_loops)} loops)", "",
        "| set | maxima | minima | Σ saddle multiplicity | balance | = χ ? |", "|---|---:|---:|---:|---:|:---:|"]
rows += [f"| {name} | {mx} | {mn} | {s} | {b} | {'yes' if b == chi else 'no'} |" for name, mx, mn, s, b in table]
display(Markdown("\n".join(rows)))
print(f"boundary index of the raw detector: {crit.boundary_index} (0: the cuts add no critical points)")

# %% [markdown]
# ## 6. The field variants side by side
#
# One geodesic solver serves all six fields (its factorisation is computed once). Black lines
# are the level sets at τ = 0.05, 0.10, …, 0.95, the same levels in every panel:
#
# * `paper`: the literal eq. 20-23. Its bias moves the cuts off their levels (the lower cuts are
#   not at 0 and the upper ones not at 1), which opens the layers next to the interfaces.
# * `conformal` (default): the paper's saddle bias, made unit-free and local, and switched off on
#   each side's own cuts, so the cuts stay exactly at 0 and 1.
# * `both`: `d_lo / (d_lo + d_up)` from the geodesic distances to the lower and upper cuts, no bias.
# * `upper` / `lower`: the distance from one side only; the other side's cuts are not level sets.
# * `planar`: the height itself; the tilted and staggered cuts cut across its level sets.

# %%
solver = isl.make_solver(mesh, "heat")
methods = ["paper", "conformal", "both", "upper", "lower", "planar"]
fields = {m: build_field(mesh, result.boundaries, crit.saddles, solver, FieldConfig(method=m),
                         axis=result.boundaries.axis).values for m in methods}
levels = np.linspace(0.05, 0.95, 19)

fig = plt.figure(figsize=(15, 10))
for i, m in enumerate(methods):
    ax = fig.add_subplot(2, 3, i + 1, projection="3d")
    show(ax, fields[m], norm=Normalize(0, 1), title=m)
    front_lines(ax, extract_segments_batch(mesh, fields[m], levels))
fig.subplots_adjust(wspace=0.0, hspace=0.05)

# %% [markdown]
# How far each field is from the interface levels, on the loop vertices (0 would be exact):

# %%
lower, upper = result.boundaries.lower, result.boundaries.upper
rows = ["| field | max \\|F\\| on lower loops | max \\|1 − F\\| on upper loops |", "|---|---:|---:|"]
for m in methods:
    f = fields[m]
    rows.append(f"| {m} | {np.abs(f[lower]).max():.3g} | {np.abs(1 - f[upper]).max():.3g} |")
display(Markdown("\n".join(rows)))

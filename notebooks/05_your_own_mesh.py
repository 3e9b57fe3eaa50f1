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
# # 05 · Slice your own mesh
#
# Set the path of your mesh and its units in the next cell, then run all cells. The notebook
# loads the mesh, reports what it found (and anything it repaired), slices it, and evaluates the
# layers with the paper's metrics and a few more.
#
# What the method needs from a mesh: an open triangle surface (OBJ, STL, PLY, OFF or an `.npz`
# with arrays `V` and `F`), one connected piece (or set `KEEP_LARGEST`), manifold and
# orientable, cut open at both ends of the build axis: at least one boundary loop at the bottom
# (the lower interface) and one at the top (the upper interface). If it is not, `load_mesh`
# raises an error that says what is wrong, where, and how to fix it.

# %%
# ---- your settings -------------------------------------------------------------------------
MESH_PATH = None  # e.g. "/path/to/part.obj"; None: the example that ships with the package
UNITS = "mm"  # units of the coordinates in the file: "mm", "cm", "m", "in", ...
AXIS = "z"  # build axis: "x", "y", "z" or a vector such as (0.0, 0.0, 1.0)
KEEP_LARGEST = False  # True: keep the largest connected piece and drop the rest
LAYER_HEIGHT_MM = 15.0  # target layer height, always in millimetres
METHOD = "conformal"  # conformal, paper, both, upper, lower or planar
GEODESIC = "heat"  # heat, dijkstra or exact (exact is slow above a few thousand vertices)
SAMPLES = 200  # points per curve
# ----------------------------------------------------------------------------------------------

# %%
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

import igl_slicer as isl
from igl_slicer.examples import example_path
from igl_slicer.config import SliceConfig
from igl_slicer.intake import REPAIR_KEYS, load_mesh
from igl_slicer.metrics import format_table
from igl_slicer.slicer import slice_mesh

source = example_path() if MESH_PATH is None else MESH_PATH
mesh = load_mesh(source, units=UNITS, keep_largest=KEEP_LARGEST)
mesh

# %% [markdown]
# ## What the loader and the detectors found
#
# Repairs are counted: a clean file comes out unchanged, byte for byte. Check that the number
# of boundary loops and their sides match your part: every loop must be a cut at the bottom
# (`lower`) or at the top (`upper`) of the build axis. If a side is wrong, the build axis
# probably is (set `AXIS`).

# %%
info = isl.Slicer(mesh, isl.SliceConfig().replace(axis=AXIS)).describe()
repairs = {key: mesh.report[key] for key in REPAIR_KEYS if mesh.report[key]}
print(f"{info['vertices']} vertices, {info['faces']} faces, genus {info['genus']}, "
      f"mean edge {info['mean_edge_length']:.3g} {mesh.units} = {mesh.mean_edge_length * mesh.mm_per_unit:.3g} mm")
print("repairs:", repairs or "none")
if mesh.report.get("self_intersecting_faces"):
    print(f"warning: {mesh.report['self_intersecting_faces']} self-intersecting faces "
          f"(first: {mesh.report['self_intersecting_face_indices']})")
for loop in info["loops"]:
    print(f"  {loop['side']:5s} loop: mean height {loop['mean_height']:.4g} {mesh.units}, {loop['n_vertices']} vertices")
cp = info["critical_points"]
print(f"{len(cp['saddles'])} saddles; Euler balance {cp['euler_balance']}, "
      f"Euler characteristic {info['euler_characteristic']}")

# %% [markdown]
# ## Slice
#
# The layer height is in millimetres whatever the mesh's units: a mesh in metres gives the same
# layers as the same mesh in millimetres, only scaled.

# %%
config = SliceConfig().replace(**{
    "axis": AXIS,
    "geodesic": GEODESIC,
    "field.method": METHOD,
    "levels.layer_height_mm": LAYER_HEIGHT_MM,
    "curves.samples": SAMPLES,
})
result = slice_mesh(mesh, config=config)
s = result.summary()
print(f"{s['layers']} layers, {s['curves']} curves ({s['open_curves']} open), {s['saddles']} saddles, "
      f"path length {s['path_length'] * mesh.mm_per_unit / 1000:.1f} m")
print("seconds per stage:", s["timings_s"])

# %% [markdown]
# ## Evaluate
#
# `evaluate` measures the layers on the mesh; `summary()` gives every number as a flat dict and
# `format_table` prints the main ones. In short:
#
# * **h_eff / h**: the distance from each layer point to the layer below, along the surface,
#   relative to the target height. Near 1 is what you asked for; spread means uneven layers.
# * **gradient** (eq. 44) and **normalised gradient** (eq. 45): how quickly that spacing changes
#   along a layer. Low is smooth.
# * **conformance** (eq. 47): the share of closed curves; below 1 some layers run into a cut.
# * **coverage**: how far mesh vertices are from the nearest layer; **adherence**: how close the
#   first and last layers are to the lower and upper cuts; **on-surface error**: how far the
#   layer points are from the mesh.

# %%
evaluation = result.evaluate()
summary = evaluation.summary()
print(format_table(summary))

# %% [markdown]
# The layers coloured by their effective layer height relative to the target. Points without
# a value (the whole first layer, which has nothing below it, and points where no previous layer
# was found nearby) are grey. Yellow means thicker than the target, dark thinner.

# %%
h_mm = evaluation.layer_height_mm
pieces, colour_values = [], []
for layer, h_layer in zip(result.layers, evaluation.h_eff):
    for curve, h_eff in zip(layer.curves, h_layer):
        P = curve.points
        pieces.append(np.stack([P[:-1], P[1:]], axis=1))
        colour_values.append(0.5 * (h_eff[:-1] + h_eff[1:]) / h_mm)  # NaN where an end has no value
cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")
norm = plt.Normalize(0.5, 1.5)
lines = Line3DCollection(np.concatenate(pieces), cmap=cmap, norm=norm, linewidths=0.8)
lines.set_array(np.concatenate(colour_values))

fig = plt.figure(figsize=(7, 8))
ax = fig.add_subplot(projection="3d")
ax.add_collection3d(lines)
V = mesh.V
ax.view_init(elev=12, azim=-70)
ax.set_box_aspect(np.ptp(V, axis=0))
ax.set_xlim(V[:, 0].min(), V[:, 0].max())
ax.set_ylim(V[:, 1].min(), V[:, 1].max())
ax.set_zlim(V[:, 2].min(), V[:, 2].max())
ax.set_axis_off()
_ = fig.colorbar(plt.cm.ScalarMappable(norm, "viridis"), ax=ax, shrink=0.5, label="h_eff / h")

# %% [markdown]
# And the distribution of h_eff / h over all points (layers 1 and up), with the band
# [0.5 h, 1.5 h] that the table counts as on target:

# %%
rel = evaluation.h_eff_points() / h_mm
rel = rel[np.isfinite(rel)]
fig, ax = plt.subplots(figsize=(7, 3))
ax.hist(rel, bins=60, color="tab:blue")
ax.axvspan(0.5, 1.5, color="tab:green", alpha=0.1)
ax.axvline(1.0, color="k", linewidth=0.8)
ax.set_xlabel("h_eff / h")
ax.set_ylabel("points")
ax.set_title(f"median {np.median(rel):.2f}, {summary['h_eff_rel_in_band']:.0%} within [0.5, 1.5]")
fig.tight_layout()

# %% [markdown]
# To save the layers, use `result.save("part_slices.json")` (see
# notebook 01), or slice from the command line:
# `igl-slicer slice part.obj --units mm --layer-height 15 --out part_slices.json`.

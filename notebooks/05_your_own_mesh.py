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
# %matplotlib inline
from IPython.display import Markdown, display

import igl_slicer as isl

source = isl.examples.example_path() if MESH_PATH is None else MESH_PATH
mesh = isl.load_mesh(source, units=UNITS, keep_largest=KEEP_LARGEST)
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
repairs = {key: count for key, count in info["repairs"].items() if count}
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
config = isl.SliceConfig().replace(**{
    "axis": AXIS,
    "geodesic": GEODESIC,
    "field.method": METHOD,
    "levels.layer_height_mm": LAYER_HEIGHT_MM,
    "curves.samples": SAMPLES,
})
result = isl.slice_mesh(mesh, config=config)
s = result.summary()
print(f"{s['layers']} layers, {s['curves']} curves ({s['open_curves']} open), {s['saddles']} saddles, "
      f"path length {s['path_length'] * mesh.mm_per_unit / 1000:.1f} m")
print("seconds per stage:", s["timings_s"])

# %% [markdown]
# ## Evaluate
#
# `evaluate` measures the layers on the mesh; `summary()` gives every number as a flat dict (the
# table below shows the main ones; `igl-slicer evaluate` prints them too). In short:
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
MAIN = [("layers", "full layers", "{:.0f}"), ("partial_layers", "partial layers", "{:.0f}"),
        ("curves", "curves", "{:.0f}"), ("conformance", "conformance (closed share)", "{:.3f}"),
        ("h_eff_rel_median", "h_eff / h, median", "{:.3f}"), ("h_eff_rel_iqr", "h_eff / h, IQR", "{:.3f}"),
        ("h_eff_rel_in_band", "h_eff / h in [0.5, 1.5]", "{:.1%}"),
        ("normalised_gradient_median_per_mm", "normalised gradient, median (1/mm)", "{:.3g}"),
        ("coverage_max_mm", "coverage, max (mm)", "{:.2f}"), ("coverage_within_h", "surface within h of a layer", "{:.1%}"),
        ("lower_adherence_max_mm", "lower adherence, max (mm)", "{:.3f}"),
        ("upper_adherence_max_mm", "upper adherence, max (mm)", "{:.3f}"),
        ("surface_error_max_mm", "on-surface error, max (mm)", "{:.3f}")]
display(Markdown("\n".join(["| metric | value |", "|---|---:|"]
                           + [f"| {label} | {fmt.format(summary[key])} |" for key, label, fmt in MAIN])))

# %% [markdown]
# The picture `igl-slicer slice --plot` draws (`result.plot()`), here with the layers coloured by
# their effective layer height relative to the target (`color_by="h"`): red is thicker than
# the target, blue thinner, green on target; the first layer has nothing below it (grey). Beside it, the distribution of
# h_eff / h over all points with the band [0.5 h, 1.5 h] that the table counts as on target.

# %%
result.plot(evaluation=evaluation, color_by="h")

# %% [markdown]
# To save the layers, use `result.save("part_slices.json")` (see
# notebook 01), or slice from the command line:
# `igl-slicer slice part.obj --units mm --layer-height 15 --out part_slices.json`.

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
# # 07 · Judging another slicer's layers
#
# `isl.evaluate` measures *any* layer set on its mesh, not only the layers this package makes:
# closure and conformance, the effective layer height h_eff (how far each point is from the
# layer printed below it), its band, coverage of the surface and adherence to the interfaces.
# This notebook plays "another slicer" itself:
#
# 1. it makes **planar layers** of the shipped truss segment, cutting the mesh with horizontal
#    planes every 15 mm (what a conventional slicer does),
# 2. writes them as a **minimal slices file**, the least another tool has to produce: layers of
#    curves of points, no normals, no metadata,
# 3. reads the file back with `isl.read_slices` and evaluates it with `isl.evaluate`, side by side
#    with this package's non-planar layers on the same mesh, with both h_eff histograms.
#
# Set `INTERACTIVE = True` for the report's interactive plotly histograms as well; the committed
# outputs show the static PNG pictures only.

# %%
# %matplotlib inline
import json
import shutil
import tempfile
from pathlib import Path

import igl
import numpy as np
from IPython.display import Markdown, display

import igl_slicer as isl
from igl_slicer.report import histogram_figure, plot

INTERACTIVE = False  # True: also show the plotly h_eff histograms of both layer sets
H_MM = 15.0  # target layer height for both slicers

# %% [markdown]
# ## 1. The mesh and our layers
#
# The example truss is about 1 m tall; its two bottom cuts are slightly tilted and its two top
# cuts sit at different heights (940 mm on the right chord, 1000 mm on the left one), and are
# tilted too.

# %%
mesh = isl.load_mesh(isl.examples.example_path(), units="mm")
ours = isl.slice_mesh(mesh, config=isl.SliceConfig().replace(
    **{"levels.layer_height_mm": H_MM, "curves.samples": 100}))
s = ours.summary()
print(f"{mesh.n_vertices} vertices; ours: {s['layers']} full and {s['partial_layers']} partial layers, {s['curves']} curves")

# %% [markdown]
# ## 2. Planar layers from plane cuts
#
# `igl.isolines` intersects the mesh with the level sets of a per-vertex value; with the height
# `z` as the value and levels every 15 mm these are horizontal plane cuts. It returns the cut
# points and oriented segments between them, which we chain into polylines: a segment's end is
# the next segment's start. A chain that comes back to its start is a closed curve; one that
# runs from one boundary loop to another (a plane that crosses a tilted cut) stays open.
#
# The first plane sits half a layer above the lowest point so that it does not graze the bottom
# cuts.

# %%
def chain_segments(points, edges):
    """Chain oriented segments (edges into points) into polylines; closed ones repeat their start."""
    nxt = dict(zip(edges[:, 0].tolist(), edges[:, 1].tolist()))
    starts = set(nxt) - set(edges[:, 1].tolist())  # open chains start where no segment ends
    seen, chains = set(), []
    for first in sorted(starts) + sorted(nxt):
        if first in seen:
            continue
        chain, v = [first], first
        seen.add(first)
        while v in nxt:
            v = nxt[v]
            chain.append(v)
            if v in seen:
                break
            seen.add(v)
        if len(chain) >= 3:
            chains.append(points[chain])
    return chains


z = mesh.V[:, 2]
levels = np.arange(z.min() + 0.5 * H_MM, z.max(), H_MM)
iV, iE, which = igl.isolines(mesh.V, mesh.F, z, levels)
planar_layers = []
for k in range(len(levels)):
    chains = chain_segments(iV, iE[which == k])
    if chains:
        planar_layers.append(chains)
n_curves = sum(len(layer) for layer in planar_layers)
n_open = sum(not np.array_equal(c[0], c[-1]) for layer in planar_layers for c in layer)
print(f"{len(planar_layers)} planar layers, {n_curves} curves, {n_open} of them open")

# %% [markdown]
# ## 3. A minimal slices file
#
# This is all another slicer has to write: `{"layers": [{"curves": [{"points": [...]}]}]}`.
# Without normals, `evaluate` takes them from the mesh; without `closed`, a curve is closed when
# its first point equals its last; without units, the points are in mm; without a layer height,
# we give it when evaluating. We write the file into a temporary folder and read it back.

# %%
tmp = Path(tempfile.mkdtemp(prefix="igl_slicer_planar_"))
path = tmp / "planar_slices.json"
minimal = {"layers": [{"curves": [{"points": np.round(c, 4).tolist()} for c in layer]} for layer in planar_layers]}
path.write_text(json.dumps(minimal))
print(f"{path.name}: {path.stat().st_size / 1e6:.2f} MB; it starts {path.read_text()[:90]}...")

theirs = isl.read_slices(path)
print(f"read back: {len(theirs.layers)} layers, units {theirs.units}, layer height {theirs.layer_height_mm}, "
      f"method {theirs.method}")
shutil.rmtree(tmp)
# the file gave no layer height (read back as NaN); the layer set with the target, for the drawing
# below (the report's toolpath overlay takes its spacing from the slices' own layer height)
theirs_h = isl.Slices(theirs.layers, units=theirs.units, layer_height_mm=H_MM)

# %% [markdown]
# ## 4. Evaluate both
#
# Both layer sets are judged on the same mesh, with the same interface loops (the ones the
# slicer classified for our layers) and the same 15 mm target:
#
# * **conformance**: the share of closed curves in the full layers (eq. 47). A plane that crosses
#   a tilted cut leaves an open curve: the print would have to stop and restart there.
# * **h_eff band**: the share of layer points whose distance to the layer below lies in
#   [0.5, 1.5] h. Planar layers are 15 mm apart *vertically*; along a sloped surface (the
#   diagonals) the bead-to-bead distance grows to h / sin(slope).
# * **coverage**: the largest distance from a surface point to the nearest layer.
# * **adherence**: how far the first and last layers are from the lower and upper cuts. A planar
#   stack cannot follow a tilted cut, and its last layer (at the top of the left chord) is far
#   from the right chord's cut 60 mm lower: the staggered cuts are what non-planar layers are
#   for.

# %%
lower, upper = ours.boundaries.lower, ours.boundaries.upper
evaluations = {
    "ours (non-planar)": ours.evaluate(),
    "planar cuts (minimal file)": isl.evaluate(theirs, mesh, H_MM, lower=lower, upper=upper),
}
summaries = {name: e.summary() for name, e in evaluations.items()}
ROWS = [("layers", "full layers", "{:.0f}"), ("partial_layers", "partial layers", "{:.0f}"),
        ("curves", "curves", "{:.0f}"), ("open_curves", "open curves", "{:.0f}"),
        ("conformance", "conformance (closed share)", "{:.3f}"),
        ("h_eff_rel_median", "h_eff / h, median", "{:.2f}"),
        ("h_eff_rel_p5", "h_eff / h, 5th percentile", "{:.2f}"), ("h_eff_rel_p95", "h_eff / h, 95th percentile", "{:.2f}"),
        ("h_eff_rel_in_band", "h_eff / h in [0.5, 1.5]", "{:.1%}"),
        ("coverage_max_mm", "coverage, max (mm)", "{:.1f}"), ("coverage_within_h", "surface within h", "{:.1%}"),
        ("lower_adherence_max_mm", "lower adherence, max (mm)", "{:.2f}"),
        ("upper_adherence_max_mm", "upper adherence, max (mm)", "{:.2f}"),
        ("path_length_mm", "path length (m)", "{:.1f}")]
table = ["| | " + " | ".join(summaries) + " |", "|---|" + "---:|" * len(summaries)]
for key, label, fmt in ROWS:
    values = [fmt.format(s[key] / 1e3 if key == "path_length_mm" else s[key]) for s in summaries.values()]
    table.append(f"| {label} | " + " | ".join(values) + " |")
display(Markdown("\n".join(table)))

# %% [markdown]
# ## 5. The layers and their h_eff histograms
#
# The report's static picture (`igl_slicer.report.plot`, what `SliceResult.plot()` and
# `igl-slicer slice --plot` draw) for each layer set, coloured by h_eff / h: red where a layer
# sits too far above the one below it, blue where too close, green on target. The histogram beside each view is
# the report's h_eff / h histogram with the [0.5, 1.5] band. Planar layers spread out on the
# diagonals (a long tail to the right) and leave open curves at the tilted top cut of the right
# chord.

# %%
plot(ours.slices, mesh, boundaries=ours.boundaries, evaluation=evaluations["ours (non-planar)"],
     color_by="h")

# %%
plot(theirs_h, mesh, boundaries=ours.boundaries, evaluation=evaluations["planar cuts (minimal file)"],
     color_by="h")

# %% [markdown]
# With `INTERACTIVE = True` the report's interactive histograms (`igl_slicer.report.histogram_figure`,
# the ones in the HTML report) are shown as well; they are plotly figures, so they are not part
# of the committed outputs.

# %%
if INTERACTIVE:
    for name, evaluation in evaluations.items():
        layer_set = ours.slices if name.startswith("ours") else theirs_h
        fig = histogram_figure(layer_set, mesh, evaluation=evaluation, layer_height_mm=H_MM)
        fig.update_layout(title=name)
        fig.show()
else:
    print("INTERACTIVE is False: the plotly histograms are not shown")

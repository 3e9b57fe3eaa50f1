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
# # 06 · Print-ready layers and toolpaths
#
# Between "a set of layers" and "a file a printer runs" lie a few decisions this notebook
# makes visible, on a small test part that ships with the package (a tube with a flange whose
# free rim sits at mid-height):
#
# 1. **interfaces**: which boundary loop the print starts from (lower) and which it ends on
#    (upper), the *printable* rule that decides a loop in the middle of the height range, and how
#    to override a loop by its id;
# 2. **partial layers**: extra, shorter layers where the full layers open a gap wider than the
#    band allows, judged with coverage and the h_eff band from `.evaluate()`;
# 3. **the toolpath**: `igl_slicer.toolpath.organize` orders the curves, places the seams, adds
#    lifted travels and measures the layer height under every point;
# 4. **G-code** for a small part, read back and drawn: extrusion moves against travels.
#
# Set `INTERACTIVE = True` to also get the interactive plotly report (written to a temporary
# HTML file, its path printed); the committed outputs show the static PNG figures only.

# %%
# %matplotlib inline
import re
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display
from mpl_toolkits.mplot3d.art3d import Line3DCollection

import igl_slicer as isl
from igl_slicer.toolpath import gcode_text, load_printer, organize

INTERACTIVE = False  # True: also write the plotly HTML report of the default slicing to a temp file

# %% [markdown]
# ## 1. The part and its boundary loops
#
# `isl.examples.flanged_tube()` is a vertical tube (400 mm, radius 30 mm) with a horizontal
# bracket at mid-height whose arm is cut open by a vertical plane: genus 1, three boundary loops.
# The test shapes come as `V, F` arrays; `isl.Mesh` makes a mesh of them.
#
# `isl.describe_mesh` reports every loop with its **id** (what an override names), its **side**
# and the **rule** that decided it, with a **margin** (how clearly the rule applied, in the
# rule's unit). Loops near the bottom or top of the range of loop heights are decided by height
# (`bottom`/`top`, margin as a fraction of the height spread). The rim of the flange lies in the
# middle of the range; the default *printable* rule decides it from the direction in which the
# surface leaves it: a print can start on a loop only if the surface rises from it by less than
# `boundaries.max_rise_deg` (45°) from the vertical and hardly any of it lies below the loop.
# The flange leaves its rim horizontally (rise about 90°), so the rim is an **upper** interface:
# the print ends there.

# %%
shape = isl.examples.flanged_tube()
mesh = isl.Mesh(shape.V, shape.F, units="mm")
info = isl.describe_mesh(mesh)
print(f"{info['vertices']} vertices, genus {info['genus']}, {len(info['loops'])} loops, "
      f"{len(info['critical_points']['saddles'])} saddles")
rows = ["| id | side | rule | margin | rise from vertical | printable | mean height (mm) | vertices |",
        "|---:|---|---|---:|---:|:---:|---:|---:|"]
for loop in info["loops"]:
    rows.append(f"| {loop['id']} | **{loop['side']}** | {loop['rule']} | {loop['margin']:.3g} {loop['margin_unit']} "
                f"| {loop['rise_deg']:.0f}° | {'yes' if loop['printable'] else 'no'} | {loop['mean_height']:.0f} "
                f"| {loop['n_vertices']} |")
display(Markdown("\n".join(rows)))

# %% [markdown]
# Slice with the defaults (15 mm layers; fewer points per curve than the default to stay quick).
# `result.plot()` is the same static picture as `igl-slicer slice --plot`: the layers coloured by
# print order, the lower (blue) and upper (red) interface loops, the saddles, and the h_eff / h
# histogram with the [0.5, 1.5] band.

# %%
config = isl.SliceConfig().replace(**{"levels.layer_height_mm": 15.0, "curves.samples": 100})
result = isl.slice_mesh(mesh, config=config)
evaluation = result.evaluate()
result.plot(evaluation=evaluation)

# %% [markdown]
# ## 2. Overriding a loop
#
# Suppose the flange is printed on a support block, so the print should *start* on its rim as
# well as on the bottom cut. The override is one setting, `boundaries.lower_ids` (or
# `boundaries.upper_ids`), with the loop ids `describe_mesh` printed (on the command line:
# `--lower 1`). The field is then 0 on both the bottom cut and the rim, and the layers of the
# flange grow from its rim towards the tube.

# %%
RIM = next(loop["id"] for loop in info["loops"] if loop["rule"] == "printable")
overridden = isl.slice_mesh(mesh, config=config.replace(**{"boundaries.lower_ids": (RIM,)}))
loops_after = isl.describe_mesh(mesh, overridden.boundaries)["loops"]
print("sides after the override:", {loop["id"]: f"{loop['side']} ({loop['rule']})" for loop in loops_after})
overridden.plot()

# %% [markdown]
# ## 3. Partial layers: with and without
#
# Where the full layers fan out (here around the flange, whose layers are spaced by the long way
# round the bracket) the gap between two neighbouring full layers can exceed `partial.h_max`
# (1.5) times the layer height. The partial-layer stage fills such gaps with shorter layers
# clipped to the wide regions, printed in order between the full layers. Switching it off
# (`partial.enabled = False`, `--no-partial-layers`) leaves the gaps open. Two numbers from
# `.evaluate()` tell the difference:
#
# * **coverage**: the largest distance from a surface point to the nearest layer (the worst hole
#   between layers; `coverage_within_h` is the fraction of the surface within h of a layer);
# * **band fraction**: the fraction of layer points whose effective layer height h_eff (distance
#   to the layer printed below) lies within [0.5, 1.5] h.

# %%
without = isl.slice_mesh(mesh, config=config.replace(**{"partial.enabled": False}))
runs = {"with partial layers (default)": evaluation, "without": without.evaluate()}
keys = [("partial_layers", "partial layers", "{:.0f}"), ("layers", "layers in all", "{:.0f}"),
        ("coverage_max_mm", "coverage max (mm)", "{:.1f}"), ("coverage_p95_mm", "coverage p95 (mm)", "{:.1f}"),
        ("coverage_within_h", "surface within h", "{:.1%}"), ("h_eff_rel_p95", "h_eff / h, p95", "{:.2f}"),
        ("h_eff_rel_in_band", "h_eff in [0.5, 1.5] h", "{:.1%}")]
rows = ["| | " + " | ".join(runs) + " |", "|---|" + "---:|" * len(runs)]
summaries = {name: e.summary() for name, e in runs.items()}
for key, label, fmt in keys:
    rows.append(f"| {label} | " + " | ".join(fmt.format(s[key]) for s in summaries.values()) + " |")
display(Markdown("\n".join(rows)))

# %% [markdown]
# The same picture for both, now coloured by h_eff / h (`color_by="h"`): without partial layers
# the layers next to the flange sit too far above the ones below them (red, above 1.5).

# %%
without.plot(color_by="h")

# %%
result.plot(evaluation=evaluation, color_by="h")

# %% [markdown]
# ## 4. The toolpath
#
# `organize(slices, mesh)` turns the layers into one ordered toolpath (see
# docs/toolpath_formats.md): every closed curve runs in the same direction (counter-clockwise
# seen from above) and starts at a **seam** placed on the same side layer after layer, the curves
# are resampled at a spacing of h, ordered layer by layer (or branch by branch with
# `order="branches"`), and joined by **travels** lifted clear of the part. Every point carries the
# layer height under it: the distance to the supporting point on the layer below.
#
# The report's figures draw the seams and travels only in the interactive view, so this drawing
# of the toolpath is the notebook's own: the extruded paths coloured by the layer height under
# each point, the seams (black dots) and the travels (grey).

# %%
toolpath = organize(result.slices, result.mesh)
s = toolpath.summary()
print(f"{s['paths']} paths on {s['layers']} layers, {s['points']} points; printed {s['print_length_mm'] / 1e3:.2f} m, "
      f"travels {s['travel_lifted_total_mm'] / 1e3:.2f} m (lifted; {s['travel_total_mm'] / 1e3:.2f} m straight)")
print(f"layer height under the points: {s['layer_height_min_mm']:.1f} .. {s['layer_height_max_mm']:.1f} mm")

P, lh = toolpath.points, toolpath.layer_height
segments, heights = [], []
for sl in toolpath.paths():
    segments.append(np.stack([P[sl][:-1], P[sl][1:]], axis=1))
    heights.append(lh[sl][:-1])
segments, heights = np.concatenate(segments), np.concatenate(heights)

fig = plt.figure(figsize=(11, 6))
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.computed_zorder = False
lines = Line3DCollection(segments, cmap="viridis", linewidths=1.2)
lines.set_array(heights)
lines.set_clim(0.5 * 15.0, 1.5 * 15.0)
ax.add_collection3d(lines)
for waypoints in toolpath.travels[1:]:
    ax.plot(*waypoints.T, color="0.6", linewidth=0.5)
ax.scatter(*P[toolpath.seams].T, color="k", s=8, depthshade=False)
ax.set_box_aspect(np.ptp(np.vstack([P, *toolpath.travels]), axis=0))
ax.auto_scale_xyz(*np.vstack([P, *toolpath.travels]).T)
ax.view_init(elev=15, azim=-60)
ax.set_title("toolpath: layer height under each point, seams, travels")
ax.set_axis_off()
fig.colorbar(lines, ax=ax, shrink=0.6, label="layer height (mm)")
# the print order: which layer each path belongs to (partial layers are printed between full ones)
ax = fig.add_subplot(1, 2, 2)
order = np.arange(toolpath.n_paths)
ax.scatter(order[~toolpath.path_partial], toolpath.path_layer[~toolpath.path_partial], s=10, label="full layer")
ax.scatter(order[toolpath.path_partial], toolpath.path_layer[toolpath.path_partial], s=14, marker="s",
           color="tab:orange", label="partial layer")
ax.set_xlabel("path, in print order")
ax.set_ylabel("layer (index in the slices)")
ax.legend()
fig.tight_layout()

# %% [markdown]
# ## 5. G-code for a small part, read back
#
# The G-code writer (`gcode_text`, Marlin flavour, printer profile from `load_printer()`) moves
# the toolpath onto the printer's bed and writes absolute XYZ with relative extrusion. Non-planar
# layers mean Z changes *within* a layer. To keep the file short we slice a small tube whose top
# cut is tilted by 20°, with 2 mm layers, and then parse the file back: every `G1` with an `E`
# word extrudes; the others travel.

# %%
small = isl.examples.tube(radius=15.0, height=30.0, n_around=32, tilt_upper_deg=20.0)
small_result = isl.slice_mesh((small.V, small.F), config=isl.SliceConfig().replace(
    **{"levels.layer_height_mm": 2.0, "curves.samples": 60}))
printer = load_printer()
gcode = gcode_text(organize(small_result.slices, small_result.mesh), printer)
lines_g = gcode.splitlines()
print(f"{len(small_result.layers)} layers -> {len(lines_g)} lines of G-code for '{printer.name}'")
print("\n".join(lines_g[:24]))

# %%
WORD = re.compile(r"([XYZEF])(-?\d+(?:\.\d*)?)")
position = np.zeros(3)
moves = []  # (start, end, extruding)
for line in lines_g:
    if not line.startswith("G1 "):
        continue
    words = dict(WORD.findall(line.split(";")[0]))
    end = position.copy()
    for i, axis_name in enumerate("XYZ"):
        if axis_name in words:
            end[i] = float(words[axis_name])
    moves.append((position, end, "E" in words and float(words["E"]) > 0))
    position = end
moves = moves[1:]  # the first move comes from the unknown position after homing
start = np.array([m[0] for m in moves])
end = np.array([m[1] for m in moves])
extruding = np.array([m[2] for m in moves])
z_in_layer = np.array([np.ptp(np.r_[a[2], b[2]]) for a, b, e in moves if e])
print(f"{extruding.sum()} extrusion moves, {(~extruding).sum()} travel moves; "
      f"Z changes along {np.count_nonzero(z_in_layer > 1e-3)} extrusion moves (non-planar layers)")

fig = plt.figure(figsize=(7, 6))
ax = fig.add_subplot(projection="3d")
ax.add_collection3d(Line3DCollection(np.stack([start[extruding], end[extruding]], axis=1), colors="tab:blue",
                                     linewidths=0.8, label="extrusion"))
ax.add_collection3d(Line3DCollection(np.stack([start[~extruding], end[~extruding]], axis=1), colors="tab:red",
                                     linewidths=0.6, linestyles="dotted", label="travel"))
ax.auto_scale_xyz(*np.vstack([start, end]).T)
ax.set_box_aspect(np.ptp(np.vstack([start, end]), axis=0))
ax.set_xlabel("X (mm)")
ax.set_ylabel("Y (mm)")
ax.set_zlabel("Z (mm)")
ax.legend(loc="upper left")
ax.set_title("the G-code read back: extrusion and travel moves")
ax.view_init(elev=20, azim=-60)

# %% [markdown]
# ## The interactive report (optional)
#
# `result.report(path)` writes the self-contained HTML report (plotly: rotate, zoom, toggle the
# seams and travels, recolour by h_eff). It is a few MB, so the notebook writes it only when
# `INTERACTIVE` is set, into a temporary folder, and prints where.

# %%
if INTERACTIVE:
    report_dir = Path(tempfile.mkdtemp(prefix="igl_slicer_report_"))
    print("open", result.report(report_dir / "flanged_tube.html", evaluation=evaluation))
    print("(delete the folder when done: shutil.rmtree(report_dir))")
else:
    print("INTERACTIVE is False: no HTML report written")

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
# # 04 · A small comparative study
#
# The paper compares its slicer with simpler fields on segments of topology-optimised beams
# (sec. 3), by two measures:
#
# * **interface boundary conformance** (eq. 47): the share of curves that are closed. An open
#   curve is a layer that runs into a cut instead of following it: a gap at the interface;
# * the **normalised effective layer-height gradient** (eq. 45): how abruptly the distance
#   between a layer and the one below it changes along the layer, divided by the layer's mean
#   spacing (1/mm). Low is smooth.
#
# Here is a small version of that study: two generated truss segments with tilted,
# non-coplanar cuts (a few thousand vertices each, so the notebook runs in seconds), the six
# field variants, the conformance table, the box plot and density plot of the gradient (the
# paper's Fig. 18), and the open curves drawn in red (Fig. 19). The numbers are for these
# small meshes only; they say nothing about the paper's beams.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display
from scipy.stats import gaussian_kde

import igl_slicer as isl

METHODS = ["conformal", "paper", "both", "upper", "lower", "planar"]
COLOURS = dict(zip(METHODS, plt.cm.tab10.colors))

# %% [markdown]
# ## The two segments
#
# Both are planar trusses of tubes, 1 m tall, with two chords. Segment **A** has 3 cells, cuts
# tilted by ±10° and its right chord's upper cut 50 mm below the left one's. Segment **B** has
# 5 cells, cuts tilted by 20° and a stagger of 80 mm the other way.

# %%
SEGMENTS = {
    "A": dict(genus=3, target_vertices=3000, tilt_lower_deg=10.0, tilt_upper_deg=-10.0, stagger=50.0, seed=0),
    "B": dict(genus=5, target_vertices=4000, tilt_lower_deg=20.0, tilt_upper_deg=20.0, stagger=-80.0, seed=2),
}
meshes = {}
for name, params in SEGMENTS.items():
    shape = isl.examples.truss_segment(**params)
    meshes[name] = isl.load_mesh((shape.V, shape.F), units="mm", name=f"segment {name}")
    print(meshes[name])

# the notebook's own drawing of the bare meshes and their cuts (the report draws layers, not a mesh preview)
fig = plt.figure(figsize=(8, 6))
for i, (name, mesh) in enumerate(meshes.items()):
    ax = fig.add_subplot(1, 2, i + 1, projection="3d")
    V = mesh.V
    ax.plot_trisurf(V[:, 0], V[:, 1], V[:, 2], triangles=mesh.F, color="0.8", linewidth=0)
    for loop in mesh.boundary_loops:
        ax.plot(*V[np.append(loop, loop[0])].T, color="k", linewidth=1.5)
    ax.set_box_aspect(np.ptp(V, axis=0))
    ax.view_init(elev=15, azim=-60)
    ax.set_axis_off()
    ax.set_title(f"segment {name}: genus {mesh.genus}")

# %% [markdown]
# ## Slice and evaluate: 2 segments × 6 methods
#
# Every run uses the paper's settings (15 mm layers, α = 0.5) and heat geodesics; one solver
# per mesh serves all six methods. `evaluate` computes every metric from the layers and the
# mesh.

# %%
config = isl.SliceConfig().replace(**{"levels.layer_height_mm": 15.0, "levels.alpha": 0.5})
results, evaluations = {}, {}
t0 = time.perf_counter()
for name, mesh in meshes.items():
    solver = isl.make_solver(mesh, "heat")
    for method in METHODS:
        result = isl.Slicer(mesh, config.replace(**{"field.method": method}), solver=solver).slice()
        results[name, method] = result
        evaluations[name, method] = result.evaluate()
print(f"{len(results)} runs in {time.perf_counter() - t0:.1f} s")

# %% [markdown]
# ## Interface boundary conformance (the paper's Table 2)
#
# `both` and `conformal` keep every curve closed: both fields are exactly 0 on the lower cuts
# and 1 on the upper ones, so no level set can run into a cut. `upper` and `lower` know only one
# side, `planar` neither, so some of their layers cross a tilted cut. The literal `paper` field
# moves the cuts off their levels (notebook 02), and layers next to the interfaces open.

# %%
rows = ["| method | " + " | ".join(f"segment {n}: conformance (open / curves)" for n in meshes) + " |",
        "|---|" + "---:|" * len(meshes)]
for method in METHODS:
    cells = []
    for name in meshes:
        s = evaluations[name, method].summary()
        cells.append(f"{s['conformance']:.3f} ({s['open_curves']} / {s['curves']})")
    rows.append(f"| {method} | " + " | ".join(cells) + " |")
display(Markdown("\n".join(rows)))

# %% [markdown]
# ## The normalised gradient (the paper's Fig. 18)
#
# Every segment of every curve gives one value of eq. 45; the plots pool both segments. The box
# plot shows median and quartiles (whiskers at 1.5 IQR, outliers left out), the density plot the
# shape of each distribution: a Gaussian kernel density estimate of log10 of the values (the
# values span four orders of magnitude; zeros are left out), drawn on a logarithmic axis.

# %%
# gradient box and density plots are the notebook's own (the report draws the h_eff histogram only)
values = {}
for method in METHODS:
    g = np.concatenate([np.concatenate([a for layer in evaluations[name, method].normalised_gradient for a in layer])
                        for name in meshes])
    values[method] = g[np.isfinite(g)]

rows = ["| method | median (1/mm) | IQR (1/mm) | p95 (1/mm) | layers (A / B) |", "|---|---:|---:|---:|---:|"]
for method in METHODS:
    g = values[method]
    q25, q50, q75, q95 = np.percentile(g, [25, 50, 75, 95])
    layers = " / ".join(str(len(results[name, method].layers)) for name in meshes)
    rows.append(f"| {method} | {q50:.2e} | {q75 - q25:.2e} | {q95:.2e} | {layers} |")
display(Markdown("\n".join(rows)))

fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4.5))
box = ax0.boxplot([values[m] for m in METHODS], showfliers=False, patch_artist=True)
ax0.set_xticks(range(1, len(METHODS) + 1), METHODS)
for patch, method in zip(box["boxes"], METHODS):
    patch.set_facecolor(COLOURS[method])
    patch.set_alpha(0.6)
ax0.set_ylabel("normalised gradient, eq. 45 (1/mm)")
ax0.set_title("box plot")
positive = np.concatenate([g[g > 0] for g in values.values()])
grid = np.linspace(*np.log10(np.percentile(positive, [0.5, 99.5])), 300)
rng = np.random.default_rng(0)
for method in METHODS:
    g = np.log10(values[method][values[method] > 0])
    g = rng.choice(g, size=min(g.size, 20_000), replace=False)  # a subsample keeps the KDE quick
    ax1.plot(10.0**grid, gaussian_kde(g)(grid), color=COLOURS[method], label=method)
ax1.set_xscale("log")
ax1.set_xlabel("normalised gradient, eq. 45 (1/mm)")
ax1.set_ylabel("density of log10 values")
ax1.set_title("kernel density estimate")
ax1.legend()
fig.tight_layout()

# %% [markdown]
# What to read from it, for these two small segments: `planar` has the smallest gradients
# (flat layers have nearly constant spacing along each layer, except where they meet a tilted
# cut, which is what conformance measures). The interesting comparison is among the fields
# that keep every curve closed, `both` and `conformal` (the saddle bias is the only difference
# between them), against the one-sided fields and the literal `paper` field. The paper reports a
# clear advantage for its method on its larger, saddle-rich beams; whether two small segments
# show one is printed below. The full study, with more and larger segments, is
# `benchmarks/comparative_study.py`.

# %%
median = {m: float(np.median(values[m])) for m in METHODS}
closed_fields = [m for m in METHODS if all(evaluations[n, m].conformance == 1.0 for n in meshes)]
order = sorted(METHODS, key=median.get)
print("methods by median normalised gradient, lowest first:", ", ".join(order))
print("methods with every curve closed on both segments:", ", ".join(closed_fields))
print(f"conformal vs both: median {median['conformal']:.3g} vs {median['both']:.3g} 1/mm "
      f"({(median['conformal'] / median['both'] - 1):+.0%})")

# %% [markdown]
# ## Open curves in red (the paper's Fig. 19)
#
# Segment B sliced with `planar` and with `conformal`, closed curves in green and open curves
# in red. The horizontal planes cross the tilted cuts: the layers there end on the cut instead
# of running along it.

# %%
# the notebook's own drawing: the report colours layers by print order or h_eff, not by open/closed
fig = plt.figure(figsize=(12, 8))
for i, method in enumerate(["planar", "conformal"]):
    ax = fig.add_subplot(1, 2, i + 1, projection="3d")
    result = results["B", method]
    for curve in result.curves:
        ax.plot(*curve.points.T, color="tab:red" if not curve.closed else "tab:green",
                linewidth=2.0 if not curve.closed else 0.6)
    V = meshes["B"].V
    ax.set_box_aspect(np.ptp(V, axis=0))
    ax.set_xlim(V[:, 0].min(), V[:, 0].max())
    ax.set_ylim(V[:, 1].min(), V[:, 1].max())
    ax.set_zlim(V[:, 2].min(), V[:, 2].max())
    ax.view_init(elev=15, azim=-60)
    ax.set_axis_off()
    s = evaluations["B", method].summary()
    ax.set_title(f"{method}: {s['open_curves']} open of {s['curves']} curves")
fig.tight_layout()

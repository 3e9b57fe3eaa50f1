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
# # 01 · Quick start: slice the shipped example
#
# `igl_slicer` turns an open surface mesh (a hollow rib, a truss segment, a vase) into
# **non-planar layers**: closed curves that lie on the surface, hug its top and bottom cuts and
# bend around its holes. This notebook goes once through the whole pipeline on the example mesh
# that ships with the package:
#
# 1. load the mesh and look at what `igl-slicer info` reports about it,
# 2. slice it with the default settings (15 mm layers, the `both` field, heat geodesics),
# 3. draw the layers in 3D,
# 4. save them as a slices JSON file (into a temporary folder, so running this notebook leaves
#    nothing behind).

# %%
# %matplotlib inline
import json
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import igl_slicer as isl

# %% [markdown]
# ## 1. The mesh
#
# The example is a segment of a planar truss made of tubes, about 1 m tall, in millimetres. Its
# cuts at the bottom and the top are tilted, and the two upper cuts sit at different heights:
# the interfaces are *non-coplanar*, the case the method is made for.
#
# `load_mesh` reads the file, repairs what it safely can (duplicate vertices, degenerate faces,
# inconsistent orientation) and refuses meshes that break the method's assumptions, with an error
# that says what is wrong and where. The units are declared by the caller; layer heights are
# always given in mm.

# %%
mesh = isl.load_mesh(isl.examples.example_path(), units="mm")
mesh

# %% [markdown]
# `describe_mesh` collects the facts that `igl-slicer info` prints: size, topology (genus, Euler
# characteristic), the boundary loops and which side of the part each belongs to, and the saddle
# points found on the height function. The right chord's upper cut (at about 940 mm) lies
# neither near the top nor near the bottom of the range of loop heights; its side comes from
# the direction in which the surface leaves it (downwards: it is an upper loop).

# %%
info = isl.describe_mesh(mesh)
print(f"{info['vertices']} vertices, {info['faces']} faces, genus {info['genus']}, "
      f"Euler characteristic {info['euler_characteristic']}")
print(f"bounding box {np.round(info['bbox']['min'], 1)} .. {np.round(info['bbox']['max'], 1)} {info['units']}")
print(f"mean edge length {info['mean_edge_length']:.2f} mm")
print("boundary loops:")
for loop in info["loops"]:
    print(f"  {loop['side']:5s}  mean height {loop['mean_height']:7.1f} mm, {loop['n_vertices']} vertices"
          + ("  (middle range: side taken from where the surface goes)" if loop["middle_range"] else ""))
cp = info["critical_points"]
print(f"{len(cp['saddles'])} saddles, Euler balance {cp['euler_balance']} "
      f"(equals the Euler characteristic: {cp['euler_balance'] == info['euler_characteristic']})")
repairs = {key: count for key, count in info["repairs"].items() if count}
print("repairs:", repairs or "none (the file was clean)")

# %% [markdown]
# The whole dict is JSON-ready (this is what `igl-slicer info --json` prints). Here is its first
# saddle:

# %%
print(json.dumps(cp["saddles"][0], indent=1))

# %% [markdown]
# ## 2. Slice
#
# `slice_mesh` runs every stage in the paper's order: boundary classification, saddle
# detection, the geodesic scalar field (0 on the lower cuts, 1 on the upper ones), and the
# adaptive choice of levels with their iso-curves. The configuration is one typed object;
# `replace` changes single fields by dotted name. Here we keep the defaults, but ask for fewer
# points per curve than the default 200 to keep the notebook quick.

# %%
config = isl.SliceConfig().replace(**{"levels.layer_height_mm": 15.0, "curves.samples": 150})
result = isl.slice_mesh(mesh, config=config)
summary = result.summary()
for key, value in summary.items():
    print(f"{key:16s} {value}")

# %% [markdown]
# Every layer has an index (the print order), its field level `tau` and one curve per
# connected piece. Where the truss splits into several members a layer has several curves.
# The adaptive controller does not space the levels evenly: where the field changes quickly
# along the surface it takes smaller steps, so that the physical spacing stays close to 15 mm.

# %%
# the notebook's own small chart (the report has no per-layer bar chart)
curves_per_layer = np.array([len(layer.curves) for layer in result.layers])
levels = np.array([layer.level for layer in result.layers])

fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.2))
ax0.bar(np.arange(len(curves_per_layer)), curves_per_layer, color="tab:blue")
ax0.set_xlabel("layer index")
ax0.set_ylabel("curves in the layer")
ax1.plot(np.diff(levels), ".-")
ax1.set_xlabel("layer index")
ax1.set_ylabel("step in the field, Δτ")
fig.tight_layout()

# %% [markdown]
# ## 3. The layers in 3D
#
# `result.plot()` draws the picture `igl-slicer slice --plot` writes: each curve in the colour of
# its layer (dark: printed first, bright: printed last; partial layers dashed), the lower and
# upper interface loops and the saddles, and beside it the histogram of the effective layer
# height h_eff / h (the distance from each layer point to the layer printed below it, relative
# to the 15 mm target) with the band [0.5, 1.5]. Near the bottom and the top the layers follow
# the tilted cuts; in between they bend smoothly from one tilt to the other, and the layers of
# the two chords meet the diagonals without gaps. (`result.plot(path)` also writes the PNG;
# `result.report(path)` writes the interactive HTML report.)

# %%
result.plot()

# %% [markdown]
# ## 4. Save the layers
#
# `result.save` writes the slices file (format `igl_slicer.slices/1`, with a JSON schema in
# the package), atomically. We write it into a temporary folder and read it back;
# `isl.read_slices` checks the file and returns the same layer and curve types.

# %%
out_dir = Path(tempfile.mkdtemp(prefix="igl_slicer_quickstart_"))
path = result.save(out_dir / "example_slices.json")
back = isl.read_slices(path)
print(f"{path.name}: {path.stat().st_size / 1e6:.2f} MB, units {back.units}, "
      f"method {back.method}, {len(back.layers)} layers")
first = back.layers[0].curves[0]
print("first curve of layer 0:", first.points.shape, "points, closed =", first.closed)

# %% [markdown]
# The same file can be evaluated from the command line with
# `igl-slicer evaluate example_slices.json <mesh>`; notebook 05 does it from Python. We remove the
# temporary folder again.

# %%
shutil.rmtree(out_dir)
print("temporary folder removed:", not out_dir.exists())

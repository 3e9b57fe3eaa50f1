"""Metamorphic tests: transformations of the input that must not change the layers (issue 15).

On three shapes (a tube, a branch, a small genus-2 truss; 0.6k-2.5k vertices):

* **units**: the part in metres (coordinates / 1000, ``units="m"``) gives the same layers, scaled,
  to 1e-9 of the part's size; composed with a vertex and face **renumbering** (the helper of
  ``tests/test_determinism.py``), the faces map onto each other too.
* **rigid motion about the build axis** (a rotation about z and a translation): the same field and
  levels (to 1e-9), the same number of layers and curves and, per layer, the same curves *as
  curves*. Stated reason for the weaker comparison: a closed curve is resampled from its start
  point, and the start rule ("lexicographically smallest point") is not rotation invariant, so the
  samples sit at other places along the same curve. We compare the curves by the symmetric
  point-to-polyline distance (every sample of one within ``CHORD_TOL`` of the other polyline:
  the chord error of resampling) and their lengths (to 1e-2 relative, the smoothing). The raw
  iso-curves (edge crossings, before resampling) *are* compared as point sets to 1e-9 of the size.
* **build axis x on the part turned on its side** (rotated so its build direction is +x, sliced
  with ``axis="x"``): as for the rigid motion.
* **reruns**: byte-identical slices JSON and toolpath CSV.
"""

from __future__ import annotations

import numpy as np
import pytest

from scipy.spatial import cKDTree

from igl_slicer.config import SliceConfig
from igl_slicer.curves import level_polylines
from igl_slicer.toolpath import gcode_text, organize, robot_csv
from igl_slicer.mesh import Mesh
from igl_slicer.metrics import polyline_distance
from igl_slicer.slicer import slice_mesh
from igl_slicer.slices import slices_json

from igl_slicer.examples import branch, truss_segment, tube
from test_determinism import assert_same_layers, renumber

REL_TOL = 1e-9
#: fewer samples per curve than the default keeps the suite fast; the properties do not depend on it
CONFIG = SliceConfig().replace(**{"curves.samples": 60})


@pytest.fixture(scope="module")
def parts():
    shapes = {
        "tube": tube(n_around=24, irregular=True, seed=3),
        "branch": branch(target_vertices=2000),
        "truss": truss_segment(genus=2, target_vertices=2000),
    }
    out = {}
    for name, s in shapes.items():
        V, F = np.asarray(s.V, np.float64), np.asarray(s.F, np.int64)
        out[name] = (V, F, slice_mesh(Mesh(V, F), config=CONFIG))
    return out


NAMES = ["tube", "branch", "truss"]


def rot_z(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])


#: +z -> +x (a quarter turn about y): the part lies on its side, its build direction along x
Z_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def assert_same_level_sets(a, b, R: np.ndarray, t: np.ndarray, size: float) -> float:
    """The raw iso-curves (edge crossings, before resampling) of ``b`` are ``a``'s moved by
    ``x -> R x + t``, as point sets, at every level; returns the worst distance / size."""
    assert len(a.slices.full_layers) == len(b.slices.full_layers)
    # partial layers: a gap is measured on the resampled curves, whose start point is not rotation
    # invariant, so a gap within the chord error of partial.h_max can flip one partial level (the
    # lifted-minima truss: a gap at 1.5 h; h_max 1.48 or 1.52 gives equal counts)
    assert abs(len(a.slices.partial_layers) - len(b.slices.partial_layers)) <= 1
    np.testing.assert_allclose(a.plan.tau, b.plan.tau, rtol=0, atol=1e-9)
    worst = 0.0
    for ta, tb in zip(a.plan.tau, b.plan.tau):
        _, pa = level_polylines(a.mesh, a.field.values, float(ta), a.config.curves)
        _, pb = level_polylines(b.mesh, b.field.values, float(tb), b.config.curves)
        assert len(pa) == len(pb)
        if not pa:
            continue
        A = np.concatenate([p.points for p in pa]) @ R.T + t
        B = np.concatenate([p.points for p in pb])
        d = max(cKDTree(B).query(A)[0].max(), cKDTree(A).query(B)[0].max())
        worst = max(worst, d / size)
    assert worst <= LEVEL_TOL, worst
    return worst


def assert_same_curves(a, b, R: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """``b``'s finished curves are ``a``'s moved by ``x -> R x + t``, compared as curves (module
    docstring): every sample within ``SPACING_TOL`` sample spacings of the other polyline, lengths
    within ``LENGTH_TOL``. Returns the worst (distance / spacing, relative length difference)."""
    # full layers only: a partial layer's pieces are clipped where the gap falls below a threshold
    # on its resampled curve, whose start point is not rotation invariant, so piece ends (and at a
    # threshold, a piece) move with the samples
    full_a, full_b = a.slices.full_layers, b.slices.full_layers
    assert len(full_a) == len(full_b)
    worst_d = worst_len = 0.0
    for la, lb in zip(full_a, full_b):
        assert len(la.curves) == len(lb.curves), f"layer {la.index}"
        if not la.curves:
            continue
        moved = [c.replace(points=c.points @ R.T + t, normals=c.normals @ R.T) for c in la.curves]
        # pair the curves by centroid (the loop order rule is not rotation invariant either)
        ca = np.array([c.unique_points.mean(axis=0) for c in moved])
        cb = np.array([c.unique_points.mean(axis=0) for c in lb.curves])
        order = np.argmin(np.linalg.norm(ca[:, None] - cb[None], axis=2), axis=1)
        assert sorted(order.tolist()) == list(range(len(lb.curves))), f"layer {la.index}: curves do not pair up"
        for cm, j in zip(moved, order):
            other = lb.curves[j]
            assert cm.closed == other.closed and cm.points.shape == other.points.shape
            spacing = other.length / (len(other.points) - 1)
            d = max(polyline_distance(cm.points, [other]).max(), polyline_distance(other.points, [cm]).max())
            worst_d = max(worst_d, d / spacing)
            worst_len = max(worst_len, abs(cm.length - other.length) / other.length)
    assert worst_d <= SPACING_TOL and worst_len <= LENGTH_TOL, (worst_d, worst_len)
    return worst_d, worst_len


#: raw iso-curves: edge crossings of the same field values (measured: below 1e-13)
LEVEL_TOL = REL_TOL
#: finished curves, resampled from another start point: the chord error of the resampling and of
#: the smoothing window that rides on the samples (60 samples; 0.38 spacings and 0.55 % with conformal)
SPACING_TOL = 0.75  # measured with the default field (both): 0.54 spacings
LENGTH_TOL = 1.5e-2  # measured with the default field (both) and 60 samples: 1.1 %


@pytest.mark.parametrize("name", NAMES)
def test_units_and_renumbering(parts, name):
    V, F, a = parts[name]
    V2, F2, _, pf = renumber(V, F, seed=7)
    b = slice_mesh(Mesh(V2 / 1000.0, F2, units="m"), config=CONFIG)
    assert b.slices.units == "m" and b.slices.layer_height_mm == a.slices.layer_height_mm
    scaled = [
        type(layer)(layer.index, layer.level, tuple(c.replace(points=c.points * 1000.0) for c in layer.curves),
                    layer.partial)
        for layer in b.layers
    ]
    assert_same_layers(a, _with_layers(b, scaled), REL_TOL * Mesh(V, F).bbox_diagonal, face_map=pf)
    # the evaluation reads in mm and dimensionless numbers: the same in either unit (eq. 44-45 too)
    ea, eb = a.evaluate().summary(), b.evaluate().summary()
    for key in ("gradient_median", "gradient_p95", "normalised_gradient_median_per_mm", "h_eff_median_mm",
                "coverage_max_mm", "path_length_mm"):
        assert eb[key] == pytest.approx(ea[key], rel=1e-6), key


def _with_layers(result, layers):
    class View:  # what assert_same_layers reads: .layers and .plan
        pass

    v = View()
    v.layers, v.plan = layers, result.plan
    return v


@pytest.mark.parametrize("name", NAMES)
def test_rigid_motion_about_the_build_axis(parts, name):
    V, F, a = parts[name]
    R, t = rot_z(37.0), np.array([120.0, -45.0, 250.0])
    b = slice_mesh(Mesh(V @ R.T + t, F), config=CONFIG)
    np.testing.assert_allclose(a.field.values, b.field.values, rtol=0, atol=1e-9)
    assert_same_level_sets(a, b, R, t, Mesh(V, F).bbox_diagonal)
    assert_same_curves(a, b, R, t)


@pytest.mark.parametrize("name", NAMES)
def test_build_axis_x_on_the_part_on_its_side(parts, name):
    V, F, a = parts[name]
    b = slice_mesh(Mesh(V @ Z_TO_X.T, F), config=CONFIG.replace(axis="x"))
    np.testing.assert_allclose(a.field.values, b.field.values, rtol=0, atol=1e-9)
    assert_same_level_sets(a, b, Z_TO_X, np.zeros(3), Mesh(V, F).bbox_diagonal)
    assert_same_curves(a, b, Z_TO_X, np.zeros(3))


@pytest.mark.parametrize("name", NAMES)
def test_rerun_gives_byte_identical_files(parts, name):
    V, F, a = parts[name]
    b = slice_mesh(Mesh(V.copy(), F.copy()), config=CONFIG)
    assert slices_json(a.slices) == slices_json(b.slices)
    ta, tb = organize(a.slices, a.mesh), organize(b.slices, b.mesh)
    assert robot_csv(ta) == robot_csv(tb) and gcode_text(ta) == gcode_text(tb)


def test_cli_rerun_writes_byte_identical_files(parts, tmp_path):
    from igl_slicer.cli import main

    V, F, _ = parts["tube"]
    mesh = tmp_path / "tube.npz"
    np.savez(mesh, V=V, F=F)
    runs = []
    for k in range(2):
        d = tmp_path / f"run{k}"
        argv = ["slice", str(mesh), "-q", "--samples", "60", "--out", str(d / "s.json"), "--printpoints", str(d / "p.json"),
                "--gcode", str(d / "p.gcode"), "--robot-csv", str(d / "r.csv")]
        assert main(argv) == 0
        runs.append(tuple((d / f).read_bytes() for f in ("s.json", "p.json", "p.gcode", "r.csv")))
    assert runs[0] == runs[1]

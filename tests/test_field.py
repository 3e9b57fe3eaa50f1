"""Scalar fields (paper 2.2, 3.2): analytic tube, interface exactness, invariance, saddle influence."""

import numpy as np
import pytest

from igl_slicer.boundaries import classify_boundaries
from igl_slicer.config import FieldConfig
from igl_slicer.critical import find_critical_points
from igl_slicer.examples import branch, truss_segment, tube
from igl_slicer.field import build_field, log_csch, paper_weights, softmax_rows
from igl_slicer.geodesics import make_solver
from igl_slicer.mesh import Mesh

METHODS = ["conformal", "paper", "both", "upper", "lower", "planar"]


def field_of(mesh, method, backend="heat", axis="z", **kw):
    solver = make_solver(mesh, backend)
    b = classify_boundaries(mesh, axis)
    saddles = find_critical_points(mesh, axis=axis).saddles
    return build_field(mesh, b, saddles, solver, FieldConfig(method=method, **kw)), b, saddles


@pytest.fixture(scope="module")
def staggered():
    s = truss_segment(genus=4, target_vertices=7000, tilt_lower_deg=12.0, tilt_upper_deg=-6.0, stagger=90.0, seed=2)
    return Mesh(s.V, s.F)


def test_log_csch_is_stable():
    y = np.array([0.0, 1e-8, 1.0, 50.0, 800.0])
    out = log_csch(y)
    assert out[0] == np.inf
    np.testing.assert_allclose(out[1:4], np.log(1.0 / np.sinh(y[1:4])), rtol=1e-12)
    assert out[4] == pytest.approx(np.log(2.0) - 800.0)  # csch(800) underflows; its log does not


def test_paper_weights_never_vanish_at_mm_scale():
    # the authors' code: weights ~1e-23..1e-56 divided by (sum + 1e-12) -> numerically zero
    D = np.array([[10.0, 300.0], [900.0, 5.0], [400.0, 400.0]])
    W = paper_weights(D, np.array([60.0, 60.0]), 2.0)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, rtol=1e-14)
    assert W[0, 0] > 0.5 and W[1, 1] > 0.5 and W[2, 0] == pytest.approx(0.5)
    # with unequal radii R^n dominates: the saddle nearest a boundary wins everywhere (a trait of eq. 20)
    W = paper_weights(D, np.array([60.0, 130.0]), 2.0)
    assert np.all(W[:, 0] > 0.99)
    assert softmax_rows(np.array([[np.inf, 0.0, np.inf]])).tolist() == [[0.5, 0.0, 0.5]]


@pytest.mark.parametrize("method", METHODS)
def test_tube_reduces_to_height_fraction(method):
    m = Mesh(*tube(radius=40.0, height=240.0, n_around=40, n_along=30)[:2])
    f, _, saddles = field_of(m, method, backend="exact")
    assert saddles.size == 0
    np.testing.assert_allclose(f.values, m.V[:, 2] / 240.0, atol=1e-3)


@pytest.mark.parametrize("backend", ["heat", "dijkstra"])
def test_conformal_is_exact_on_staggered_tilted_interfaces(staggered, backend):
    f, b, saddles = field_of(staggered, "conformal", backend)
    assert saddles.size >= 4  # genus 4, four loops: chi = -10 -> at least ten saddle multiplicities
    assert np.max(np.abs(f.values[b.lower])) < 1e-12
    assert np.max(np.abs(1.0 - f.values[b.upper])) < 1e-12
    interior = ~staggered.boundary_vertices
    assert np.all((f.values[interior] > 0) & (f.values[interior] < 1))
    fb, *_ = field_of(staggered, "both", backend)
    assert np.max(np.abs(fb.values[b.lower])) < 1e-12 and np.max(np.abs(1 - fb.values[b.upper])) < 1e-12


def test_paper_variant_moves_the_loops(staggered):
    f, b, _ = field_of(staggered, "paper", "dijkstra")
    spread_lower = np.ptp(f.values[b.lower])
    assert np.max(f.values[b.lower]) > 1e-3 and np.max(1.0 - f.values[b.upper]) > 1e-3
    assert spread_lower > 1e-3  # a loop no longer lies on one level: its layer opens


@pytest.mark.parametrize("method", ["conformal", "paper", "both", "planar"])
def test_units_rigid_motion_and_permutation(staggered, method):
    base, _, _ = field_of(staggered, method, "heat")
    # metres instead of millimetres
    metres = Mesh(staggered.V * 1e-3, staggered.F, units="m")
    f_m, _, _ = field_of(metres, method, "heat")
    np.testing.assert_allclose(f_m.values, base.values, atol=1e-9)
    # a rigid motion, the build axis moved along
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    moved = Mesh(staggered.V @ Q.T + [250.0, -40.0, 1e3], staggered.F)
    f_r, _, _ = field_of(moved, method, "heat", axis=tuple(Q @ [0.0, 0.0, 1.0]))
    np.testing.assert_allclose(f_r.values, base.values, atol=1e-9)
    # a random vertex and face permutation
    pv, pf = rng.permutation(staggered.n_vertices), rng.permutation(staggered.n_faces)
    inv = np.argsort(pv)
    permuted = Mesh(staggered.V[pv], inv[staggered.F[pf]])
    f_p, _, _ = field_of(permuted, method, "heat")
    np.testing.assert_allclose(f_p.values[inv], base.values, atol=1e-9)


def test_saddle_flattens_the_field_around_it():
    m = Mesh(*branch(target_vertices=4000, spread_deg=35.0)[:2])
    fc, b, saddles = field_of(m, "conformal", "dijkstra")
    fb, _, _ = field_of(m, "both", "dijkstra")
    assert saddles.size == 1
    s = saddles[0]
    # documented: the saddle keeps its `both` value ...
    assert fc.values[s] == pytest.approx(fb.values[s], abs=1e-12)
    # ... and the field around it is drawn towards it: smaller gradient, wider level spacing
    from igl_slicer.levels import face_gradient_norm

    d = make_solver(m, "dijkstra").distance([s])
    gc = face_gradient_norm(m.V, m.F, fc.values)
    gb = face_gradient_norm(m.V, m.F, fb.values)
    ratios = []
    for frac in (0.1, 0.25, 0.5):
        faces = (d < frac * fc.radii[0])[m.F].all(axis=1)
        ratios.append(gc[faces].mean() / gb[faces].mean())
    # the flattening is strongest at the saddle and fades with distance
    assert ratios[0] < 0.75 and ratios[1] < 0.9 and ratios[0] < ratios[1] < ratios[2] < 1.0

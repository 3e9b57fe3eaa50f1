"""TAGAS controller and per-face gradients (paper 2.3.1-2.3.2, Appendix 2)."""

import igl
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igl_slicer.config import LevelsConfig
from igl_slicer.levels import effective_gradient, face_gradient_norm, initial_intervals, tagas_levels


def test_face_gradient_matches_igl_grad():
    rng = np.random.default_rng(3)
    V, F = igl.cylinder(24, 10)
    V = V + 0.01 * rng.standard_normal(V.shape)
    f = rng.random(len(V))
    G = igl.grad(V, F)
    g = (G @ f).reshape(3, -1).T
    np.testing.assert_allclose(face_gradient_norm(V, F, f), np.linalg.norm(g, axis=1), rtol=1e-10, atol=1e-12)


def test_face_gradient_of_linear_field_is_exact():
    V, F = igl.cylinder(32, 8)
    a = np.array([0.3, -0.2, 0.7])
    # on a vertical cylinder the tangential gradient of z is (0, 0, 1) on every face
    g = face_gradient_norm(V, F, V[:, 2])
    np.testing.assert_allclose(g, 1.0, rtol=1e-12)
    V2 = np.c_[V[:, 0], V[:, 1], np.zeros(len(V))]  # flattened: every face's corners collinear
    assert np.isnan(face_gradient_norm(V2, F, V2 @ a)).all()  # no gradient (not 0, not 1e12)


def test_a_cap_face_has_no_gradient_and_does_not_steer_the_controller():
    """A face with collinear corners gave |grad| 2e12 (1e15 times the part's): the level crossing it
    took the largest step, 0.2 of the field (a 60 mm layer at h = 2 mm on a 300 mm tube)."""
    from test_geodesics import capped_tube

    from igl_slicer.slicer import Slicer

    mesh, f, clean = capped_tube()
    z = mesh.V[:, 2] / 300.0
    g = face_gradient_norm(mesh.V, mesh.F, z)
    assert np.isnan(g[f]) and np.isnan(g).sum() == 1
    moved = np.flatnonzero(np.any(mesh.V != clean.V, axis=1))
    away = ~np.isin(mesh.F, moved).any(axis=1)  # faces off the moved vertex: a vertical cylinder's, |grad z| = 1
    np.testing.assert_allclose(g[away], 1 / 300.0, rtol=1e-10)
    assert effective_gradient(g) == pytest.approx(1 / 300.0, rel=1e-9)
    result = Slicer(mesh).slice(layer_height_mm=2.0, geodesic="dijkstra")
    steps = result.plan.step[:-1]
    assert len(result.plan.tau) == 151 and np.abs(steps / (2.0 / 300.0) - 1.0).max() < 0.02


def test_initial_intervals():
    assert initial_intervals(15.0, 1 / 300.0) == 20  # 300 mm of field, 15 mm layers
    assert initial_intervals(1000.0, 1 / 300.0) == 1  # never below one interval
    assert initial_intervals(15.0, 0.0) == 1
    assert initial_intervals(15.0, (1.0 - 1e-13) / 300.0) == 20  # round-off does not cost a layer
    # a part exactly 60 layers tall keeps them when one remeshed face moves g_eff by 3e-5 of it ...
    assert initial_intervals(5.0, (1.0 + 3e-5) / 300.0) == 60
    # ... but a part 0.05 % short of 60 layers gets 59 (layers are never thinner than h by more than 1e-4)
    assert initial_intervals(5.0, (1.0 + 5e-4) / 300.0) == 59


def run(alpha, g_of_tau, h=15.0, g_eff=1 / 300.0, **kw):
    seen = []

    def measure(tau):
        seen.append(tau)
        return g_of_tau(tau)

    plan = tagas_levels(measure, h, g_eff, LevelsConfig(alpha=alpha, **kw))
    assert seen == plan.tau.tolist()  # measured once per level, in order
    return plan


def test_alpha_zero_is_uniform():
    plan = run(0.0, lambda tau: 5.0 / 300.0)  # a gradient the uniform rule must ignore
    np.testing.assert_allclose(plan.tau, np.linspace(0, 1, 21), atol=1e-12)
    assert plan.tau[0] == 0.0 and plan.tau[-1] == 1.0


def test_alpha_one_is_purely_adaptive():
    g = lambda tau: (1.0 + tau) / 300.0  # noqa: E731  gradient grows along the part
    plan = run(1.0, g)
    steps = np.diff(plan.tau)
    expected = 15.0 * (1.0 + plan.tau[:-1]) / 300.0
    np.testing.assert_allclose(steps[:-1], expected[:-1], rtol=1e-12)
    assert steps[-1] <= 1.5 * expected[-1]  # the last step ends at tau = 1 (a remainder < half a step merged)


def test_hybrid_is_the_blend_and_clamped():
    plan = run(0.5, lambda tau: 1e-9, step_min=1e-3)  # vanishing gradient: the clamp holds
    steps = np.diff(plan.tau)
    assert np.all(steps[:-1] >= 1e-3 - 1e-15)
    assert np.all(steps <= 0.2 + 1e-15)
    plan = run(0.5, lambda tau: 10.0)  # a steep field: the step h * g_m is capped at delta_max
    assert np.all(np.diff(plan.tau)[:-1] == pytest.approx(0.2))
    plan = run(1.0, lambda tau: 1e-12, step_max=0.5)  # a flat field, purely adaptive: delta_min
    steps = np.diff(plan.tau)
    assert np.all(steps[:-1] == pytest.approx(1e-4)) and abs(len(plan.tau) - 10_001) <= 1


@settings(max_examples=40, deadline=None)
@given(alpha=st.floats(0, 1), h=st.floats(0.5, 200), g=st.floats(1e-4, 1.0))
def test_levels_increase_from_zero_to_one(alpha, h, g):
    plan = tagas_levels(lambda tau: g, h, g, LevelsConfig(alpha=alpha))
    assert plan.tau[0] == 0.0 and plan.tau[-1] == 1.0
    assert np.all(np.diff(plan.tau) > 0)
    assert len(plan.tau) == len(plan.g) == len(plan.step)


def test_effective_gradient_is_the_median():
    assert effective_gradient(np.array([1.0, 100.0, 2.0])) == 2.0


def test_no_sliver_last_layer():
    # steps of 0.0149 leave 0.0053 before tau = 1: merged into the last layer instead of a sliver
    plan = run(1.0, lambda tau: 0.0149 / 15.0)
    steps = np.diff(plan.tau)
    assert plan.tau[-1] == 1.0 and steps[-1] >= 0.5 * 0.0149
    assert np.all(steps[:-1] == pytest.approx(0.0149))


def test_a_point_end_keeps_the_last_steps_instead_of_merging_the_remainder():
    # at an interface the last layer is the loop and absorbs a remainder below half a step; at a
    # point end (a dome's apex) the last level is a point, no layer, so the remainder would be
    # left unprinted: only the paper's terminal rule ends the run there
    config = LevelsConfig(alpha=1.0, step_min=1e-4, step_max=0.5)
    plan = tagas_levels(lambda tau: 0.3, 1.0, 0.3, config)
    np.testing.assert_allclose(plan.tau, [0.0, 0.3, 0.6, 1.0])  # 0.1 left after 0.9: merged
    ends = tagas_levels(lambda tau: 0.3, 1.0, 0.3, config, point_end=True)
    np.testing.assert_allclose(ends.tau, [0.0, 0.3, 0.6, 0.9, 1.0])

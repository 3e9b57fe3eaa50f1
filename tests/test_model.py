"""The polyline helpers of igl_slicer.model: PolylineIndex answers exactly as closest_on_polylines."""

from __future__ import annotations

import igl
import numpy as np
import pytest

from igl_slicer.model import PolylineIndex, closest_on_polylines


def _reference(X, polylines):
    """closest_on_polylines written out on igl.point_mesh_squared_distance (one tree per call)."""
    X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
    counts = [max(len(p) - 1, 0) for p in polylines]
    V = np.ascontiguousarray(np.concatenate(polylines))
    starts = np.cumsum([0] + [len(p) for p in polylines])[:-1]
    a = np.concatenate([s + np.arange(c) for s, c in zip(starts, counts)]).astype(np.int64)
    sqrD, seg, C = igl.point_mesh_squared_distance(X, V, np.ascontiguousarray(np.stack([a, a + 1], axis=1)))
    owner = np.repeat(np.arange(len(polylines)), counts)[seg]
    first = (np.cumsum(counts) - counts)[owner]
    return np.sqrt(np.maximum(sqrD, 0.0)), owner, C, seg - first


def _case(seed: int, grid: bool):
    rng = np.random.default_rng(seed)
    polys = [rng.normal(size=(int(rng.integers(1, 60)), 3)) for _ in range(int(rng.integers(1, 5)))]
    polys.append(rng.normal(size=(40, 3)))  # at least one segment
    polys[-1][-1] = polys[-1][0]  # a closed one
    if grid:  # coordinates on a half grid: many exact ties between segments
        polys = [np.round(p * 2.0) / 2.0 for p in polys]
    P = np.concatenate(polys)
    X = np.vstack([
        rng.normal(size=(150, 3)),
        P,  # on the vertices (shared by two segments)
        (P[:-1] + P[1:]) / 2.0,
        np.round(rng.normal(size=(80, 3)) * 2.0) / 2.0,
    ])
    return polys, X


@pytest.mark.parametrize("seed", range(6))
def test_index_answers_exactly_as_a_fresh_tree_including_ties(seed):
    polys, X = _case(seed, grid=seed % 2 == 1)
    index = PolylineIndex(polys)
    want = _reference(X, polys)
    for got in (index.closest(X), closest_on_polylines(X, polys)):
        for a, b in zip(got, want):
            assert a.dtype == b.dtype and np.array_equal(a, b)
    assert np.array_equal(index.distance(X), want[0])
    # the same index asked again, in pieces and in another order: the same answers per point
    order = np.random.default_rng(seed).permutation(len(X))
    parts = np.array_split(order, 4)
    d = np.empty(len(X))
    for p in parts:
        d[p] = index.distance(X[p])
    assert np.array_equal(d, want[0])
    assert index.n_polylines == len(polys) and index.n_segments == sum(len(p) - 1 for p in polys)


def test_index_distances_are_the_distances_to_the_segments():
    P = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    index = PolylineIndex([P])
    d, which, C, seg = index.closest([[5.0, 3.0, 0.0], [12.0, 5.0, 4.0], [-3.0, -4.0, 0.0], [10.0, 0.0, 0.0]])
    np.testing.assert_allclose(d, [3.0, np.hypot(2.0, 4.0), 5.0, 0.0])
    np.testing.assert_allclose(C, [[5.0, 0.0, 0.0], [10.0, 5.0, 0.0], [0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    assert list(which) == [0, 0, 0, 0] and list(seg[:3]) == [0, 1, 0]


@pytest.mark.parametrize("polys", [[], [np.zeros((1, 3))], [np.zeros((1, 3)), np.ones((1, 3))]])
def test_index_without_segments_gives_inf(polys):
    index = PolylineIndex(polys)
    X = np.random.default_rng(0).normal(size=(5, 3))
    for d, which, C, seg in (index.closest(X), closest_on_polylines(X, polys)):
        assert np.isinf(d).all() and (which == -1).all() and np.isnan(C).all() and (seg == -1).all()
    assert np.isinf(index.distance(X)).all() and index.n_segments == 0


def test_index_with_no_query_points():
    index = PolylineIndex([np.eye(3)])
    d, which, C, seg = index.closest(np.zeros((0, 3)))
    assert d.shape == (0,) and which.shape == (0,) and C.shape == (0, 3) and seg.shape == (0,)
    assert index.distance(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize("seed", range(4))
def test_an_index_over_more_polylines_is_never_farther(seed):
    # partial.py skips a gap's hole search where its band lies near enough to a full layer alone:
    # the answer over all the gap's curves is at most the answer over a subset (to rounding)
    polys, X = _case(seed, grid=seed % 2 == 1)
    extra = [p + 0.25 for p in polys[:2]]
    sub, other = PolylineIndex(polys).distance(X), PolylineIndex(extra).distance(X)
    full = PolylineIndex(polys + extra).distance(X)
    assert np.all(full <= sub + 1e-12) and np.all(full <= other + 1e-12)
    np.testing.assert_allclose(full, np.minimum(sub, other), rtol=0.0, atol=1e-12)

"""End-to-end determinism: the layers do not depend on how the mesh is numbered.

Any renumbering of the vertices and faces, and any cyclic roll of each face's corners, must give
the same layers: the same number of layers and curves, in the same order, with points equal to
1e-9 of the bounding-box diagonal (what remains is the round-off of the geodesic solve), faces that
map to each other, and byte-identical output when the same mesh is sliced twice.
"""

from __future__ import annotations

import numpy as np
import pytest

from igl_slicer.config import SliceConfig
from igl_slicer.critical import find_critical_points
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import slice_mesh

from igl_slicer.examples import branch, truss_segment, tube
from igl_slicer.toolpath import organize, robot_csv

REL_TOL = 1e-9


def renumber(V, F, seed):
    """A random vertex and face renumbering and a random cyclic roll of every face's corners.

    Returns the new arrays and the maps old vertex -> new vertex and new face -> old face.
    """
    rng = np.random.default_rng(seed)
    pv = rng.permutation(len(V))  # new vertex i is old vertex pv[i]
    new_of_old = np.empty_like(pv)
    new_of_old[pv] = np.arange(len(V))
    pf = rng.permutation(len(F))  # new face j is old face pf[j]
    roll = rng.integers(0, 3, len(F))
    F2 = np.take_along_axis(new_of_old[F[pf]], (np.arange(3)[None, :] + roll[:, None]) % 3, axis=1)
    return V[pv], F2, new_of_old, pf


@pytest.fixture(scope="module")
def parts():
    out = {"tube": tube(n_around=24, irregular=True, seed=3)}
    out["branch"] = branch(target_vertices=2000)
    out["truss"] = truss_segment(genus=2, target_vertices=2500)
    return {k: (np.asarray(s.V, np.float64), np.asarray(s.F, np.int64)) for k, s in out.items()}


def assert_same_layers(a, b, tol, face_map=None):
    assert len(a.layers) == len(b.layers)
    np.testing.assert_allclose(a.plan.tau, b.plan.tau, rtol=0, atol=1e-12)
    for la, lb in zip(a.layers, b.layers):
        assert len(la.curves) == len(lb.curves), f"layer {la.index}"
        for ca, cb in zip(la.curves, lb.curves):
            assert ca.closed == cb.closed and ca.component == cb.component
            assert ca.points.shape == cb.points.shape
            assert np.abs(ca.points - cb.points).max() <= tol, f"layer {la.index}"
            assert np.abs(ca.normals - cb.normals).max() <= 1e-9
            if face_map is not None:
                assert np.array_equal(face_map[cb.faces], ca.faces)


CONFIGS = {
    "default": SliceConfig(),
    "both": SliceConfig().replace(**{"field.method": "both"}),
    "dijkstra": SliceConfig(geodesic="dijkstra"),
}


@pytest.mark.parametrize(
    "name, config",
    [("tube", "default"), ("branch", "default"), ("branch", "both"), ("branch", "dijkstra"), ("truss", "default")],
)
def test_layers_independent_of_numbering(parts, name, config):
    V, F = parts[name]
    cfg = CONFIGS[config]
    a = slice_mesh(Mesh(V, F), config=cfg)
    tol = REL_TOL * Mesh(V, F).bbox_diagonal
    for seed in (1, 2):
        V2, F2, new_of_old, pf = renumber(V, F, seed)
        b = slice_mesh(Mesh(V2, F2), config=cfg)
        assert_same_layers(a, b, tol, face_map=pf)
        # the stages above the curves: loops, saddles, field
        assert [l.side for l in a.boundaries.loops] == [l.side for l in b.boundaries.loops]
        for la, lb in zip(a.boundaries.loops, b.boundaries.loops):
            assert np.array_equal(new_of_old[la.vertices], lb.vertices)
        assert np.array_equal(new_of_old[a.critical.saddles], b.critical.saddles)
        np.testing.assert_allclose(a.field.values[np.argsort(new_of_old)], b.field.values, rtol=0, atol=1e-9)


def test_rerun_is_byte_identical(parts):
    V, F = parts["branch"]
    a = slice_mesh(Mesh(V, F))
    b = slice_mesh(Mesh(V.copy(), F.copy()))
    assert len(a.curves) == len(b.curves)
    for ca, cb in zip(a.curves, b.curves):
        for name in ("points", "normals", "faces"):
            assert getattr(ca, name).tobytes() == getattr(cb, name).tobytes()
    # and the exported toolpath text
    assert robot_csv(organize(a.slices)) == robot_csv(organize(b.slices))


def test_critical_ties_use_geometry_not_index():
    """A quantised saddle field has plateaus of equal values: the saddles come from geometry."""
    n = 25
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    V = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    F = np.r_[np.c_[a, a + n, a + n + 1], np.c_[a, a + n + 1, a + 1]]
    f = np.round(4 * (V[:, 0] ** 2 - V[:, 1] ** 2)) / 4  # exact ties everywhere
    cp = find_critical_points(Mesh(V, F), f)
    assert cp.saddles.size
    for seed in (1, 2, 3):
        V2, F2, new_of_old, _ = renumber(V, F, seed)
        cq = find_critical_points(Mesh(V2, F2), f[np.argsort(new_of_old)])
        assert np.array_equal(new_of_old[cp.saddles], cq.saddles)
        assert np.array_equal(cp.multiplicity, cq.multiplicity)
        assert np.array_equal(np.sort(new_of_old[cp.maxima]), np.sort(cq.maxima))
        assert np.array_equal(np.sort(new_of_old[cp.minima]), np.sort(cq.minima))

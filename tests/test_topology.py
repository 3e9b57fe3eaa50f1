"""Ordered one-rings: cyclic order, orientation, open fans, errors."""

import igl
import numpy as np
import pytest
from scipy.spatial import Delaunay

from igl_slicer.errors import FaceIndexError, MeshFormatError, NonManifoldError, NonOrientableError
from igl_slicer.mesh import Mesh
from igl_slicer.topology import OneRings, ordered_one_rings


def grid(nx, ny):
    """Unit-spaced grid in the xy plane, triangles counter-clockwise seen from +z."""
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(nx * ny)]
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def random_disk(n, seed):
    """Delaunay triangulation of random points in the unit square, oriented counter-clockwise."""
    rng = np.random.default_rng(seed)
    P = rng.random((n, 2))
    F = Delaunay(P).simplices.astype(np.int64)
    e1, e2 = P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    F[cw] = F[cw][:, [0, 2, 1]]
    return np.c_[P, np.zeros(n)], F


def slow_rings(F, n):
    """Reference: walk each vertex's faces with a dict, one vertex at a time."""
    rings, closed = [], []
    for v in range(n):
        arcs = {}
        for f in F:
            f = [int(x) for x in f]
            if v in f:
                i = f.index(v)
                arcs[f[(i + 1) % 3]] = f[(i + 2) % 3]
        if not arcs:
            rings.append([])
            closed.append(False)
            continue
        ends = set(arcs.values())
        starts = [b for b in arcs if b not in ends]
        start = starts[0] if starts else next(iter(arcs))
        ring = [start]
        while ring[-1] in arcs and len(ring) <= len(arcs):
            ring.append(arcs[ring[-1]])
        if not starts:
            ring = ring[:-1]
        rings.append(ring)
        closed.append(not starts)
    return rings, closed


def same_cycle(a, b):
    a, b = list(a), list(b)
    if len(a) != len(b):
        return False
    if not a:
        return True
    if b[0] not in a:
        return False
    k = a.index(b[0])
    return a[k:] + a[:k] == b


def check_faces(rings, F):
    """Every consecutive ring pair (v, r[i], r[i+1]) is a stored face, in its orientation."""
    oriented = set()
    for a, b, c in F.tolist():
        oriented |= {(a, b, c), (b, c, a), (c, a, b)}
    for v in range(rings.n_vertices):
        r = rings.ring(v).tolist()
        pairs = list(zip(r, r[1:] + r[:1])) if rings.closed[v] else list(zip(r[:-1], r[1:]))
        assert all((v, x, y) in oriented for x, y in pairs), v
        assert len(set(r)) == len(r)


def test_grid_interior_valence_and_order():
    V, F = grid(6, 5)
    R = ordered_one_rings(F, len(V))
    assert isinstance(R, OneRings)
    assert R.ptr.dtype == np.int64 and R.nbr.dtype == np.int64 and R.closed.dtype == bool
    interior = (V[:, 0] > 0) & (V[:, 0] < 5) & (V[:, 1] > 0) & (V[:, 1] < 4)
    np.testing.assert_array_equal(R.closed, interior)
    assert (R.sizes[interior] == 6).all()
    for v in np.flatnonzero(interior):
        d = V[R.ring(v)] - V[v]
        ang = np.arctan2(d[:, 1], d[:, 0])
        steps = np.mod(np.diff(np.r_[ang, ang[0]]), 2 * np.pi)
        # counter-clockwise seen from +z (the normal side): one full turn in positive steps
        assert np.all(steps > 0) and np.all(steps < np.pi)
        assert np.isclose(steps.sum(), 2 * np.pi)
    check_faces(R, F)


def test_grid_boundary_fans_open_and_ordered():
    V, F = grid(6, 5)
    R = ordered_one_rings(F, len(V))
    on_b = ~R.closed
    bnd = set(np.flatnonzero(on_b).tolist())
    for v in np.flatnonzero(on_b):
        r = R.ring(v)
        assert r[0] in bnd and r[-1] in bnd  # both ends are boundary neighbours
        d = V[r] - V[v]
        ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        assert np.all(np.diff(ang) > 0)  # counter-clockwise, strictly
        assert ang[-1] - ang[0] <= np.pi + 1e-12  # an open fan: a half-disk at most
        # the fan's faces: one fewer than its entries
        assert R.sizes[v] == np.count_nonzero((F == v).any(axis=1)) + 1
    corner = 0  # (0, 0): faces (0,1,7) and (0,7,6) -> fan 1, 7, 6
    np.testing.assert_array_equal(R.ring(corner), [1, 7, 6])


@pytest.mark.parametrize(
    "make",
    [
        lambda: igl.cylinder(12, 7),
        lambda: (igl.icosahedron()),
        lambda: igl.upsample(*igl.icosahedron(), 2),
        lambda: random_disk(60, 3),
    ],
    ids=["cylinder", "icosahedron", "ico-upsampled", "random-disk"],
)
def test_primitives_faces_and_adjacency(make):
    V, F = make()
    F = np.asarray(F, dtype=np.int64)
    R = ordered_one_rings(F, len(V))
    check_faces(R, F)
    adj = igl.adjacency_list(F)
    for v in range(len(V)):
        assert sorted(R.ring(v).tolist()) == sorted(adj[v])
    boundary = np.zeros(len(V), dtype=bool)
    for loop in igl.boundary_loop_all(F):
        boundary[loop] = True
    np.testing.assert_array_equal(R.closed, ~boundary)
    # closed ring: one entry per face; open fan: one more
    n_faces = np.bincount(F.ravel(), minlength=len(V))
    np.testing.assert_array_equal(R.sizes, n_faces + boundary)


def test_icosahedron_valence_five():
    V, F = igl.icosahedron()
    R = ordered_one_rings(F, len(V))
    assert R.closed.all() and (R.sizes == 5).all()


@pytest.mark.parametrize("seed", range(4))
def test_matches_slow_reference(seed):
    V, F = random_disk(30 + 10 * seed, seed)
    R = ordered_one_rings(F, len(V))
    ref, ref_closed = slow_rings(F, len(V))
    np.testing.assert_array_equal(R.closed, ref_closed)
    for v in range(len(V)):
        if ref_closed[v]:
            assert same_cycle(R.ring(v), ref[v])
        else:
            assert R.ring(v).tolist() == ref[v]


def test_matches_slow_reference_closed_surface():
    V, F = igl.upsample(*igl.icosahedron(), 1)
    R = ordered_one_rings(F, len(V))
    ref, _ = slow_rings(F, len(V))
    assert all(same_cycle(R.ring(v), ref[v]) for v in range(len(V)))


@pytest.mark.parametrize("seed", range(3))
def test_invariant_under_permutations(seed):
    rng = np.random.default_rng(seed)
    V, F = igl.cylinder(9, 6)
    R = ordered_one_rings(F, len(V))
    perm = rng.permutation(len(V))  # new index of old vertex i is perm[i]
    F2 = perm[F][rng.permutation(len(F))]
    shift = rng.integers(0, 3, len(F2))
    F2 = np.take_along_axis(F2, (np.arange(3)[None, :] + shift[:, None]) % 3, axis=1)
    R2 = ordered_one_rings(F2, len(V))
    for v in range(len(V)):
        mapped = perm[R.ring(v)]
        r2 = R2.ring(perm[v])
        assert R2.closed[perm[v]] == R.closed[v]
        if R.closed[v]:
            assert same_cycle(mapped, r2)
        else:
            np.testing.assert_array_equal(mapped, r2)


def test_flipped_orientation_reverses_rings():
    V, F = igl.cylinder(10, 5)
    R = ordered_one_rings(F, len(V))
    Rf = ordered_one_rings(F[:, ::-1], len(V))
    for v in range(len(V)):
        if R.closed[v]:
            assert same_cycle(R.ring(v)[::-1], Rf.ring(v))
        else:
            np.testing.assert_array_equal(R.ring(v)[::-1], Rf.ring(v))


def test_unreferenced_vertex_has_empty_ring():
    V, F = grid(3, 3)
    R = ordered_one_rings(F, len(V) + 2)
    assert R.sizes[-2:].tolist() == [0, 0]
    assert not R.closed[-2:].any()
    assert R.ptr[-1] == R.nbr.size


def test_mesh_one_rings_property():
    V, F = igl.cylinder(8, 4)
    m = Mesh(V, F)
    R = m.one_rings
    np.testing.assert_array_equal(R.nbr, ordered_one_rings(F, len(V)).nbr)


def test_empty_faces():
    R = ordered_one_rings(np.zeros((0, 3), dtype=np.int64), 3)
    assert R.ptr.tolist() == [0, 0, 0, 0] and R.nbr.size == 0


def test_inconsistent_orientation_raises():
    V, F = grid(3, 3)
    F = F.copy()
    F[0] = F[0, ::-1]
    with pytest.raises(NonOrientableError, match="oriented inconsistently"):
        ordered_one_rings(F, len(V))


def test_non_manifold_edge_raises():
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(NonManifoldError, match="more than two faces"):
        ordered_one_rings(F, 5)


def test_bowtie_vertex_raises():
    # two triangles sharing only vertex 0 (open fans), and two closed-around fans of vertex 0
    with pytest.raises(NonManifoldError, match="several fans"):
        ordered_one_rings(np.array([[0, 1, 2], [0, 3, 4]]), 5)
    V1, F1 = igl.icosahedron()
    F2 = np.where(F1 == 0, 0, F1 + 11)  # a second icosahedron glued at vertex 0
    with pytest.raises(NonManifoldError, match="several fans"):
        ordered_one_rings(np.r_[F1, F2], 23)


def test_bad_input_raises():
    with pytest.raises(FaceIndexError, match="outside"):
        ordered_one_rings(np.array([[0, 1, 5]]), 3)
    with pytest.raises(FaceIndexError):
        ordered_one_rings(np.array([[0, -1, 2]]), 3)
    with pytest.raises(MeshFormatError, match="integer"):
        ordered_one_rings(np.array([[0.0, 1.0, 2.0]]), 3)
    with pytest.raises(MeshFormatError):
        ordered_one_rings(np.array([[0, 1, 2, 3]]), 4)
    with pytest.raises(MeshFormatError, match="repeat a vertex"):
        ordered_one_rings(np.array([[0, 1, 1]]), 3)

"""The Mesh object: immutability, cached topology, units."""

import igl
import numpy as np
import pytest

from igl_slicer.errors import ConfigError, MeshFormatError
from igl_slicer.mesh import Mesh, axis_vector, mm_per_unit


@pytest.fixture
def cyl():
    V, F = igl.cylinder(16, 6)
    return Mesh(V, F, units="mm")


def test_arrays_are_read_only_and_typed(cyl):
    assert cyl.V.dtype == np.float64 and cyl.F.dtype == np.int64 and cyl.V.flags.c_contiguous
    with pytest.raises(ValueError):
        cyl.V[0, 0] = 1.0


def test_counts_and_topology(cyl):
    # open cylinder: an annulus, chi = 0, two loops, genus 0
    assert cyl.euler_characteristic == 0 and len(cyl.boundary_loops) == 2 and cyl.genus == 0
    assert cyl.n_components == 1
    assert len(cyl.edges) == cyl.n_vertices + cyl.n_faces  # chi = 0
    assert cyl.boundary_vertices.sum() == 32


def test_face_edge_maps_agree(cyl):
    E, FE, EF = cyl.edges, cyl.face_edges, cyl.edge_faces
    for k in range(3):
        a, b = cyl.F[:, k], cyl.F[:, (k + 1) % 3]
        np.testing.assert_array_equal(E[FE[:, k]], np.sort(np.c_[a, b], axis=1))
    boundary = EF[:, 1] == -1
    assert boundary.sum() == 32 and np.all(EF[:, 0] >= 0)
    # every interior edge lists two distinct faces that both contain it
    inner = np.flatnonzero(~boundary)
    assert np.all(EF[inner, 0] != EF[inner, 1])
    assert np.all((FE[EF[inner, 1]] == inner[:, None]).any(axis=1))


def test_vertex_faces_csr(cyl):
    ptr, faces = cyl.vertex_faces
    for v in (0, 5, 40):
        np.testing.assert_array_equal(np.sort(faces[ptr[v]:ptr[v + 1]]), np.flatnonzero((cyl.F == v).any(axis=1)))


def test_normals_and_areas(cyl):
    assert np.allclose(np.linalg.norm(cyl.face_normals, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(cyl.vertex_normals, axis=1), 1.0)
    assert np.all(cyl.face_areas > 0)


def test_units():
    assert mm_per_unit("m") == 1000.0 and mm_per_unit("in") == 25.4
    V, F = igl.cylinder(8, 3)
    assert Mesh(V, F, units="m").to_units(15.0) == pytest.approx(0.015)
    with pytest.raises(ConfigError, match="units"):
        Mesh(V, F, units="furlong")


def test_axis_vector():
    np.testing.assert_array_equal(axis_vector("z"), [0, 0, 1])
    np.testing.assert_array_equal(axis_vector("-x"), [-1, 0, 0])
    np.testing.assert_allclose(axis_vector((0, 3, 4)), [0, 0.6, 0.8])
    for bad in ("w", (0, 0, 0), (1, 2)):
        with pytest.raises(ConfigError):
            axis_vector(bad)


def test_axis_vector_huge_and_tiny_components(recwarn):
    """Huge or tiny components are scaled before normalising: no overflow, no underflow, no warning."""
    np.testing.assert_allclose(axis_vector((1e200, 0, 1e200)), [2**-0.5, 0, 2**-0.5], rtol=1e-15)
    np.testing.assert_array_equal(axis_vector((1e-300, 0, 0)), [1, 0, 0])
    np.testing.assert_array_equal(axis_vector((0, -5e-324, 0)), [0, -1, 0])  # the smallest subnormal
    np.testing.assert_allclose(axis_vector(np.full(3, 1.7e308)), np.full(3, 3**-0.5), rtol=1e-15)
    # ordinary vectors are normalised exactly as before (a / |a|, no scaling)
    a = np.array([0.3, -1.7, 2.9])
    assert axis_vector(a).tobytes() == (a / np.linalg.norm(a)).tobytes()
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    # the message shows the vector as given, never an array repr or a vector normalised to zero
    for bad, shown in [((0, 0, 0), r"\(0\.0, 0\.0, 0\.0\)"), (np.array([np.nan, 0, 1]), r"\(nan, 0\.0, 1\.0\)"),
                       ((1e400, 0, 0), r"\(inf, 0\.0, 0\.0\)"), (("a", "b", "c"), r"\('a', 'b', 'c'\)")]:
        with pytest.raises(ConfigError, match=rf"build axis {shown} must be a non-zero finite 3-vector"):
            axis_vector(bad)


def test_bad_shapes():
    with pytest.raises(MeshFormatError, match=r"V must have shape \(n, 3\), got \(4, 2\)"):
        Mesh(np.zeros((4, 2)), np.zeros((2, 3), dtype=int))


# --------------------------------------------------------------------------- boundary loops
def _libigl_loops(F):
    return [np.asarray(loop, dtype=np.int64) for loop in igl.boundary_loop_all(F)]


@pytest.fixture(scope="module")
def holed_shapes():
    from igl_slicer.examples import t_pipe, truss_segment, tube

    return [tube(), t_pipe(), truss_segment(genus=2, seed=0, target_vertices=4000)]


@pytest.mark.parametrize("seed", range(6))
def test_boundary_loops_are_libigls(holed_shapes, seed):
    """The loops from the edge map are libigl's: same loops, same order, same start and direction,
    under any numbering, with holes punched in (manifold ones from the edge map, bow-tie vertices
    through libigl)."""
    rng = np.random.default_rng(seed)
    shape = holed_shapes[seed % 3]
    V, F = shape.V, np.asarray(shape.F, dtype=np.int64)
    perm = rng.permutation(len(V))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(V))
    V, F = V[perm], np.roll(inv[F][rng.permutation(len(F))], int(rng.integers(3)), axis=1)
    F = F[rng.random(len(F)) > 0.002 * seed]  # a few faces removed: holes, some with bow-tie corners
    loops = Mesh(V, F).boundary_loops
    assert len(loops) == len(_libigl_loops(F))
    for mine, theirs in zip(loops, _libigl_loops(F)):
        np.testing.assert_array_equal(mine, theirs)
        assert not mine.flags.writeable


def test_boundary_loops_of_a_closed_surface_and_of_a_bow_tie():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert Mesh(V, tet).boundary_loops == []
    # two triangles sharing only vertex 0: one boundary vertex with two edges out (libigl's walk)
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 3, 4]])
    loops = Mesh(V, F).boundary_loops
    assert [loop.tolist() for loop in loops] == [loop.tolist() for loop in _libigl_loops(F)]


def test_boundary_loops_of_a_manifold_hole_come_from_the_edge_map(holed_shapes):
    from igl_slicer.mesh import _boundary_cycles

    shape = holed_shapes[2]
    F = np.delete(np.asarray(shape.F, dtype=np.int64), [100, 2000], axis=0)  # two separate triangle holes
    m = Mesh(shape.V, F)
    cycles = _boundary_cycles(m.F, m.face_edges, m.edge_faces, m.n_vertices)
    assert cycles is not None and len(cycles) == len(_libigl_loops(F)) == len(Mesh(shape.V, shape.F).boundary_loops) + 2
    for mine, theirs in zip(m.boundary_loops, _libigl_loops(F)):
        np.testing.assert_array_equal(mine, theirs)


# --------------------------------------------------------------------------- array checks (F2)
def _bad_arrays():
    """(label, V, F, error, message) for every kind of bad array a Mesh refuses."""
    from igl_slicer import errors as E

    V, F = igl.cylinder(16, 6)
    V, F = np.array(V), np.array(F, dtype=np.int64)
    n = len(V)

    def v(**at):
        W = V.copy()
        for i, x in at.items():
            W[int(i[1:])] = x
        return W

    def f(value, dtype=np.int64, where=(3, 1)):
        G = F.astype(dtype)
        G[where] = value
        return G

    return [
        ("nan", v(r5=np.nan, r9=[0, np.nan, 1]), F, E.NonFiniteVertexError, r"2 vertices have NaN .*first vertices \[5, 9\]"),
        ("inf", v(r2=np.inf), F, E.NonFiniteVertexError, r"1 vertices .*infinite.*\[2\]"),
        ("huge", v(r7=1e300), F, E.CoordinateRangeError, r"1 vertices have coordinates beyond 1e\+15 .*\[7\]"),
        ("negative index", V, f(-1), E.FaceIndexError, rf"1 faces index vertices outside 0\.\.{n - 1} \(first faces \[3\]"),
        ("index n", V, f(n), E.FaceIndexError, r"first faces \[3\], e\.g\. \[\d+, %d" % n),
        ("uint64 2**64-1", V, f(2**64 - 1, np.uint64), E.FaceIndexError, r"far outside .*first faces \[3\], e\.g\. index 1\.84467e\+19"),
        ("float 1e30 index", V, f(1e30, np.float64), E.FaceIndexError, r"far outside .*first faces \[3\]"),
        ("fractional index", V, f(0.5, np.float64), E.MeshFormatError, "non-integer values"),
        ("complex V", V.astype(complex), F, E.MeshFormatError, "real numbers, got dtype complex128"),
        ("bool F", V, F.astype(bool), E.MeshFormatError, "integer indices, got dtype bool"),
        ("object V", V.astype(object), F, E.MeshFormatError, "real numbers, got dtype object"),
        ("str V", V.astype(str), F, E.MeshFormatError, "real numbers"),
        ("(n, 2) V", V[:, :2], F, E.MeshFormatError, r"V must have shape \(n, 3\)"),
        ("quads", V, np.c_[F, F[:, :1]], E.NonTriangleFaceError, r"F has 4 columns.*triangulate"),
        ("no faces", V, np.zeros((0, 3), np.int64), E.DegenerateMeshError, "no faces"),
        ("no vertices", np.zeros((0, 3)), F, E.DegenerateMeshError, "no vertices"),
    ]


@pytest.mark.parametrize("case", _bad_arrays(), ids=lambda c: c[0])
def test_mesh_refuses_bad_arrays_with_the_named_error(case):
    """Mesh(V, F) runs load_mesh's array checks: each bad array is its named error, with counts
    and first indices, from the constructor (so no stage ever sees it)."""
    _, V, F, error, message = case
    with pytest.raises(error, match=message):
        Mesh(V, F, name="part")
    with pytest.raises(error, match="^part: "):
        Mesh(V, F, name="part")


def test_mesh_accepts_what_load_mesh_accepts():
    V, F = igl.cylinder(16, 6)
    ref = Mesh(V, F)
    for W, G in [(V.astype(np.float32).astype(np.float64), F.astype(np.uint32)), (V.tolist(), F.tolist()),
                 (np.asfortranarray(V), F.astype(np.float64)), (V, F.astype(np.int16))]:
        m = Mesh(W, G)
        assert m.V.dtype == np.float64 and m.F.dtype == np.int64 and m.V.flags.c_contiguous
        np.testing.assert_array_equal(m.F, ref.F)


# --------------------------------------------------------------------------- ownership (F3)
def test_mesh_copies_the_callers_arrays_and_leaves_them_writable():
    V, F = igl.cylinder(16, 6)
    V, F = np.array(V), np.array(F, dtype=np.int64)  # float64 / int64, C-contiguous: no conversion needed
    V0, F0 = V.copy(), F.copy()
    m = Mesh(V, F)
    assert V.flags.writeable and F.flags.writeable
    assert not np.shares_memory(m.V, V) and not np.shares_memory(m.F, F)
    V[0] += 1.0
    F[0] = F[0, ::-1]
    np.testing.assert_array_equal(m.V, V0)
    np.testing.assert_array_equal(m.F, F0)
    for a in (m.V, m.F):  # read-only for good: the flag cannot be set back
        with pytest.raises(ValueError):
            a.setflags(write=True)


def test_mesh_on_a_view_does_not_follow_its_base():
    V, F = igl.cylinder(16, 6)
    stack = np.stack([V, V])  # a batch of parts: stack[0] is a view of a writable base
    m = Mesh(stack[0], F)
    fp, (_, hi) = m.fingerprint, m.bbox
    stack *= 2.0
    np.testing.assert_array_equal(m.V, V)
    assert Mesh(V, F).fingerprint == fp == m.fingerprint and np.array_equal(m.bbox[1], hi)


def test_a_mesh_shares_another_meshs_arrays():
    """A Mesh's own read-only arrays are not copied again (load_mesh, replace(), renaming)."""
    import dataclasses

    V, F = igl.cylinder(16, 6)
    m = Mesh(V, F)
    r = dataclasses.replace(m, name="renamed")
    assert r.V is m.V and r.F is m.F and r.name == "renamed"


# --------------------------------------------------------------------------- pickling (F5)
def test_mesh_pickles_and_deep_copies_with_native_caches_built():
    import copy
    import pickle

    V, F = igl.cylinder(16, 6)
    m = Mesh(V, F, units="cm", report={"format": "arrays"}, name="cyl")
    m.aabb, m.edge_graph, m.one_rings, m.fingerprint  # noqa: B018 (fill the caches, libigl's AABB among them)
    for c in (pickle.loads(pickle.dumps(m)), copy.deepcopy(m)):
        assert (c.units, c.report, c.name) == ("cm", {"format": "arrays"}, "cyl")
        np.testing.assert_array_equal(c.V, m.V)
        np.testing.assert_array_equal(c.F, m.F)
        assert not c.V.flags.writeable and not c.F.flags.writeable and not np.shares_memory(c.V, m.V)
        assert "aabb" not in c.__dict__ and c.fingerprint == m.fingerprint
        P = V[:5] + 0.01
        np.testing.assert_array_equal(c.aabb.squared_distance(c.V, c.F, P)[0], m.aabb.squared_distance(m.V, m.F, P)[0])


# --------------------------------------------------------------------------- caps (collinear corners)
def test_a_cap_face_takes_no_part_in_the_vertex_normals():
    """A face with collinear corners has a plane of rounding noise; with angle weights its corner of
    180 degrees weighed half its vertex's fan and tilted that normal by 46 degrees off the tube's
    radial direction, and every layer point around it (the tool axis of an exported toolpath)."""
    from test_geodesics import capped_tube

    from igl_slicer.slicer import Slicer
    from igl_slicer.tolerances import TOL

    mesh, f, clean = capped_tube()
    assert mesh.face_widths[f] < 1e-12 and clean.face_widths.min() > TOL.sliver_width
    # a sound mesh keeps libigl's angle-weighted normals bit for bit
    np.testing.assert_array_equal(
        clean.vertex_normals, igl.per_vertex_normals(clean.V, clean.F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
    )

    def off_radial(P, N):
        radial = P * [1.0, 1.0, 0.0]
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", N, radial)), 0.0, 1.0)))

    assert off_radial(mesh.V, mesh.vertex_normals).max() < 3.0  # the moved vertex's fan leans 1.9 degrees
    result = Slicer(mesh).slice(layer_height_mm=15.0)
    P = np.concatenate([c.points for layer in result.layers for c in layer.curves])
    N = np.concatenate([c.normals for layer in result.layers for c in layer.curves])
    assert off_radial(P, N).max() < 3.0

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


def test_bad_shapes():
    with pytest.raises(MeshFormatError, match=r"\(n,3\)"):
        Mesh(np.zeros((4, 2)), np.zeros((2, 3), dtype=int))

"""Tests of igl_slicer.intake: readers, repairs (counted), and one named error per broken assumption.

Every input file is written here, into tmp_path. The base shape is the ``float32_tube`` fixture
(tests/conftest.py): an open tube of 32 vertices, 48 triangles and two boundary loops, vertex
``8 * ring + column``.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

import igl
import numpy as np
import pymeshlab as ml
import pytest

from igl_slicer.errors import (
    BoundaryError,
    ComponentsError,
    ConfigError,
    DegenerateMeshError,
    FaceIndexError,
    MeshFileError,
    MeshFormatError,
    NonFiniteVertexError,
    NonManifoldError,
    NonOrientableError,
    NonTriangleFaceError,
    SlicerInputError,
)
from igl_slicer.intake import REPAIR_KEYS, load_mesh
from igl_slicer.readers import read_mesh_file

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


# ---------------------------------------------------------------- shapes
def moebius(n=16, w=0.3):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)

    def ring(s):
        r = 1 + s * np.cos(t / 2)
        return np.c_[r * np.cos(t), r * np.sin(t), s * np.sin(t / 2)]

    V = np.vstack([ring(-w), ring(w)])  # 0..n-1 one edge, n..2n-1 the other
    F = []
    for i in range(n):
        # the last quad closes the strip with a half twist: column 0 comes back with its sides swapped
        a, b, c, d = (i, i + 1, n + i + 1, n + i) if i < n - 1 else (i, n, 0, n + i)
        F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def fan(k=8, z=0.0, apex=(0.0, 0.0, 0.0), rim_z=0.0):
    """A disk: apex 0 and a rim of k vertices."""
    t = np.linspace(0, 2 * np.pi, k, endpoint=False)
    V = np.vstack([apex, np.c_[np.cos(t), np.sin(t), np.full(k, rim_z)]])
    F = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    return V, F


def same_orientation(A, B):
    """Row-wise: B[f] is a cyclic rotation of A[f]."""
    return np.array([any(np.array_equal(np.roll(b, s), a) for s in range(3)) for a, b in zip(A, B)])


def assert_clean(mesh):
    assert {k: mesh.report[k] for k in REPAIR_KEYS} == dict.fromkeys(REPAIR_KEYS, 0)


def assert_identical(mesh, V, F):
    assert mesh.V.dtype == np.float64 and mesh.F.dtype == np.int64
    assert mesh.V.tobytes() == np.ascontiguousarray(V, np.float64).tobytes()
    assert mesh.F.tobytes() == np.ascontiguousarray(F, np.int64).tobytes()


# ---------------------------------------------------------------- writers (exact text: %.17g)
def write_obj(path, V, F, polys=None):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in f) for f in (polys or F.tolist())]
    path.write_text("# test\n" + "\n".join(lines) + "\n")
    return path


def write_off(path, V, F, polys=None):
    faces = polys or F.tolist()
    lines = ["OFF", "# comment", f"{len(V)} {len(faces)} 0"]
    lines += [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    lines += [f"{len(f)} " + " ".join(map(str, f)) + " 255 0 0" for f in faces]  # colour tokens ignored
    path.write_text("\n".join(lines) + "\n")
    return path


def ply_header(fmt, nv, nf, extra_vertex=""):
    return (
        f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {nv}\nproperty double x\n"
        f"property double y\nproperty double z\n{extra_vertex}element face {nf}\n"
        "property list uchar int vertex_indices\nend_header\n"
    ).encode()


def write_ply_ascii(path, V, F, polys=None):
    faces = polys or F.tolist()
    body = [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    body += [f"{len(f)} " + " ".join(map(str, f)) for f in faces]
    path.write_bytes(ply_header("ascii", len(V), len(faces)) + ("\n".join(body) + "\n").encode())
    return path


def write_ply_binary(path, V, F, endian="<", arity=None):
    arity = np.full(len(F), 3) if arity is None else arity
    fmt = "binary_little_endian" if endian == "<" else "binary_big_endian"
    vert = np.asarray(V, dtype=endian + "f8").tobytes()
    rec = np.zeros(len(F), dtype=[("n", "u1"), ("i", endian + "i4", (3,))])
    rec["n"], rec["i"] = arity, F
    path.write_bytes(ply_header(fmt, len(V), len(F)) + vert + rec.tobytes())
    return path


def write_stl_binary(path, V, F):
    rec = np.zeros(len(F), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[F]
    path.write_bytes(b"binary stl written by the tests".ljust(80) + struct.pack("<I", len(F)) + rec.tobytes())
    return path


def write_stl_ascii(path, V, F, loops=None):
    out = ["solid test"]
    for corners in loops or [V[f].tolist() for f in F]:
        out += ["  facet normal 0 0 0", "    outer loop"]
        out += [f"      vertex {x!r} {y!r} {z!r}" for x, y, z in corners]
        out += ["    endloop", "  endfacet"]
    path.write_text("\n".join(out + ["endsolid test"]) + "\n")
    return path


# ================================================================= readers: round trips
@pytest.mark.parametrize(
    "writer, suffix",
    [
        (write_obj, ".obj"),
        (write_off, ".off"),
        (write_ply_ascii, ".ply"),
        (write_ply_binary, ".ply"),
        (lambda p, V, F: write_ply_binary(p, V, F, endian=">"), ".ply"),
    ],
    ids=["obj", "off", "ply-ascii", "ply-binary-le", "ply-binary-be"],
)
def test_indexed_formats_round_trip_byte_identical(tmp_path, writer, suffix, float32_tube):
    V, F = float32_tube
    mesh = load_mesh(writer(tmp_path / f"tube{suffix}", V, F))
    assert_identical(mesh, V, F)
    assert_clean(mesh)
    assert mesh.report["boundary_loops"] == 2 and mesh.report["self_intersecting_faces"] == 0
    assert mesh.name == f"tube{suffix}" and mesh.units == "mm"


@pytest.mark.parametrize("writer, fmt", [(write_stl_binary, "stl-binary"), (write_stl_ascii, "stl-ascii")])
def test_stl_soup_is_welded_to_the_same_surface(tmp_path, writer, fmt, float32_tube):
    V, F = float32_tube
    mesh = load_mesh(writer(tmp_path / "tube.stl", V, F))
    assert mesh.report["format"] == fmt
    assert mesh.report["stl_welded_vertices"] == 3 * 48 - 32  # welding the soup is not a repair
    assert_clean(mesh)
    assert mesh.V.shape == V.shape and mesh.F.shape == F.shape
    np.testing.assert_array_equal(mesh.V[mesh.F], V[F])  # same triangles, same corner order
    # vertices are numbered by first appearance in the soup
    first_use = np.unique(F.reshape(-1), return_index=True)[1]
    order = F.reshape(-1)[np.sort(first_use)]
    np.testing.assert_array_equal(mesh.V, V[order])


def test_npz_and_arrays_round_trip(tmp_path, float32_tube):
    V, F = float32_tube
    np.savez(tmp_path / "tube.npz", V=V, F=F.astype(np.int32), units="cm")
    mesh = load_mesh(tmp_path / "tube.npz")
    assert_identical(mesh, V, F)
    assert mesh.units == "mm" and mesh.report["file_units"] == "cm"  # the caller's units win
    assert load_mesh(tmp_path / "tube.npz", units="cm").units == "cm"
    mesh = load_mesh((V, F), units="m", name="tube")
    assert_identical(mesh, V, F)
    assert_clean(mesh)
    assert mesh.units == "m" and mesh.name == "tube" and mesh.report["format"] == "arrays"
    # other dtypes and layouts are accepted and converted
    mesh = load_mesh((np.asfortranarray(V.astype(np.float32)), F.astype(np.uint32)))
    assert_identical(mesh, V, F)


def test_library_writers_are_read_too(tmp_path):
    """Files written by igl and MeshLab (binary PLY with colour and quality, 'f a//n' OBJ) are read.

    libigl's own reader aborts the process (double free) on MeshLab's binary PLY with colour and
    quality, so that file is compared with the arrays it was written from.
    """
    V, F = igl.cylinder(8, 4)
    igl.write_triangle_mesh(str(tmp_path / "igl.off"), V, F)
    igl.write_triangle_mesh(str(tmp_path / "igl.ply"), V, F, igl.Binary)
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(V, F))
    ms.save_current_mesh(str(tmp_path / "ml.ply"), binary=True, save_vertex_color=True, save_vertex_quality=True)
    ms.save_current_mesh(str(tmp_path / "ml.obj"), save_vertex_normal=True)
    for name in ("igl.off", "igl.ply", "ml.ply", "ml.obj"):
        mesh = load_mesh(tmp_path / name)
        np.testing.assert_array_equal(mesh.F, F, err_msg=name)
        np.testing.assert_allclose(mesh.V, V, rtol=0, atol=1e-6, err_msg=name)
        assert_clean(mesh)
        if name != "ml.ply":
            V0, F0 = igl.read_triangle_mesh(str(tmp_path / name))
            assert_identical(mesh, V0, F0)


def write_ply_elements(path, V, F, order, endian="<"):
    """A binary PLY whose elements come in ``order``: "vertex", "face", and extra elements the reader
    must skip by their sizes: "edge" (two int scalars), "material" (scalars around a list whose
    length is the same in every record), "ragged" (lists of 0, 1, 2, ... entries)."""
    e = endian
    n_extra = 5
    heads, bodies = [], []
    for name in order:
        if name == "vertex":
            heads.append(f"element vertex {len(V)}\nproperty double x\nproperty double y\nproperty double z\n")
            bodies.append(np.asarray(V, dtype=e + "f8").tobytes())
        elif name == "face":
            heads.append(f"element face {len(F)}\nproperty uchar flags\nproperty list uchar int vertex_indices\n")
            rec = np.zeros(len(F), dtype=[("s", "u1"), ("n", "u1"), ("i", e + "i4", (3,))])
            rec["s"], rec["n"], rec["i"] = 7, 3, F
            bodies.append(rec.tobytes())
        elif name == "edge":
            heads.append(f"element edge {n_extra}\nproperty int vertex1\nproperty int vertex2\n")
            bodies.append(np.arange(2 * n_extra, dtype=e + "i4").tobytes())
        elif name == "material":
            heads.append(f"element material {n_extra}\nproperty float shine\nproperty list ushort double rgb\n"
                         "property uchar alpha\n")
            rec = np.zeros(n_extra, dtype=[("a", e + "f4"), ("n", e + "u2"), ("c", e + "f8", (3,)), ("b", "u1")])
            rec["n"] = 3
            bodies.append(rec.tobytes())
        elif name == "ragged":
            heads.append(f"element ragged {n_extra}\nproperty list int short ids\nproperty list uchar float w\n")
            bodies.append(b"".join(
                np.array([k], e + "i4").tobytes() + np.arange(k, dtype=e + "i2").tobytes()
                + np.array([k % 2], "u1").tobytes() + np.ones(k % 2, e + "f4").tobytes()
                for k in range(n_extra)
            ))
    fmt = "binary_little_endian" if endian == "<" else "binary_big_endian"
    head = f"ply\nformat {fmt} 1.0\n" + "".join(heads) + "end_header\n"
    path.write_bytes(head.encode() + b"".join(bodies))
    return path


@pytest.mark.parametrize("endian", ["<", ">"])
@pytest.mark.parametrize(
    "order",
    [
        ("vertex", "face"),
        ("face", "vertex"),
        ("edge", "face", "vertex"),
        ("face", "edge", "material", "vertex", "ragged"),
        ("ragged", "vertex", "material", "face", "edge"),
        ("material", "ragged", "face", "edge", "vertex"),
    ],
    ids=lambda o: "-".join(o),
)
def test_binary_ply_elements_in_any_order(tmp_path, float32_tube, order, endian):
    """Faces before vertices, and other elements (fixed or list properties) anywhere, load the same mesh."""
    V, F = float32_tube
    mesh = load_mesh(write_ply_elements(tmp_path / "tube.ply", V, F, order, endian))
    assert_identical(mesh, V, F)
    assert_clean(mesh)
    assert mesh.report["format"] == "ply-binary"
    # the same file in ASCII (whose reader always took any order) gives the same mesh
    ascii_head = [f"element {n} {len(V)}\nproperty double x\nproperty double y\nproperty double z\n" if n == "vertex"
                  else f"element face {len(F)}\nproperty list uchar int vertex_indices\n" for n in order
                  if n in ("vertex", "face")]
    rows = {"vertex": [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()], "face": [f"3 {a} {b} {c}" for a, b, c in F.tolist()]}
    text = "ply\nformat ascii 1.0\n" + "".join(ascii_head) + "end_header\n"
    text += "".join("\n".join(rows[n]) + "\n" for n in order if n in rows)
    (tmp_path / "tube_ascii.ply").write_text(text)
    other = load_mesh(tmp_path / "tube_ascii.ply")
    assert other.V.tobytes() == mesh.V.tobytes() and other.F.tobytes() == mesh.F.tobytes()


def test_binary_ply_skipped_elements_are_checked(tmp_path, float32_tube):
    """An element that is skipped still has to fit in the file: truncation is named, not misread."""
    V, F = float32_tube
    data = write_ply_elements(tmp_path / "tube.ply", V, F, ("face", "ragged", "vertex")).read_bytes()
    head_end = data.index(b"end_header\n") + len(b"end_header\n")
    ragged_at = head_end + len(F) * 14  # 1 flag + 1 count + 3 int32 per face
    (tmp_path / "cut.ply").write_bytes(data[: ragged_at + 10])
    with pytest.raises(MeshFileError, match=r"cut.ply: ragged record 1 declares a list of 1 entries, past the end"):
        load_mesh(tmp_path / "cut.ply")
    (tmp_path / "cut2.ply").write_bytes(data[: ragged_at + 130])  # inside the vertices
    with pytest.raises(MeshFileError, match=r"declares 32 vertex records \(768 bytes\) but only .* bytes follow"):
        load_mesh(tmp_path / "cut2.ply")
    bad = bytearray(data)
    bad[ragged_at : ragged_at + 4] = np.array([-5], "<i4").tobytes()  # a negative list length
    (tmp_path / "neg.ply").write_bytes(bytes(bad))
    with pytest.raises(MeshFileError, match=r"ragged record 0 has a list of -5 entries"):
        load_mesh(tmp_path / "neg.ply")


def test_obj_negative_indices_are_relative(tmp_path, float32_tube):
    V, F = float32_tube
    # the first 8 faces are written before the last ring of vertices exists: -k counts back from
    # the vertices defined so far
    early = F.max(axis=1) < 24
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V[:24].tolist()]
    lines += ["f " + " ".join(str(i - 24) for i in f) for f in F[early].tolist()]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in V[24:].tolist()]
    lines += ["f " + " ".join(str(i - 32) for i in f) for f in F[~early].tolist()]
    path = tmp_path / "neg.obj"
    path.write_text("\n".join(lines) + "\n")
    assert 0 < early.sum() < len(F)
    assert_identical(load_mesh(path), V, np.vstack([F[early], F[~early]]))


# ================================================================= repairs, each counted
def cut_seam(F):
    """The tube cut open along column 0: faces between columns 7 and 0 use new vertices 32..35."""
    F2 = F.copy()
    left = (F % 8 == 7).any(axis=1)
    sub = F2[left]
    seam = np.arange(0, 32, 8)
    for k, s in enumerate(seam):
        sub[sub == s] = 32 + k
    F2[left] = sub
    return F2, seam


def test_unwelded_seam_duplicates_are_merged(float32_tube):
    V, F = float32_tube
    F2, seam = cut_seam(F)
    V2 = np.vstack([V, V[seam]])
    assert len(igl.boundary_loop_all(F2)) == 1  # cut open along the seam before welding
    mesh = load_mesh((V2, F2))
    assert mesh.report["duplicate_vertices"] == 4
    assert_identical(mesh, V, F)


def test_near_duplicates_need_weld_tolerance(float32_tube):
    V, F = float32_tube
    F2, seam = cut_seam(F)
    V2 = np.vstack([V, V[seam] + 1e-7])
    with pytest.raises(BoundaryError, match="only one boundary loop"):
        load_mesh((V2, F2))
    mesh = load_mesh((V2, F2), weld_tolerance=1e-5)
    assert mesh.report["merged_close_vertices"] == 4 and mesh.report["duplicate_vertices"] == 0
    assert mesh.V.shape == V.shape and len(mesh.boundary_loops) == 2
    np.testing.assert_allclose(mesh.V, V, atol=1e-6)
    with pytest.raises(ConfigError, match="weld_tolerance"):
        load_mesh((V, F), weld_tolerance=-1.0)


def test_duplicate_faces_are_removed(float32_tube):
    V, F = float32_tube
    F2 = np.vstack([F, F[3][[1, 2, 0]], F[10][::-1]])  # a rotated copy and a reversed copy
    mesh = load_mesh((V, F2))
    assert mesh.report["duplicate_faces"] == 2
    assert_identical(mesh, V, F)


def test_unreferenced_vertex_is_removed(float32_tube):
    V, F = float32_tube
    V2 = np.insert(V, 5, [[7.0, 7.0, 7.0]], axis=0)
    F2 = np.where(F >= 5, F + 1, F)
    mesh = load_mesh((V2, F2))
    assert mesh.report["unreferenced_vertices"] == 1
    assert_identical(mesh, V, F)


def test_null_faces_are_removed(float32_tube):
    V, F = float32_tube
    mid = 0.5 * (V[0] + V[1])  # on the boundary edge (0, 1): the sliver (1, 32, 0) has zero area
    V2 = np.vstack([V, mid])
    F2 = np.vstack([F, [[1, 32, 0], [0, 0, 1]]])  # plus a face with a repeated corner
    mesh = load_mesh((V2, F2))
    assert mesh.report["null_faces"] == 2
    assert mesh.report["unreferenced_vertices"] == 1  # the sliver's apex is left over
    assert_identical(mesh, V, F)
    with pytest.raises(DegenerateMeshError, match="no faces are left"):
        load_mesh((np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), np.array([[0, 1, 2]])))


@pytest.mark.parametrize("flip", [[5], [0], [0, 17, 30]])
def test_flipped_faces_are_reoriented_to_the_majority(flip, float32_tube):
    V, F = float32_tube
    F2 = F.copy()
    F2[flip] = F2[flip][:, ::-1]
    mesh = load_mesh((V, F2))
    assert mesh.report["reoriented_faces"] == len(flip)
    assert same_orientation(F, mesh.F).all()
    others = np.setdiff1d(np.arange(len(F)), flip)
    np.testing.assert_array_equal(mesh.F[others], F[others])
    # a consistently reversed mesh is already coherent: nothing is repaired
    mesh = load_mesh((V, F[:, ::-1]))
    assert mesh.report["reoriented_faces"] == 0
    np.testing.assert_array_equal(mesh.F, F[:, ::-1])


def test_two_components_keep_largest(float32_tube):
    V, F = float32_tube
    V2, F2 = igl.cylinder(6, 3)
    VV = np.vstack([V2 + [5.0, 0, 0], V])  # the small tube first, to check which one is kept
    FF = np.vstack([F2, F + len(V2)])
    with pytest.raises(ComponentsError, match=r"2 connected components \(48, 24\) by face count.*--keep-largest"):
        load_mesh((VV, FF))
    mesh = load_mesh((VV, FF), keep_largest=True)
    assert_identical(mesh, V, F)
    r = mesh.report
    assert r["dropped_components"] == 1 and r["dropped_component_faces"] == [24]
    assert r["dropped_faces"] == 24 and r["dropped_vertices"] == 18
    # equal sizes: the component holding face 0 (the unshifted tube, vertices 32..63) is kept
    VV = np.vstack([V + [5.0, 0, 0], V])
    FF = np.vstack([F[:30] + 32, F, F[30:] + 32])
    with pytest.raises(ComponentsError, match=r"\(48, 48\) by face count \(the smaller ones start at faces \[30\]"):
        load_mesh((VV, FF))
    mesh = load_mesh((VV, FF), keep_largest=True)
    assert_identical(mesh, V, F)


def test_components_touching_along_an_unwelded_seam_are_told_to_weld(caplog):
    """A tube exported as two halves whose shared ring is duplicated 1e-7 apart is one part: the
    refusal names the seam and a tolerance (not --keep-largest, which would slice half of it), and
    that tolerance loads the whole tube; a real second part keeps the --keep-largest advice."""
    from igl_slicer.examples import cylinder

    V, F, z, _ = cylinder(16, 7, height=3.0)
    ring = np.flatnonzero(z == 1.5)
    copy = np.arange(len(V), len(V) + ring.size)
    remap = np.arange(len(V))
    remap[ring] = copy
    above = (z[F] >= 1.5).all(axis=1)  # the upper half's faces take the copies of the middle ring
    G = np.where(above[:, None], remap[F], F)
    W = np.vstack([V, V[ring] * [1 + 1e-7, 1 + 1e-7, 1.0]])
    with pytest.raises(ComponentsError, match=r"2 connected components \(96, 96\).*32 of their boundary vertices lie "
                       r"within 1e-07 .*exported unwelded.*--weld-tolerance 3e-07.*only part of it") as err:
        load_mesh((W, G))
    assert "--keep-largest" not in str(err.value)
    mesh = load_mesh((W, G), weld_tolerance=3e-7)
    assert mesh.n_vertices == len(V) and mesh.n_faces == len(F) and mesh.report["boundary_loops"] == 2
    # keeping the largest anyway slices half, and says why that may be wrong
    with caplog.at_level(logging.WARNING, logger="igl_slicer.intake"):
        half = load_mesh((W, G), keep_largest=True)
    assert half.n_faces == len(F) // 2 and "unwelded seam" in caplog.text and "--weld-tolerance" in caplog.text
    # two tubes side by side, 1e-7 apart nowhere: the usual advice
    with pytest.raises(ComponentsError, match=r"--keep-largest") as err:
        load_mesh((np.vstack([V, V + [5.0, 0, 0]]), np.vstack([F, F + len(V)])))
    assert "unwelded" not in str(err.value)
    # two tubes whose rims touch at one vertex (1e-7 apart): welding would pinch them there, not
    # join a seam, so they are two parts and get the usual advice
    touch = V + [2.0 + 1e-7, 0, 3.0]  # its bottom rim's vertex (-1, 0, 0) meets the top rim's (1, 0, 3)
    with pytest.raises(ComponentsError, match=r"--keep-largest") as err:
        load_mesh((np.vstack([V, touch]), np.vstack([F, F + len(V)])))
    assert "unwelded" not in str(err.value)


def test_self_intersections_are_reported_not_raised(caplog, float32_tube):
    V, F = float32_tube
    V2 = V.copy()
    V2[9] = [-1.6, -0.3, 1 / 3]  # pull a ring vertex across the tube through the opposite wall
    with caplog.at_level(logging.WARNING, logger="igl_slicer.intake"):
        mesh = load_mesh((V2, F))
    n = mesh.report["self_intersecting_faces"]
    idx = mesh.report["self_intersecting_face_indices"]
    assert n > 0 and len(idx) == min(n, 10)
    assert set(np.flatnonzero((F == 9).any(axis=1))) & set(idx)  # a face of the moved vertex
    assert "crossing other faces" in caplog.text and "floating point" in caplog.text
    assert_identical(mesh, V2, F)  # reported, not repaired
    assert load_mesh((V, F)).report["self_intersecting_faces"] == 0


def meshlab_self_intersections(V, F):
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=V, face_matrix=F))
    ms.compute_selection_by_self_intersections_per_face()
    return np.flatnonzero(ms.current_mesh().face_selection_array())


def strip_grid(nx, ny, rng):
    """A flat ``nx`` x ``ny`` vertex grid in z = 0, each square split along a random diagonal."""
    x, y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)].astype(float)
    F = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
            F += [[a, b, c], [a, c, d]] if rng.random() < 0.5 else [[a, b, d], [b, c, d]]
    return V, np.array(F)


def hostile_surfaces(rng):
    """Oriented manifold surfaces near and past self-contact: noisy and squeezed tubes, a vertex
    pushed through the wall, tilted flat grids (coplanar faces), fans with slivers, strips bent
    through themselves; some moved far from the origin or rescaled."""
    from igl_slicer.examples import cylinder

    kind = rng.integers(6)
    if kind == 0:
        V, F, _, _ = cylinder(int(rng.integers(6, 20)), int(rng.integers(3, 10)), height=float(rng.uniform(0.5, 3)))
        V = V + rng.normal(size=V.shape) * 10.0 ** rng.uniform(-13, -0.5)
    elif kind == 1:
        V, F, _, _ = cylinder(int(rng.integers(8, 20)), int(rng.integers(3, 8)), height=2.0)
        V = V * [1.0, 10.0 ** rng.uniform(-9, 0), 1.0] + rng.normal(size=V.shape) * 10.0 ** rng.uniform(-14, -2)
    elif kind == 2:
        V, F, _, _ = cylinder(int(rng.integers(6, 14)), int(rng.integers(3, 8)), height=1.0)
        i = rng.integers(len(V))
        V[i] = V[i] * rng.uniform(-1.5, 1.0) + rng.normal(size=3) * 0.2
    elif kind == 3:
        V, F = strip_grid(int(rng.integers(3, 10)), int(rng.integers(3, 10)), rng)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        V = (V * 10.0 ** rng.uniform(-2, 2)) @ q.T + rng.normal(size=V.shape) * 10.0 ** rng.uniform(-17, -3)
    elif kind == 4:
        k = int(rng.integers(5, 30))
        t, r = np.sort(rng.uniform(0, 2 * np.pi, k)), rng.uniform(0.2, 2.0, k)
        rim = np.c_[r * np.cos(t), r * np.sin(t), rng.normal(size=k) * 10.0 ** rng.uniform(-6, 0)]
        V = np.vstack([[0, 0, rng.normal() * 0.3], rim])
        F = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    else:
        V, F = strip_grid(int(rng.integers(6, 14)), 3, rng)
        x = V[:, 0] / V[:, 0].max() * rng.uniform(3, 7)
        V = np.c_[np.cos(x), np.sin(x) + V[:, 0] * rng.uniform(-0.05, 0.05), V[:, 1] * rng.uniform(0.1, 1)]
    if rng.random() < 0.3:
        V = V * 10.0 ** rng.uniform(-4, 4) + rng.normal(size=3) * 10.0 ** rng.uniform(0, 7)
    return np.ascontiguousarray(V, dtype=float), np.ascontiguousarray(F, dtype=np.int64)


def test_self_intersection_report_is_meshlabs():
    """The report equals MeshLab's selection, whether numpy proved it empty or MeshLab ran."""
    from igl_slicer.intake import _coherent, _HalfEdges, _no_self_intersections, _vertex_manifold
    from igl_slicer.intake import _report_self_intersections

    rng = np.random.default_rng(2)
    seen = {"proved clean": 0, "meshlab clean": 0, "meshlab found some": 0}
    for _ in range(150):
        V, F = hostile_surfaces(rng)
        he = _HalfEdges(F, len(V))
        if not (he.edge_manifold() and _vertex_manifold(he).all() and _coherent(F, len(V))):
            continue
        ref = meshlab_self_intersections(V, F)
        proved = _no_self_intersections(V, F, he)
        assert not (proved and ref.size)
        report = {}
        _report_self_intersections(V, F, report, "x", he)
        assert report["self_intersecting_faces"] == ref.size
        assert report["self_intersecting_face_indices"] == ref[:10].tolist()
        seen["proved clean" if proved else "meshlab found some" if ref.size else "meshlab clean"] += 1
    assert min(seen.values()) >= 10, seen


def test_clean_parts_are_proved_free_of_self_intersections():
    """Real parts take the numpy proof (no MeshLab), and MeshLab agrees there is nothing."""
    from igl_slicer.intake import _HalfEdges, _no_self_intersections

    paths = [Path(__file__).resolve().parents[1] / "igl_slicer" / "examples" / "data" / "example_truss.npz"]
    paths += sorted(DATA.glob("*.obj")) if DATA.is_dir() else []
    for path in paths:
        mesh = load_mesh(path, keep_largest=True)
        assert _no_self_intersections(mesh.V, mesh.F, _HalfEdges(mesh.F, mesh.n_vertices)), path.name
        assert mesh.report["self_intersecting_faces"] == 0 == meshlab_self_intersections(mesh.V, mesh.F).size


def test_a_clean_file_loads_without_pymeshlab_or_scipy_spatial():
    import subprocess
    import sys

    path = Path(__file__).resolve().parents[1] / "igl_slicer" / "examples" / "data" / "example_truss.npz"
    code = (
        "import sys; from igl_slicer.intake import load_mesh; m = load_mesh(sys.argv[1]); "
        "assert m.report['self_intersecting_faces'] == 0; "
        "print(sorted(k for k in ('pymeshlab', 'scipy.spatial', 'scipy.sparse.csgraph') if k in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_seam_hint_needs_pairs_close_for_their_own_edges(caplog, float32_tube):
    """A tube squashed to 1e-4 of its height has rims 1e-4 apart, far less than 1 % of its median
    edge, but its vertical edges are shorter still: that is a thin part, not an unwelded seam."""
    V, F = float32_tube
    V[:, 2] *= 1e-4
    with caplog.at_level(logging.WARNING, logger="igl_slicer.intake"):
        mesh = load_mesh((V, F))
    assert mesh.report["boundary_loops"] == 2
    assert "seam" not in caplog.text
    # a real seam on the same thin part is still found: its sides are close for their edges
    F2, seam = cut_seam(F)
    with pytest.raises(BoundaryError, match=r"only one boundary loop .*8 of its vertices lie within 1\.73e-07 .*"
                       r"unwelded seam.*weld_tolerance=4e-07"):
        load_mesh((np.vstack([V, V[seam] + 1e-7]), F2))


def test_collapsed_surface_is_degenerate(float32_tube):
    """A tube squashed to 1e-9 of its height is a circle: refused at intake, with its extent."""
    V, F = float32_tube
    squashed = V * [1, 1, 1e-9]
    with pytest.raises(DegenerateMeshError, match=r"squashed: the surface has collapsed to a curve or a point: its "
                       r"faces are on average 4\.4e-10 times as wide as they are long \(48 of 48 faces are narrower "
                       r"than 1e-07 of their longest edge, first faces \[0, 1, 2, 3, 4, \.\.\.\]\); the part spans "
                       r"\(2, 2, 1e-09\) mesh units"):
        load_mesh((squashed, F), name="squashed")
    # thin but sound: squashed to 1e-5, or a sound tube with one needle face, loads as it is
    for W in (V * [1, 1, 1e-5], V):
        assert_identical(load_mesh((W, F)), W, F)
    needle = np.vstack([V, 0.5 * (V[0] + V[1]) + [0, 0, -1e-10]])  # just below boundary edge (0, 1)
    G = np.vstack([F, [[1, 0, 32]]])
    assert_identical(load_mesh((needle, G)), needle, G)


@pytest.mark.parametrize("scale, units", [(1e-3, "um"), (1e-12, "um"), (1e-60, "um"), (1e9, "um")])
def test_tiny_and_huge_parts_are_not_collapsed(float32_tube, scale, units):
    """The collapse test is relative: a micrometre part (or a far smaller or larger one) is sound."""
    V, F = float32_tube
    mesh = load_mesh((V * scale, F), units=units)
    assert_identical(mesh, V * scale, F)
    assert_clean(mesh)


def test_seam_sweep_never_misses_a_close_pair():
    """``_maybe_close`` says no only when scipy's KD-tree finds no pair within the radius."""
    from scipy.spatial import cKDTree

    from igl_slicer.intake import _maybe_close

    rng = np.random.default_rng(4)
    for _ in range(300):
        P = rng.normal(size=(int(rng.integers(2, 200)), 3)) * 10.0 ** rng.uniform(-3, 3)
        if rng.random() < 0.5:  # a near-duplicate of some point
            i, j = rng.integers(len(P), size=2)
            P[i] = P[j] + rng.normal(size=3) * 10.0 ** rng.uniform(-12, 0)
        if rng.random() < 0.2:  # all on a plane normal to an axis
            P[:, rng.integers(3)] = 1.0
        r = 10.0 ** rng.uniform(-6, 0) * np.abs(P).max()
        if not _maybe_close(P, r):
            assert cKDTree(P).query_pairs(r, output_type="ndarray").size == 0


# ================================================================= malformed inputs, each named
def test_empty_and_faceless_files(tmp_path):
    (tmp_path / "empty.obj").write_bytes(b"")
    with pytest.raises(MeshFileError, match=r"empty.obj.*empty"):
        load_mesh(tmp_path / "empty.obj")
    (tmp_path / "blank.ply").write_text("\n  \n")
    with pytest.raises(MeshFileError, match="empty"):
        load_mesh(tmp_path / "blank.ply")
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(DegenerateMeshError, match="3 vertices and no faces"):
        load_mesh(tmp_path / "points.obj")
    with pytest.raises(MeshFileError, match="no such file"):
        load_mesh(tmp_path / "missing.obj")


def test_obj_comments_after_records(tmp_path, float32_tube):
    """A '# comment' after a 'v' or 'f' record is not a corner or a coordinate."""
    V, F = float32_tube
    plain = write_obj(tmp_path / "plain.obj", V, F).read_text().splitlines()
    commented = [ln + (" # tri 7" if ln.startswith("f ") else " #x" if ln.startswith("v ") else "") for ln in plain]
    (tmp_path / "commented.obj").write_text("\n".join(commented) + "\n")
    mesh = load_mesh(tmp_path / "commented.obj")
    assert_identical(mesh, V, F)
    assert_clean(mesh)
    # a real quad with a comment is still a quad (4 corners, not 6)
    commented[-1] = "f 1 2 3 4 # quad"
    (tmp_path / "quad.obj").write_text("\n".join(commented) + "\n")
    with pytest.raises(NonTriangleFaceError, match=r"1 of 48 OBJ faces .*faces \[47\] have 4 corners"):
        load_mesh(tmp_path / "quad.obj")


@pytest.mark.parametrize("fmt", ["off", "ply"])
def test_face_row_with_too_few_indices(tmp_path, float32_tube, fmt):
    """A face row whose count says 3 but that holds 2 indices names the face and what it holds."""
    V, F = float32_tube
    rows = [f"3 {a} {b} {c}" for a, b, c in F.tolist()]
    rows[5] = "3 5 6"
    rows[9] = "3 1"
    verts = [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    if fmt == "off":
        text = f"OFF\n{len(V)} {len(F)} 0\n" + "\n".join(verts + rows) + "\n"
    else:
        text = ply_header("ascii", len(V), len(F)).decode() + "\n".join(verts + rows) + "\n"
    path = tmp_path / f"short.{fmt}"
    path.write_text(text)
    name = fmt.upper()
    with pytest.raises(MeshFileError, match=rf"short.{fmt}: 2 of 48 {name} face rows have the wrong number of values: "
                       r"face 5 is '3 5 6', 2 indices where its count says 3 \(first faces \[5, 9\]\)"):
        load_mesh(path)
    if fmt == "ply":  # a PLY row is exact: a fourth index is wrong too
        rows = [f"3 {a} {b} {c}" for a, b, c in F.tolist()]
        rows[3] += " 17"
        path.write_text(ply_header("ascii", len(V), len(F)).decode() + "\n".join(verts + rows) + "\n")
        with pytest.raises(MeshFileError, match=r"face 3 is '3 \d+ \d+ \d+ 17', 4 indices .*holds 4 numbers: "
                           r"the count 3 and three indices"):
            load_mesh(path)


def test_faces_without_vertices(tmp_path):
    (tmp_path / "noverts.obj").write_text("f 1 2 3\nf 2 3 4\n")
    with pytest.raises(DegenerateMeshError, match=r"noverts.obj: the mesh has 2 faces but no vertices \(faces \[0, 1\]"):
        load_mesh(tmp_path / "noverts.obj")
    with pytest.raises(DegenerateMeshError, match=r"mesh: the mesh has 1 faces but no vertices"):
        load_mesh((np.zeros((0, 3)), [[0, 1, 2]]))


def test_nan_vertex(tmp_path, float32_tube):
    V, F = float32_tube
    V[3] = [np.nan, 0, 0]
    V[20, 2] = np.inf
    with pytest.raises(NonFiniteVertexError, match=r"2 vertices .*vertices \[3, 20\]"):
        load_mesh(write_obj(tmp_path / "nan.obj", V, F))
    with pytest.raises(NonFiniteVertexError, match=r"vertices \[3, 20\]"):
        load_mesh((V, F))


@pytest.mark.parametrize("writer, suffix", [(write_obj, ".obj"), (write_off, ".off"), (write_ply_ascii, ".ply")])
def test_quads_are_rejected_before_triangulation(tmp_path, writer, suffix, float32_tube):
    V, F = float32_tube
    quads = [
        [8 * i + j, 8 * i + (j + 1) % 8, 8 * (i + 1) + (j + 1) % 8, 8 * (i + 1) + j] for i in range(3) for j in range(8)
    ]
    with pytest.raises(NonTriangleFaceError, match=r"24 of 24 .*faces \[0, 1, 2, 3, 4, \.\.\.\] have 4, 4"):
        load_mesh(writer(tmp_path / f"quads{suffix}", V, F, polys=quads))
    mixed = F.tolist()[:7] + [quads[0]] + F.tolist()[7:]
    with pytest.raises(NonTriangleFaceError, match=r"1 of 49 .*faces \[7\] have 4 corners"):
        load_mesh(writer(tmp_path / f"mixed{suffix}", V, F, polys=mixed))


def test_polygons_in_binary_ply_stl_and_arrays(tmp_path, float32_tube):
    V, F = float32_tube
    arity = np.full(len(F), 3)
    arity[5] = 4
    with pytest.raises(NonTriangleFaceError, match="face 5 has 4 corners"):
        load_mesh(write_ply_binary(tmp_path / "quad.ply", V, F, arity=arity))
    loops = [V[f].tolist() for f in F]
    loops[2] = loops[2] + [V[30].tolist()]
    with pytest.raises(NonTriangleFaceError, match=r"faces \[2\] have 4 corners"):
        load_mesh(write_stl_ascii(tmp_path / "quad.stl", V, F, loops=loops))
    with pytest.raises(NonTriangleFaceError, match="4 columns"):
        load_mesh((V, np.zeros((3, 4), dtype=int)))
    with pytest.raises(NonTriangleFaceError, match=r"faces \[1\] have 4 corners"):
        load_mesh((V, [[0, 1, 8], [1, 2, 10, 9], [1, 9, 8]]))


def test_non_manifold_edge(float32_tube):
    V, F = float32_tube
    V2 = np.vstack([V, [[2.0, 0.0, 1 / 6]]])
    F2 = np.vstack([F, [[0, 8, 32]]])  # a fin on the seam edge (0, 8): three faces share it
    with pytest.raises(NonManifoldError, match=r"1 non-manifold edges .*\(0, 8\).*faces \["):
        load_mesh((V2, F2))


def test_non_manifold_vertex():
    Va, Fa = fan(8, rim_z=1.0)  # two cones, apex to apex: an hourglass pinched at vertex 0
    Vb, Fb = fan(8, rim_z=-1.0)
    V = np.vstack([Va, Vb[1:]])
    Fb = np.where(Fb == 0, 0, Fb + 8)[:, ::-1]
    F = np.vstack([Fa, Fb])
    assert igl.is_edge_manifold(F)[0]
    with pytest.raises(NonManifoldError, match=r"1 non-manifold vertices.*vertices \[0\]"):
        load_mesh((V, F))


def test_closed_mesh_is_refused_and_a_single_loop_loads():
    V, F = igl.icosahedron()
    with pytest.raises(BoundaryError, match="closed.*slices open surfaces: cut the part's interfaces open"):
        load_mesh((V, F))
    V, F = fan(8)  # a disk: one loop, which the single-distance and planar fields slice
    mesh = load_mesh((V, F))
    assert len(mesh.boundary_loops) == 1 and mesh.report["duplicate_vertices"] == 0


def test_moebius_strip_is_not_orientable():
    V, F = moebius()
    assert igl.is_edge_manifold(F)[0] and igl.is_vertex_manifold(F).all()
    with pytest.raises(NonOrientableError, match=r"not orientable .*edges \(\d+, \d+\).*faces \["):
        load_mesh((V, F))


# ---------------------------------------------------------------- the topology checks give libigl's verdicts
def pinched_tubes(rng):
    """1-3 small tubes, apart, with 0-3 vertex pairs identified (pinches: bow-ties, fins, fused rims),
    some faces flipped and the faces shuffled; unused vertices dropped, duplicate and degenerate
    faces removed (what cleanup guarantees the topology checks)."""
    from igl_slicer.examples import cylinder

    Vs, Fs, off = [], [], 0
    for i in range(int(rng.integers(1, 4))):
        V, F, _, _ = cylinder(int(rng.integers(3, 9)), int(rng.integers(2, 5)), height=1.0)
        Vs.append(V + [3.7 * i, 0.0, 0.0])
        Fs.append(F + off)
        off += len(V)
    V, F = np.vstack(Vs), np.vstack(Fs)
    for _ in range(int(rng.integers(0, 4))):
        a, b = rng.integers(0, off, 2)
        F[F == b] = a
    flip = rng.random(len(F)) < 0.2
    F[flip] = F[flip][:, ::-1]
    F = F[rng.permutation(len(F))]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    F = F[np.sort(np.unique(np.sort(F, axis=1), axis=0, return_index=True)[1])]
    used = np.unique(F)
    return V[used], np.searchsorted(used, F)


def test_topology_checks_match_libigl():
    """Edge- and vertex-manifold verdicts, face components and boundary loops equal libigl's."""
    from igl_slicer.errors import first_indices
    from igl_slicer.intake import _boundary_loops, _coherent, _face_components, _HalfEdges, _vertex_manifold

    rng = np.random.default_rng(11)
    seen = {"edge": 0, "vertex": 0, "components": 0, "loops": 0}
    for _ in range(400):
        V, F = pinched_tubes(rng)
        he = _HalfEdges(F, len(V))
        assert he.edge_manifold() == bool(igl.is_edge_manifold(F)[0])
        if not he.edge_manifold():
            seen["edge"] += 1
            continue
        ok, ref = _vertex_manifold(he), np.asarray(igl.is_vertex_manifold(F), dtype=bool).reshape(-1)
        assert np.array_equal(ok, ref)
        count, labels = _face_components(he)
        ref_count, ref_labels = igl.facet_components(F)
        assert count == ref_count and len(np.unique(np.c_[labels, ref_labels], axis=0)) == count  # same partition
        seen["components"] += count > 1
        if not ok.all():
            seen["vertex"] += 1
            with pytest.raises(NonManifoldError) as err:
                load_mesh((V, F))
            assert f"{(~ref).sum()} non-manifold vertices" in str(err.value)
            assert f"(first vertices {first_indices(~ref)})" in str(err.value)
            continue
        G = np.asarray(igl.bfs_orient(F)[0], dtype=np.int64)
        if not _coherent(G, len(V)):
            continue  # not orientable (a twisted pinch): no loops to compare
        found = _boundary_loops(_HalfEdges(G, len(V)))
        loops = igl.boundary_loop_all(G)
        if found is not None:
            assert found[0] == len(loops)
            assert np.array_equal(found[1], np.unique(np.concatenate([np.r_[-1], *loops]))[1:])
            seen["loops"] += 1
    assert min(seen.values()) > 10, seen  # every kind of case was met


def test_vertex_manifold_special_fans():
    """A closed fan and an open fan at one vertex (counting edges cannot tell), and two open fans."""
    from igl_slicer.intake import _HalfEdges, _vertex_manifold

    Va, Fa = fan(6, rim_z=1.0)  # closed fan at the apex 0: a cone
    Vb, Fb = fan(6, rim_z=-1.0)
    Fb = np.where(Fb == 0, 0, Fb + 6)[:-2, ::-1]  # the second cone opened: 4 faces, a half-disk
    for G in (np.vstack([Fa, Fb]), np.vstack([Fa[:-2], Fb])):  # closed + open, open + open
        used = np.unique(G)
        G = np.searchsorted(used, G)
        ok = _vertex_manifold(_HalfEdges(G, len(used)))
        assert np.array_equal(ok, np.asarray(igl.is_vertex_manifold(G), dtype=bool).reshape(-1))
        assert not ok[0] and ok[1:].all()


def test_wrong_file_types(tmp_path, float32_tube):
    (tmp_path / "mesh.txt").write_text("v 0 0 0\n")
    with pytest.raises(MeshFileError, match=r"unsupported file type '\.txt'"):
        load_mesh(tmp_path / "mesh.txt")
    (tmp_path / "image.obj").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    with pytest.raises(MeshFileError, match="image.obj.*PNG image"):
        load_mesh(tmp_path / "image.obj")
    V, F = float32_tube
    write_ply_ascii(tmp_path / "tube.ply", V, F).rename(tmp_path / "ply_inside.obj")
    with pytest.raises(MeshFileError, match="extension says OBJ but the content looks like a PLY"):
        load_mesh(tmp_path / "ply_inside.obj")
    (tmp_path / "garbage.stl").write_bytes(np.random.default_rng(0).bytes(1000))
    with pytest.raises(MeshFileError, match="garbage.stl.*not a valid STL"):
        load_mesh(tmp_path / "garbage.stl")
    (tmp_path / "notes.obj").write_text("hello world\n")
    with pytest.raises(MeshFileError, match="not an OBJ"):
        load_mesh(tmp_path / "notes.obj")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated zip")
    with pytest.raises(MeshFileError, match="bad.npz"):
        load_mesh(tmp_path / "bad.npz")
    np.savez(tmp_path / "keys.npz", vertices=V, faces=F)
    with pytest.raises(MeshFileError, match="needs arrays 'V'"):
        load_mesh(tmp_path / "keys.npz")
    with pytest.raises(MeshFileError, match="is a directory"):
        load_mesh(_mkdir(tmp_path / "dir.obj"))


def _mkdir(path):
    path.mkdir()
    return path


def test_truncated_files(tmp_path, float32_tube):
    V, F = float32_tube
    data = write_stl_binary(tmp_path / "tube.stl", V, F).read_bytes()
    (tmp_path / "cut.stl").write_bytes(data[: 84 + 50 * 20 + 17])
    with pytest.raises(MeshFileError, match=r"cut.stl.*declaring 48 triangles .*2484 bytes .*1101.*truncated"):
        load_mesh(tmp_path / "cut.stl")
    data = write_ply_binary(tmp_path / "tube.ply", V, F).read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-40])
    with pytest.raises(MeshFileError, match="declares 48 faces but the file holds 44: it is truncated"):
        load_mesh(tmp_path / "cut.ply")
    (tmp_path / "cut2.ply").write_bytes(data[:300])
    with pytest.raises(MeshFileError, match="32 vertex records .*truncated"):
        load_mesh(tmp_path / "cut2.ply")
    text = write_off(tmp_path / "tube.off", V, F).read_text()
    (tmp_path / "cut.off").write_text(text[: len(text) // 2])
    with pytest.raises(MeshFileError, match="declares 32 vertices and 48 faces .*truncated"):
        load_mesh(tmp_path / "cut.off")
    text = write_stl_ascii(tmp_path / "tube_a.stl", V, F).read_text()
    (tmp_path / "cut_a.stl").write_text(text[: len(text) // 2])
    with pytest.raises(MeshFileError, match="truncated"):
        load_mesh(tmp_path / "cut_a.stl")


def test_face_index_out_of_range(tmp_path, float32_tube):
    V, F = float32_tube
    F2 = F.copy()
    F2[2, 1] = 99
    with pytest.raises(FaceIndexError, match=r"1 faces index vertices outside 0\.\.31 \(first faces \[2\]"):
        load_mesh(write_obj(tmp_path / "oob.obj", V, F2))
    F2[2, 1] = -1
    with pytest.raises(FaceIndexError, match=r"first faces \[2\]"):
        load_mesh((V, F2))


def test_bad_arrays_and_arguments(float32_tube):
    V, F = float32_tube
    with pytest.raises(MeshFormatError, match=r"shape \(n, 3\)"):
        load_mesh((V[:, :2], F))
    with pytest.raises(MeshFormatError, match="non-integer"):
        load_mesh((V, F + 0.5))
    with pytest.raises(MeshFormatError, match="path or a \\(V, F\\) pair"):
        load_mesh(42)
    with pytest.raises(ConfigError, match="unknown units"):
        load_mesh((V, F), units="furlong")


def test_crlf_and_byte_order_mark(tmp_path, float32_tube):
    V, F = float32_tube
    text = write_obj(tmp_path / "tube.obj", V, F).read_text().split("\n", 1)[1]  # starts with 'v '
    (tmp_path / "dos.obj").write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    assert_identical(load_mesh(tmp_path / "dos.obj"), V, F)


def test_read_mesh_file_does_not_clean(tmp_path, float32_tube):
    V, F = float32_tube
    V2 = np.vstack([V, [[9.0, 9.0, 9.0]]])
    Vr, Fr, info = read_mesh_file(write_obj(tmp_path / "extra.obj", V2, F))
    assert info == {"format": "obj"}
    np.testing.assert_array_equal(Vr, V2)
    np.testing.assert_array_equal(Fr, F)


# ================================================================= shared example meshes
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data is not present")


@needs_data
def test_shared_meshes():
    mesh = load_mesh(DATA / "y_shape.obj")
    assert mesh.n_vertices == 2014 and mesh.n_faces == 3942 and len(mesh.boundary_loops) == 3
    assert_clean(mesh)
    V0, F0 = igl.read_triangle_mesh(str(DATA / "y_shape.obj"))
    assert_identical(mesh, V0, F0)  # our OBJ parser reads exactly what libigl reads
    mesh = load_mesh(DATA / "vase.obj")
    assert mesh.n_vertices == 1750 and len(mesh.boundary_loops) == 2
    assert_clean(mesh)


@needs_data
def test_shared_facade_infill_is_messy():
    path = DATA / "facade_infill.obj"
    V, F, _ = read_mesh_file(path)
    assert V.shape == (6477, 3) and igl.facet_components(F)[0] == 7
    # 7 components as stored; welding its 40 duplicates leaves the part and one closed 96-face piece
    with pytest.raises(ComponentsError, match=r"2 connected components \(11641, 96\).*keep_largest=True"):
        load_mesh(path)
    mesh = load_mesh(path, keep_largest=True)
    r = mesh.report
    assert r["input_vertices"] == 6477 and r["duplicate_vertices"] == 40
    assert r["dropped_component_faces"] == [96] and r["dropped_vertices"] == 50
    assert mesh.n_vertices == 6387 and mesh.n_faces == 11641 and mesh.n_components == 1
    assert len(mesh.boundary_loops) == r["boundary_loops"] == 24


@pytest.mark.parametrize(
    "writer, suffix",
    [(write_obj, ".obj"), (write_off, ".off"), (write_ply_ascii, ".ply"), (write_ply_binary, ".ply"),
     (write_stl_binary, ".stl"), (write_stl_ascii, ".stl")],
    ids=["obj", "off", "ply-ascii", "ply-binary", "stl-binary", "stl-ascii"],
)  # fmt: skip
def test_damaged_files_raise_only_named_errors(tmp_path, writer, suffix, float32_tube):
    """Truncated or byte-corrupted files give a SlicerInputError (or load), never a library exception."""
    V, F = float32_tube
    data = writer(tmp_path / f"tube{suffix}", V, F).read_bytes()
    rng = np.random.default_rng(7)
    variants = [data[:k] for k in np.linspace(1, len(data) - 1, 12).astype(int)]
    for _ in range(12):
        buf = np.frombuffer(data, dtype=np.uint8).copy()
        buf[rng.integers(0, buf.size, size=8)] = rng.integers(0, 256, size=8)
        variants.append(buf.tobytes())
    outcomes = set()
    for k, blob in enumerate(variants):
        path = tmp_path / f"damaged{k}{suffix}"
        path.write_bytes(blob)
        try:
            load_mesh(path)
            outcomes.add("loaded")
        except SlicerInputError as err:
            assert str(path.name) in str(err) or "mesh" in str(err)
            outcomes.add(type(err).__name__)
    assert outcomes - {"loaded"}  # damage was detected at least once


# ------------------------------------------------------------------ fast path (no MeshLab cleanup)
def _full_path(monkeypatch):
    import igl_slicer.intake as intake

    monkeypatch.setattr(intake, "_is_clean", lambda V, F, tol: False)
    monkeypatch.setattr(intake, "_coherent", lambda F, n: False)


@pytest.mark.parametrize("defect", [None, "flip", "duplicate_face", "duplicate_vertex", "unreferenced", "null"])
def test_fast_path_gives_the_full_paths_mesh_and_report(monkeypatch, defect):
    """A clean mesh skips MeshLab's cleanup and re-orientation; dirty ones take it. Same Mesh, same report."""
    from igl_slicer.examples import tube
    from igl_slicer.intake import _coherent, _is_clean

    s = tube(radius=20.0, height=40.0, n_around=16)
    V, F = s.V.copy(), s.F.astype(np.int64).copy()
    if defect == "flip":
        F[3] = F[3][[0, 2, 1]]
    elif defect == "duplicate_face":
        F = np.vstack([F, F[5][[1, 2, 0]]])
    elif defect == "duplicate_vertex":  # vertex 0 again, used by one face
        V = np.vstack([V, V[0]])
        f = np.flatnonzero((F == 0).any(axis=1))[0]
        F[f] = np.where(F[f] == 0, len(V) - 1, F[f])
    elif defect == "unreferenced":
        V = np.vstack([V, [1e3, 1e3, 1e3]])
    elif defect == "null":  # a zero-area sliver on a new vertex at an edge's midpoint, nothing else changes
        a, b = F[0][:2]
        V = np.vstack([V, 0.5 * (V[a] + V[b])])
        F = np.vstack([F, [a, len(V) - 1, b]])
    clean = defect is None
    assert (_is_clean(V, F, 0.0) and _coherent(F, len(V))) == clean
    with monkeypatch.context() as m:
        _full_path(m)
        try:
            full = load_mesh((V, F), keep_largest=True)
        except Exception as err:  # noqa: BLE001 - the fast path must fail the same way
            with pytest.raises(type(err)):
                load_mesh((V, F), keep_largest=True)
            return
    fast = load_mesh((V, F), keep_largest=True)
    assert fast.V.tobytes() == full.V.tobytes() and fast.F.tobytes() == full.F.tobytes()
    assert fast.report == full.report
    if clean:
        assert fast.V.tobytes() == V.tobytes() and fast.F.tobytes() == F.tobytes()
        assert all(fast.report[k] == 0 for k in REPAIR_KEYS)


def test_fast_path_checks(monkeypatch):
    from igl_slicer.intake import _is_clean

    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    assert _is_clean(V, F, 0.0)
    assert not _is_clean(V, F, 1e-3)  # welding requested: MeshLab decides
    assert not _is_clean(V, np.array([[0, 1, 1], [1, 3, 2]]), 0.0)  # repeated corner
    assert not _is_clean(np.vstack([V, [[-0.0, 0.0, 0.0]]]), np.array([[4, 1, 2], [1, 3, 2], [0, 1, 3]]), 0.0)  # -0 == 0
    W = V.copy()
    W[3] = [0.5, 0.5, 0]  # face 1 collinear: zero area
    assert not _is_clean(W, F, 0.0)


def test_fast_path_duplicate_tests_match_a_full_sort():
    """The hashed duplicate-vertex and keyed duplicate-face tests agree with sorting whole rows."""
    from igl_slicer.intake import _has_duplicate_faces, _has_duplicate_vertices

    rng = np.random.default_rng(5)
    for _ in range(300):
        V = rng.integers(-2, 3, size=(int(rng.integers(2, 40)), 3)).astype(float)  # small grid: many repeats
        V[rng.random(V.shape) < 0.2] *= -0.0  # signed zeros are equal to zeros
        W = np.where(V == 0, 0.0, V)
        assert _has_duplicate_vertices(V) == (len(np.unique(W, axis=0)) < len(W))
        F = rng.integers(0, 9, size=(int(rng.integers(1, 30)), 3))
        assert _has_duplicate_faces(F, 9) == (len(np.unique(np.sort(F, axis=1), axis=0)) < len(F))
    F = np.array([[0, 1, 2], [2, 1, 3]])
    assert not _has_duplicate_faces(F, 3_000_000) and _has_duplicate_faces(np.vstack([F, [[3, 2, 1]]]), 3_000_000)


def test_a_pinch_stored_as_two_coincident_vertices_is_kept_apart(caplog):
    """Two sheets touching at one point, stored as two vertices (MeshLab's repair of a non-manifold
    vertex writes that): welding the copies would make the vertex non-manifold and the mesh be
    refused, so intake keeps them apart; a non-manifold vertex of the input is still refused."""
    from igl_slicer.examples import cylinder

    c = cylinder(n_around=16, n_rings=9, radius=10.0, height=40.0)
    V, F = np.array(c.V, dtype=np.float64), np.array(c.F)
    V[4] = V[12] = [0.0, 0.0, 0.0]  # the bottom ring pinched at its centre: one loop through the point twice
    with caplog.at_level(logging.WARNING, logger="igl_slicer.intake"):
        mesh = load_mesh((V, F))
    assert mesh.n_vertices == len(V) and mesh.report["duplicate_vertices"] == 0
    assert igl.is_vertex_manifold(mesh.F).all() and len(mesh.boundary_loops) == 2
    assert "unwelded seam" not in caplog.text  # the pinch is not a seam to weld
    welded = F.copy()
    welded[welded == 12] = 4  # the same pinch as one vertex in the file: non-manifold, refused
    with pytest.raises(NonManifoldError, match="non-manifold vertices"):
        load_mesh((np.delete(V, 12, axis=0), np.where(welded > 12, welded - 1, welded)))


# ------------------------------------------------------------------------------- T-junctions
def t_junction_ring(n=16):
    """A tube whose lower half has ``n`` vertices around and upper half ``2n``: the upper half's
    bottom ring holds the lower half's top ring and the midpoints of its edges, which no face
    below uses (a crack of T-junctions, as a mesh joined from parts refined differently has)."""
    from igl_slicer.examples import cylinder

    V, F, z, _ = cylinder(n, 4, height=1.5)
    top = np.flatnonzero(z == 1.5)
    ring = np.empty(2 * n, np.int64)
    ring[0::2], ring[1::2] = top, len(V) + np.arange(n)
    W, rings = [V, (V[top] + V[np.roll(top, -1)]) / 2], [ring]
    t = 2 * np.pi * np.arange(2 * n) / (2 * n)
    for j, h in enumerate((2.0, 2.5, 3.0)):
        W.append(np.c_[np.cos(t), np.sin(t), np.full(2 * n, h)])
        rings.append(len(V) + n + 2 * n * j + np.arange(2 * n))
    faces = [F]
    for r0, r1 in zip(rings[:-1], rings[1:]):
        faces += [np.c_[r0, np.roll(r0, -1), np.roll(r1, -1)], np.c_[r0, np.roll(r1, -1), r1]]
    return np.vstack(W), np.vstack(faces)


def undirected_faces(mesh):
    """The mesh's faces as sorted corner-coordinate tuples: the surface, whatever its numbering."""
    return sorted(tuple(sorted(map(tuple, mesh.V[f].round(12)))) for f in mesh.F)


def test_a_crack_of_t_junctions_is_closed_by_splitting_the_faces_it_runs_along():
    V, F = t_junction_ring(16)
    mesh = load_mesh((V, F))
    r = mesh.report
    # each of the 16 lower top edges holds one midpoint: its face becomes two, nothing moves
    assert r["split_t_junctions"] == 16 and mesh.n_faces == len(F) + 16 and mesh.n_vertices == len(V)
    np.testing.assert_array_equal(mesh.V, V)
    assert r["boundary_loops"] == 2
    E = np.sort(mesh.F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, per_edge = np.unique(E, axis=0, return_counts=True)
    assert per_edge.max() == 2 and (per_edge == 1).sum() == 16 + 32  # only the two end loops are open
    # the same surface whatever the numbering
    rng = np.random.default_rng(3)
    pv, pf = rng.permutation(len(V)), rng.permutation(len(F))
    inv = np.argsort(pv)
    shuffled = load_mesh((V[pv], np.roll(inv[F[pf]], 1, axis=1)))
    assert shuffled.report["split_t_junctions"] == 16
    assert undirected_faces(shuffled) == undirected_faces(mesh)


def test_a_single_t_junction_and_a_near_miss():
    """One face split on one side of an edge only leaves a 3-vertex crack loop of no area: it is
    closed, and the tube slices like the clean one. A vertex 1e-3 of the edge off it is a real gap:
    left alone (a third loop)."""
    from igl_slicer.examples import cylinder

    V, F, _, _ = cylinder(16, 7, height=3.0)
    f1 = 40
    u, v, w = F[f1]
    m = len(V)
    W = np.vstack([V, (V[u] + V[v]) / 2])
    G = np.vstack([np.delete(F, f1, axis=0), [[u, m, w], [m, v, w]]])
    mesh = load_mesh((W, G))
    assert mesh.report["split_t_junctions"] == 1 and mesh.report["boundary_loops"] == 2
    assert mesh.n_faces == len(F) + 2
    off = W.copy()
    off[m] += 1e-3 * np.linalg.norm(V[u] - V[v]) * np.cross(V[v] - V[u], [0, 0, 1]) / np.linalg.norm(np.cross(V[v] - V[u], [0, 0, 1]))
    near = load_mesh((off, G))
    assert near.report["split_t_junctions"] == 0 and near.report["boundary_loops"] == 3
    # a T-vertex 1e-9 of the edge from its end is on the edge too: joined (a sliver face closes it)
    end = W.copy()
    end[m] = V[u] + 1e-9 * (V[v] - V[u])
    at_end = load_mesh((end, G))
    assert at_end.report["split_t_junctions"] == 1 and at_end.report["boundary_loops"] == 2


def zipper_tube(below=2, above=3, side=1.0):
    """A square tube (walls ``side`` wide) whose lower half has ``below`` vertices per wall and upper
    half ``above``: at the seam z = 1 each side's vertices lie on the other side's edges, a crack no
    chain of boundary edges closes (two refinements that are not multiples of each other)."""
    def ring(k, z):
        s = np.arange(4 * k) / k  # position along the perimeter, in walls
        wall, t = np.floor(s).astype(int), s - np.floor(s)
        corner = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float) * side
        xy = corner[wall] + t[:, None] * (corner[(wall + 1) % 4] - corner[wall])
        return np.c_[xy, np.full(4 * k, float(z))]

    V, rows = [], []
    seam = {}
    for k, zs in ((below, (0.0, 0.5, 1.0)), (above, (1.0, 1.5, 2.0))):
        for z in zs:
            P = ring(k, z)
            idx = []
            for p in P:  # the seam's shared positions (the corners) are one vertex
                key = tuple(np.round(p, 12))
                if z == 1.0 and key in seam:
                    idx.append(seam[key])
                    continue
                V.append(p)
                idx.append(len(V) - 1)
                if z == 1.0:
                    seam[key] = idx[-1]
            rows.append(np.array(idx))
    F = []
    for r0, r1 in ((rows[0], rows[1]), (rows[1], rows[2]), (rows[3], rows[4]), (rows[4], rows[5])):
        F += [np.c_[r0, np.roll(r0, -1), np.roll(r1, -1)], np.c_[r0, np.roll(r1, -1), r1]]
    return np.array(V), np.vstack(F)


@pytest.mark.parametrize("below, above", [(2, 3), (3, 2), (4, 6)])
def test_a_zipper_of_t_junctions_on_both_sides_of_a_crack_is_closed(below, above):
    # each side's vertices lie on the other side's edges: split on both sides, the seam's edges pair up
    V, F = zipper_tube(below, above)
    mesh = load_mesh((V, F))
    corners_shared = 4 * np.gcd(below, above)
    assert mesh.report["split_t_junctions"] == 4 * (below + above) - 2 * corners_shared
    assert mesh.report["boundary_loops"] == 2 and mesh.n_vertices == len(V)
    np.testing.assert_array_equal(mesh.V, V)
    E = np.sort(mesh.F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, per_edge = np.unique(E, axis=0, return_counts=True)
    assert per_edge.max() == 2 and (per_edge == 1).sum() == 4 * (below + above)  # only the two end loops


def test_a_zipper_between_pieces_stored_with_their_own_vertices_is_welded_then_closed():
    # two objects of an OBJ, an STL, a triangle soup: the weld joins the pieces at the vertices they
    # share only (the square's corners), which pinched them together until the crack is closed; the
    # pinch was split apart again and the two pieces refused as two components
    V, F = zipper_tube(4, 6)
    soup_V, soup_F = V[F].reshape(-1, 3), np.arange(3 * len(F)).reshape(-1, 3)
    mesh = load_mesh((soup_V, soup_F))
    assert mesh.report["split_t_junctions"] == 24 and mesh.report["boundary_loops"] == 2
    assert mesh.n_vertices == len(V) and mesh.report["duplicate_vertices"] == len(soup_V) - len(V)

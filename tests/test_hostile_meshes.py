"""Hostile mesh inputs: a corpus built here, and fuzzing of every reader.

:data:`CORPUS` is one row per hostile input: ``(name, builder, expected, says)``. ``builder(folder)``
writes the input into ``folder`` and returns its path; ``expected`` is the named error class, or a
repair key of :data:`igl_slicer.intake.REPAIR_KEYS` whose count must be positive, or ``"clean"``
for an input that loads without repairs; ``says`` is a regex the error message must contain.
Every case runs under a hard time limit, so a reader that blocks (a FIFO) fails instead of hanging.

The fuzz tests feed ``load_mesh`` random bytes and valid files of every format mutated byte by
byte (flip, insert, delete, truncate); it must return a Mesh or raise a ``SlicerInputError``.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import signal
import stat
import struct
from pathlib import Path

import igl
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_intake import (
    cut_seam,
    fan,
    moebius,
    ply_header,
    write_obj,
    write_off,
    write_ply_ascii,
    write_ply_binary,
    write_ply_elements,
    write_stl_ascii,
    write_stl_binary,
)

from igl_slicer.errors import (
    BoundaryError,
    ComponentsError,
    ConfigError,
    CoordinateRangeError,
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
from igl_slicer.examples import cylinder
from igl_slicer.intake import REPAIR_KEYS, load_mesh

TIME_LIMIT_S = 10  # per corpus case; a 48-face tube loads in milliseconds


@contextlib.contextmanager
def hard_timeout(seconds: float):
    """Fail (instead of hanging) if the block runs longer than ``seconds`` (POSIX, main thread)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def expired(*_):
        raise TimeoutError(f"load_mesh took more than {seconds} s: it hangs")

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# ---------------------------------------------------------------- shapes (the tube: 32 vertices, 48 faces)
def float32_tube():
    """The tests' 8 x 4 tube (as tests/conftest.py's ``float32_tube``), float32-exact for binary STL."""
    V, F, _, _ = cylinder(8, 4, height=1.0)
    return V.astype(np.float32).astype(np.float64), F


V0, F0 = float32_tube()


def with_vertex(V, i, xyz):
    V = V.copy()
    V[i] = xyz
    return V


def with_index(F, f, k, value):
    F = F.copy()
    F[f, k] = value
    return F


def quads():
    return [[8 * i + j, 8 * i + (j + 1) % 8, 8 * (i + 1) + (j + 1) % 8, 8 * (i + 1) + j] for i in range(3) for j in range(8)]


def fin():
    """A fourth face on edge (0, 8): three faces share it."""
    return np.vstack([V0, [[2.0, 0.0, 1 / 6]]]), np.vstack([F0, [[0, 8, 32]]])


def bowtie():
    """Two cones touching apex to apex at vertex 0."""
    Va, Fa = fan(8, rim_z=1.0)
    Vb, Fb = fan(8, rim_z=-1.0)
    return np.vstack([Va, Vb[1:]]), np.vstack([Fa, np.where(Fb == 0, 0, Fb + 8)[:, ::-1]])


def two_tubes():
    V2, F2 = igl.cylinder(6, 3)
    return np.vstack([V0, V2 + [5.0, 0, 0]]), np.vstack([F0, F2 + len(V0)])


def seam_opened(gap):
    """The tube cut along column 0, the seam's second copy moved by ``gap``: one boundary loop."""
    F2, seam = cut_seam(F0)
    return np.vstack([V0, V0[seam] + gap]), F2


# ---------------------------------------------------------------- byte builders
def put(name, data):
    """A builder writing ``data`` (bytes or str) to ``folder/name``."""

    def build(folder: Path) -> Path:
        path = folder / name
        path.write_bytes(data.encode() if isinstance(data, str) else data)
        return path

    return build


def via(writer, name, V, F, **kw):
    return lambda folder: writer(folder / name, V, F, **kw)


def npz(name, **arrays):
    def build(folder: Path) -> Path:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return put(name, buf.getvalue())(folder)

    return build


def edited(writer, name, edit, V=V0, F=F0):
    """A valid file from ``writer``, then ``edit(bytes) -> bytes``."""

    def build(folder: Path) -> Path:
        path = writer(folder / name, V, F)
        path.write_bytes(edit(path.read_bytes()))
        return path

    return build


def special(name, make):
    def build(folder: Path) -> Path:
        path = folder / name
        make(path)
        return path

    return build


def symlink_loop(path: Path) -> None:
    os.symlink(path.with_name("other.obj"), path)
    os.symlink(path, path.with_name("other.obj"))


def link_to_tube(path: Path) -> None:
    write_obj(path.with_name("real_tube.obj"), V0, F0)
    os.symlink(path.with_name("real_tube.obj"), path)


def stl_header_solid(folder: Path) -> Path:
    """A binary STL whose 80-byte header starts with 'solid', as some exporters write it."""
    path = write_stl_binary(folder / "solid_header.stl", V0, F0)
    path.write_bytes(b"solid exported by a CAD tool".ljust(80) + path.read_bytes()[80:])
    return path


def off_text(V, F, counts=None):
    counts = counts or f"{len(V)} {len(F)} 0"
    rows = [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + [f"3 {a} {b} {c}" for a, b, c in F.tolist()]
    return f"OFF\n{counts}\n" + "\n".join(rows) + "\n"


def ply_ascii_text(V, F, nv=None, nf=None):
    body = [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + [f"3 {a} {b} {c}" for a, b, c in F.tolist()]
    head = ply_header("ascii", len(V) if nv is None else nv, len(F) if nf is None else nf)
    return head + ("\n".join(body) + "\n").encode()


def replace_line(text: str, i: int, line: str) -> str:
    lines = text.split("\n")
    lines[i] = line
    return "\n".join(lines)


TUBE_OBJ = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V0.tolist()) + "".join(
    f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F0.tolist()
)
PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4
DUP_V = np.vstack([V0, V0[5]])  # vertex 32 duplicates vertex 5; two faces use the copy
DUP_F = np.where((np.arange(len(F0))[:, None] < 2) & (F0 == 5), 32, F0)
TWO_V, TWO_F = two_tubes()
FIN_V, FIN_F = fin()
BOW_V, BOW_F = bowtie()
MOE_V, MOE_F = moebius()
ICO_V, ICO_F = igl.icosahedron()
SEAM_V, SEAM_F = seam_opened(1e-4)
FLIP_F = np.vstack([F0[:5], F0[5:6, ::-1], F0[6:]])
NULL_V = np.vstack([V0, 0.5 * (V0[0] + V0[1])])  # on boundary edge (0, 1): the sliver has zero area
NULL_F = np.vstack([F0, [[1, 32, 0], [0, 0, 1]]])

# ================================================================= the corpus
# (name, builder, expected error class | repair key | "clean", message regex)
CORPUS = [
    # --- coordinates
    ("obj NaN vertex", via(write_obj, "nan.obj", with_vertex(V0, 3, [np.nan, 0, 0]), F0), NonFiniteVertexError, r"vertices \[3\]"),
    ("off inf vertex", via(write_off, "inf.off", with_vertex(V0, 7, [0, np.inf, 0]), F0), NonFiniteVertexError, r"vertices \[7\]"),
    ("ply-ascii NaN vertex", via(write_ply_ascii, "nan.ply", with_vertex(V0, 0, [np.nan] * 3), F0), NonFiniteVertexError, r"\[0\]"),
    ("ply-binary -inf vertex", via(write_ply_binary, "inf.ply", with_vertex(V0, 31, [0, 0, -np.inf]), F0), NonFiniteVertexError, r"\[31\]"),
    ("stl-binary NaN corner", via(write_stl_binary, "nan.stl", with_vertex(V0, 9, [np.nan] * 3), F0), NonFiniteVertexError, "NaN"),
    ("npz inf vertex", npz("inf.npz", V=with_vertex(V0, 4, [np.inf] * 3), F=F0), NonFiniteVertexError, r"\[4\]"),
    ("ply-binary coordinate 6e293 (fuzzer find)", via(write_ply_binary, "huge.ply", with_vertex(V0, 30, [0, -1, -6.4e293]), F0), CoordinateRangeError, r"beyond 1e\+15 mesh units \(first vertices \[30\]"),
    ("obj coordinate 1e16", put("far.obj", TUBE_OBJ.replace("v ", "v 1e16 0 0 # ", 1)), CoordinateRangeError, r"vertices \[0\]"),
    ("npz complex vertices", npz("cplx.npz", V=V0.astype(complex), F=F0), MeshFormatError, "real numbers"),
    ("npz V with 2 columns", npz("flat.npz", V=V0[:, :2], F=F0), MeshFormatError, r"shape \(n, 3\)"),
    # --- indices
    ("obj index past the end", via(write_obj, "oob.obj", V0, with_index(F0, 2, 1, 99)), FaceIndexError, r"outside 0\.\.31 \(first faces \[2\]"),
    ("off index past the end", put("oob.off", off_text(V0, with_index(F0, 40, 0, 32))), FaceIndexError, r"first faces \[40\]"),
    ("ply-binary index past the end", via(write_ply_binary, "oob.ply", V0, with_index(F0, 0, 2, 1 << 30)), FaceIndexError, r"\[0\]"),
    ("off negative index", put("neg.off", off_text(V0, with_index(F0, 11, 2, -3))), FaceIndexError, r"first faces \[11\]"),
    ("obj relative index before the first vertex", put("rel.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n"), FaceIndexError, r"first faces \[0\]"),
    ("obj index 0", put("zero.obj", TUBE_OBJ.replace("f 1 ", "f 0 ", 1)), FaceIndexError, "start at 1"),
    ("obj index too large for int64", put("huge.obj", TUBE_OBJ + "f 1 2 99999999999999999999999\n"), MeshFileError, "out-of-range"),
    ("npz uint64 index past int64", npz("u64.npz", V=V0, F=F0.astype(np.uint64) + np.uint64(2**63)), FaceIndexError, "far outside 0..31"),
    ("npz float indices", npz("float.npz", V=V0, F=F0 + 0.5), MeshFormatError, "non-integer"),
    # --- faces that are not triangles
    ("obj quads", via(write_obj, "quads.obj", V0, F0, polys=quads()), NonTriangleFaceError, r"24 of 24"),
    ("off pentagon", via(write_off, "penta.off", V0, F0, polys=F0.tolist()[:3] + [[0, 1, 2, 10, 9]] + F0.tolist()[3:]), NonTriangleFaceError, r"faces \[3\] have 5"),
    ("ply-ascii quads", via(write_ply_ascii, "quads.ply", V0, F0, polys=quads()), NonTriangleFaceError, "24 of 24"),
    ("ply-binary one quad", via(write_ply_binary, "quad.ply", V0, F0, arity=np.r_[np.full(6, 3), 4, np.full(41, 3)]), NonTriangleFaceError, "face 6 has 4"),
    ("stl-ascii four-corner loop", via(write_stl_ascii, "quad.stl", V0, F0, loops=[V0[f].tolist() + ([V0[30].tolist()] if i == 2 else []) for i, f in enumerate(F0)]), NonTriangleFaceError, r"\[2\] have 4"),
    ("npz F with 4 columns", npz("quad.npz", V=V0, F=np.zeros((3, 4), dtype=int)), NonTriangleFaceError, "4 columns"),
    # --- empty, header-only, truncated, wrong counts
    ("obj empty", put("empty.obj", b""), MeshFileError, "empty"),
    ("stl whitespace only", put("blank.stl", " \n\t\n"), MeshFileError, "empty"),
    ("obj vertices only", put("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"), DegenerateMeshError, "3 vertices and no faces"),
    ("ply header only", put("head.ply", ply_header("ascii", 32, 48)), MeshFileError, "declares 32 vertex records but the file holds 0"),
    ("off header only", put("head.off", "OFF\n"), MeshFileError, "no 'vertices faces edges' counts"),
    ("stl-binary header only", put("head.stl", b"\0" * 80 + struct.pack("<I", 48)), MeshFileError, "declaring 48 triangles needs 2484 bytes .* 84 bytes: it is truncated"),
    ("stl-binary truncated", edited(write_stl_binary, "cut.stl", lambda b: b[:-77]), MeshFileError, "truncated"),
    ("ply-binary truncated", edited(write_ply_binary, "cut.ply", lambda b: b[:-100]), MeshFileError, "declares 48 faces but the file holds 40"),
    ("stl-ascii truncated", edited(write_stl_ascii, "cut.stl", lambda b: b[: len(b) // 2]), MeshFileError, "ends inside a facet"),
    ("off truncated", edited(write_off, "cut.off", lambda b: b[: len(b) // 2]), MeshFileError, "declares 32 vertices and 48 faces"),
    ("ply vertex count too large", put("count.ply", ply_ascii_text(V0, F0, nv=40)), MeshFileError, "declares 48 face records but the file holds 40"),
    ("ply negative count", put("negc.ply", ply_ascii_text(V0, F0, nf=-1)), MeshFileError, "declares -1 face records, a negative count"),
    ("ply-binary negative face count", edited(write_ply_binary, "negc.ply", lambda b: b.replace(b"element face 48", b"element face -1")), MeshFileError, "negative count"),
    ("off vertex count too small", put("count.off", off_text(V0, F0, counts="30 48 0")), MeshFileError, "corner counts contain non-integer"),
    ("off negative count", put("negc.off", off_text(V0, F0, counts="-3 48 0")), MeshFileError, "declares -3 vertices"),
    ("off huge declared counts", put("huge.off", off_text(V0, F0, counts=f"32 {10**12} 0")), MeshFileError, "1000000000000 faces but the file holds only 80"),
    ("ply-binary huge declared count", edited(write_ply_binary, "huge.ply", lambda b: b.replace(b"vertex 32", b"vertex 1000000000000000000")), MeshFileError, "only 1392 bytes follow"),
    ("stl-binary count 2**32-1", put("huge.stl", b"\0" * 80 + struct.pack("<I", 2**32 - 1) + b"\0" * 50), MeshFileError, "declaring 4294967295 triangles"),
    ("off face row with 2 indices", put("short.off", replace_line(off_text(V0, F0), 34 + 5, "3 5 6")), MeshFileError, r"face 5 is '3 5 6', 2 indices where its count says 3 \(first faces \[5\]\)"),
    ("ply-ascii face row with 4 indices", put("long.ply", ply_ascii_text(V0, F0).replace(b"\n3 0 1 9\n", b"\n3 0 1 9 8\n")), MeshFileError, r"face 0 is '3 0 1 9 8', 4 indices where its count says 3"),
    ("obj faces without vertices", put("noverts.obj", "f 1 2 3\n"), DegenerateMeshError, r"1 faces but no vertices"),
    ("obj ragged vertex row", put("ragged.obj", replace_line(TUBE_OBJ, 4, "v 0.5 0.5")), MeshFileError, "vertex 4 is not three numbers"),
    ("off ragged vertex row", put("ragged.off", replace_line(off_text(V0, F0), 3, "0.5 0.25")), MeshFileError, "vertex 1 is not three numbers"),
    ("ply unknown property type", put("type.ply", ply_ascii_text(V0, F0).replace(b"double x", b"quad x")), MeshFileError, "unknown type 'quad'"),
    ("ply incomplete element line", put("elem.ply", ply_ascii_text(V0, F0).replace(b"element vertex 32", b"element vertex")), MeshFileError, "header line 4 .* is incomplete"),
    # --- topology
    ("non-manifold edge (fin)", via(write_obj, "fin.obj", FIN_V, FIN_F), NonManifoldError, r"edges \(0, 8\)"),
    ("bowtie vertex", via(write_off, "bowtie.off", BOW_V, BOW_F), NonManifoldError, r"non-manifold vertices.*\[0\]"),
    ("Moebius strip", via(write_ply_ascii, "moebius.ply", MOE_V, MOE_F), NonOrientableError, "not orientable"),
    ("closed sphere (no boundary)", via(write_stl_binary, "sphere.stl", ICO_V.astype(np.float32).astype(float), ICO_F), BoundaryError, "closed"),
    ("unwelded seam", via(write_off, "seam.off", SEAM_V, SEAM_F), BoundaryError, r"8 of its vertices lie within 0\.000173 .*unwelded seam.*weld_tolerance=0\.0004 \(CLI: --weld-tolerance 0\.0004"),
    ("two components", via(write_ply_binary, "two.ply", TWO_V, TWO_F), ComponentsError, r"2 connected components \(48, 24\).*faces \[48\].*--keep-largest"),
    ("tube squashed to 1e-9 of its height (a circle)", via(write_obj, "squashed.obj", V0 * [1, 1, 1e-9], F0), DegenerateMeshError, r"collapsed to a curve or a point.*48 of 48 faces .*spans \(2, 2, 1e-09\)"),
    ("all faces zero-area", put("line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n"), DegenerateMeshError, "no faces are left"),
    # --- repaired, and counted
    ("duplicate faces", via(write_obj, "dupf.obj", V0, np.vstack([F0, F0[3][[1, 2, 0]], F0[10][::-1]])), "duplicate_faces", None),
    ("zero-area faces", via(write_ply_ascii, "null.ply", NULL_V, NULL_F), "null_faces", None),
    ("unreferenced vertex", via(write_off, "unref.off", np.vstack([V0, [[7.0, 7, 7]]]), F0), "unreferenced_vertices", None),
    ("duplicate vertex", via(write_ply_binary, "dupv.ply", DUP_V, DUP_F), "duplicate_vertices", None),
    ("one flipped face", via(write_obj, "flip.obj", V0, FLIP_F), "reoriented_faces", None),
    ("non-UTF-8 OBJ (latin-1 comment, group, material)", put("latin1.obj", b"# caf\xe9 \xff\xfe\ng pi\xe8ce\nusemtl m\xe9tal\n" + TUBE_OBJ.encode()), "clean", None),
    ("CRLF and byte-order mark", put("dos.obj", b"\xef\xbb\xbf" + TUBE_OBJ.replace("\n", "\r\n").encode()), "clean", None),
    ("binary STL whose header starts with 'solid'", stl_header_solid, "clean", None),
    ("obj comments after every record", put("comment.obj", TUBE_OBJ.replace("\n", "  # from CAD\n")), "clean", None),
    ("ply-binary faces before vertices, an edge element between", lambda d: write_ply_elements(d / "order.ply", V0, F0, ("face", "edge", "vertex")), "clean", None),
    # --- not a mesh file
    ("text file named .stl", put("notes.stl", "hello, these are my notes\n" * 30), MeshFileError, r"the file is text \(it starts with 'hello, these"),
    ("PNG renamed .ply", put("image.ply", PNG), MeshFileError, "PNG image"),
    ("random binary named .stl", put("noise.stl", np.random.default_rng(0).bytes(1000)), MeshFileError, "not a valid STL: binary data"),
    ("npz without V and F", npz("keys.npz", vertices=V0, faces=F0), MeshFileError, "needs arrays 'V'"),
    ("npz holding a pickled object", npz("pickle.npz", V=np.array([{}], dtype=object), F=F0), MeshFileError, "could not read it as npz"),
    ("unsupported extension", put("mesh.3mf", b"PK\x03\x04"), MeshFileError, "unsupported file type '.3mf'"),
    # --- not a regular file
    ("a directory", special("folder.obj", lambda p: p.mkdir()), MeshFileError, "is a directory, not a regular mesh file"),
    ("a FIFO", special("pipe.stl", os.mkfifo), MeshFileError, r"is a named pipe \(FIFO\)"),
    ("a symlink loop", special("loop.obj", symlink_loop), MeshFileError, "symlink loop"),
    ("a dangling symlink", special("dangling.obj", lambda p: os.symlink(p.with_name("gone.obj"), p)), MeshFileError, "no such file"),
    ("a symlink to a good file", special("link.obj", link_to_tube), "clean", None),
]  # fmt: skip


@pytest.mark.parametrize("name, build, expected, says", CORPUS, ids=[row[0] for row in CORPUS])
def test_hostile_input(tmp_path, name, build, expected, says):
    path = build(tmp_path)
    with hard_timeout(TIME_LIMIT_S):
        if isinstance(expected, type):
            with pytest.raises(expected) as err:
                load_mesh(path)
            assert type(err.value) is expected  # the named class itself, not a sibling or the base
            message = str(err.value)
            assert path.name in message  # says where
            assert re.search(says, message), message
        else:
            mesh = load_mesh(path)
            repairs = {k: mesh.report[k] for k in REPAIR_KEYS if mesh.report[k]}
            if expected == "clean":
                assert repairs == {}
            else:
                assert repairs.get(expected, 0) > 0, repairs  # a side effect may be counted too
            assert mesh.n_faces > 0 and len(mesh.boundary_loops) >= 2


def test_corpus_topology_and_self_intersections_match_libigl_and_meshlab(tmp_path):
    """On every corpus mesh that gets past the raw checks and cleanup, the numpy topology checks
    give libigl's verdicts, and the self-intersection report (numpy proof or MeshLab) is MeshLab's."""
    import pymeshlab as ml

    from igl_slicer import intake, readers

    compared = 0
    for i, (name, build, _, _) in enumerate(CORPUS):
        folder = tmp_path / str(i)
        folder.mkdir()
        try:
            path = build(folder)
            V, F, _ = readers.read_mesh_file(path)
            intake.check_arrays(V, F, name)
            V, F = intake._clean(V, F, 0.0, dict.fromkeys(REPAIR_KEYS, 0) | {"input_faces": len(F)}, name)
        except (SlicerInputError, OSError):
            continue
        he = intake._HalfEdges(F, len(V))
        assert he.edge_manifold() == bool(igl.is_edge_manifold(F)[0]), name
        if not he.edge_manifold():
            continue
        ok = intake._vertex_manifold(he)
        assert np.array_equal(ok[: F.max() + 1], np.asarray(igl.is_vertex_manifold(F), dtype=bool).reshape(-1)), name
        count, labels = intake._face_components(he)
        assert count == igl.facet_components(F)[0], name
        compared += 1
        if ok.all() and count == 1 and intake._coherent(F, len(V)):
            found = intake._boundary_loops(he)
            assert found is not None and found[0] == len(igl.boundary_loop_all(F)), name
            report = {}
            intake._report_self_intersections(V, F, report, name, he)
            ms = ml.MeshSet()
            ms.add_mesh(ml.Mesh(vertex_matrix=V, face_matrix=F))
            ms.compute_selection_by_self_intersections_per_face()
            assert report["self_intersecting_faces"] == int(ms.current_mesh().face_selection_array().sum()), name
    assert compared >= 10


def test_corpus_covers_every_format_and_many_cases():
    assert len(CORPUS) >= 40
    names = " ".join(row[0] for row in CORPUS)
    for fmt in ("obj", "off", "ply-ascii", "ply-binary", "stl-ascii", "stl-binary", "npz"):
        assert fmt in names, fmt


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_character_device_as_input_is_refused(tmp_path, device):
    if not os.path.exists(device) or not stat.S_ISCHR(os.stat(device).st_mode):
        pytest.skip(f"{device} is not a character device here")
    link = tmp_path / "dev.stl"
    os.symlink(device, link)  # give it a mesh extension
    with hard_timeout(TIME_LIMIT_S), pytest.raises(MeshFileError, match="is a character device"):
        load_mesh(link)


# ================================================================= weld_tolerance, every format
WRITERS = {
    "obj": (write_obj, ".obj"),
    "off": (write_off, ".off"),
    "ply-ascii": (write_ply_ascii, ".ply"),
    "ply-binary": (write_ply_binary, ".ply"),
    "stl-binary": (write_stl_binary, ".stl"),
    "stl-ascii": (write_stl_ascii, ".stl"),
    "npz": (lambda p, V, F: (np.savez(p, V=V, F=F), p)[1], ".npz"),
}


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_the_suggested_weld_tolerance_welds_the_seam(tmp_path, fmt):
    """The unwelded-seam message names a tolerance; loading with it gives the welded tube."""
    writer, suffix = WRITERS[fmt]
    path = writer(tmp_path / f"seam{suffix}", SEAM_V, SEAM_F)
    with pytest.raises(BoundaryError, match=r"unwelded seam.*--weld-tolerance") as err:
        load_mesh(path)
    tol = float(re.search(r"weld_tolerance=([0-9.e+-]+)", str(err.value)).group(1))
    assert 1.7e-4 < tol <= 1e-3  # the gap is 1e-4 per coordinate, 1.73e-4 mesh units
    mesh = load_mesh(path, weld_tolerance=tol)
    assert mesh.report["merged_close_vertices"] == 4 and len(mesh.boundary_loops) == 2
    assert mesh.n_vertices == 32 and mesh.n_faces == 48
    np.testing.assert_allclose(np.sort(mesh.V, axis=0), np.sort(V0, axis=0), atol=2e-4)
    with pytest.raises(BoundaryError):  # too small a tolerance leaves the seam open
        load_mesh(path, weld_tolerance=1e-6)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "wide", True, [1e-3]])
def test_weld_tolerance_is_validated(bad):
    with pytest.raises(ConfigError, match=r"weld_tolerance .*--weld-tolerance"):
        load_mesh((V0, F0), weld_tolerance=bad)


def test_weld_tolerance_zero_and_none_merge_exact_duplicates_only():
    V, F = seam_opened(0.0)
    for tol in (None, 0, 0.0):
        mesh = load_mesh((V, F), weld_tolerance=tol)
        assert mesh.report["duplicate_vertices"] == 4 and mesh.report["merged_close_vertices"] == 0


# ================================================================= fuzzing
SEEDS: dict[str, tuple[bytes, str]] = {}


def _seed_files(folder: Path) -> dict[str, tuple[bytes, str]]:
    if not SEEDS:
        for fmt, (writer, suffix) in WRITERS.items():
            SEEDS[fmt] = (writer(folder / f"seed-{fmt}{suffix}", V0, F0).read_bytes(), suffix)
    return SEEDS


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    _seed_files(folder)
    return folder


def must_load_or_name(path: Path) -> str:
    """``load_mesh(path)`` returns a valid Mesh or raises a SlicerInputError, within 5 s."""
    with hard_timeout(5):
        try:
            mesh = load_mesh(path)
        except SlicerInputError as err:
            assert str(err)
            return type(err).__name__
    assert mesh.V.ndim == 2 and mesh.V.shape[1] == 3 and np.isfinite(mesh.V).all()
    assert mesh.F.shape[1] == 3 and mesh.F.min() >= 0 and mesh.F.max() < mesh.n_vertices
    return "loaded"


def mutate(data: bytes, edits) -> bytes:
    buf = bytearray(data)
    for op, where, payload in edits:
        i = min(int(where * len(buf)), max(len(buf) - 1, 0))
        if op == "flip" and buf:
            buf[i] ^= payload[0] or 0x20
        elif op == "set" and buf:
            buf[i] = payload[0]
        elif op == "digit" and buf:  # text formats break in more interesting ways through digits
            buf[i] = b"0123456789-.e \n"[payload[0] % 15]
        elif op == "insert":
            buf[i:i] = payload
        elif op == "delete":
            del buf[i : i + len(payload)]
        elif op == "truncate":
            del buf[i:]
    return bytes(buf)


EDITS = st.lists(
    st.tuples(
        st.sampled_from(["flip", "set", "digit", "insert", "delete", "truncate"]),
        st.floats(0, 1),
        st.binary(min_size=1, max_size=12),
    ),
    min_size=1,
    max_size=6,
)
FUZZ = settings(
    max_examples=150,
    deadline=3000,  # ms per example; the hard timeout above catches a hang hypothesis would wait on
    derandomize=True,  # the same examples every run: the suite stays deterministic
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    database=None,
)


@pytest.mark.parametrize("fmt", list(WRITERS))
@FUZZ
@given(edits=EDITS)
def test_fuzz_mutated_files(fuzz_dir, fmt, edits):
    data, suffix = SEEDS[fmt]
    path = fuzz_dir / f"mutated-{fmt}{suffix}"
    path.write_bytes(mutate(data, edits))
    must_load_or_name(path)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".npz"])
@settings(FUZZ, max_examples=100)
@given(
    blob=st.one_of(
        st.binary(max_size=600),
        st.text(alphabet="vf0123456789 .-e/\n#", max_size=400).map(str.encode),
        st.binary(max_size=300).map(lambda b: b"solid x\n" + b),
        st.binary(max_size=300).map(lambda b: b"ply\nformat binary_little_endian 1.0\n" + b),
        st.binary(max_size=300).map(lambda b: b"OFF\n" + b),
        st.binary(max_size=300).map(lambda b: b"PK\x03\x04" + b),
    )
)
def test_fuzz_random_bytes(fuzz_dir, suffix, blob):
    path = fuzz_dir / f"random{suffix}"
    path.write_bytes(blob)
    must_load_or_name(path)


def test_mutate_covers_every_edit():
    data = b"abcdef"
    assert mutate(data, [("truncate", 0.5, b"x")]) == b"abc"
    assert mutate(data, [("insert", 0.0, b"XY")]) == b"XYabcdef"
    assert mutate(data, [("delete", 0.0, b"12")]) == b"cdef"
    assert mutate(data, [("set", 1.0, b"Z")]) == b"abcdeZ"
    assert mutate(b"", [("flip", 0.5, b"\x01"), ("set", 0.2, b"x")]) == b""

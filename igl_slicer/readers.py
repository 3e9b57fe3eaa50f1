"""Mesh files read as they are: OBJ, STL (binary or ASCII), PLY (ASCII or binary), OFF and npz.

Step 1 of the intake (:mod:`igl_slicer.intake` cleans and validates what is read here).
:func:`read_mesh_file` picks the reader by the file extension and checks that the content
matches it: a PNG renamed ``.obj`` is a :class:`~igl_slicer.errors.MeshFileError`, not a parser
traceback. Only regular files are read, so a FIFO or ``/dev/zero`` cannot hang the run. Faces
are parsed by our own vectorised readers, which reject polygons with the index of the first
offending face; the library readers would triangulate them without a word. STL triangle soups
are welded at read time by exact position; that is how STL stores a mesh, not a repair.
Every failure is a named :class:`~igl_slicer.errors.SlicerInputError` that says what is wrong,
where and what to do.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np

from .errors import FaceIndexError, MeshFileError, NonTriangleFaceError, SlicerInputError, first_indices
from .files import read_regular_file
from .mesh import TRIANGULATE_HINT, coerce_arrays, reject_polygons

#: File extensions :func:`read_mesh_file` understands, with the format they must contain.
SUPPORTED_EXTENSIONS: dict[str, str] = {".obj": "OBJ", ".stl": "STL", ".ply": "PLY", ".off": "OFF", ".npz": "npz"}

def read_mesh_file(path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Read a mesh file without cleaning it.

    Parameters
    ----------
    path : str or os.PathLike
        ``.obj``, ``.stl`` (binary or ASCII), ``.ply`` (ASCII, binary little or big endian),
        ``.off`` or ``.npz`` (arrays ``V``, ``F``, optional scalar ``units``).

    Returns
    -------
    V : (n, 3) float64
        Vertex positions as stored (STL soups welded by exact position, first occurrence first).
    F : (m, 3) int64
        0-based triangle indices, not yet range-checked.
    info : dict
        ``format`` and, where applicable, ``stl_welded_vertices`` or ``units``.

    Raises
    ------
    MeshFileError
        The file is missing, empty, truncated, of an unsupported type, or its content does not
        match its extension.
    NonTriangleFaceError
        A face has other than three corners (reported with the first offending face index).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise MeshFileError(
            f"{path}: unsupported file type {ext or '(no extension)'!r}; "
            f"save the mesh as one of {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    data = read_regular_file(path, "mesh", MeshFileError)
    if data.startswith(b"\xef\xbb\xbf"):  # UTF-8 byte-order mark of some text exporters
        data = data[3:]
    if not data.strip():
        raise MeshFileError(f"{path}: the file is empty ({len(data)} bytes); export the mesh again")
    kind = _sniff(data)
    expected = SUPPORTED_EXTENSIONS[ext]
    # unrecognised content goes to the reader, which says what is wrong with it
    lenient = {"OBJ": ("text",), "STL": ("text", "binary data")}.get(expected, ())
    if not kind.startswith(expected) and kind not in lenient:
        raise MeshFileError(
            f"{path}: the extension says {expected} but the content looks like {_article(kind)}; "
            "rename the file to match its content or export it again"
        )
    reader = {"OBJ": _read_obj, "STL": _read_stl, "PLY": _read_ply, "OFF": _read_off, "npz": _read_npz}[expected]
    try:
        V, F, info = reader(data, path)
    except SlicerInputError:
        raise
    except (
        ValueError, TypeError, IndexError, OverflowError, KeyError, EOFError, OSError, NotImplementedError,
        zipfile.BadZipFile,
    ) as err:  # NotImplementedError: zip compression methods or versions the zipfile module lacks
        raise MeshFileError(
            f"{path}: could not read it as {expected} ({type(err).__name__}: {err}); "
            "the file is probably truncated or corrupt: export it again"
        ) from None
    return V, F, info


# ====================================================================== sniffing
def _sniff(data: bytes) -> str:
    """A short description of what ``data`` contains (``"OBJ"``, ``"STL (binary)"``, ``"a PNG image"``...)."""
    head = data[:4096]
    magic = {
        b"\x89PNG": "a PNG image",
        b"\xff\xd8\xff": "a JPEG image",
        b"GIF8": "a GIF image",
        b"%PDF": "a PDF document",
        b"\x1f\x8b": "a gzip archive",
        b"PK\x03\x04": "npz (zip archive)",
        b"PK\x05\x06": "npz (zip archive)",
        b"\x93NUMPY": "a raw .npy array",
    }
    for prefix, what in magic.items():
        if head.startswith(prefix):
            return what
    if head.startswith(b"ply") and head[3:4] in (b"\n", b"\r"):
        return "PLY"
    stripped = head.lstrip()
    if _binary_stl_count(data) is not None and not (_is_text(head) and stripped[:5].lower() == b"solid"):
        return "STL (binary)"
    if b"\x00" in head:
        return "binary data" if not stripped[:5].lower() == b"solid" else "STL (binary, wrong size)"
    if re.match(rb"(ST)?C?N?4?n?OFF\b", stripped):
        return "OFF"
    if stripped[:5].lower() == b"solid":
        return "STL (ASCII)"
    if re.search(rb"(?m)^\s*[vf][ \t]", head):
        return "OBJ"
    return "text"


_PRINTABLE = frozenset(range(32, 127)) | {9, 10, 12, 13}


def _is_text(head: bytes) -> bool:
    """Mostly printable ASCII (>= 95 % of the first bytes) and no NUL: a text file, not binary data."""
    if not head or b"\x00" in head:
        return False
    printable = sum(b in _PRINTABLE for b in head[:4096])
    return printable >= 0.95 * min(len(head), 4096)


def _first_line(data: bytes, width: int = 40) -> str:
    line = data.lstrip()[:200].splitlines()[0] if data.strip() else b""
    text = line.decode("latin-1")
    return repr(text[:width] + ("..." if len(text) > width else ""))


def _article(kind: str) -> str:
    if kind.startswith(("a ", "an ")):
        return kind
    return f"an {kind} file" if kind[0] in "AEIOU" else f"a {kind} file"


# ====================================================================== readers
def _lines(data: bytes) -> list[str]:
    text = data.decode("latin-1")
    if "\\\n" in text or "\\\r\n" in text:
        text = text.replace("\\\r\n", " ").replace("\\\n", " ")
    return text.splitlines()


def _to_float(rows: list[list[str]], what: str, path: Path) -> np.ndarray:
    try:
        return np.array(rows, dtype=np.float64).reshape(len(rows), 3)
    except ValueError:
        bad = next(i for i, r in enumerate(rows) if len(r) != 3 or not _all_float(r))
        raise MeshFileError(
            f"{path}: {what} {bad} is not three numbers ({' '.join(rows[bad]) or 'empty'!r}); "
            "the file is corrupt: export it again"
        ) from None


def _all_float(tokens) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return True


def _to_int(tokens: list[str], path: Path, what: str) -> np.ndarray:
    try:
        return np.array(tokens, dtype=np.int64)
    except (ValueError, OverflowError):
        raise MeshFileError(
            f"{path}: {what} contain non-integer or out-of-range indices; the file is corrupt: export it again"
        ) from None


def _count(token: str, what: str, path: Path) -> int:
    """A record count from a PLY/OFF header: a non-negative integer, or a named error."""
    try:
        n = int(token)
    except ValueError:
        raise MeshFileError(f"{path}: the header's {what} count {token!r} is not an integer; the file is corrupt: export it again") from None
    if n < 0:
        raise MeshFileError(f"{path}: the header declares {n} {what}, a negative count; the file is corrupt: export it again")
    return n


def _reject_short_rows(rows, bad: np.ndarray, indices, path, fmt: str, form: str) -> None:
    """A :class:`MeshFileError` naming the face rows ``bad``, whose number of tokens is wrong: the
    count says 3 corners but the row holds fewer (or, in a PLY, more) indices. ``indices``: the
    number of indices in each row, if known; ``form``: what a face row holds."""
    if not bad.any():
        return
    at = np.flatnonzero(bad)
    first = int(at[0])
    row = " ".join(rows[first])
    held = "" if indices is None else f", {max(int(indices[first]), 0)} indices where its count says 3"
    raise MeshFileError(
        f"{path}: {at.size} of {bad.size} {fmt} face rows have the wrong number of values: face {first} is "
        f"{row[:60]!r}{held} (first faces {first_indices(at)}); a face row holds {form}: "
        "the file is corrupt or was cut, export it again"
    )


def _read_obj(data: bytes, path: Path):
    if b"#" in data:  # a comment runs to the end of its line, also after a 'v' or 'f' record
        lines = [ln.split("#", 1)[0].strip() for ln in _lines(data)]
    else:
        lines = [ln.strip() for ln in _lines(data)]
    kind = np.fromiter(
        (1 if ln[:2] in ("v ", "v\t") else 2 if ln[:2] in ("f ", "f\t") else 0 for ln in lines),
        dtype=np.int8,
        count=len(lines),
    )
    v_at = np.flatnonzero(kind == 1)
    f_at = np.flatnonzero(kind == 2)
    if v_at.size == 0 and f_at.size == 0:
        raise MeshFileError(f"{path}: no 'v' or 'f' records: this is not an OBJ mesh, or it is empty")
    rows = [lines[i].split()[1:4] for i in v_at]
    V = _to_float(rows, "vertex", path) if rows else np.zeros((0, 3))
    faces = [lines[i].split()[1:] for i in f_at]
    arity = np.fromiter(map(len, faces), dtype=np.int64, count=len(faces))
    reject_polygons(arity, path, "OBJ")
    raw = _to_int([tok.split("/", 1)[0] for face in faces for tok in face], path, "faces").reshape(-1, 3)
    if (raw == 0).any():
        bad = (raw == 0).any(axis=1)
        raise FaceIndexError(
            f"{path}: {int(bad.sum())} faces use index 0 (first faces {first_indices(bad)}); "
            "OBJ indices start at 1: the file is corrupt, export it again"
        )
    F = raw - 1
    neg = raw < 0
    if neg.any():  # relative indices count back from the vertices defined so far
        defined = np.cumsum(kind == 1)[f_at]
        F = np.where(neg, defined[:, None] + raw, F)
    return V, F, {"format": "obj"}


def _read_off(data: bytes, path: Path):
    lines = [ln.split("#", 1)[0].split() for ln in _lines(data)]
    lines = [t for t in lines if t]
    header = lines[0]
    tag = header[0]
    if "4" in tag or "n" in tag:
        raise MeshFileError(f"{path}: {tag} files (4-D or n-D vertices) are not supported; export a 3-D OFF")
    counts = header[1:] if len(header) > 1 else (lines[1] if len(lines) > 1 else [])
    body = lines[1:] if len(header) > 1 else lines[2:]
    if len(counts) < 2:
        raise MeshFileError(f"{path}: the OFF header has no 'vertices faces edges' counts; export it again")
    nv, nf = _count(counts[0], "vertices", path), _count(counts[1], "faces", path)
    if len(body) < nv + nf:
        raise MeshFileError(
            f"{path}: the header declares {nv} vertices and {nf} faces but the file holds only "
            f"{len(body)} records: it is truncated, export it again"
        )
    V = _to_float([t[:3] for t in body[:nv]], "vertex", path) if nv else np.zeros((0, 3))
    faces = body[nv : nv + nf]
    arity = _to_int([t[0] for t in faces], path, "face corner counts")
    reject_polygons(arity, path, "OFF")
    tokens = np.fromiter(map(len, faces), dtype=np.int64, count=len(faces))
    _reject_short_rows(faces, tokens < 4, tokens - 1, path, "OFF", "the count 3, three indices and optional colour values")
    F = _to_int([tok for t in faces for tok in t[1:4]], path, "faces").reshape(-1, 3)
    return V, F, {"format": "off"}


def _binary_stl_count(data: bytes):
    """The triangle count if ``data`` has exactly the size of a binary STL, else ``None``."""
    if len(data) < 84:
        return None
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    return n if len(data) == 84 + 50 * n else None


_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def _read_stl(data: bytes, path: Path):
    """Binary STL when the size is exactly ``84 + 50 n`` (unless it is an ASCII STL), else ASCII.

    A binary header may itself start with ``solid`` (some exporters write that), so the size decides
    first; only a file that is text, starts with ``solid`` and has facets is ASCII regardless of size.
    """
    n = _binary_stl_count(data)
    head = data[:4096]
    text = _is_text(head)
    ascii_stl = text and head.lstrip()[:5].lower() == b"solid"
    if n is not None and not (ascii_stl and b"facet" in head.lower()):
        corners = np.frombuffer(data, dtype=_STL_RECORD, count=n, offset=84)["v"].reshape(-1, 3)
        fmt = "stl-binary"
    elif text and not ascii_stl:
        raise MeshFileError(
            f"{path}: not a valid STL: the file is text (it starts with {_first_line(data)}) but an ASCII "
            f"STL starts with 'solid', and at {len(data)} bytes it is not a binary STL (84 + 50 bytes per "
            "triangle); it is not an STL mesh: export the mesh as STL again"
        )
    elif not ascii_stl:
        declared = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0]) if len(data) >= 84 else None
        if declared is None:
            size = f"it has {len(data)} bytes, fewer than the 84-byte header of a binary STL"
        elif 84 + 50 * declared > len(data):
            size = (f"its header declaring {declared} triangles needs {84 + 50 * declared} bytes but the file has "
                    f"{len(data)} bytes: it is truncated")  # fmt: skip
        else:
            size = (f"its header declaring {declared} triangles needs {84 + 50 * declared} bytes but the file has "
                    f"{len(data)} bytes: extra data follows, or it is not an STL")  # fmt: skip
        raise MeshFileError(
            f"{path}: not a valid STL: binary data that is not a binary STL ({size}; "
            f"a binary STL has exactly 84 + 50 n bytes); export it again"
        )
    else:
        corners = _stl_ascii_corners(data, path)
        fmt = "stl-ascii"
    with np.errstate(invalid="ignore"):  # damaged files can hold signalling NaNs
        corners = np.asarray(corners, dtype=np.float64)
    if not np.isfinite(corners).all():  # welding NaNs is meaningless; validation reports them
        return corners, np.arange(corners.shape[0], dtype=np.int64).reshape(-1, 3), {"format": fmt}
    V, F = _weld_exact(corners)
    return V, F, {"format": fmt, "stl_welded_vertices": int(corners.shape[0] - V.shape[0])}


def _stl_ascii_corners(data: bytes, path: Path) -> np.ndarray:
    tokens = np.array(data.decode("latin-1").lower().split())
    at_vertex = np.flatnonzero(tokens == "vertex")
    at_end = np.flatnonzero(tokens == "endloop")
    if at_vertex.size == 0:
        raise MeshFileError(f"{path}: an ASCII STL without any 'vertex' records; export the mesh again")
    at_solid_end = np.flatnonzero(tokens == "endsolid")
    closed = at_end.size and at_solid_end.size and at_vertex[-1] < at_end[-1] < at_solid_end[-1]
    if not closed:
        raise MeshFileError(f"{path}: the ASCII STL ends inside a facet: it is truncated, export it again")
    loop_of = np.searchsorted(at_end, at_vertex)
    reject_polygons(np.bincount(loop_of, minlength=at_end.size), path, "STL")
    coords = tokens[at_vertex[:, None] + np.arange(1, 4)]
    try:
        return coords.astype(np.float64)
    except ValueError:
        raise MeshFileError(f"{path}: an ASCII STL 'vertex' record is not three numbers; export it again") from None


def _weld_exact(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge bit-identical corner positions; vertices keep the order of their first appearance."""
    corners = np.ascontiguousarray(corners + 0.0)  # -0.0 -> 0.0 so that signed zeros weld
    rows = corners.view(np.dtype((np.void, corners.itemsize * 3))).reshape(-1)  # bytewise row keys
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return corners[first[order]], rank[inverse.reshape(-1)].reshape(-1, 3).astype(np.int64)


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _ply_header(data: bytes, path: Path):
    end = re.search(rb"end_header[ \t]*\r?\n", data)
    if end is None:
        raise MeshFileError(f"{path}: the PLY header has no end_header line: the file is truncated or corrupt")
    fmt, elements = None, []
    for number, line in enumerate(data[: end.start()].decode("latin-1").splitlines(), start=1):
        t = line.split()
        if not t or t[0] in ("comment", "obj_info", "ply"):
            continue
        need = {"format": 2, "element": 3, "property": 3}.get(t[0], 0)
        if t[0] == "property" and len(t) > 1 and t[1] == "list":
            need = 5
        if len(t) < need:
            raise MeshFileError(
                f"{path}: PLY header line {number} ({line.strip()!r}) is incomplete; the file is corrupt: export it again"
            )
        types = t[2:4] if t[0] == "property" and t[1] == "list" else t[1:2] if t[0] == "property" else []
        unknown = [x for x in types if x not in _PLY_TYPES]
        if unknown:
            raise MeshFileError(
                f"{path}: PLY header line {number} ({line.strip()!r}) uses the unknown type {unknown[0]!r}; "
                f"PLY types are {', '.join(sorted(set(_PLY_TYPES)))}: export the file again"
            )
        if t[0] == "format":
            fmt = t[1]
        elif t[0] == "element":
            elements.append({"name": t[1], "count": _count(t[2], f"{t[1]} records", path), "props": []})
        elif t[0] == "property" and elements:
            if t[1] == "list":
                elements[-1]["props"].append((t[4], "list", _PLY_TYPES[t[2]], _PLY_TYPES[t[3]]))
            else:
                elements[-1]["props"].append((t[2], "scalar", _PLY_TYPES[t[1]], None))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshFileError(f"{path}: unknown PLY format {fmt!r}; export as ascii or binary PLY")
    return fmt, elements, end.end()


def _ply_face_layout(element, path):
    """(number of scalars before the index list, index of the list property) of the face element."""
    props = element["props"]
    lists = [i for i, p in enumerate(props) if p[1] == "list"]
    names = [props[i][0] for i in lists]
    if len(lists) != 1 or names[0] not in ("vertex_indices", "vertex_index"):
        raise MeshFileError(
            f"{path}: unsupported PLY face layout (list properties {names}); "
            "export faces with a single vertex_indices list, without per-face texture coordinates"
        )
    return lists[0]


def _read_ply(data: bytes, path: Path):
    fmt, elements, offset = _ply_header(data, path)
    names = [e["name"] for e in elements]
    if "vertex" not in names:
        raise MeshFileError(f"{path}: the PLY file has no vertex element; export the mesh again")
    reader = _read_ply_ascii if fmt == "ascii" else _read_ply_binary
    V, F = reader(data, offset, elements, "<" if fmt == "binary_little_endian" else ">", path)
    return V, F, {"format": "ply-ascii" if fmt == "ascii" else "ply-binary"}


def _xyz_columns(element, path):
    props = element["props"]
    if any(p[1] == "list" for p in props):
        raise MeshFileError(f"{path}: PLY vertices with list properties are not supported")
    cols = {p[0]: i for i, p in enumerate(props)}
    if not {"x", "y", "z"} <= cols.keys():
        raise MeshFileError(f"{path}: the PLY vertex element lacks x, y or z")
    return [cols["x"], cols["y"], cols["z"]]


def _read_ply_ascii(data, offset, elements, _endian, path):
    records = [ln.split() for ln in data[offset:].decode("latin-1").splitlines()]
    records = [r for r in records if r]
    V = np.zeros((0, 3))
    F = np.zeros((0, 3), dtype=np.int64)
    start = 0
    for el in elements:
        block = records[start : start + el["count"]]
        if len(block) < el["count"]:
            raise MeshFileError(
                f"{path}: the header declares {el['count']} {el['name']} records but the file holds "
                f"{len(block)}: it is truncated, export it again"
            )
        start += el["count"]
        if el["name"] == "vertex":
            cols = _xyz_columns(el, path)
            V = _to_float([[r[c] for c in cols] if len(r) > max(cols) else r[:0] for r in block], "vertex", path)
        elif el["name"] == "face":
            at = _ply_face_layout(el, path)  # scalars before the list take one token each
            if any(len(r) <= at for r in block):
                short = np.fromiter((len(r) <= at for r in block), dtype=bool, count=len(block))
                _reject_short_rows(block, short, None, path, "PLY", f"{len(el['props']) + 3} numbers")  # no count
            arity = _to_int([r[at] for r in block], path, "face corner counts")
            reject_polygons(arity, path, "PLY")
            want = len(el["props"]) + 3  # one token per scalar, the count and three indices
            tokens = np.fromiter(map(len, block), dtype=np.int64, count=len(block))
            form = f"{want} numbers: the count 3 and three indices" + (", and one per other face property" if want > 4 else "")
            _reject_short_rows(block, tokens != want, tokens - len(el["props"]), path, "PLY", form)
            F = _to_int([tok for r in block for tok in r[at + 1 : at + 4]], path, "faces").reshape(-1, 3)
    return V, F


def _read_ply_binary(data, offset, elements, endian, path):
    """Vertices and faces of a binary PLY body, its elements in any order.

    The other elements (edges, materials...) are skipped by their declared sizes, list properties
    included (:func:`_ply_skip`); elements after both the vertices and the faces are not read.
    """
    V = F = None
    for el in elements:
        if V is not None and F is not None:
            break  # elements after the vertices and the faces are not needed
        if el["name"] == "face" and F is None:
            F, offset = _ply_binary_faces(data, offset, el, endian, path)
        elif el["name"] == "vertex" and V is None:
            cols = _xyz_columns(el, path)  # refuses vertex list properties
            block, offset = _ply_fixed_block(data, offset, el, endian, path)
            V = np.stack([block[f"p{c}"].astype(np.float64) for c in cols], axis=1)
        else:
            offset = _ply_skip(data, offset, el, endian, path)
    V = np.zeros((0, 3)) if V is None else V
    F = np.zeros((0, 3), dtype=np.int64) if F is None else F
    return V, F


def _ply_fixed_block(data, offset, el, endian, path):
    """The records of an element without list properties, and the offset after them."""
    props, count = el["props"], el["count"]
    rec = np.dtype([(f"p{i}", endian + p[2]) for i, p in enumerate(props)])
    if len(data) - offset < count * rec.itemsize:
        raise MeshFileError(
            f"{path}: the header declares {count} {el['name']} records ({count * rec.itemsize} bytes) "
            f"but only {len(data) - offset} bytes follow: it is truncated, export it again"
        )
    block = np.frombuffer(data, dtype=rec, count=count, offset=offset)
    return block, offset + count * rec.itemsize


def _ply_binary_faces(data, offset, el, endian, path):
    """``(F, offset after the faces)``: every face must have 3 corners, so the records have one size."""
    props, count = el["props"], el["count"]
    at = _ply_face_layout(el, path)
    fields = [(f"s{i}", endian + p[2]) for i, p in enumerate(props[:at])]
    fields += [("n", endian + props[at][2]), ("idx", endian + props[at][3], (3,))]
    fields += [(f"t{i}", endian + p[2]) for i, p in enumerate(props[at + 1 :])]
    rec = np.dtype(fields)
    fit = min(count, (len(data) - offset) // rec.itemsize)
    faces = np.frombuffer(data, dtype=rec, count=fit, offset=offset)
    bad = faces["n"] != 3
    if bad.any():  # records up to the first non-triangle are aligned, so its index is exact
        first = int(np.argmax(bad))
        raise NonTriangleFaceError(
            f"{path}: PLY face {first} has {int(faces['n'][first])} corners, not 3 "
            f"(faces after it were not examined); {TRIANGULATE_HINT}"
        )
    if fit < count:
        raise MeshFileError(
            f"{path}: the header declares {count} faces but the file holds {fit}: "
            "it is truncated, export it again"
        )
    return faces["idx"].astype(np.int64), offset + count * rec.itemsize


def _ply_skip(data, offset, el, endian, path) -> int:
    """The offset after the records of an element that is not read (any properties).

    Without list properties the size is the count times the record size. With lists, the first
    record's list lengths give a record layout; if every record has those lengths (the usual
    case, e.g. edges or two-index lists) the block is checked in one vectorised read, otherwise
    the records are walked one by one (an element this reader ignores, so no hot path).
    """
    props, count, name = el["props"], el["count"], el["name"]
    if not any(p[1] == "list" for p in props):
        return _ply_fixed_block(data, offset, el, endian, path)[1]
    if count == 0:
        return offset
    rec, lengths = _ply_record_layout(data, offset, props, endian, path, name, 0)
    fit = min(count, (len(data) - offset) // rec.itemsize)
    block = np.frombuffer(data, dtype=rec, count=fit, offset=offset)
    same = np.ones(fit, dtype=bool)
    for i, k in lengths.items():
        same &= block[f"n{i}"] == k
    if same.all():
        if fit < count:
            raise MeshFileError(
                f"{path}: the header declares {count} {name} records ({count * rec.itemsize} bytes) "
                f"but only {len(data) - offset} bytes follow: it is truncated, export it again"
            )
        return offset + count * rec.itemsize
    first = int(np.argmin(same))  # records before it are aligned
    offset += first * rec.itemsize
    for r in range(first, count):
        rec, _ = _ply_record_layout(data, offset, props, endian, path, name, r)
        offset += rec.itemsize
    return offset


def _ply_record_layout(data, offset, props, endian, path, name, index):
    """The dtype of the record at ``offset`` (its list lengths read from the data) and the lengths."""
    fields, lengths, pos = [], {}, offset
    for i, p in enumerate(props):
        if p[1] == "scalar":
            fields.append((f"p{i}", endian + p[2]))
            pos += np.dtype(p[2]).itemsize
            continue
        size = np.dtype(p[2]).itemsize
        if pos + size > len(data):
            raise MeshFileError(
                f"{path}: the file ends inside {name} record {index}: it is truncated, export it again"
            )
        k = np.frombuffer(data, dtype=endian + p[2], count=1, offset=pos)[0]
        if not (np.isfinite(k) and k >= 0 and k == int(k)):
            raise MeshFileError(
                f"{path}: {name} record {index} has a list of {k} entries; the file is corrupt: export it again"
            )
        k = int(k)
        pos += size + k * np.dtype(p[3]).itemsize
        if pos > len(data):
            raise MeshFileError(
                f"{path}: {name} record {index} declares a list of {k} entries, past the end of the file: "
                "it is truncated or corrupt, export it again"
            )
        fields += [(f"n{i}", endian + p[2]), (f"l{i}", endian + p[3], (k,))]
        lengths[i] = k
    return np.dtype(fields), lengths


def _read_npz(data: bytes, path: Path):
    import io

    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        keys = set(z.files)
        if not {"V", "F"} <= keys:
            raise MeshFileError(
                f"{path}: the .npz holds {sorted(keys)} but needs arrays 'V' (n,3) and 'F' (m,3); "
                "save it with np.savez(path, V=V, F=F)"
            )
        V, F = z["V"], z["F"]
        units = str(z["units"]) if "units" in keys and z["units"].ndim == 0 else None
    V, F = coerce_arrays(V, F, str(path))
    info = {"format": "npz"}
    if units is not None:
        info["units"] = units
    return V, F, info

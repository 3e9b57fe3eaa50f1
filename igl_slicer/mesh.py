"""The :class:`Mesh`: vertex and face arrays, declared units and lazily cached topology.

A ``Mesh`` is immutable: it keeps private read-only copies of its arrays, so every cached property
stays valid for the object's lifetime and the caller's own arrays stay writable and untouched.
Build one with :func:`igl_slicer.intake.load_mesh` (files or arrays, with cleanup and every
validation: the front door for untrusted input) or directly from arrays whose topology is known to
be clean (``Mesh(V, F, units="mm")``). Either way the arrays themselves are checked here, in
O(n) (:func:`coerce_arrays`, :func:`check_arrays`): real dtypes, shapes, finite coordinates within
:data:`MAX_COORDINATE`, face indices in range; a bad array is a named
:class:`~igl_slicer.errors.SlicerInputError`, never a crash or a 13 GB allocation later on.
"""

from __future__ import annotations

import hashlib
import weakref
from dataclasses import dataclass, field
from functools import cached_property

import igl
import numpy as np
import scipy.sparse as sp

from .errors import (
    ConfigError,
    CoordinateRangeError,
    DegenerateMeshError,
    FaceIndexError,
    MeshFormatError,
    NonFiniteVertexError,
    NonTriangleFaceError,
    first_indices,
)
from .tolerances import TOL
from .topology import ordered_one_rings

#: Millimetres per declared unit. The method's physical parameters (layer height, radii) are in mm.
UNIT_MM: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "um": 1e-3, "in": 25.4, "ft": 304.8}


#: Largest accepted coordinate magnitude, in mesh units. Beyond it squared lengths overflow (from
#: about 1e154) or float64 spacing exceeds 0.1 (from about 1e15): no real part is that large.
MAX_COORDINATE = 1e15

#: The end of every message that rejects polygons.
TRIANGULATE_HINT = (
    "the method needs a triangle mesh: triangulate it and export again "
    "(MeshLab: Filters > Polygonal and Quad Mesh > Turn into a Pure-Triangular mesh; "
    "Blender: Triangulate modifier)"
)


def reject_polygons(arity: np.ndarray, path, fmt: str) -> None:
    """A :class:`NonTriangleFaceError` if any face's corner count ``arity`` is not 3."""
    bad = arity != 3
    if bad.any():
        corners = ", ".join(str(int(k)) for k in arity[bad][:5])
        raise NonTriangleFaceError(
            f"{path}: {int(bad.sum())} of {arity.size} {fmt} faces are not triangles "
            f"(first faces {first_indices(bad)} have {corners} corners); {TRIANGULATE_HINT}"
        )


def coerce_arrays(V, F, label: str) -> tuple[np.ndarray, np.ndarray]:
    """``V`` as (n, 3) float64 and ``F`` as (m, 3) int64, or a named error.

    Refuses complex, bool, string and object arrays (no silent truncation), and integer or
    integral float indices that would wrap around when cast to int64 (``uint64`` 2**64-1 is not
    -1). The results may share memory with the inputs (no copy when none is needed).
    """
    got = ""
    try:
        Va = np.asarray(V)
        if Va.dtype.kind not in "fiu":  # complex, bool, strings, objects: not coordinates
            got = f", got dtype {Va.dtype}"
            raise TypeError(Va.dtype)
        V = np.ascontiguousarray(Va, dtype=np.float64)
    except (TypeError, ValueError):
        raise MeshFormatError(f"{label}: V must be an (n, 3) array of real numbers{got}") from None
    try:
        Fa = np.asarray(F)
    except ValueError:  # ragged rows: polygons of different sizes
        arity = np.array([len(f) for f in F])
        reject_polygons(arity, label, "input")
        raise MeshFormatError(f"{label}: F must be an (m, 3) integer array") from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshFormatError(f"{label}: V must have shape (n, 3), got {V.shape}; pass 3-D vertex positions")
    if Fa.ndim != 2:
        raise MeshFormatError(f"{label}: F must have shape (m, 3), got {Fa.shape}; pass triangle indices")
    if Fa.shape[1] != 3 and Fa.shape[0] > 0:
        raise NonTriangleFaceError(
            f"{label}: F has {Fa.shape[1]} columns, so all {Fa.shape[0]} faces (first faces "
            f"{first_indices(np.arange(Fa.shape[0]))}) have {Fa.shape[1]} corners; {TRIANGULATE_HINT}"
        )
    if Fa.dtype.kind == "f":
        if not (np.isfinite(Fa).all() and (Fa == np.round(Fa)).all()):
            raise MeshFormatError(f"{label}: F holds non-integer values; pass integer vertex indices")
    elif Fa.dtype.kind not in "iu":
        raise MeshFormatError(f"{label}: F must hold integer indices, got dtype {Fa.dtype}")
    lim = np.iinfo(np.int64)
    if Fa.size and Fa.dtype.kind in "uf":  # values past int64 would wrap around when cast
        huge = (Fa > lim.max) | (Fa < lim.min) if Fa.dtype.kind == "f" else Fa > lim.max
        if huge.any():
            big = huge.any(axis=1)
            raise FaceIndexError(
                f"{label}: {int(big.sum())} faces index vertices far outside 0..{V.shape[0] - 1} (first faces "
                f"{first_indices(big)}, e.g. index {Fa[huge][0]:.6g}); the file is corrupt: export it again"
            )
    return V, np.ascontiguousarray(Fa.reshape(-1, 3), dtype=np.int64)


def check_arrays(V: np.ndarray, F: np.ndarray, label: str) -> None:
    """The O(n) checks of coerced arrays (:func:`coerce_arrays`): some faces and vertices, finite
    coordinates within :data:`MAX_COORDINATE`, face indices in ``0..n-1``; a named error otherwise."""
    n, m = V.shape[0], F.shape[0]
    if m == 0:
        raise DegenerateMeshError(
            f"{label}: the mesh has {n} vertices and no faces; export the surface, not a point cloud"
        )
    if n == 0:
        raise DegenerateMeshError(
            f"{label}: the mesh has {m} faces but no vertices (faces {first_indices(np.arange(m))} index "
            f"vertices that are not there, e.g. {F[0].tolist()}); the file is truncated or lost its vertex "
            "records: export the mesh again with its vertices"
        )
    lo, hi = float(V.min()), float(V.max())  # NaN propagates: one pass each, the rows only on failure
    if not -MAX_COORDINATE <= lo <= hi <= MAX_COORDINATE:
        _refuse_coordinates(V, label)
    lo_f, hi_f = int(F.min()), int(F.max())
    if lo_f < 0 or hi_f >= n:
        bad_f = ((F < 0) | (F >= n)).any(axis=1)
        raise FaceIndexError(
            f"{label}: {int(bad_f.sum())} faces index vertices outside 0..{n - 1} "
            f"(first faces {first_indices(bad_f)}, e.g. {F[bad_f][0].tolist()}); "
            "the file is corrupt or truncated: export it again"
        )


def _refuse_coordinates(V: np.ndarray, label: str) -> None:
    """The error for coordinates that are not finite or beyond :data:`MAX_COORDINATE`."""
    bad_v = ~np.isfinite(V).all(axis=1)
    if bad_v.any():
        raise NonFiniteVertexError(
            f"{label}: {int(bad_v.sum())} vertices have NaN or infinite coordinates "
            f"(first vertices {first_indices(bad_v)}); fix or delete them and export again"
        )
    huge = (np.abs(V) > MAX_COORDINATE).any(axis=1)
    if huge.any():
        raise CoordinateRangeError(
            f"{label}: {int(huge.sum())} vertices have coordinates beyond {MAX_COORDINATE:.0e} mesh units "
            f"(first vertices {first_indices(huge)}, e.g. {V[huge][0].tolist()}); lengths would overflow: "
            "the file is corrupt, or the units are wrong: fix or delete them and export again"
        )
    raise AssertionError("unreachable: some coordinate is out of range")  # pragma: no cover


#: the read-only arrays Meshes made (by id), which another Mesh may share instead of copying
_OWN: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def _private(a: np.ndarray, given) -> np.ndarray:
    """``a`` (``given`` coerced) as an array no one else can write: ``given`` itself if a Mesh made
    it; else ``a`` if the coercion copied, else a copy. A read-only view of a read-only base, so
    ``setflags(write=True)`` cannot undo it."""
    if _OWN.get(id(given)) is given and not given.flags.writeable:
        return given
    if not isinstance(given, np.ndarray) or a is given or np.may_share_memory(a, given) or not a.flags.owndata:
        a = np.array(a, order="C", copy=True)
    a.setflags(write=False)
    out = a.view()
    out.setflags(write=False)
    _OWN[id(out)] = out
    return out


def mm_per_unit(units: str) -> float:
    """Millimetres in one ``units`` (``"mm"``, ``"cm"``, ``"m"``, ``"um"``, ``"in"``, ``"ft"``)."""
    if not isinstance(units, str):
        raise ConfigError(f"units must be a word, one of {', '.join(UNIT_MM)}, got {type(units).__name__} {units!r:.40}")
    try:
        return UNIT_MM[units]
    except KeyError:
        raise ConfigError(
            f"unknown units {units!r}; declare one of {', '.join(UNIT_MM)} (e.g. --units mm)"
        ) from None


def axis_vector(axis) -> np.ndarray:
    """Unit build-axis vector from ``"x"|"y"|"z"`` (optionally signed, ``"-z"``) or a 3-vector."""
    if isinstance(axis, str):
        key = axis.strip().lower()
        sign = -1.0 if key.startswith("-") else 1.0
        key = key.lstrip("+-")
        if key not in ("x", "y", "z"):
            raise ConfigError(f"build axis {axis!r} is not x, y, z or a 3-vector such as 0,0,1")
        a = np.zeros(3)
        a["xyz".index(key)] = sign
        return a
    try:
        a = np.asarray(axis, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)) or not np.any(a):
        raise ConfigError(f"build axis {_show_axis(axis)} must be a non-zero finite 3-vector, such as 0,0,1")
    m = float(np.abs(a).max())
    if not 1e-150 < m < 1e150:  # the squared norm would overflow or lose its digits: scale first
        a = a / m
    return a / np.linalg.norm(a)


def _show_axis(axis) -> str:
    """An axis as the user gave it, for messages: ``(1e+200, 0.0, 1e+200)``, not an array repr."""
    try:
        values = np.asarray(axis, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        return repr(axis)
    if isinstance(axis, str) or values.size > 8:
        return repr(axis)
    return "(" + ", ".join(repr(float(x)) for x in values) + ")"


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle surface with boundary, in declared units.

    The constructor checks the arrays (O(n), see :func:`coerce_arrays` and :func:`check_arrays`)
    and keeps private read-only copies of them; it does not check the topology (manifold, one
    component, oriented, two boundary loops, no self-intersections): a ``Mesh`` built directly is
    documented to be clean there. :func:`igl_slicer.intake.load_mesh` checks and repairs all of
    that; it is the front door for untrusted input.

    A ``Mesh`` pickles and deep-copies (the caches, some of them native libigl objects, are left
    out and rebuilt on demand); the copy has equal, read-only arrays and the same fingerprint.

    Parameters
    ----------
    V : (n, 3) array of real numbers
        Vertex positions in ``units``; finite, within :data:`MAX_COORDINATE`. Stored as a
        C-contiguous float64 copy.
    F : (m, 3) array of integers
        Triangles (0-based vertex indices in ``0..n-1``), consistently oriented. Stored as an int64
        copy.
    units : str
        Declared length unit of ``V`` (see :data:`UNIT_MM`).
    report : dict
        What intake repaired (counts) and found (e.g. self-intersections).
    name : str
        A label for messages (the file name when loaded from disk).

    Raises
    ------
    MeshFormatError, NonTriangleFaceError, FaceIndexError
        Not real (n, 3) coordinates and (m, 3) integer indices (complex, bool, strings, objects;
        polygons; indices that do not fit int64).
    NonFiniteVertexError, CoordinateRangeError, FaceIndexError, DegenerateMeshError
        NaN/inf or huge coordinates, indices outside ``0..n-1``, no faces or no vertices: what
        :func:`~igl_slicer.intake.load_mesh` refuses before any repair.
    ConfigError
        Unknown ``units``.
    """

    V: np.ndarray
    F: np.ndarray
    units: str = "mm"
    report: dict = field(default_factory=dict)
    name: str = "mesh"

    def __post_init__(self):
        V, F = coerce_arrays(self.V, self.F, self.name)
        mm_per_unit(self.units)  # validates the unit name
        check_arrays(V, F, self.name)
        object.__setattr__(self, "V", _private(V, self.V))
        object.__setattr__(self, "F", _private(F, self.F))

    # ----------------------------------------------------------------- pickling
    def __getstate__(self) -> dict:
        """The fields only: the cached properties (an ``igl.AABB`` among them) are rebuilt on demand."""
        return {"V": self.V, "F": self.F, "units": self.units, "report": self.report, "name": self.name}

    def __setstate__(self, state: dict) -> None:
        Mesh.__init__(self, **state)  # checks again and re-freezes private copies

    # ----------------------------------------------------------------- sizes and units
    @property
    def n_vertices(self) -> int:
        return int(self.V.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.F.shape[0])

    @property
    def mm_per_unit(self) -> float:
        """Millimetres in one mesh unit."""
        return mm_per_unit(self.units)

    def to_units(self, length_mm: float) -> float:
        """A length given in mm expressed in the mesh's units."""
        return float(length_mm) / self.mm_per_unit

    # ----------------------------------------------------------------- geometric order
    @cached_property
    def vertex_rank(self) -> np.ndarray:
        """(n,) int64 position of each vertex in the lexicographic order of ``(x, y, z)``.

        A numbering-independent total order of the vertices (ties only between coincident
        vertices, broken by index): every tie-break that would otherwise use a vertex index (the
        symbolic perturbation of :mod:`igl_slicer.critical`, the orientation of a crossing on an
        edge in :mod:`igl_slicer.curves`) uses this rank, so the results do not depend on how the
        vertices are numbered.
        """
        order = np.lexsort(self.V.T[::-1])
        rank = np.empty(self.n_vertices, dtype=np.int64)
        rank[order] = np.arange(self.n_vertices, dtype=np.int64)
        rank.setflags(write=False)
        return rank

    # ----------------------------------------------------------------- edges
    @cached_property
    def _edge_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`edges`, :attr:`face_edges` and :attr:`edge_faces` from one sort of the half-edges."""
        n = np.int64(max(self.n_vertices, 1))
        a, b = self.F.reshape(-1), self.F[:, [1, 2, 0]].reshape(-1)  # half-edge 3 f + k: F[f, k] -> F[f, k+1]
        keys = np.minimum(a, b) * n + np.maximum(a, b)
        order = np.argsort(keys, kind="stable")  # ties: the lower face first
        sorted_keys = keys[order]
        first = np.ones(sorted_keys.size, dtype=bool)
        np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=first[1:])
        edge_of_sorted = np.cumsum(first) - 1
        face_edges = np.empty_like(order)
        face_edges[order] = edge_of_sorted
        unique_keys = sorted_keys[first]
        edges = np.stack([unique_keys // n, unique_keys % n], axis=1)
        face_of_sorted = order // 3
        edge_faces = np.full((unique_keys.size, 2), -1, dtype=np.int64)
        edge_faces[edge_of_sorted[first], 0] = face_of_sorted[first]
        edge_faces[edge_of_sorted[~first], 1] = face_of_sorted[~first]
        out = edges, face_edges.reshape(-1, 3), edge_faces
        for x in out:
            x.setflags(write=False)
        return out

    @property
    def edges(self) -> np.ndarray:
        """(e, 2) int64 unique undirected edges, each row sorted ascending, rows sorted."""
        return self._edge_map[0]

    @property
    def face_edges(self) -> np.ndarray:
        """(m, 3) int64 row of :attr:`edges` for face edge ``(F[f, k], F[f, (k+1) % 3])``."""
        return self._edge_map[1]

    @property
    def edge_faces(self) -> np.ndarray:
        """(e, 2) int64 the faces on each side of an edge (the lower face index first); ``-1`` where
        the edge is on the boundary.

        On a non-manifold edge only two of its faces are recorded (intake rejects such meshes).
        """
        return self._edge_map[2]

    @cached_property
    def faces_per_edge(self) -> np.ndarray:
        """(e,) int64 number of faces on each row of :attr:`edges` (1 on the boundary, 2 inside;
        more on a non-manifold edge, which :attr:`edge_faces` records only two of)."""
        c = np.bincount(self.face_edges.reshape(-1), minlength=len(self.edges)).astype(np.int64)
        c.setflags(write=False)
        return c

    @cached_property
    def boundary_edge_count(self) -> np.ndarray:
        """(n,) int64 number of boundary edges at each vertex (2 on a manifold boundary, 0 inside)."""
        ends = self.edges[self.edge_faces[:, 1] < 0].reshape(-1)
        c = np.bincount(ends, minlength=self.n_vertices).astype(np.int64)
        c.setflags(write=False)
        return c

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """(e,) float64 length of each row of :attr:`edges`."""
        L = np.linalg.norm(self.V[self.edges[:, 1]] - self.V[self.edges[:, 0]], axis=1)
        L.setflags(write=False)
        return L

    @cached_property
    def mean_edge_length(self) -> float:
        return float(self.edge_lengths.mean())

    @cached_property
    def edge_graph(self) -> sp.csr_matrix:
        """(n, n) symmetric CSR adjacency weighted by edge length (for graph Dijkstra)."""
        n = self.n_vertices
        E, L = self.edges, self.edge_lengths
        G = sp.coo_matrix(
            (np.concatenate([L, L]), (np.concatenate([E[:, 0], E[:, 1]]), np.concatenate([E[:, 1], E[:, 0]]))),
            shape=(n, n),
        ).tocsr()
        return G

    # ----------------------------------------------------------------- faces and normals
    @cached_property
    def face_normals(self) -> np.ndarray:
        """(m, 3) unit face normals (zero-area faces get the zero vector)."""
        N = np.cross(self.V[self.F[:, 1]] - self.V[self.F[:, 0]], self.V[self.F[:, 2]] - self.V[self.F[:, 0]])
        norm = np.linalg.norm(N, axis=1, keepdims=True)
        N = np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)
        N.setflags(write=False)
        return N

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(m,) float64 triangle areas."""
        A = 0.5 * igl.doublearea(self.V, self.F).reshape(-1)
        A.setflags(write=False)
        return A

    @cached_property
    def face_widths(self) -> np.ndarray:
        """(m,) each face's doubled area over its longest edge squared: 0.43 for an equilateral
        triangle, 0 for collinear corners (below ``TOL.sliver_width``: a needle or sliver)."""
        longest = self.edge_lengths[self.face_edges].max(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(longest > 0, 2.0 * self.face_areas / np.square(longest), 0.0)
        w.setflags(write=False)
        return w

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """(n, 3) unit angle-weighted vertex normals, without the faces narrower than
        ``TOL.sliver_width`` (:attr:`face_widths`).

        A face whose corners are collinear to rounding (a cap, as CAD exports leave them) has a
        plane that is noise, and its corner of nearly 180 degrees would weigh half of its vertex's
        fan: one such face tilted a tube's normal by 46 degrees. A vertex that has only such
        faces keeps their normal.
        """
        kind = igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE
        N = igl.per_vertex_normals(self.V, self.F, kind)
        thin = self.face_widths < TOL.sliver_width
        if thin.any():
            FN = np.where(thin[:, None], 0.0, self.face_normals)
            with np.errstate(invalid="ignore", divide="ignore"):
                M = igl.per_vertex_normals(self.V, self.F, kind, FN)
            ok = np.isfinite(M).all(axis=1) & (np.linalg.norm(M, axis=1) > 0.5)
            N = np.where(ok[:, None], M, N)
        N = np.ascontiguousarray(N)
        N.setflags(write=False)
        return N

    @cached_property
    def vertex_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR vertex-face adjacency ``(ptr, faces)``: faces of v are ``faces[ptr[v]:ptr[v+1]]``."""
        n = self.n_vertices
        corner_v = self.F.reshape(-1)
        order = np.argsort(corner_v, kind="stable")
        ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(corner_v, minlength=n), out=ptr[1:])
        faces = (order // 3).astype(np.int64)
        return ptr, faces

    @cached_property
    def one_rings(self):
        """Ordered one-rings (see :func:`igl_slicer.topology.ordered_one_rings`)."""
        return ordered_one_rings(self.F, self.n_vertices)

    # ----------------------------------------------------------------- global topology
    @cached_property
    def boundary_loops(self) -> list[np.ndarray]:
        """Every boundary loop as an ordered int64 array of vertex indices.

        ``igl.boundary_loop_all``'s loops: each starts at its smallest vertex index and runs along
        the faces' orientation, the loops ordered by that start. On a manifold boundary they are
        the cycles of the boundary half-edges, found here from :attr:`edge_faces` (no second
        adjacency build); libigl itself walks any other boundary.
        """
        loops = _boundary_cycles(self.F, self.face_edges, self.edge_faces, self.n_vertices)
        if loops is None:
            loops = [np.asarray(loop, dtype=np.int64) for loop in igl.boundary_loop_all(self.F)]
        for loop in loops:
            loop.setflags(write=False)
        return loops

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """(n,) bool: vertex lies on a boundary loop."""
        mask = np.zeros(self.n_vertices, dtype=bool)
        for loop in self.boundary_loops:
            mask[loop] = True
        mask.setflags(write=False)
        return mask

    @cached_property
    def component_labels(self) -> np.ndarray:
        """(n,) int64 connected-component label of each vertex (by face connectivity)."""
        _, labels = sp.csgraph.connected_components(self.edge_graph, directed=False)
        return labels.astype(np.int64)

    @property
    def n_components(self) -> int:
        return int(self.component_labels.max()) + 1 if self.n_vertices else 0

    @property
    def euler_characteristic(self) -> int:
        """V - E + F."""
        return self.n_vertices - len(self.edges) + self.n_faces

    @property
    def genus(self) -> int:
        """Genus of a connected orientable surface with boundary: (2 - chi - #loops) / 2."""
        return (2 * self.n_components - self.euler_characteristic - len(self.boundary_loops)) // 2

    @cached_property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        return self.V.min(axis=0), self.V.max(axis=0)

    @property
    def bbox_diagonal(self) -> float:
        lo, hi = self.bbox
        return float(np.linalg.norm(hi - lo))

    @cached_property
    def aabb(self) -> igl.AABB:
        """An ``igl.AABB`` tree of the faces, built once (closest-point queries)."""
        tree = igl.AABB()
        tree.init(self.V, self.F)
        return tree

    @cached_property
    def fingerprint(self) -> str:
        """First 16 hex digits of the sha256 of the float64 vertices and int64 faces (identity)."""
        h = hashlib.sha256()
        h.update(np.int64(self.n_vertices).tobytes() + np.int64(self.n_faces).tobytes())
        h.update(self.V.tobytes())
        h.update(self.F.tobytes())
        return h.hexdigest()[:16]

    def identity(self) -> dict:
        """What a slices file records of the mesh it was made from (JSON-ready)."""
        lo, hi = self.bbox
        return {
            "name": self.name,
            "units": self.units,
            "vertices": self.n_vertices,
            "faces": self.n_faces,
            "fingerprint": self.fingerprint,
            "bbox": [lo.tolist(), hi.tolist()],
        }

    def heights(self, axis="z") -> np.ndarray:
        """(n,) coordinate of each vertex along the build axis (eq. 2 without the shift)."""
        return self.V @ axis_vector(axis)

    def __repr__(self) -> str:
        return (
            f"Mesh({self.name!r}, V={self.n_vertices}, F={self.n_faces}, units={self.units!r}, "
            f"loops={len(self.boundary_loops)}, genus={self.genus})"
        )


def _boundary_cycles(F: np.ndarray, face_edges: np.ndarray, edge_faces: np.ndarray, n: int) -> list[np.ndarray] | None:
    """The boundary loops of a surface whose boundary vertices each have one boundary edge out and
    one in (``None`` otherwise, or if an edge has more than two faces): the cycles of ``v -> w``
    over the boundary half-edges ``(v, w)`` of ``F``, each from its smallest vertex, ordered by it."""
    if F.size == 0:
        return []
    if np.bincount(face_edges.reshape(-1), minlength=len(edge_faces)).max() > 2:
        return None
    on = edge_faces[face_edges, 1] < 0  # (m, 3): half-edge F[f, k] -> F[f, k+1] is a boundary edge
    src, dst = F[on], F[:, [1, 2, 0]][on]
    if src.size == 0:
        return []
    if np.bincount(src, minlength=n).max() > 1 or np.bincount(dst, minlength=n).max() > 1:
        return None
    B = np.sort(src)  # the boundary vertices, ascending; each is the tail of one half-edge
    nxt = np.empty(B.size, dtype=np.int64)
    nxt[np.searchsorted(B, src)] = np.searchsorted(B, dst)
    # every cycle's smallest member (pointer doubling), then the cycles cut before it and ranked
    label, jump = np.arange(B.size), nxt.copy()
    for _ in range(int(B.size).bit_length()):
        label = np.minimum(label, label[jump])
        jump = jump[jump]
    start = label == np.arange(B.size)
    prev = np.empty_like(nxt)
    prev[nxt] = np.arange(B.size)
    step = nxt.copy()
    step[prev[start]] = -1  # the chain of a cycle ends at the member before its start
    rest = (step >= 0).astype(np.int64)  # members after each one, to the chain's end
    live = np.flatnonzero(step >= 0)
    while live.size:
        rest[live] += rest[step[live]]
        step[live] = step[step[live]]
        live = live[step[live] >= 0]
    order = np.lexsort((-rest, label))  # by cycle (its start ascending), then along it
    ends = np.flatnonzero(np.diff(label[order])) + 1
    return [B[part] for part in np.split(order, ends)]


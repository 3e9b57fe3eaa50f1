"""Mesh intake: read, clean and validate an open triangle surface (paper sec. 2, "method assumption").

The method assumes "an input 2-manifold surface, possibly with boundary, free of self-intersections
and non-manifold elements". :func:`load_mesh` turns a file or a ``(V, F)`` pair into a
:class:`~igl_slicer.mesh.Mesh` that satisfies what the later stages rely on, in this order:

1. **Read** (:func:`igl_slicer.readers.read_mesh_file`): the reader is chosen by the file
   extension, the content must match it, polygons are rejected by face index, STL soups are welded
   by exact position (see :mod:`igl_slicer.readers`).
2. **Raw checks** (:func:`igl_slicer.mesh.coerce_arrays` and :func:`igl_slicer.mesh.check_arrays`,
   which every :class:`~igl_slicer.mesh.Mesh` also runs): real dtypes, some vertices and faces,
   finite coordinates (within :data:`~igl_slicer.mesh.MAX_COORDINATE`), face indices in range.
3. **Cleanup** with pymeshlab, each repair counted in ``Mesh.report``: exact duplicate vertices,
   optional welding within ``weld_tolerance``, duplicate faces, zero-area (null) faces,
   unreferenced vertices. When nothing is repaired the input arrays are returned unchanged.
   Fast path: when cheap numpy tests show there is nothing to repair (and in step 4 when the
   orientation is already coherent), MeshLab is not called; the result and the report are the
   same as through MeshLab (a test checks both paths on clean and dirty meshes).
4. **Topology checks**: edge-manifold, vertex-manifold, one connected component (or the largest
   with ``keep_largest=True``), coherent orientation (repaired with MeshLab's coherent
   re-orientation, keeping the majority orientation, then verified), at least one boundary and at
   least two boundary loops (lower and upper interfaces; which is which is decided later by
   :mod:`igl_slicer.boundaries`). One sort of the half-edges serves all of them; the verdicts
   and messages are libigl's (``is_edge_manifold``, ``is_vertex_manifold``, ``facet_components``,
   ``boundary_loop_all``), which the tests compare.
5. **Self-intersections**, as MeshLab's "Select Self Intersecting Faces" finds them, are counted in
   the report and logged as a warning, not raised: they do not break the field computation, but
   the printed part will collide. MeshLab runs only when numpy cannot prove that it would select
   no face (:func:`_no_self_intersections`), so the report is always MeshLab's. MeshLab's tests are
   floating point and not robust: near a degenerate configuration, notably on coplanar faces of a
   flat region, it can report an intersection across a visible gap (or miss a touching one). The
   proof therefore only clears configurations far (relative margins of 1e-9 and more) from any
   such case, and leaves the others to MeshLab, which then reports what it always reported.

pymeshlab (and scipy's KD-tree for the unwelded-seam hint) is imported only when a step needs it:
a clean file is read, checked and reported without either.

Every rejection is a named :class:`~igl_slicer.errors.SlicerInputError` whose message says what is
wrong, where (counts, first indices) and how to fix it.

Report keys (all JSON-ready):

``format``, ``input_vertices``, ``input_faces``
    What was read (for STL, after welding the soup; ``stl_welded_vertices`` says how many corners
    were merged).
:data:`REPAIR_KEYS`
    Integer repair counts; all zero for a clean input.
``dropped_component_faces``, ``dropped_faces``, ``dropped_vertices``
    What ``keep_largest=True`` removed.
``boundary_loops``
    Number of boundary loops of the result.
``self_intersecting_faces``, ``self_intersecting_face_indices``
    Count and the first :data:`MAX_REPORTED_INDICES` face indices (of the result).
``file_units``
    Only for ``.npz`` files that store a ``units`` entry (the caller's ``units`` wins).
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import igl
import numpy as np
import scipy.sparse as sp

from .errors import (
    BoundaryError,
    ComponentsError,
    ConfigError,
    DegenerateMeshError,
    MeshFormatError,
    NonManifoldError,
    NonOrientableError,
    first_indices,
    list_counts,
)
from .mesh import MAX_COORDINATE, Mesh, check_arrays, mm_per_unit  # noqa: F401 (MAX_COORDINATE: still importable from here)
from .meshlab import load_pymeshlab
from .readers import coerce_arrays, read_mesh_file

log = logging.getLogger(__name__)

#: Report entries that count repairs; all are 0 for a clean input.
REPAIR_KEYS: tuple[str, ...] = (
    "duplicate_vertices",
    "merged_close_vertices",
    "duplicate_faces",
    "null_faces",
    "unreferenced_vertices",
    "reoriented_faces",
    "dropped_components",
    "split_t_junctions",
)

#: Smallest accepted mean width of the faces relative to their length (the faces' doubled areas
#: over their longest edges squared, summed over the mesh). Below it the surface has collapsed to a
#: curve (e.g. a tube squashed along its axis): on the 16 x 16 tube squashed to this ratio the heat
#: method is 10 % off, at 3e-8 30-40 %, and at 1e-8 libigl's setup fails while scipy's returns
#: distances 8 times too long. The ratio does not depend on the scale, so tiny parts are not affected.
MIN_FACE_WIDTH = 1e-7

#: How many offending indices a report list keeps.
MAX_REPORTED_INDICES = 10



# ====================================================================== public API
def load_mesh(source, units: str = "mm", *, keep_largest: bool = False, weld_tolerance=None, name=None) -> Mesh:
    """Read, clean and validate an open triangle surface.

    Parameters
    ----------
    source : str or os.PathLike or tuple of (V, F)
        A mesh file (``.obj``, ``.stl`` binary or ASCII, ``.ply`` ASCII or binary, ``.off``, or a
        ``.npz`` holding arrays ``V`` and ``F``), or a pair ``(V, F)`` with ``V : (n, 3)`` float
        and ``F : (m, 3)`` integer (0-based) arrays.
    units : str
        Declared length unit of the coordinates (see :data:`igl_slicer.mesh.UNIT_MM`). It always
        wins over a ``units`` entry stored in a ``.npz`` file (a differing entry is logged).
    keep_largest : bool
        If the mesh has several connected components, keep the one with the most faces (on ties,
        the one holding the lowest face index) and record the others in the report instead of
        raising :class:`ComponentsError`.
    weld_tolerance : float, optional
        Also merge vertices closer than this distance (in ``units``), e.g. for a seam exported
        with rounding noise. ``None`` or 0 merges exact duplicates only.
    name : str, optional
        Label for messages and ``Mesh.name``; defaults to the file name, or ``"mesh"``.

    Returns
    -------
    Mesh
        Clean, consistently oriented, edge- and vertex-manifold, connected, with at least two
        boundary loops. ``mesh.report`` counts every repair (see the module docstring). A clean
        input comes out with ``V`` and ``F`` identical to the input, byte for byte.

    Raises
    ------
    MeshFileError
        Missing, empty, truncated, unreadable or mistyped file.
    MeshFormatError
        Arrays of the wrong shape or type.
    NonTriangleFaceError, NonFiniteVertexError, FaceIndexError, DegenerateMeshError
        Polygons, NaN/inf coordinates (or beyond :data:`~igl_slicer.mesh.MAX_COORDINATE`: CoordinateRangeError, a
        NonFiniteVertexError), indices out of range, no faces left.
    NonManifoldError, NonOrientableError, ComponentsError, BoundaryError
        The surface violates the method's assumptions.
    ConfigError
        Unknown ``units`` or a bad ``weld_tolerance``.
    """
    mm_per_unit(units)  # validates the unit name
    tol = _check_tolerance(weld_tolerance)
    report: dict = {}
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        V, F, info = read_mesh_file(path)
        label = name if name is not None else path.name
        file_units = info.pop("units", None)
        report.update(info)
        if file_units is not None:
            report["file_units"] = file_units
            if file_units != units:
                log.warning("%s stores units %r; using the caller's units %r", path, file_units, units)
    elif isinstance(source, (tuple, list)) and len(source) == 2:
        label = name if name is not None else "mesh"
        V, F = coerce_arrays(source[0], source[1], label)
        report["format"] = "arrays"
    elif isinstance(source, Mesh):
        raise MeshFormatError(
            f"load_mesh expects a file path or a (V, F) pair of arrays, got a Mesh ({source.name}), which is loaded "
            "already: pass it to Slicer or slice_mesh as it is, or load_mesh((mesh.V, mesh.F)) to check and repair it"
        )
    elif hasattr(source, "V") and hasattr(source, "F"):  # an examples Shape, a named tuple (V, F, ...)
        raise MeshFormatError(
            f"load_mesh expects a file path or a (V, F) pair of arrays, got a {type(source).__name__}: pass "
            f"load_mesh((shape.V, shape.F))"
        )
    else:
        raise MeshFormatError(
            f"load_mesh expects a file path or a (V, F) pair of arrays, got {type(source).__name__}"
        )
    check_arrays(V, F, label)
    report["input_vertices"] = int(V.shape[0])
    report["input_faces"] = int(F.shape[0])
    report["keep_largest"] = bool(keep_largest)  # the options, so a slices file can say how it read the mesh
    report["weld_tolerance"] = tol
    for key in REPAIR_KEYS:
        report[key] = 0

    V_in, F_in = V, F
    V, F = _clean(V, F, tol, report, label)
    _check_collapsed(V, F, label)
    he = _HalfEdges(F, V.shape[0])  # one sort of the half-edges for the topology checks
    # T-junction cracks first: pieces stored with their own vertices (two objects of an OBJ, a
    # triangle soup) are welded at the vertices they share only, which pinches them together
    # until the crack between those vertices is closed
    G = _split_t_junctions(V, F, he, tol, report, label)
    if G is not F:
        F, he = G, _HalfEdges(G, V.shape[0])
    if report["duplicate_vertices"] or report["merged_close_vertices"]:
        V, G = _unweld_pinches(V_in, F_in, V, F, report, label)
        if G is not F:
            F, he = G, _HalfEdges(G, V.shape[0])
    _check_manifold(F, V.shape[0], label, he)
    V, G = _single_component(V, F, keep_largest, report, label, he)
    if not _already_coherent(V, G, report):  # MeshLab re-orients, then the result is checked
        G = _orient(V, G, report, label)
        _check_orientable(G, V.shape[0], label)
    if G is not F:  # components dropped or faces flipped: the sorted half-edges are stale
        F, he = G, None
    report["boundary_loops"] = _check_boundary(V, F, label, he)
    _report_self_intersections(V, F, report, label, he)

    repairs = {k: report[k] for k in REPAIR_KEYS if report[k]}
    log.info("%s: %d vertices, %d faces, repairs %s", label, V.shape[0], F.shape[0], repairs or "none")
    return Mesh(V, F, units=units, report=report, name=label)


def intake_options(mesh: Mesh) -> dict:
    """The load options of ``mesh`` that are not the defaults: ``{"keep_largest": True}`` and/or
    ``{"weld_tolerance": t}`` (mesh units); empty for a mesh read with the defaults or built
    from arrays without :func:`load_mesh`."""
    report = mesh.report
    out: dict = {}
    if report.get("keep_largest"):
        out["keep_largest"] = True
    if report.get("weld_tolerance"):
        out["weld_tolerance"] = float(report["weld_tolerance"])
    return out


def load_sliced_mesh(source, slices, *, keep_largest: bool | None = None, weld_tolerance=None, name=None) -> Mesh:
    """The mesh that ``slices`` were made from, read the way the slicing run read it.

    :func:`load_mesh` in the slices' units, with the slices file's record of the run's load
    options (``mesh.intake``: ``keep_largest``, ``weld_tolerance``) unless given here. A file
    that records dropped components but no options (written before the record existed) is read
    with ``keep_largest``: without it the mesh would not load. So after
    ``igl-slicer slice part.obj --keep-largest``, evaluating, exporting or drawing the slices on
    ``part.obj`` needs no flags.

    Parameters
    ----------
    source : str, os.PathLike or (V, F)
        What :func:`load_mesh` takes.
    slices : igl_slicer.model.Slices
        The slices (``units`` and the ``mesh`` record are used).
    keep_largest : bool, optional
        Overrides the record (None: as recorded).
    weld_tolerance : float, optional
        Overrides the record (None: as recorded), in mesh units.
    name : str, optional
        See :func:`load_mesh`.
    """
    record = slices.mesh if isinstance(slices.mesh, dict) else {}
    recorded = record.get("intake") if isinstance(record.get("intake"), dict) else {}
    repairs = record.get("repairs") if isinstance(record.get("repairs"), dict) else {}
    if keep_largest is None:
        keep_largest = bool(recorded.get("keep_largest")) or bool(repairs.get("dropped_components"))
    if weld_tolerance is None:
        weld_tolerance = recorded.get("weld_tolerance")
    return load_mesh(source, units=slices.units, keep_largest=keep_largest, weld_tolerance=weld_tolerance, name=name)


# ====================================================================== raw checks
def _check_tolerance(tol):
    if tol is None:
        return 0.0
    if isinstance(tol, bool):
        raise ConfigError(f"weld_tolerance must be a distance in mesh units, got {tol!r} (CLI: --weld-tolerance)")
    try:
        tol = float(tol)
    except (TypeError, ValueError):
        raise ConfigError(f"weld_tolerance must be a number, got {tol!r} (CLI: --weld-tolerance)") from None
    if not math.isfinite(tol) or tol < 0:
        raise ConfigError(
            f"weld_tolerance must be a finite distance >= 0 in mesh units, got {tol} (CLI: --weld-tolerance)"
        )
    return tol


#: a T-junction's vertex lies on the opposite edge within this fraction of the edge's length (or
#: the weld tolerance, if larger): rounding, including a float32 file's
T_JUNCTION_TOL = 1e-6


def _split_t_junctions(V, F, he: _HalfEdges, tol: float, report: dict, label: str, passes: int = 4):
    """Close the cracks of T-junctions: boundary vertices lying on another face's boundary edge.

    A mesh joined from parts refined differently has vertices ``m_1 .. m_k`` on one side of a seam
    lying on an edge ``(a, b)`` of a face ``(a, b, c)`` on the other side, unconnected: a crack of
    zero width (a boundary loop of no area, or loops pinched at vertices, which the manifold check
    would refuse). Where every link of the chain ``a, m_1, .., m_k, b`` (sorted along the edge, each
    within :data:`T_JUNCTION_TOL` of it) is a boundary edge, or a link of another edge split so (a
    *zipper*: two refinements that are not multiples of each other put each side's vertices on the
    other side's edges), the face is replaced by the fan ``(m_i, m_i+1, c)``: every edge of the
    crack gets its second face and no vertex moves. Faces with T-junctions on several edges are
    split over several passes. Returns ``F`` itself when nothing is split
    (``report["split_t_junctions"]`` counts the vertices joined).
    """
    total, G = 0, F
    for _ in range(passes):
        hb = he.boundary()
        if hb.size < 3:
            break
        split = _t_junction_chains(V, he, hb, tol)
        if split is None:
            break
        h, chain_ptr, chain = split
        f, k = h // 3, h % 3
        a, b, c = G[f, k], G[f, (k + 1) % 3], G[f, (k + 2) % 3]
        pts = [np.r_[a[i], chain[chain_ptr[i]:chain_ptr[i + 1]], b[i]] for i in range(h.size)]
        new = np.concatenate([np.stack([p[:-1], p[1:], np.full(p.size - 1, c[i])], axis=1) for i, p in enumerate(pts)])
        keep = np.ones(G.shape[0], dtype=bool)
        keep[f] = False
        G = np.ascontiguousarray(np.vstack([G[keep], new]).astype(np.int64))
        total += int(chain.size)
        he = _HalfEdges(G, V.shape[0])
    report["split_t_junctions"] += total
    if total:
        log.info("%s: joined %d T-junction vertices to the edges they lie on (a crack between parts "
                 "refined differently)", label, total)
    return G


def _t_junction_chains(V, he: _HalfEdges, hb: np.ndarray, tol: float):
    """The boundary half-edges ``h`` (at most one per face) whose edge holds boundary vertices that
    form, with its ends, a chain of boundary edges: ``(h, ptr, chain)`` with edge ``i``'s vertices,
    sorted from its start, in ``chain[ptr[i]:ptr[i + 1]]``; ``None`` if there are none."""
    a, b = he.src[hb], he.dst[hb]
    verts = np.unique(np.r_[a, b])
    # candidates: boundary vertices whose coordinate along a generic direction falls in the edge's range
    s = V[verts] @ _SWEEP
    order = np.argsort(s)
    s_sorted = s[order]
    sa, sb = V[a] @ _SWEEP, V[b] @ _SWEEP
    length = np.linalg.norm(V[b] - V[a], axis=1)
    reach = np.maximum(T_JUNCTION_TOL * length, tol)
    lo = np.searchsorted(s_sorted, np.minimum(sa, sb) - reach, side="left")
    hi = np.searchsorted(s_sorted, np.maximum(sa, sb) + reach, side="right")
    count = hi - lo
    if int(count.sum()) > 64 * hb.size + 1024:  # a degenerate spread (all on one plane normal to it)
        return None
    e = np.repeat(np.arange(hb.size), count)
    m = verts[order[lo[e] + np.arange(e.size) - np.repeat(np.cumsum(count) - count, count)]]
    fine = (m != a[e]) & (m != b[e]) & (m != he.F.reshape(-1)[3 * (hb[e] // 3) + (hb[e] + 2) % 3])  # not the face's own corner
    e, m = e[fine], m[fine]
    if e.size == 0:
        return None
    d = V[b[e]] - V[a[e]]
    t = np.einsum("ij,ij->i", V[m] - V[a[e]], d) / np.maximum(length[e] ** 2, np.finfo(float).tiny)
    off = np.linalg.norm(V[m] - (V[a[e]] + t[:, None] * d), axis=1)
    r = reach[e]
    # strictly inside the edge; a vertex within r of an end is joined too (a sliver face then closes
    # the crack): the chain test below makes sure the crack is there
    on = (off <= r) & (t > 0.0) & (t < 1.0) & np.any(V[m] != V[a[e]], axis=1) & np.any(V[m] != V[b[e]], axis=1)
    e, m, t = e[on], m[on], t[on]
    if e.size == 0:
        return None
    # per edge, its vertices in order from a; keep the edges whose chain is made of boundary edges
    srt = np.lexsort((t, e))
    e, m = e[srt], m[srt]
    edges, first, n_on = np.unique(e, return_index=True, return_counts=True)
    prev = np.where(np.r_[True, e[1:] != e[:-1]], a[e], np.r_[-1, m[:-1]])
    links = [np.c_[prev, m], np.c_[m[n_on.cumsum() - 1], b[edges]]]
    links = np.vstack(links)
    owner = np.r_[e, edges]
    key = np.minimum(links[:, 0], links[:, 1]) * np.int64(he.n) + np.maximum(links[:, 0], links[:, 1])
    bkey = np.minimum(a, b) * np.int64(he.n) + np.maximum(a, b)
    bkey.sort()
    pos = np.minimum(np.searchsorted(bkey, key), bkey.size - 1)
    on_boundary = bkey[pos] == key
    # a link is matched by a boundary edge (the other side's chain) or by a link of another split edge
    # (a zipper: each side's vertices lie on the other side's edges, and split, both sides agree).
    # An edge is split when all its links are matched; dropping one can unmatch others: to a fixed point
    at = np.searchsorted(edges, owner)
    # ... a link of real length: two near-duplicate vertices (an unwelded seam) are welded, not
    # joined by slivers
    real = np.linalg.norm(V[links[:, 1]] - V[links[:, 0]], axis=1) > reach[owner]
    alive = np.ones(edges.size, dtype=bool)
    while True:
        live = alive[at]
        _, inverse, counts = np.unique(key[live], return_inverse=True, return_counts=True)
        matched = on_boundary.copy()
        matched[live] |= (counts[inverse] >= 2) & real[live]
        dead = np.zeros(edges.size, dtype=bool)
        dead[at[live & ~matched]] = True
        if not dead.any():
            break
        alive &= ~dead
    good = np.flatnonzero(alive)
    if good.size == 0:
        return None
    # one edge per face and pass: the face of edge i is hb[i] // 3
    _, one = np.unique(hb[edges[good]] // 3, return_index=True)
    good = np.sort(good[one])
    sel = edges[good]
    within = np.isin(e, sel)
    counts = n_on[good]
    return hb[sel], np.r_[0, np.cumsum(counts)], m[within]


def _check_collapsed(V: np.ndarray, F: np.ndarray, label: str) -> None:
    """A :class:`DegenerateMeshError` if the surface has collapsed to a curve or a point: its faces
    are on the whole narrower than :data:`MIN_FACE_WIDTH` of their length (each face's doubled area
    over its longest edge squared, summed over the mesh). A few slivers in a sound mesh pass."""
    top = float(np.abs(V).max())
    scale = 2.0 ** -math.frexp(top)[1] if 0 < top < math.inf else 1.0  # exact: keeps tiny parts' squares normal
    with np.errstate(over="ignore", invalid="ignore"):
        a, b, c = V[F[:, 0]] * scale, V[F[:, 1]] * scale, V[F[:, 2]] * scale
        u, v, w = b - a, c - a, c - b
        area2 = np.linalg.norm(np.cross(u, v), axis=1)
        longest = np.maximum(np.maximum(np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v)),
                             np.einsum("ij,ij->i", w, w))
        total = float(longest.sum())
        ratio = float(area2.sum()) / total if total > 0 else 0.0
    if not math.isfinite(ratio) or ratio >= MIN_FACE_WIDTH:
        return
    with np.errstate(divide="ignore", invalid="ignore"):
        thin = ~(area2 >= MIN_FACE_WIDTH * longest)
    extent = ", ".join(f"{x:.3g}" for x in np.ptp(V, axis=0))
    raise DegenerateMeshError(
        f"{label}: the surface has collapsed to a curve or a point: its faces are on average {ratio:.2g} times "
        f"as wide as they are long ({int(thin.sum())} of {F.shape[0]} faces are narrower than "
        f"{MIN_FACE_WIDTH:g} of their longest edge, first faces {first_indices(thin)}); the part spans "
        f"({extent}) mesh units along x, y, z. Check that it was not scaled along one axis or exported with "
        "one coordinate in other units, and export it again"
    )


# ====================================================================== cleanup
def _meshset(V: np.ndarray, F: np.ndarray):
    """A pymeshlab ``MeshSet`` holding ``(V, F)``."""
    ml = load_pymeshlab()  # deferred: start-up time; on a long-lived thread (see igl_slicer.meshlab)

    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=V, face_matrix=F))
    return ms


def _apply(ms, filt: str, label: str, **kwargs) -> None:
    """Run MeshLab filter ``filt`` on ``ms``; its failure is a :class:`DegenerateMeshError`."""
    ml = load_pymeshlab()  # deferred: start-up time; on a long-lived thread (see igl_slicer.meshlab)

    try:
        getattr(ms, filt)(**kwargs)
    except ml.PyMeshLabException as err:
        detail = " ".join(str(err).split())
        raise DegenerateMeshError(f"{label}: cleanup step {filt} failed ({detail}); repair the mesh in a modeller") from None


def _is_clean(V: np.ndarray, F: np.ndarray, tol: float) -> bool:
    """True when the cheap numpy tests show that :func:`_clean`'s filters would remove nothing.

    No exact duplicate vertices (``-0.0 == 0.0`` as in MeshLab), no unreferenced vertex, no face
    with a repeated corner, no duplicate face (same corner set), no zero-area (null) faces (MeshLab
    removes exactly zero areas; here any face whose doubled area is within 1e-12 of its longest edge
    squared takes the full path, so that round-off cannot make the two tests disagree), and no
    welding requested. Any doubt returns False and the pymeshlab path decides.
    """
    n = V.shape[0]
    if tol > 0 or n == 0:
        return False
    used = np.zeros(n, dtype=bool)
    used[F.reshape(-1)] = True
    if not used.all():
        return False
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    if ((a == b) | (b == c) | (c == a)).any():
        return False
    if _has_duplicate_faces(F, n) or _has_duplicate_vertices(V):
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        X, Y, Z = V[:, 0], V[:, 1], V[:, 2]
        x0, y0, z0 = X[a], Y[a], Z[a]
        ux, uy, uz = X[b] - x0, Y[b] - y0, Z[b] - z0  # edge 0 -> 1
        vx, vy, vz = X[c] - x0, Y[c] - y0, Z[c] - z0  # edge 0 -> 2
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        area2 = np.sqrt(cx * cx + cy * cy + cz * cz)
        wx, wy, wz = vx - ux, vy - uy, vz - uz  # edge 1 -> 2
        longest = np.maximum(ux * ux + uy * uy + uz * uz, vx * vx + vy * vy + vz * vz)
        np.maximum(longest, wx * wx + wy * wy + wz * wz, out=longest)
        return bool(np.all(area2 > 1e-12 * longest))


def _has_duplicate_faces(F: np.ndarray, n: int) -> bool:
    """Two faces with the same corner set (in any order)."""
    S = np.sort(F, axis=1)
    if n <= 2_097_151:  # n**3 < 2**63: one integer key per face
        key = np.sort((S[:, 0] * np.int64(n) + S[:, 1]) * np.int64(n) + S[:, 2])
        return bool((key[1:] == key[:-1]).any())
    S = S[np.lexsort(S.T[::-1])]
    return bool((S[1:] == S[:-1]).all(axis=1).any())


#: odd 64-bit multipliers mixing the coordinate bits of a vertex into one hash
_HASH_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))


def _has_duplicate_vertices(V: np.ndarray) -> bool:
    """Two vertices at exactly the same position (``-0.0 == 0.0``; V is finite).

    Equal positions have equal bit patterns once ``-0.0`` is made ``+0.0``, hence equal hashes;
    only when two hashes collide are the rows compared exactly (a sort of all rows).
    """
    bits = np.ascontiguousarray(V + 0.0).view(np.uint64)  # + 0.0 turns -0.0 into +0.0
    h = bits[:, 0] * _HASH_MIX[0] ^ bits[:, 1] * _HASH_MIX[1] ^ bits[:, 2] * _HASH_MIX[2]
    h.sort()
    if not (h[1:] == h[:-1]).any():
        return False
    W = V[np.lexsort(V.T[::-1])]
    return bool((W[1:] == W[:-1]).all(axis=1).any())


def _clean(V, F, tol: float, report: dict, label: str):
    """pymeshlab cleanup, counting what each filter removed (skipped when :func:`_is_clean`)."""
    if _is_clean(V, F, tol):
        return V, F  # what the filters return when they remove nothing; the counts stay 0
    ml = load_pymeshlab()  # deferred: start-up time; on a long-lived thread (see igl_slicer.meshlab)

    ms = _meshset(V, F)
    steps = [("duplicate_vertices", "meshing_remove_duplicate_vertices", {})]
    if tol > 0:
        steps.append(("merged_close_vertices", "meshing_merge_close_vertices", {"threshold": ml.PureValue(tol)}))
    steps += [
        ("duplicate_faces", "meshing_remove_duplicate_faces", {}),
        ("null_faces", "meshing_remove_null_faces", {}),
        ("unreferenced_vertices", "meshing_remove_unreferenced_vertices", {}),
    ]
    changed = False
    for key, filt, kwargs in steps:
        cm = ms.current_mesh()
        nv, nf = cm.vertex_number(), cm.face_number()
        _apply(ms, filt, label, **kwargs)
        cm = ms.current_mesh()
        dv, df = nv - cm.vertex_number(), nf - cm.face_number()
        if key.endswith("vertices"):
            report[key] += dv
            report["null_faces"] += df  # welding collapses faces whose corners merge
        else:
            report[key] += df
            report["unreferenced_vertices"] += dv
        changed |= bool(dv or df)
    if not changed:
        return V, F
    cm = ms.current_mesh()
    V = np.ascontiguousarray(cm.vertex_matrix(), dtype=np.float64)
    F = np.ascontiguousarray(cm.face_matrix(), dtype=np.int64)
    if F.shape[0] == 0:
        raise DegenerateMeshError(
            f"{label}: no faces are left after cleanup (all {report['input_faces']} faces were "
            "duplicates or had zero area); export the surface again"
        )
    return V, F


def _unweld_pinches(V_in, F_in, V, F, report: dict, label: str):
    """Split again the vertices that welding made non-manifold, when the input had none.

    Two sheets that touch at one point (two boundary loops meeting at a vertex, as cutting a
    lattice open leaves them) are a manifold surface when the point is stored twice, which is
    what MeshLab's "Repair non Manifold Vertices" writes; welding the two copies makes the vertex
    non-manifold again, and the mesh would be refused for a defect the file does not have. Such
    vertices are split back, one copy per fan of faces (``igl.split_nonmanifold``), and no longer
    counted as welded. A non-manifold vertex of the input itself is left for the check to refuse.
    """
    he = _HalfEdges(F, V.shape[0])
    if not he.edge_manifold():
        return V, F  # welding joined edges: the manifold check says so
    ok = _vertex_manifold(he)
    if ok.all():
        return V, F
    he_in = _HalfEdges(F_in, V_in.shape[0])
    if not (he_in.edge_manifold() and _vertex_manifold(he_in).all()):
        return V, F
    SV, SF, _ = igl.split_nonmanifold(V, F)
    SV = np.ascontiguousarray(SV, dtype=np.float64)
    SF = np.ascontiguousarray(SF, dtype=np.int64)
    added = SV.shape[0] - V.shape[0]
    key = "duplicate_vertices" if report["duplicate_vertices"] >= added else "merged_close_vertices"
    report[key] -= added
    log.info("%s: kept %d coincident vertices apart where welding them would pinch sheets together (first "
             "vertices %s)", label, added, first_indices(~ok))
    return SV, SF


# ====================================================================== topology
#: half-edge ``3 f + k`` is followed in its face by ``3 f + k + _NEXT_STEP[k]``
_NEXT_STEP = np.array([1, 1, -2], dtype=np.int64)


class _HalfEdges:
    """The half-edges of ``F`` sorted once by undirected edge, shared by the topology checks.

    Half-edge ``h = 3 f + k`` runs from ``F[f, k]`` to ``F[f, (k + 1) % 3]``; corner ``h`` is the
    corner of face ``f`` at that start vertex. ``order`` lists the half-edges grouped by undirected
    edge and ``same[i]`` says whether sorted positions ``i`` and ``i + 1`` hold the same edge, so an
    edge with more than two faces shows as two consecutive ``same``. The checks below run on the
    cleaned mesh: no face repeats a corner and no two faces have the same corner set.
    """

    def __init__(self, F: np.ndarray, n: int):
        self.F = F
        self.n = int(n)
        self.src = F.reshape(-1)
        self.dst = F[:, [1, 2, 0]].reshape(-1)
        key = np.minimum(self.src, self.dst) * np.int64(n) + np.maximum(self.src, self.dst)
        self.order = np.argsort(key)
        self.same = key[self.order[1:]] == key[self.order[:-1]]

    @staticmethod
    def next(h: np.ndarray) -> np.ndarray:
        """The half-edge (and corner) after ``h`` in its face."""
        return h + _NEXT_STEP[h % 3]

    def edge_manifold(self) -> bool:
        """No undirected edge is used by more than two faces (``igl.is_edge_manifold``)."""
        return not (self.same[1:] & self.same[:-1]).any()

    def interior(self) -> tuple[np.ndarray, np.ndarray]:
        """The two half-edges of every edge with two faces (on an edge-manifold ``F``)."""
        at = np.flatnonzero(self.same)
        return self.order[at], self.order[at + 1]

    def boundary(self) -> np.ndarray:
        """The half-edges whose edge has one face."""
        alone = np.ones(self.order.size, dtype=bool)
        alone[1:] &= ~self.same
        alone[:-1] &= ~self.same
        return self.order[alone]


def _face_components(he: _HalfEdges) -> tuple[int, np.ndarray]:
    """``(count, label per face)``: faces connected through shared edges, on an edge-manifold ``F``.

    libigl's (C++) breadth-first labelling of the face adjacency matrix, built column by column
    from the face across each half-edge (no sort needed: half-edges are numbered face by face).
    """
    m = he.F.shape[0]
    h1, h2 = he.interior()
    across = np.full(3 * m, -1, dtype=np.int32)
    across[h1], across[h2] = h2 // 3, h1 // 3
    has = across >= 0
    indptr = np.zeros(m + 1, dtype=np.int32)
    np.cumsum(has.reshape(-1, 3).sum(axis=1), out=indptr[1:])
    A = sp.csc_matrix((np.ones(int(indptr[-1]), dtype=np.int32), across[has], indptr), shape=(m, m))
    count, labels, _ = igl.connected_components(A)
    return int(count), np.asarray(labels, dtype=np.int64)


def _vertex_manifold(he: _HalfEdges) -> np.ndarray:
    """(n,) bool ``igl.is_vertex_manifold(F)``, padded with True past ``F.max()``, on an edge-manifold ``F``.

    A vertex is manifold iff the faces around it form one fan (a disk or a half-disk): its corners
    are one component of the corner graph, where the corners of two faces sharing an edge are
    joined at each end of the edge. (libigl floods the faces around the vertex across any shared
    edge, which without duplicate faces is an edge containing the vertex; it also calls an
    unreferenced vertex below ``F.max()`` non-manifold.) Each corner has two edges at its vertex,
    so the components are cycles or paths: from one corner per vertex, walk around the vertex,
    crossing an edge and leaving the next corner through its other edge, until the walk comes back
    or meets the boundary (then walk the other way too), and compare the corners met with the
    vertex's corners. All vertices walk at once, one vectorised step per corner of the largest fan.
    """
    N = he.src.size
    h1, h2 = he.interior()
    n1, n2 = he.next(h1), he.next(h2)
    opposite = he.src[h1] != he.src[h2]  # h2 runs the other way (a consistently oriented pair)
    # state 2c: at corner c, leaving across the edge of half-edge c; 2c + 1: across the one before c
    out_start, in_start = 2 * h1, np.where(opposite, 2 * n2 + 1, 2 * h2)  # corners at the start of h1
    out_end, in_end = 2 * n1 + 1, np.where(opposite, 2 * h2, 2 * n2 + 1)  # corners at its end
    link = np.full(2 * N, -1, dtype=np.int64)
    link[out_start], link[in_start], link[out_end], link[in_end] = in_start, out_start, in_end, out_end
    step = link ^ 1  # cross the edge, then leave through the other one; the boundary (-1) stays negative
    corners = np.bincount(he.src, minlength=he.n)
    first = np.full(he.n, -1, dtype=np.int64)
    first[he.src] = np.arange(N)  # a corner of each vertex (any one will do)
    verts = np.flatnonzero(corners)
    met = np.ones(verts.size, dtype=np.int64)
    for side in (0, 1):
        start = 2 * first[verts] + side
        walker = np.arange(verts.size) if side == 0 else np.flatnonzero(open_)
        state = step[start[walker]]
        closed = np.zeros(verts.size, dtype=bool)
        for _ in range(N):
            if walker.size == 0:
                break
            ended = state < 0
            back = state == start[walker]
            closed[walker[back]] = True
            go = ~(ended | back)
            walker, state = walker[go], state[go]
            met[walker] += 1
            state = step[state]
        if side == 0:
            open_ = ~closed  # met the boundary: walk the other way from the first corner too
    ok = np.zeros(he.n, dtype=bool)
    ok[verts] = met == corners[verts]
    ok[int(he.F.max()) + 1 :] = True  # vertices past the largest index are unreferenced; cleanup removed those
    return ok


def _check_manifold(F: np.ndarray, n: int, label: str, he: _HalfEdges | None = None) -> None:
    he = he if he is not None else _HalfEdges(F, n)
    if not he.edge_manifold():
        half = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        edges, inverse, counts = np.unique(half, axis=0, return_inverse=True, return_counts=True)
        bad = np.flatnonzero(counts > 2)
        faces = np.isin(inverse.reshape(-1, 3), bad).any(axis=1)
        shown = ", ".join(f"({a}, {b})" for a, b in edges[bad[:5]].tolist())
        raise NonManifoldError(
            f"{label}: {bad.size} non-manifold edges are shared by more than two faces (first edges "
            f"{shown}; faces {first_indices(faces)}); the method needs a 2-manifold surface: delete the "
            "extra faces or split the edge (MeshLab: Filters > Cleaning and Repairing > Repair non "
            "Manifold Edges)"
        )
    ok = _vertex_manifold(he)
    if not ok.all():
        raise NonManifoldError(
            f"{label}: {int((~ok).sum())} non-manifold vertices, where sheets touch at a single point "
            f"(first vertices {first_indices(~ok)}); their faces do not form one disk or half-disk: split "
            "the vertex or separate the sheets (MeshLab: Filters > Cleaning and Repairing > Repair non "
            "Manifold Vertices)"
        )


def _single_component(V, F, keep_largest: bool, report: dict, label: str, he: _HalfEdges | None = None):
    """Faces connected through shared edges (``igl.facet_components`` on an edge-manifold ``F``)."""
    he = he if he is not None else _HalfEdges(F, V.shape[0])
    n_comp, labels = _face_components(he)
    report["dropped_component_faces"] = []
    report["dropped_faces"] = 0
    report["dropped_vertices"] = 0
    if int(n_comp) <= 1:
        return V, F
    sizes = np.bincount(labels)
    starts = np.full(sizes.size, labels.size, dtype=np.int64)
    np.minimum.at(starts, labels, np.arange(labels.size, dtype=np.int64))
    order = np.lexsort((starts, -sizes))  # largest first; on ties, the one with the lowest face index
    seam = _seam_between_components(V, F, labels, he)
    if not keep_largest:
        counts = list_counts("connected components", sizes[order].tolist())
        where = f"by face count (the smaller ones start at faces {first_indices(starts[order[1:]])})"
        if seam is not None:
            raise ComponentsError(
                f"{label}: the mesh has {counts} {where}, and {seam[0]} of their boundary vertices lie "
                f"within {seam[1]:.3g} of a boundary vertex of another component (first vertices "
                f"{first_indices(seam[2])}): one part whose pieces were exported unwelded along a seam; weld "
                f"it: load with weld_tolerance={seam[3]:g} (CLI: --weld-tolerance {seam[3]:g}, in mesh units) "
                "or merge close vertices in a modeller. Keeping the largest piece would slice only part of it"
            )
        raise ComponentsError(
            f"{label}: the mesh has {counts} {where}; the method slices one connected part: keep the "
            "largest with keep_largest=True (CLI: --keep-largest) or split the parts into separate files"
        )
    if seam is not None:
        log.warning(
            "%s: %d boundary vertices of the components lie within %.3g of another component's (first "
            "vertices %s): an unwelded seam; keeping the largest slices only part of the part, "
            "weld_tolerance=%g (CLI: --weld-tolerance) would join them",
            label, seam[0], seam[1], first_indices(seam[2]), seam[3],
        )  # fmt: skip
    keep = labels == order[0]
    used = np.zeros(V.shape[0], dtype=bool)
    used[F[keep]] = True
    remap = np.cumsum(used) - 1
    report["dropped_components"] = int(n_comp) - 1
    report["dropped_component_faces"] = [int(s) for s in sizes[order[1:]]]
    report["dropped_faces"] = int((~keep).sum())
    report["dropped_vertices"] = int((~used).sum())
    log.warning(
        "%s: kept the largest of %d components (%d faces), dropped %d faces",
        label, n_comp, int(keep.sum()), report["dropped_faces"],
    )  # fmt: skip
    return np.ascontiguousarray(V[used]), np.ascontiguousarray(remap[F[keep]])


def _seam_between_components(V, F, labels: np.ndarray, he: _HalfEdges) -> tuple | None:
    """:func:`_unwelded_seam` over the boundary vertices, counting only pairs in different
    components (``labels`` per face): pieces of one part exported unwelded along a seam.

    Only a seam whose weld (at the suggested tolerance) would make fewer components of a manifold
    surface counts: separate parts that merely touch (at a point, or wall to wall) are not one part.
    """
    b = np.unique(he.src[he.boundary()])
    if b.size < 2:
        return None
    part = np.empty(V.shape[0], dtype=np.int64)
    part[F.reshape(-1)] = np.repeat(labels, 3)  # a vertex's faces share its component
    seam = _unwelded_seam(V, F, b, part)
    if seam is None:
        return None
    from scipy.spatial import cKDTree  # deferred: start-up time (as in _unwelded_seam)
    from scipy.sparse.csgraph import connected_components

    # what loading with that tolerance does: every vertex pair within it merged (not only on the
    # boundary: parts wall to wall have coincident walls), collapsed and repeated faces removed
    pairs = cKDTree(V).query_pairs(seam[3], output_type="ndarray")
    n = V.shape[0]
    _, rep = connected_components(sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)),
                                  directed=False)
    G = rep[F]
    G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 2] != G[:, 0])]
    G = G[np.sort(np.unique(np.sort(G, axis=1), axis=0, return_index=True)[1])]
    welded = _HalfEdges(G, n)
    if not welded.edge_manifold() or not _vertex_manifold(welded)[np.unique(G)].all():
        return None
    if _face_components(welded)[0] >= int(labels.max()) + 1:
        return None
    return seam


def _same_orientation(F: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(m,) bool: row ``G[f]`` is a cyclic rotation of ``F[f]`` (not of its reverse)."""
    rows = np.arange(F.shape[0])
    at = np.argmax(G == F[:, :1], axis=1)
    return G[rows, (at + 1) % 3] == F[:, 1]


def _coherent(F: np.ndarray, n: int) -> bool:
    """Every directed edge occurs once: on an edge-manifold surface, a coherent orientation."""
    half = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(half[:, 0] * np.int64(n) + half[:, 1])
    return not (key[1:] == key[:-1]).any()


def _already_coherent(V, F, report: dict) -> bool:
    """True (and no re-orientation counted) if ``F`` is already coherent: :func:`_orient` would
    return it as it is, and it is orientable (every directed edge occurs once)."""
    if not _coherent(F, V.shape[0]):
        return False
    report["reoriented_faces"] = 0
    return True


def _orient(V, F, report: dict, label: str) -> np.ndarray:
    """MeshLab's coherent re-orientation, keeping the orientation most input faces already have.

    An already coherent surface (:func:`_coherent`) is returned as it is without calling MeshLab:
    its re-orientation would keep every face or flip every face, and the majority rule then keeps
    every face.
    """
    if _coherent(F, V.shape[0]):
        report["reoriented_faces"] = 0
        return F
    ms = _meshset(V, F)
    _apply(ms, "meshing_re_orient_faces_coherently", label)
    G = np.asarray(ms.current_mesh().face_matrix(), dtype=np.int64)
    if G.shape != F.shape or not np.array_equal(np.sort(G, axis=1), np.sort(F, axis=1)):
        raise DegenerateMeshError(f"{label}: coherent re-orientation changed the faces; repair the mesh in a modeller")
    flipped = ~_same_orientation(F, G)
    m = F.shape[0]
    if 2 * flipped.sum() > m or (2 * flipped.sum() == m and flipped[0]):
        flipped = ~flipped  # MeshLab seeds from one face; follow the majority instead
    report["reoriented_faces"] = int(flipped.sum())
    if not flipped.any():
        return F
    F = F.copy()
    F[flipped] = F[flipped][:, [0, 2, 1]]
    return F


def _check_orientable(F: np.ndarray, n: int, label: str) -> None:
    """Every edge must be traversed at most once per direction (twice in opposite directions inside)."""
    half = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = half[:, 0] * np.int64(n) + half[:, 1]
    s = np.sort(key)
    dup = np.unique(s[1:][s[1:] == s[:-1]])
    if dup.size:
        faces = np.isin(key, dup).reshape(-1, 3).any(axis=1)
        shown = ", ".join(f"({k // n}, {k % n})" for k in dup[:5].tolist())
        raise NonOrientableError(
            f"{label}: the surface is not orientable (like a Moebius strip): after coherent "
            f"re-orientation {dup.size} edges are still traversed twice in the same direction "
            f"(first edges {shown}; faces {first_indices(faces)}); the method needs a two-sided "
            "surface: remodel the part without the twist"
        )


def _boundary_loops(he: _HalfEdges) -> tuple[int, np.ndarray] | None:
    """``(number of boundary loops, sorted boundary vertices)`` of a manifold, oriented ``F``.

    Every boundary vertex then starts exactly one boundary half-edge, so "the boundary half-edge
    starting where this one ends" is a permutation whose cycles are the loops; they are counted by
    pointer jumping (each vertex learns the smallest vertex of its loop). ``None`` if ``F`` is not
    such a mesh (the caller then asks libigl).
    """
    hb = he.boundary()
    a, b = he.src[hb], he.dst[hb]
    k = a.size
    slot = np.full(he.n, -1, dtype=np.int64)
    slot[a] = np.arange(k)
    if k == 0:
        return 0, a
    succ = slot[b]
    if (succ < 0).any() or (slot[a] != np.arange(k)).any() or np.bincount(succ, minlength=k).max() != 1:
        return None
    low = np.arange(k)
    for _ in range(max(1, int(k - 1).bit_length())):
        low = np.minimum(low, low[succ])
        succ = succ[succ]
    return int((low == np.arange(k)).sum()), np.sort(a)


def _check_boundary(V: np.ndarray, F: np.ndarray, label: str, he: _HalfEdges | None = None) -> int:
    he = he if he is not None else _HalfEdges(F, V.shape[0])
    found = _boundary_loops(he)
    if found is None:  # not a manifold oriented boundary (cannot happen after the checks above): ask libigl
        loops = igl.boundary_loop_all(F)
        b = np.unique(np.concatenate([np.asarray(lp, dtype=np.int64) for lp in loops] + [np.zeros(0, np.int64)]))
        found = len(loops), b
    n_loops, b = found
    if n_loops == 0:
        raise BoundaryError(
            f"{label}: the mesh is closed (0 boundary edges, {F.shape[0]} faces); the method slices "
            "open surfaces: cut the part's interfaces open (delete the faces of the bottom and top "
            "caps where the part meets its neighbours or the print bed) and export again"
        )
    seam = _unwelded_seam(V, F, b)
    if n_loops == 1:
        loop = np.asarray(igl.boundary_loop_all(F)[0], dtype=np.int64)  # libigl's order, for the message
        if seam is not None:
            raise BoundaryError(
                f"{label}: the surface has only one boundary loop ({loop.size} vertices, first vertices "
                f"{first_indices(loop)}), and {seam[0]} of its vertices lie within {seam[1]:.3g} of another "
                f"boundary vertex (first vertices {first_indices(seam[2])}): an unwelded seam, whose two sides "
                f"were exported as separate vertices; weld it: load with weld_tolerance={seam[3]:g} "
                f"(CLI: --weld-tolerance {seam[3]:g}, in mesh units) or merge close vertices in a modeller"
            )
        # a dome, cup or vase with a base: one interface; the single-distance and planar fields
        # slice it, the paper's fields refuse it by name (igl_slicer.field.build_field)
    if seam is not None:
        log.warning(
            "%s: %d boundary vertices lie within %.3g of another boundary vertex (first vertices %s): an "
            "unwelded seam adds boundary loops; weld it with weld_tolerance=%g (CLI: --weld-tolerance)",
            label, seam[0], seam[1], first_indices(seam[2]), seam[3],
        )  # fmt: skip
    return n_loops


def _unwelded_seam(V: np.ndarray, F: np.ndarray, b: np.ndarray, part: np.ndarray | None = None) -> tuple | None:
    """Boundary vertices closer to another boundary vertex than 1 % of the median edge length and
    than 1 % of the shortest edge at either vertex.

    ``b`` are the boundary vertices; with ``part`` (a label per vertex) only pairs with different
    labels count. Returns ``(count, largest gap, vertex indices, suggested
    weld_tolerance)`` or ``None``. Such pairs are the two sides of a seam that was exported without
    welding (cleanup already merged bit-identical ones); the suggestion is the largest gap doubled,
    rounded up to one digit. A numpy sweep first rules out any pair within 1 % of an upper median
    (a bound on the radius); only if it cannot is scipy's KD-tree asked (imported then).
    """
    if b.size < 2:
        return None
    with np.errstate(over="ignore", invalid="ignore"):  # coordinates near 1e308 overflow squared
        src, dst = F.reshape(-1), F[:, [1, 2, 0]].reshape(-1)
        X, Y, Z = V[:, 0], V[:, 1], V[:, 2]
        dx, dy, dz = X[src] - X[dst], Y[src] - Y[dst], Z[src] - Z[dst]
        lengths = np.sqrt(dx * dx + dy * dy + dz * dz)
        upper = float(np.partition(lengths, lengths.size // 2)[lengths.size // 2])  # >= the median
        if math.isfinite(upper) and not _maybe_close(V[b], 0.01 * upper):
            return None
        E = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        scale = float(np.median(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)))
        if not (math.isfinite(scale) and scale > 0):
            return None
        from scipy.spatial import cKDTree  # deferred: start-up time (see the igl_slicer.cli docstring)

        try:
            pairs = cKDTree(V[b]).query_pairs(0.01 * scale, output_type="ndarray")
        except ValueError:  # scipy refuses distances that overflow; such a mesh has no welding hint
            return None
        if pairs.size == 0:
            return None
        # a seam's two sides are close compared with the edges at them; vertices of a part that is
        # thin there (a squashed tube's rims) are as close as their own edges are long: no seam
        u, v = b[pairs[:, 0]], b[pairs[:, 1]]
        gaps = np.linalg.norm(V[u] - V[v], axis=1)
        shortest = np.full(V.shape[0], np.inf)
        np.minimum.at(shortest, src, lengths)
        np.minimum.at(shortest, dst, lengths)
        # coincident pairs left after cleanup are pinches kept apart on purpose (_unweld_pinches)
        seam = (gaps > 0) & (gaps < 0.01 * np.minimum(shortest[u], shortest[v]))
        if part is not None:
            seam &= part[u] != part[v]
        if not seam.any():
            return None
        pairs, gap = pairs[seam], float(gaps[seam].max())
    close = np.unique(b[pairs.reshape(-1)])
    want = max(2 * gap, np.finfo(float).tiny)
    digits = math.floor(math.log10(want))
    suggest = math.ceil(want / 10**digits) * 10**digits
    return int(close.size), gap, close, float(f"{suggest:.1g}")


#: a direction for :func:`_maybe_close`'s sweep that no boundary plane of a real part is normal to
_SWEEP = np.array([0.6133, 0.5309, 0.5847]) / np.linalg.norm([0.6133, 0.5309, 0.5847])


def _maybe_close(P: np.ndarray, r: float) -> bool:
    """False only if no two of the points ``P`` are within ``r`` (True: maybe, or too many to check).

    Points within ``r`` are within ``r`` along any unit direction: sort along one, pair each point
    with those ahead of it within ``r`` (plus a round-off margin), and measure those pairs.
    """
    s = P @ _SWEEP
    order = np.argsort(s)
    s = s[order]
    reach = r * (1 + 1e-9) + 8 * np.finfo(float).eps * float(np.abs(P).max())
    ahead = np.searchsorted(s, s + reach, side="right") - np.arange(1, s.size + 1)
    total = int(ahead.sum())
    if not math.isfinite(reach) or total > 16 * s.size:
        return True
    i = np.repeat(np.arange(s.size), ahead)
    j = i + 1 + np.arange(total) - np.repeat(np.cumsum(ahead) - ahead, ahead)
    D = P[order[i]] - P[order[j]]
    return bool((np.einsum("ij,ij->i", D, D) <= (r * r) * (1 + 1e-6)).any())


# ====================================================================== self-intersections
def _report_self_intersections(V, F, report: dict, label: str, he: _HalfEdges | None = None) -> None:
    """MeshLab's self-intersecting faces, counted in the report; pymeshlab runs only if needed.

    :func:`_no_self_intersections` first tries to prove, in numpy, that MeshLab's test selects no
    face; when it cannot (an intersection, or a configuration too close to one to be sure), MeshLab
    itself decides, so the report is MeshLab's in every case.
    """
    if _no_self_intersections(V, F, he if he is not None else _HalfEdges(F, V.shape[0])):
        idx = np.zeros(0, dtype=np.int64)
    else:
        ms = _meshset(V, F)
        _apply(ms, "compute_selection_by_self_intersections_per_face", label)
        idx = np.flatnonzero(np.asarray(ms.current_mesh().face_selection_array(), dtype=bool).reshape(-1))
    report["self_intersecting_faces"] = int(idx.size)
    report["self_intersecting_face_indices"] = [int(i) for i in idx[:MAX_REPORTED_INDICES]]
    if idx.size:
        log.warning(
            "%s: MeshLab finds %d faces crossing other faces (first faces %s); where they do cross, the printed "
            "layers will collide: look at them (MeshLab: Filters > Selection > Select Self Intersecting Faces; its test "
            "is floating point and can flag faces that only come close) and fix the model",
            label, idx.size, first_indices(idx),
        )  # fmt: skip


#: the determinant below which MeshLab's line-triangle test calls a line parallel (vcglib
#: ``IntersectionLineTriangle``'s ``EPSIL``), in mesh units squared
_MESHLAB_EPSIL = 1e-6

#: relative margin (to the coordinates' magnitude) of the numpy decisions in
#: :func:`_no_self_intersections`, a million times the round-off of MeshLab's floating-point tests
_MARGIN = 1e-9


def _no_self_intersections(V: np.ndarray, F: np.ndarray, he: _HalfEdges) -> bool:
    """True only if MeshLab's ``compute_selection_by_self_intersections_per_face`` selects no face.

    For every pair of faces (vcglib ``Clean::SelfIntersections``) MeshLab reports: faces with the
    same three vertices (cleanup removed those); never faces sharing an edge; for faces sharing one
    vertex, whether the segment halfway between the shared vertex and the opposite edge of one
    face crosses the other face strictly inside (a floating-point line-triangle test); for
    vertex-disjoint faces, whether the triangles intersect (a floating-point triangle-triangle
    test). Both conditions are proven false with margins far above the round-off of those tests,
    by :func:`_fans_embedded` and :func:`_disjoint_faces_apart`; anything closer returns False.
    """
    with np.errstate(all="ignore"):
        return _fans_embedded(V, F, he) and _disjoint_faces_apart(V, F)


def _fans_embedded(V: np.ndarray, F: np.ndarray, he: _HalfEdges) -> bool:
    """No two faces sharing only a vertex can pass MeshLab's shared-vertex test.

    Around each vertex ``v``, project its faces along their mean normal ``w``: if every face keeps
    its orientation and the projected corner angles add up to one turn (less than one at a
    boundary vertex), the projected corners are disjoint sectors, so two faces around ``v`` that
    do not share an edge meet only at ``v``, with an angular gap ``theta`` of at least the smallest
    corner angle (at a boundary vertex also the open angle). Each face's halfway segment then lies
    at least ``h / 2 * sin(theta)`` from the other face (``h``: the projected height of the face
    over ``v``, at least twice its projected area over the opposite edge), and MeshLab's
    line-triangle test cannot accept it while that distance exceeds the test's round-off (bounded
    with the largest edge around ``v``, the smallest opposite edge, the largest coordinate and
    MeshLab's determinant threshold; a safety factor of 1e4 on top).
    """
    n = V.shape[0]
    X = [np.ascontiguousarray(V[:, i]) for i in range(3)]
    P = [[X[i][F[:, k]] for i in range(3)] for k in range(3)]  # P[k][i]: coordinate i of corner k
    E = [[P[(k + 1) % 3][i] - P[k][i] for i in range(3)] for k in range(3)]  # edge from corner k to k + 1
    ell = [np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) for e in E]
    u, v = E[0], [-x for x in E[2]]
    N = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]  # twice the area long
    W = [sum(np.bincount(F[:, k], weights=N[i], minlength=n) for k in range(3)) for i in range(3)]
    norm = np.sqrt(W[0] * W[0] + W[1] * W[1] + W[2] * W[2])
    if not (norm > 0).all():
        return False
    W = [x / norm for x in W]
    turn, faces = np.zeros(n), np.bincount(F.reshape(-1), minlength=n)
    smallest, height, opposite = np.full(n, np.inf), np.full(n, np.inf), np.full(n, np.inf)
    longest = np.zeros(n)
    for k in range(3):  # corner k of every face: edges a (leaving) and b (arriving, reversed)
        at = F[:, k]
        w = [x[at] for x in W]
        a, b = E[k], [-x for x in E[(k + 2) % 3]]
        la, lb, lo = ell[k], ell[(k + 2) % 3], ell[(k + 1) % 3]
        s = N[0] * w[0] + N[1] * w[1] + N[2] * w[2]  # w . (a x b): the projected orientation
        if not (s > 1e-6 * la * lb).all():  # every face clearly keeps its orientation (and its angle is accurate)
            return False
        aw, bw = a[0] * w[0] + a[1] * w[1] + a[2] * w[2], b[0] * w[0] + b[1] * w[1] + b[2] * w[2]
        alpha = np.arctan2(s, a[0] * b[0] + a[1] * b[1] + a[2] * b[2] - aw * bw)  # the projected angle
        turn += np.bincount(at, weights=alpha, minlength=n)
        np.minimum.at(smallest, at, alpha)
        np.minimum.at(height, at, s / lo)
        np.minimum.at(opposite, at, lo)
        np.maximum.at(longest, at, np.maximum(np.maximum(la, lb), lo))
    border = np.zeros(n, dtype=bool)
    border[he.src[he.boundary()]] = True
    gap = np.where(border, np.minimum(smallest, 2 * np.pi - turn), smallest)
    fans = np.where(border, faces >= 3, faces >= 4)  # vertices with two faces sharing only the vertex
    if not np.where(border, turn < 2 * np.pi - 1e-6, turn < 3 * np.pi)[fans].all():
        return False  # a fan overlapping itself in projection, or nearly closing at the boundary
    clearance = 0.25 * height * np.sin(np.minimum(gap, np.pi / 2))
    R = float(np.abs(V).max())
    roundoff = 1e4 * np.finfo(float).eps * (longest**3 / _MESHLAB_EPSIL + R * longest / opposite + R + longest)
    return bool((clearance > roundoff)[fans].all())


def _disjoint_faces_apart(V: np.ndarray, F: np.ndarray) -> bool:
    """No two faces without a shared vertex can pass MeshLab's triangle-triangle test.

    MeshLab tests such pairs, when their bounding boxes overlap, with Moller's interval test in
    floating point (vcglib ``NoDivTriTriIsect``), which is reliable away from degenerate
    configurations but not near them: on two coplanar faces it may report an intersection across
    a visible gap. So a candidate pair (:func:`_candidate_pairs`) is cleared only if either all
    three corners of one face lie on the same side of the other's plane by far more than the
    round-off of the test's signed distances (it then stops at once), or the faces cross each
    other's planes transversally (the planes clearly not parallel, no edge of one face within
    round-off of the other's plane, so that the test's intervals on the planes' common line are
    accurate) and one of the 17 axes that separate any two disjoint triangles separates them by a
    gap that the test's interval arithmetic cannot close.
    """
    found = _candidate_pairs(V, F)
    if found is None:
        return False
    f, g = found
    X = [np.ascontiguousarray(V[:, i]) for i in range(3)]
    # every 16th pair first: a mesh with (nearly) coplanar pairs, which go to MeshLab, fails fast
    return _pairs_apart(X, F, f[::16], g[::16]) and _pairs_apart(X, F, f, g)


def _pairs_apart(X: list, F: np.ndarray, f: np.ndarray, g: np.ndarray) -> bool:
    """:func:`_disjoint_faces_apart` for the candidate pairs ``(f, g)`` (``X``: the coordinate columns)."""
    if f.size == 0:
        return True
    corners = [[x[F[t, k]] for x in X] for t in (f, g) for k in range(3)]  # 6 corners, 3 coordinates each
    R = np.zeros(f.size)  # the largest coordinate: the scale of the test's round-off
    for c in corners:
        R = np.maximum(R, np.maximum(np.maximum(np.abs(c[0]), np.abs(c[1])), np.abs(c[2])))
    pts = [[c[i] - corners[0][i] for i in range(3)] for c in corners]  # relative to a corner of f

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    def minus(a, b):
        return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]

    eP = [minus(pts[(k + 1) % 3], pts[k]) for k in range(3)]
    eQ = [minus(pts[3 + (k + 1) % 3], pts[3 + k]) for k in range(3)]
    nP, nQ = cross(eP[0], eP[1]), cross(eQ[0], eQ[1])
    lP, lQ = np.sqrt(dot(nP, nP)), np.sqrt(dot(nQ, nQ))
    dQ = [dot(nP, pts[3 + k]) / lP for k in range(3)]  # distances of g's corners to f's plane
    dP = [dot(nQ, minus(pts[k], pts[3])) / lQ for k in range(3)]  # ... and of f's corners to g's plane
    tiny = _MARGIN * R

    def one_side(d, tol):
        return ((d[0] > tol) & (d[1] > tol) & (d[2] > tol)) | ((d[0] < -tol) & (d[1] < -tol) & (d[2] < -tol))

    cleared = one_side(dQ, tiny) | one_side(dP, tiny)
    rest = np.flatnonzero(~cleared)
    if rest.size == 0:
        return True

    def keep(vectors):
        return [[x[rest] for x in v] for v in vectors]

    pts, eP, eQ, (nP, nQ) = keep(pts), keep(eP), keep(eQ), keep([nP, nQ])
    R, lP, lQ = R[rest], lP[rest], lQ[rest]
    dQ, dP = [d[rest] for d in dQ], [d[rest] for d in dP]
    D = cross(nP, nQ)
    clear = 100 * tiny[rest]  # an edge with a corner this far from the other plane crosses it accurately
    near_P = (np.abs(dP[0]) <= clear).astype(int) + (np.abs(dP[1]) <= clear) + (np.abs(dP[2]) <= clear)
    near_Q = (np.abs(dQ[0]) <= clear).astype(int) + (np.abs(dQ[1]) <= clear) + (np.abs(dQ[2]) <= clear)
    transversal = (near_P <= 1) & (near_Q <= 1)  # no edge (nearly) in the other plane
    transversal &= np.maximum(np.maximum(np.abs(D[0]), np.abs(D[1])), np.abs(D[2])) > 1e-6 * lP * lQ
    if not transversal.all():
        return False  # a pair (nearly) in one plane, or with an edge in the other's plane: MeshLab decides
    extent = np.zeros(rest.size)
    for x in pts:
        extent = np.maximum(extent, np.maximum(np.maximum(np.abs(x[0]), np.abs(x[1])), np.abs(x[2])))
    need = 1e-5 * extent + tiny[rest]
    # the candidate separating axes, tried in turn on the pairs no axis has separated yet
    axes = ([lambda: nP, lambda: nQ] + [lambda i=i, j=j: cross(eP[i], eQ[j]) for i in range(3) for j in range(3)]
            + [lambda i=i: cross(nP, eP[i]) for i in range(3)] + [lambda j=j: cross(nQ, eQ[j]) for j in range(3)])
    for axis in axes:  # separated along some axis by the gap ``need``
        ax = axis()
        p0, p1, p2, q0, q1, q2 = (dot(x, ax) for x in pts)
        p_lo, p_hi = np.minimum(np.minimum(p0, p1), p2), np.maximum(np.maximum(p0, p1), p2)
        q_lo, q_hi = np.minimum(np.minimum(q0, q1), q2), np.maximum(np.maximum(q0, q1), q2)
        gap = np.maximum(q_lo - p_hi, p_lo - q_hi)
        left = np.flatnonzero(~(gap > need * np.sqrt(dot(ax, ax))))
        if left.size == 0:
            return True
        if left.size < need.size:
            pts, eP, eQ, (nP, nQ) = ([[x[left] for x in v] for v in group] for group in (pts, eP, eQ, [nP, nQ]))
            need = need[left]
    return False


def _candidate_pairs(V: np.ndarray, F: np.ndarray, spread: float = 2.0):
    """Faces ``(f, g)`` sharing no vertex whose bounding boxes overlap (some pairs repeated).

    ``None`` if the grid would be too large for this mesh (a few huge faces among small ones).
    Cells are sorted by decreasing size, so the pairs ``(i, i + d)`` of the cell-sorted face list
    are tested for all ``d`` at once on array slices: those within one cell, with overlapping
    boxes (rounded outwards to float32) and no common vertex.
    """
    m = F.shape[0]
    X = [np.ascontiguousarray(V[:, i]) for i in range(3)]
    P = [[x[F[:, k]] for k in range(3)] for x in X]
    lo = [np.minimum(np.minimum(p[0], p[1]), p[2]) for p in P]
    hi = [np.maximum(np.maximum(p[0], p[1]), p[2]) for p in P]
    extent = np.maximum(np.maximum(hi[0] - lo[0], hi[1] - lo[1]), hi[2] - lo[2])
    h = spread * float(np.partition(extent, m // 2)[m // 2])
    if not (math.isfinite(h) and h > 0):
        return None
    c0 = [np.floor((lo[i] - lo[i].min()) / h).astype(np.int64) for i in range(3)]
    span = [np.floor((hi[i] - lo[i].min()) / h).astype(np.int64) - c0[i] + 1 for i in range(3)]
    dims = [int(c0[i].max() + span[i].max()) + 1 for i in range(3)]
    if int((span[0] * span[1] * span[2]).sum()) > 16 * m or float(dims[0]) * dims[1] * dims[2] > 2.0**62:
        return None
    base = (c0[0] * dims[1] + c0[1]) * dims[2] + c0[2]
    cells, faces = [], []
    every = np.arange(m)
    for dx in range(int(span[0].max())):  # the cells at offset (dx, dy, dz) from the box's first cell
        fx = every[span[0] > dx] if dx else every
        for dy in range(int(span[1][fx].max())):
            fy = fx[span[1][fx] > dy] if dy else fx
            for dz in range(int(span[2][fy].max())):
                fz = fy[span[2][fy] > dz] if dz else fy
                cells.append(base[fz] + (dx * dims[1] + dy) * dims[2] + dz)
                faces.append(fz)
    cell, face = np.concatenate(cells), np.concatenate(faces)
    order = np.argsort(cell)
    cell, face = cell[order], face[order]
    total = cell.size
    first = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    size = np.diff(np.r_[first, total])
    if int((size.astype(np.int64) ** 2).sum()) > 128 * m:
        return None
    keep = size > 1
    first, size = first[keep], size[keep]
    by_size = np.argsort(-size, kind="stable")
    first, size = first[by_size], size[by_size]
    pos = np.repeat(first - np.cumsum(np.r_[0, size[:-1]]), size) + np.arange(int(size.sum()))
    S = face[pos]  # faces, cell after cell, the largest cells first
    group = np.repeat(np.arange(size.size, dtype=np.int32), size)
    end = np.cumsum(size)
    down, up = np.float32(-np.inf), np.float32(np.inf)
    L = [np.nextafter(x.astype(np.float32), down)[S] for x in lo]  # float32 boxes, rounded outwards
    H = [np.nextafter(x.astype(np.float32), up)[S] for x in hi]
    C = [F[:, k].astype(np.int32)[S] for k in range(3)]
    ok = np.empty(S.size, dtype=bool)
    tmp = np.empty(S.size, dtype=bool)
    out_f, out_g = [], []
    for d in range(1, int(size[0]) if size.size else 0):
        cells_left = int(np.searchsorted(-size, -d, side="left"))  # the cells with more than d faces
        n = int(end[cells_left - 1]) - d
        o, t = ok[:n], tmp[:n]
        np.equal(group[:n], group[d : d + n], out=o)
        for i in range(3):
            np.less_equal(L[i][:n], H[i][d : d + n], out=t)
            o &= t
            np.less_equal(L[i][d : d + n], H[i][:n], out=t)
            o &= t
        at = np.flatnonzero(o)
        A, B = [c[at] for c in C], [c[at + d] for c in C]
        apart = (A[0] != B[0]) & (A[0] != B[1]) & (A[0] != B[2]) & (A[1] != B[0]) & (A[1] != B[1])
        apart &= (A[1] != B[2]) & (A[2] != B[0]) & (A[2] != B[1]) & (A[2] != B[2])
        at = at[apart]
        out_f.append(S[at])
        out_g.append(S[at + d])
    if not out_f:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_f), np.concatenate(out_g)

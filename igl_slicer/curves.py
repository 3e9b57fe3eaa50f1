"""Iso-curves of a per-vertex field: paper sec. 2.3.3 (phases 1-6) and appendices 3-4.

Stages (paper phase -> function):

====================  ===============================  ==========================================
phase                 function                         output
====================  ===============================  ==========================================
1 segment extraction  :func:`extract_segments`         :class:`Segments` (one per crossed face)
2-3 clustering/order  :func:`assemble`                 ordered :class:`Polyline` per component
(fallback, eq. 36-38) :func:`assemble_soup`            the same from a bare segment soup
4 quality filters     :func:`passes_filters`           eq. 41
5 smoothing           :func:`smooth_polyline`          Savitzky-Golay (eq. 42), ends pinned
6 resampling          :func:`resample_polyline`        eq. A14-A18
all, one level        :func:`curves_at_level`          :class:`LevelCurves`
TAGAS input (eq. 28)  :func:`length_weighted_gradient` g_m
====================  ===============================  ==========================================

Degenerate levels. A vertex whose value equals the level gets a strict side by symbolic
perturbation: the level is read as ``tau - 0`` (``f_v >= tau`` counts as *above*), except at or
below the field minimum, where it is read as ``tau + 0`` (``f_v > tau`` is above). Every
triangle then has exactly 0 or 2 crossed edges, the crossed set is the level set of a generic
field, so the curves are 1-manifolds: no segment is dropped or duplicated, and the terminal
levels ``tau = min f`` and ``tau = max f`` return the boundary loops on which ``f`` is constant.
A crossing point depends on its edge only (it is interpolated from the edge's end that comes
first in :attr:`Mesh.vertex_rank`, a geometric order), so the two faces of an edge share it bit for
bit and it does not change when the mesh is renumbered. A vertex on
the level makes the crossings of several edges coincide (``t`` is exactly 0 or 1): the segments
in the faces of its fan then have zero length. They are kept in :class:`Segments` (they carry
the connectivity, and weigh nothing in eq. 28) and the repeated points are removed when the
polylines are assembled.

Orientation. A segment runs from its *tail* edge to its *head* edge in the direction
``n x grad f`` (n the face normal from the face's corner order), i.e. the boundary orientation of
the sub-level set ``{f < tau}``: walking along a curve on the side the normals point to, lower
values lie on the left. On a consistently oriented mesh the head edge of one segment is the tail
edge of the next one, so assembly is a successor map, no geometry involved.

Order of phases 5-6 (a deliberate change from the paper, which smooths then resamples): the
raw polyline is first resampled uniformly at its own density (as many points as it has), then
smoothed, then resampled to ``samples`` points, then projected onto the surface. Savitzky-Golay
assumes samples evenly spaced in the curve parameter; raw crossings cluster where the level
passes near a vertex (several edges of a fan crossed at ``t`` close to 0 or 1), and a window of 7
raw points there spans a fraction of an edge while elsewhere it spans several: the cluster is
over-weighted and the filter pulls neighbouring points toward it. After the first resampling the
window is a fixed arc length (7 mean spacings, i.e. a few edge lengths, the scale of the
discretisation noise the filter is meant to remove). The measured effect is in
``benchmarks/results/measurements-curves.md``.

Numbering independence. Nothing here depends on how vertices and faces are numbered or on the
corner order of a face: crossing points are bit-identical under renumbering (see above), a closed
curve starts at its lexicographically smallest raw point in ``(x, y, z)`` (fixed in
:func:`assemble`, i.e. *before* the resamplings, which therefore sample the same curve from the
same arc-length origin), components are ordered by geometry, and the surface projection breaks
near-ties between faces by geometry (:meth:`SurfaceProjector.project`), so the reported face, the
normal and the guard decisions that use the face are numbering-independent too. What remains is
the round-off of the field itself (the geodesic solve). The start rule is not invariant under a
rotation about the build axis; :mod:`igl_slicer.toolpath` re-seams closed curves anyway.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .config import CurvesConfig
from .errors import FieldError, MeshFormatError, NonOrientableError, first_indices
from .mesh import Mesh
from .model import Curve, closest_on_polylines, polyline_length
from .surface import SurfaceProjector

log = logging.getLogger(__name__)

#: Rounding tolerance of eq. 36, relative to the bounding-box diagonal of the segment soup.
EPS_ROUND = 1e-6
#: Connectivity factor k_theta of eq. 38.
K_THETA = 0.1
#: A raw point of a level curve is a corner of the part, which smoothing keeps, where the surface
#: creases there by at least CORNER_CREASE_DEG (the angle between the normals of the two faces the
#: curve passes through), the curve turns there by at least CORNER_TURN_DEG, and the raw points on
#: either side lie on flat surface (creases under CORNER_FLAT_DEG) or are such corners: the edge between two walls of a
#: column exported from CAD, not the crumples of a scan. Measured: no corner on the trusses, the
#: shipped example and the meshes of ../shared/data; one in ten curves of a tube jittered by 0.3
#: edge; every corner of square, triangular and hexagonal columns, whose curves smoothing otherwise
#: cut by up to 4.6 mm (0.9 h) across each corner
CORNER_CREASE_DEG = 50.0
CORNER_TURN_DEG = 45.0
CORNER_FLAT_DEG = 5.0


# ==================================================================================== data types
@dataclass(frozen=True, eq=False)
class Segments:
    """The iso-segments of one level (phase 1, eq. 34-35, A11-A13).

    Per crossed edge (sorted by edge id):

    Attributes
    ----------
    tau : float
        The level.
    edge_ids : (c,) int64
        Rows of ``mesh.edges`` crossed by the level, ascending.
    edge_t : (c,) float64
        Crossing parameter in [0, 1] on the edge ``edges[e] = (a, b)``: point = (1-t) p_a + t p_b
        (to round-off: the stored point is interpolated from the end first in ``Mesh.vertex_rank``).
    edge_points : (c, 3) float64
        The crossing points.

    Per segment (one per crossed face, sorted by face index):

    faces : (k,) int64
        The crossed face.
    ends : (k, 2) int64
        Indices into the per-edge arrays of the tail and head crossing; the segment runs
        tail -> head in the direction ``n x grad f``.
    lengths : (k,) float64
        Euclidean segment lengths (eq. 27); zero where the level passes through a vertex.
    """

    tau: float
    edge_ids: np.ndarray
    edge_t: np.ndarray
    edge_points: np.ndarray
    faces: np.ndarray
    ends: np.ndarray
    lengths: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(self.faces.shape[0])

    @property
    def edges(self) -> np.ndarray:
        """(k, 2) int64 edge ids (rows of ``mesh.edges``) of each segment's tail and head."""
        return self.edge_ids[self.ends]

    @property
    def points_a(self) -> np.ndarray:
        """(k, 3) float64 tail points."""
        return self.edge_points[self.ends[:, 0]]

    @property
    def points_b(self) -> np.ndarray:
        """(k, 3) float64 head points."""
        return self.edge_points[self.ends[:, 1]]

    @property
    def total_length(self) -> float:
        return float(self.lengths.sum())


@dataclass(frozen=True, eq=False)
class Polyline:
    """One assembled, ordered iso-curve component before smoothing (phases 2-3).

    Attributes
    ----------
    points : (n, 3) float64
        Ordered points; a closed polyline repeats its first point at the end (eq. 40).
    closed : bool
        True iff the component never reaches a boundary edge.
    component : int
        Rank of the component in the level's deterministic order.
    edge_ids : (n,) int64 or None
        Crossed edge (row of ``mesh.edges``) of each point; None for soups.
    faces : (n - 1,) int64 or None
        Face containing the piece from point i to point i + 1; None for soups.
    """

    points: np.ndarray
    closed: bool
    component: int
    edge_ids: np.ndarray | None = None
    faces: np.ndarray | None = None

    @property
    def n_distinct(self) -> int:
        """Number of distinct points (the closing repeat not counted)."""
        n = int(self.points.shape[0])
        return n - 1 if self.closed and n > 1 else n

    @property
    def length(self) -> float:
        return polyline_length(self.points)


@dataclass(frozen=True, eq=False)
class LevelCurves:
    """Everything one level produced: the raw segments (for g_m) and the final curves."""

    tau: float
    segments: Segments
    curves: tuple[Curve, ...]


# ==================================================================================== phase 1
class SegmentExtractor:
    """Segment extraction for many levels of one field (phase 1, amortised).

    Sorts the faces by their lowest field value once (O(m log m)); each level then visits only
    the faces whose value range can contain it, instead of all m faces.

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        Per-vertex field.
    """

    def __init__(self, mesh: Mesh, f):
        self.mesh = mesh
        self.f = _as_field(mesh, f).copy()  # a private, frozen copy: the face ranges below stay valid
        self.f.setflags(write=False)
        fF = self.f[mesh.F]
        lo = np.minimum(np.minimum(fF[:, 0], fF[:, 1]), fF[:, 2])
        hi = np.maximum(np.maximum(fF[:, 0], fF[:, 1]), fF[:, 2])
        span = hi - lo
        # faces with an unusually wide range are checked on every level, the rest by window
        cut = 4.0 * float(np.percentile(span, 99)) if span.size else 0.0
        wide = span > cut
        self._wide = np.flatnonzero(wide)
        narrow = np.flatnonzero(~wide)
        order = np.argsort(lo[narrow], kind="stable")
        self._narrow = narrow[order]
        self._lo_sorted = lo[self._narrow]
        self._span = float(span[narrow].max()) if narrow.size else 0.0
        self._lo, self._hi = lo, hi
        self.fmin = float(self.f.min()) if self.f.size else 0.0
        self.fmax = float(self.f.max()) if self.f.size else 0.0

    def candidates(self, tau: float, strict: bool) -> np.ndarray:
        """Sorted indices of the faces crossed by level ``tau`` under the given side rule."""
        a = np.searchsorted(self._lo_sorted, tau - self._span, side="left")
        b = np.searchsorted(self._lo_sorted, tau, side="right")
        cand = np.concatenate([self._narrow[a:b], self._wide])
        lo, hi = self._lo[cand], self._hi[cand]
        hit = (lo <= tau) & (tau < hi) if strict else (lo < tau) & (tau <= hi)
        return np.sort(cand[hit])

    def extract(self, tau: float) -> Segments:
        """The :class:`Segments` of level ``tau`` (see :func:`extract_segments`)."""
        tau = _as_level(tau)
        strict = tau <= self.fmin
        return _segments_of_levels(self.mesh, self.f, [tau], [strict], [self.candidates(tau, strict)])[0]


def extract_segments(mesh: Mesh, f, tau: float) -> Segments:
    """Iso-segments of the level ``tau`` in every face (phase 1, eq. 34-35, A11-A13).

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        Per-vertex field, piecewise linear over the faces.
    tau : float
        The level.

    Returns
    -------
    Segments
        One segment per crossed face (see the module docstring for the side rule on vertices
        lying exactly on the level). For many levels of one field, :class:`SegmentExtractor` is
        faster.

    Raises
    ------
    FieldError
        ``f`` is not a finite (n,) array or ``tau`` is not finite.
    NonOrientableError
        The crossed faces are not consistently oriented.
    """
    f = _as_field(mesh, f)
    tau = _as_level(tau)
    strict = bool(f.size) and tau <= float(f.min())
    fF = f[mesh.F]
    lo = np.minimum(np.minimum(fF[:, 0], fF[:, 1]), fF[:, 2])
    hi = np.maximum(np.maximum(fF[:, 0], fF[:, 1]), fF[:, 2])
    hit = (lo <= tau) & (tau < hi) if strict else (lo < tau) & (tau <= hi)
    return _segments_of_levels(mesh, f, [tau], [strict], [np.flatnonzero(hit)])[0]


def extract_segments_batch(mesh: Mesh, f, taus, faces=None) -> list[Segments]:
    """:func:`extract_segments` for several levels of one field, bit for bit, in one vectorised pass.

    The faces' value ranges are computed once for all the levels, and each level looks only at
    the faces whose range meets ``[min(taus), max(taus)]``.

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        Per-vertex field.
    taus : sequence of float
        The levels, in any order (the result follows it).
    faces : (j,) int64, optional
        Ascending face indices that hold every face crossed by one of the levels (the caller knows
        it from how ``f`` was made): only these are looked at. Default: all faces.

    Returns
    -------
    list of Segments
        One per level, each equal to ``extract_segments(mesh, f, tau)``.
    """
    f = _as_field(mesh, f)
    taus = np.asarray(taus, dtype=np.float64).reshape(-1)
    finite = np.isfinite(taus)
    if not finite.all():  # as level by level: the levels before the first bad one may raise first
        first_bad = int(np.argmin(finite))
        extract_segments_batch(mesh, f, taus[:first_bad], faces)
        _as_level(taus[first_bad])
    if taus.size == 0:
        return []
    cand = np.arange(mesh.n_faces) if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1)
    fF = f[mesh.F] if faces is None else f[mesh.F[cand]]
    lo = np.minimum(np.minimum(fF[:, 0], fF[:, 1]), fF[:, 2])
    hi = np.maximum(np.maximum(fF[:, 0], fF[:, 1]), fF[:, 2])
    meets = (lo <= taus.max()) & (hi >= taus.min())  # holds every face one of the levels crosses
    cand, lo, hi = cand[meets], lo[meets], hi[meets]
    strict = taus <= float(f.min()) if f.size else np.zeros(taus.size, dtype=bool)
    crossed = [cand[(lo <= t) & (t < hi)] if s else cand[(lo < t) & (t <= hi)] for t, s in zip(taus.tolist(), strict)]
    return _segments_of_levels(mesh, f, taus, strict, crossed)


def _segments_of_levels(mesh: Mesh, f: np.ndarray, taus, strict, faces) -> list[Segments]:
    """The :class:`Segments` of each level ``taus[i]`` in its faces ``faces[i]`` (ascending, all
    crossed under the side rule ``strict[i]``), all levels computed together."""
    n_levels = len(taus)
    taus = np.asarray(taus, dtype=np.float64).reshape(-1)
    strict = np.asarray(strict, dtype=bool).reshape(-1)
    counts = np.array([len(fc) for fc in faces], dtype=np.int64)
    seg_off = _starts(counts)
    faces = np.concatenate([np.asarray(fc, dtype=np.int64).reshape(-1) for fc in faces])
    k = faces.size
    level = np.repeat(np.arange(n_levels), counts)  # the level of each segment
    fv = f[mesh.F[faces]]
    tau_s = taus[level][:, None]
    if strict.all() or not strict.any():  # one side rule for all (always so for one level)
        up = fv > tau_s if strict[0] else fv >= tau_s
    else:
        up = np.where(strict[level][:, None], fv > tau_s, fv >= tau_s)
    lone_up = up.sum(axis=1) == 1  # the lone vertex is above (else: it is the one below)
    lone = np.where(lone_up, np.argmax(up, axis=1), np.argmin(up, axis=1))
    FE = mesh.face_edges[faces]
    rows = np.arange(k)
    out_e = FE[rows, lone]  # edge (lone, next corner)
    in_e = FE[rows, (lone + 2) % 3]  # edge (previous corner, lone)
    # boundary orientation of {f < tau}: below-lone corner runs out -> in, above-lone in -> out
    tail = np.where(lone_up, in_e, out_e)
    head = np.where(lone_up, out_e, in_e)
    # the crossed edges of every level: keys (level, edge id), ascending
    n_edges = np.int64(len(mesh.edges))
    if n_levels == 1:  # the keys are the edge ids (the call per TAGAS level: kept lean)
        keys, inv = np.unique(np.concatenate([tail, head]), return_inverse=True)
        edge_level = np.zeros(keys.size, dtype=np.int64)
    else:
        keys, inv = np.unique(np.concatenate([tail, head]) + np.tile(level, 2) * n_edges, return_inverse=True)
        edge_level = keys // n_edges
    ends = inv.reshape(2, k).T.astype(np.int64)  # rows of the per-edge arrays of all levels
    edge_ids = keys - edge_level * n_edges
    twice = [np.bincount(ends[:, col], minlength=keys.size) > 1 for col in (0, 1)]
    if twice[0].any() or twice[1].any():  # the first level with a problem, its tails first
        first = int(edge_level[twice[0] | twice[1]].min())
        col = 0 if twice[0][edge_level == first].any() else 1
        bad = edge_ids[twice[col] & (edge_level == first)]
        raise NonOrientableError(
            f"level {taus[first]:g}: {bad.size} crossed edges are the {('tail', 'head')[col]} of two segments (edges "
            f"{first_indices(bad)}): the faces around them are not consistently oriented or the edge "
            "is non-manifold; load the mesh through igl_slicer.intake.load_mesh to repair it"
        )
    E = mesh.edges[edge_ids]
    # the point is interpolated from the edge's geometrically lower end (Mesh.vertex_rank), so it
    # is the same bit for bit however the vertices are numbered
    rk = mesh.vertex_rank
    swap = rk[E[:, 0]] > rk[E[:, 1]]
    lo_v = np.where(swap, E[:, 1], E[:, 0])
    hi_v = np.where(swap, E[:, 0], E[:, 1])
    fa, fb = f[lo_v], f[hi_v]
    u = np.clip((taus[edge_level] - fa) / (fb - fa), 0.0, 1.0)  # fa != fb: the two ends lie on opposite sides
    P = (1.0 - u)[:, None] * mesh.V[lo_v] + u[:, None] * mesh.V[hi_v]
    t = np.where(swap, 1.0 - u, u)
    lengths = np.linalg.norm(P[ends[:, 1]] - P[ends[:, 0]], axis=1)
    edge_off = np.searchsorted(edge_level, np.arange(n_levels + 1))
    out = []
    for i in range(n_levels):
        s, e = slice(seg_off[i], seg_off[i] + counts[i]), slice(edge_off[i], edge_off[i + 1])
        out.append(Segments(
            tau=float(taus[i]),
            edge_ids=edge_ids[e],
            edge_t=t[e],
            edge_points=P[e],
            faces=faces[s],
            ends=ends[s] - edge_off[i],
            lengths=lengths[s],
        ))
    return out


# ==================================================================================== phases 2-3
def assemble(mesh: Mesh, segments: Segments, dedupe: bool = True) -> list[Polyline]:
    """Components of a level and the order of their points, from edge identity (phases 2-3).

    Each segment's head edge is the tail edge of the segment in the face across it, so the
    successor of every segment is known without geometry; a chain that ends on a boundary edge
    (``edge_faces == -1``) is an open curve, every other component is a cycle. The successor map
    is a set of chains and cycles: pointer jumping on it gives both the components and the order
    within each (list ranking), vectorised (:func:`assemble_batch`).

    Deterministic order, from geometry only (the same for any numbering of vertices and faces):
    components by segment count (descending), then by the coordinates of their start point and of
    the point after it (lexicographically). A closed curve starts at its lexicographically smallest
    point in ``(x, y, z)`` (the extreme along -x, ties along -y, then -z; a point visited twice
    starts at the visit with the smaller next point); an open one at its tail end. The direction
    is ``n x grad f`` (module docstring). The start is fixed here, before any resampling, so the
    final curves of :func:`finish_polylines` are uniform samples from that geometric start.

    Parameters
    ----------
    mesh : Mesh
        The mesh the segments were extracted from.
    segments : Segments
    dedupe : bool
        Remove consecutive repeated points (a vertex on the level).

    Returns
    -------
    list of Polyline
        Closed polylines repeat their first point at the end.
    """
    return assemble_batch(mesh, [segments], dedupe)[0]


def assemble_batch(mesh: Mesh, segments: Sequence[Segments], dedupe: bool = True) -> list[list[Polyline]]:
    """:func:`assemble` for several levels at once (they may come from different fields).

    The levels' segments form one successor map, so the pointer jumping, the removal of repeated
    points and the choice of the closed curves' starts run once for all of them; per level, the
    result is that of :func:`assemble`, bit for bit.
    """
    n_levels = len(segments)
    out: list[list[Polyline]] = [[] for _ in range(n_levels)]
    counts = np.array([s.n_segments for s in segments], dtype=np.int64)
    k = int(counts.sum())
    if k == 0:
        return out
    n_edges = np.array([s.edge_ids.size for s in segments], dtype=np.int64)
    level = np.repeat(np.arange(n_levels), counts)
    ends = np.concatenate([s.ends for s in segments]) + np.repeat(_starts(n_edges), counts)[:, None]
    edge_points = np.concatenate([s.edge_points for s in segments])
    edge_ids = np.concatenate([s.edge_ids for s in segments])
    seg_faces = np.concatenate([s.faces for s in segments])
    tails, heads = ends[:, 0], ends[:, 1]
    segs = np.arange(k)
    tail_seg = np.full(edge_ids.size, -1, dtype=np.int64)
    tail_seg[tails] = segs
    head_seg = np.full(edge_ids.size, -1, dtype=np.int64)
    head_seg[heads] = segs
    succ = tail_seg[heads]
    pred = head_seg[tails]
    _check_links(mesh, segments, edge_ids, tails, heads, succ, pred)

    # pointer jumping over the successor map, a chain's last segment pointing to itself: after r
    # rounds, jump is 2^r segments ahead (or the chain's last), dist the steps to it, low the
    # smallest segment on the way there and ahead the steps to that one
    jump = np.where(succ >= 0, succ, segs)
    dist = (succ >= 0).astype(np.int64)
    low, ahead = segs, np.zeros(k, dtype=np.int64)
    steps, longest = 1, int(counts.max())
    while steps < longest:
        low_there = low[jump]
        smaller = low_there < low
        low = np.where(smaller, low_there, low)
        ahead = np.where(smaller, dist + ahead[jump], ahead)
        dist = dist + dist[jump]
        jump = jump[jump]
        steps *= 2
    in_chain = succ[jump] < 0  # else in a cycle, whose smallest segment is low
    # components, ordered by their smallest segment (so level by level); the start of an open one
    # is its chain head, that of a closed one its smallest segment (its point is chosen below)
    chain_heads = np.flatnonzero(pred < 0)
    cycle_mins = np.flatnonzero(~in_chain & (low == segs))
    smallest = np.concatenate([low[chain_heads], cycle_mins])
    by = np.argsort(smallest)
    start = np.concatenate([chain_heads, cycle_mins])[by]
    is_open = by < chain_heads.size
    n_comp = start.size
    comp_of = np.empty(k, dtype=np.int64)  # component of each chain's last segment and cycle's smallest
    comp_of[np.where(is_open, jump[start], start)] = np.arange(n_comp)
    label = comp_of[np.where(in_chain, jump, low)]
    size = np.bincount(label, minlength=n_comp)
    # position from the start: chains count back from their end, cycles on from their smallest
    pos = np.where(in_chain, size[label] - 1 - dist, (size[label] - ahead) % size[label])

    # the points of a component: the tail edge of its start, then the head edge of each segment
    comp_seg = _starts(size)
    seq = np.empty(k, dtype=np.int64)  # the segments in component order
    seq[comp_seg[label] + pos] = segs
    comp_pt = comp_seg + np.arange(n_comp)
    idx = np.empty(k + n_comp, dtype=np.int64)  # rows of the per-edge arrays
    idx[comp_pt] = tails[start]
    idx[comp_pt[label[seq]] + 1 + pos[seq]] = heads[seq]
    pts, eids = edge_points[idx], edge_ids[idx]
    faces = seg_faces[seq]  # the face from each point to the next, the components' last points excepted
    n_pts = size + 1
    if dedupe:
        # points equal to their predecessor go; each kept piece keeps the face it lies in; a run of
        # equal points keeps its first edge id, except the last run, which keeps its last one
        keep = np.ones(idx.size, dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        keep[comp_pt] = True
        if not keep.all():
            kept = np.flatnonzero(keep)
            owner = np.repeat(np.arange(n_comp), n_pts)
            last_eid = eids[comp_pt + size]
            n_pts = np.bincount(owner[kept], minlength=n_comp)
            pts, eids = pts[kept], eids[kept]
            eids[_starts(n_pts) + n_pts - 1] = last_eid
            keep[comp_pt] = False
            later = np.flatnonzero(keep)  # kept points after their component's first
            faces = faces[later - owner[later] - 1]
    first_pt = _starts(n_pts)
    first_face = first_pt - np.arange(n_comp)

    # a closed curve of 3 points or more starts at its smallest point (_canonical_start): point j
    # becomes its point (j + shift) mod m (m distinct points; the last repeats the first)
    m = n_pts - 1
    turn = np.flatnonzero(~is_open & (n_pts > 2))
    if turn.size:
        rows = _ranges(first_pt[turn], m[turn])
        owner = np.repeat(turn, m[turn])
        P = pts[rows]
        N = pts[np.where(np.r_[owner[1:] != owner[:-1], True], rows - m[owner] + 1, rows + 1)]
        order = np.lexsort((N[:, 2], N[:, 1], N[:, 0], P[:, 2], P[:, 1], P[:, 0], owner))
        firsts = order[np.flatnonzero(np.r_[True, np.diff(owner[order]) != 0])]
        shift = rows[firsts] - first_pt[owner[firsts]]
        turn = turn[shift > 0]
        shift = shift[shift > 0]
    if turn.size:
        s = np.zeros(n_comp, dtype=np.int64)
        s[turn] = shift
        rows = _ranges(first_pt[turn], m[turn] + 1)
        owner = np.repeat(turn, m[turn] + 1)
        src = first_pt[owner] + (rows - first_pt[owner] + s[owner]) % m[owner]
        pts[rows], eids[rows] = pts[src], eids[src]
        rows = _ranges(first_face[turn], m[turn])
        owner = np.repeat(turn, m[turn])
        faces[rows] = faces[first_face[owner] + (rows - first_face[owner] + s[owner]) % m[owner]]

    # per level: segment count (descending), then start point, then the point after it
    p0 = pts[first_pt]
    p1 = pts[np.where(~is_open & (n_pts > 1), first_pt + 1, first_pt + n_pts - 1)]
    comp_level = level[start]
    order = np.lexsort((p1[:, 2], p1[:, 1], p1[:, 0], p0[:, 2], p0[:, 1], p0[:, 0], -size, comp_level))
    for c in order.tolist():
        polys = out[comp_level[c]]
        a, b = first_pt[c], first_pt[c] + n_pts[c]
        fa = first_face[c]
        polys.append(Polyline(pts[a:b], bool(not is_open[c]), len(polys), eids[a:b], faces[fa : fa + n_pts[c] - 1]))
    return out


def _check_links(mesh: Mesh, segments: Sequence[Segments], edge_ids, tails, heads, succ, pred) -> None:
    """Raise :class:`FieldError` for the first level whose segments were not extracted from ``mesh``.

    Per level, as :func:`assemble` checks it: its edges and faces must exist in the mesh, and a
    segment without a successor (predecessor) must end (start) on a boundary edge.
    """
    n_levels = len(segments)
    counts = np.array([s.n_segments for s in segments], dtype=np.int64)
    level = np.repeat(np.arange(n_levels), counts)
    outside = np.array([s.n_segments > 0 and (s.edge_ids[-1] >= len(mesh.edges) or s.faces[-1] >= mesh.n_faces)
                        for s in segments], dtype=bool)
    known = edge_ids < len(mesh.edges)  # the levels with unknown edges are reported as such
    on_boundary = np.ones(edge_ids.size, dtype=bool)
    on_boundary[known] = mesh.edge_faces[edge_ids[known], 1] < 0
    dangling = ((succ < 0) & ~on_boundary[heads]) | ((pred < 0) & ~on_boundary[tails])
    wrong = outside | (np.bincount(level[dangling], minlength=n_levels) > 0)
    if not wrong.any():
        return
    i = int(np.argmax(wrong))
    s = segments[i]
    if outside[i]:
        raise FieldError(
            f"level {s.tau:g}: the segments use edge {int(s.edge_ids[-1])} and face "
            f"{int(s.faces[-1])} but the mesh has {len(mesh.edges)} edges and {mesh.n_faces} faces: "
            "they were not extracted from this mesh; pass the Segments that extract_segments returned for it"
        )
    bad = dangling[level == i]
    raise FieldError(
        f"level {s.tau:g}: {int(bad.sum())} segments end on interior edges (faces "
        f"{first_indices(s.faces[bad])}): these segments were not extracted from this mesh; "
        "pass the Segments that extract_segments returned for the same mesh"
    )


def _starts(counts: np.ndarray) -> np.ndarray:
    """Where each of consecutive runs of ``counts`` items starts: the exclusive cumulative sum."""
    return np.cumsum(counts) - counts


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The concatenated ``arange(start, start + length)`` of every (start, length) pair."""
    lengths = np.asarray(lengths, dtype=np.int64)
    base = np.repeat(np.asarray(starts, dtype=np.int64) - _starts(lengths), lengths)
    return base + np.arange(int(lengths.sum()))


def assemble_soup(points_a, points_b, eps_round: float = EPS_ROUND, k_theta: float = K_THETA) -> list[Polyline]:
    """The paper's tolerance assembly of a bare segment soup (eq. 36-40), without mesh topology.

    Endpoints closer than ``max(eps_round * diag, k_theta * median segment length)`` (eq. 36-38;
    ``diag`` the soup's bounding-box diagonal) are merged into one node, each merged node taking
    the coordinates of its lowest-index endpoint. Segments whose two ends merge are dropped.
    Nodes of degree > 2 (eq. 40's "topological anomalies") end the chains that meet there.

    Deterministic, independent of the input order: components by segment count (descending),
    then lexicographically smallest point; a chain starts at its lexicographically smaller end, a
    cycle at its lexicographically smallest point heading to the smaller of its two neighbours.

    Parameters
    ----------
    points_a, points_b : (k, 3) float64
        Segment endpoints.
    eps_round : float
        eq. 36 tolerance, relative to the bounding-box diagonal.
    k_theta : float
        eq. 38 factor.

    Returns
    -------
    list of Polyline
        ``edge_ids`` and ``faces`` are None.
    """
    A = np.asarray(points_a, dtype=np.float64)
    B = np.asarray(points_b, dtype=np.float64)
    if A.ndim != 2 or A.shape[1] != 3 or A.shape != B.shape or not (np.isfinite(A).all() and np.isfinite(B).all()):
        raise MeshFormatError(
            f"segment soup: expected two finite (k,3) endpoint arrays of equal shape, got {A.shape} and {B.shape}"
        )
    k = A.shape[0]
    if k == 0:
        return []
    X = np.concatenate([A, B])
    seg_len = np.linalg.norm(B - A, axis=1)
    diag = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
    radius = max(eps_round * diag, k_theta * float(np.median(seg_len)))
    from scipy.spatial import cKDTree  # deferred: start-up time (slicing never assembles a soup)

    pairs = cKDTree(X).query_pairs(radius, output_type="ndarray") if radius > 0 else np.zeros((0, 2), np.int64)
    n2 = 2 * k
    G = sp.csr_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n2, n2))
    _, cluster = connected_components(G, directed=False)
    # renumber nodes by their lowest endpoint index; the node sits at that endpoint
    rep = np.full(cluster.max() + 1, n2, dtype=np.int64)
    np.minimum.at(rep, cluster, np.arange(n2))
    order = np.argsort(rep)
    node_of_cluster = np.empty_like(order)
    node_of_cluster[order] = np.arange(order.size)
    node = node_of_cluster[cluster]
    node_xyz = X[rep[order]]
    na, nb = node[:k], node[k:]
    ok = na != nb
    na, nb = na[ok], nb[ok]
    n_nodes = node_xyz.shape[0]
    if na.size == 0:
        return []
    deg = np.bincount(np.r_[na, nb], minlength=n_nodes)
    if (deg > 2).any():
        log.warning("segment soup: %d nodes of degree > 2 split their chains", int((deg > 2).sum()))
    # incidence lists node -> segments (CSR)
    inc_node = np.r_[na, nb]
    inc_seg = np.r_[np.arange(na.size), np.arange(na.size)]
    o = np.lexsort((inc_seg, inc_node))
    inc_seg = inc_seg[o]
    ptr = np.r_[0, np.cumsum(np.bincount(inc_node, minlength=n_nodes))]
    lex = np.lexsort(node_xyz.T[::-1])  # nodes in lexicographic order of (x, y, z)
    lex_rank = np.empty(n_nodes, dtype=np.int64)
    lex_rank[lex] = np.arange(n_nodes)
    used = np.zeros(na.size, dtype=bool)
    other = lambda s, v: nb[s] if na[s] == v else na[s]  # noqa: E731

    chains: list[tuple[list[int], bool]] = []

    def walk(v0: int, s0: int) -> list[int]:
        path = [v0]
        v, s = v0, s0
        while True:
            used[s] = True
            v = int(other(s, v))
            path.append(v)
            if deg[v] != 2:
                return path
            a, b = inc_seg[ptr[v]], inc_seg[ptr[v] + 1]
            s = int(b if a == s else a)
            if used[s]:
                return path

    # chains: from terminals (degree 1 or > 2), lexicographically smaller terminal first
    terminals = [int(v) for v in lex if deg[v] != 2 and deg[v] > 0]
    for v in terminals:
        for s in inc_seg[ptr[v] : ptr[v + 1]]:
            if not used[s]:
                path = walk(v, int(s))
                if lex_rank[path[-1]] < lex_rank[path[0]] and deg[path[-1]] != 2:
                    path = path[::-1]
                chains.append((path, False))
    # cycles: what is left, every node of degree 2
    for v in lex:
        v = int(v)
        if deg[v] != 2:
            continue
        a, b = inc_seg[ptr[v]], inc_seg[ptr[v] + 1]
        if used[a]:
            continue
        s = a if lex_rank[other(a, v)] <= lex_rank[other(b, v)] else b
        chains.append((walk(v, int(s)), True))

    def sort_key(item):
        path, _ = item
        return (-(len(path) - 1), int(min(lex_rank[p] for p in path)))

    chains.sort(key=sort_key)
    return [Polyline(node_xyz[np.asarray(p)], closed, r) for r, (p, closed) in enumerate(chains)]


# ==================================================================================== phase 4
def passes_filters(poly: Polyline, min_points: int, min_length: float) -> bool:
    """eq. 41: at least ``min_points`` distinct points and length > ``min_length`` (mesh units)."""
    return poly.n_distinct >= min_points and poly.length > min_length


# ==================================================================================== phases 5-6
def resample_polyline(points, s: int) -> np.ndarray:
    """``s`` points uniform in arc length along a polyline, both ends kept (eq. A14-A18).

    A closed polyline (first point repeated at the end) stays explicitly closed: ``s`` points,
    ``s - 1`` distinct, the last one equal to the first.

    Parameters
    ----------
    points : (n, 3) float64
        n >= 2, no two consecutive points equal.
    s : int
        s >= 2.

    Returns
    -------
    (s, 3) float64
    """
    P = np.asarray(points, dtype=np.float64)
    lam, cum = _arclength_grid(P, s)
    out = np.empty((s, P.shape[1]))
    for j in range(P.shape[1]):
        out[:, j] = np.interp(lam, cum, P[:, j])
    out[0], out[-1] = P[0], P[-1]
    return out


def _arclength_grid(P: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    lam = np.linspace(0.0, cum[-1], s)
    return lam, cum


def smooth_polyline(points, closed: bool, window: int = 7, order: int = 2) -> np.ndarray:
    """Savitzky-Golay smoothing of each coordinate (phase 5, eq. 42).

    Closed polylines (first point repeated at the end) are filtered periodically
    (``mode="wrap"`` on the distinct points). Open ones are extended past each end by point
    reflection (``2 q_0 - q_k``), which makes the fitted value at the end the end itself and
    keeps the end tangent; the ends are then pinned exactly, so an endpoint on a boundary edge
    stays there. The window shrinks to the largest odd number <= the number of points; no
    smoothing when that is <= ``order``.

    Parameters
    ----------
    points : (n, 3) float64
    closed : bool
    window, order : int
        w and p.

    Returns
    -------
    (n, 3) float64
    """
    P = np.asarray(points, dtype=np.float64)
    X = P[:-1] if closed else P
    n = X.shape[0]
    w = min(int(window), n if n % 2 else n - 1)
    if w <= order or w < 3:
        return P.copy()
    h = w // 2
    if closed:
        S = _savgol_valid(np.vstack([X[n - h :], X, X[:h]]), w, order)
        return np.vstack([S, S[:1]])
    pad = np.vstack([2.0 * X[0] - X[h:0:-1], X, 2.0 * X[-1] - X[-2 : -2 - h : -1]])
    S = _savgol_valid(pad, w, order)
    S[0], S[-1] = X[0], X[-1]
    return S


@lru_cache(maxsize=64)
def _savgol_weights(window: int, order: int) -> np.ndarray:
    """(w,) weights of the Savitzky-Golay smoother: the value at the window's centre of the
    least-squares polynomial of degree ``order`` through ``window`` equally spaced samples
    (computed once per window and order; read-only)."""
    h = window // 2
    x = np.arange(-h, h + 1, dtype=np.float64)
    A = x[:, None] ** np.arange(order + 1)  # (w, p+1) Vandermonde matrix
    c = np.linalg.pinv(A)[0]
    c.setflags(write=False)
    return c


def _savgol_valid(Y: np.ndarray, window: int, order: int) -> np.ndarray:
    """Savitzky-Golay smoothing of the rows of ``Y`` where the whole window fits: (len(Y) - w + 1, 3).

    The filter is a convolution with :func:`_savgol_weights`, the same as
    ``scipy.signal.savgol_filter`` away from the ends (to round-off). It is written out here
    because importing ``scipy.signal`` costs 0.4-1 s at start-up (scipy parses its docstrings),
    more than smoothing every curve of a part; the callers pad or wrap ``Y`` themselves, so the
    library's edge modes are not needed.
    """
    c = _savgol_weights(window, order)
    m = Y.shape[0] - window + 1
    S = c[0] * Y[:m]
    for j in range(1, window):  # over the (small) window, vectorised over points
        S = S + c[j] * Y[j : j + m]
    return S


# ==================================================================================== one level
def finish_polyline(mesh: Mesh, poly: Polyline, config: CurvesConfig, projector: SurfaceProjector) -> Curve:
    """Phases 5-6 for one assembled polyline (see :func:`finish_polylines`)."""
    return finish_polylines(mesh, [poly], config, projector)[0]


def finish_polylines(mesh: Mesh, polys, config: CurvesConfig, projector: SurfaceProjector) -> list[Curve]:
    """Phases 5-6 for assembled polylines, ending on the surface; surface queries are batched.

    A polyline lying entirely on boundary vertices (a terminal level on its loop) is resampled
    along itself, unsmoothed, with every loop vertex a sample (more than ``config.samples`` points
    where the loop has more vertices: :func:`_loop_curve`), so the first and last layers are the
    interfaces. Every other one is
    resampled at its own density, smoothed, resampled to ``config.samples`` points and projected
    (a polyline through corners of the part, :func:`part_corners`, is smoothed piece by piece
    between them and resampled with every corner a sample, as a terminal loop with corners is)
    to the closest surface point (open curves' ends stay pinned on their boundary edges); the
    projected curve is resampled and projected once more, which evens out the spacing that the
    first projection stretches where the curve crosses a crease between facets. A
    projection is rejected, and the point replaced by the closest point of the raw polyline
    (which lies on the surface by construction), when it lands on a face that does not share a
    vertex with the faces the raw curve crosses (a jump to another sheet of a thin part), or when
    it reverses the direction of travel (a fold, e.g. at a sharp turn near a saddle). The closest-
    point queries of all polylines go to the AABB tree in one call per pass.
    """
    s = int(config.samples)
    out: list[Curve | None] = [None] * len(polys)
    todo, smoothed = [], []
    kept: dict[int, np.ndarray] = {}  # position in todo -> sample indices of the curve's corners
    for i, poly in enumerate(polys):
        if poly.edge_ids is None or poly.faces is None:
            raise FieldError("finish_polyline needs a polyline from assemble() (with edge ids and faces), not a soup")
        if _on_boundary(mesh, poly):
            out[i] = _loop_curve(mesh, _follow_loop(mesh, poly), s, projector)
            continue
        todo.append(i)
        corners = part_corners(mesh, poly)
        if corners.size and corners.size < s - 1:
            S, breaks = _smooth_between(poly, corners, config)
            S, at = resample_between(S, breaks, s)
            kept[len(todo) - 1] = at
            smoothed.append(S)
            continue
        n = poly.n_distinct
        R = resample_polyline(poly.points, n + 1 if poly.closed else n)
        smoothed.append(resample_polyline(smooth_polyline(R, poly.closed, config.savgol_window, config.savgol_order), s))
    if todo:
        batch = [polys[i] for i in todo]
        allowed = _AllowedFaces(mesh, batch)
        S = np.stack(smoothed)
        Q, faces = _project_guarded(S, batch, allowed, projector)
        # a second pass evens out the spacing that projection stretched at the facets' creases
        Q = np.stack([resample_polyline(q, s) if j not in kept else resample_between(q, kept[j], s)[0]
                      for j, q in enumerate(Q)])
        Q, faces = _project_guarded(Q, batch, allowed, projector)
        bary = projector.barycentric(Q.reshape(-1, 3), faces.reshape(-1))
        N = projector.normals(faces.reshape(-1), bary).reshape(Q.shape)
        for j, i in enumerate(todo):
            out[i] = _make_curve(batch[j], Q[j], faces[j], N[j])
    return out


def part_corners(mesh: Mesh, poly: Polyline) -> np.ndarray:
    """Indices (ascending) of the distinct points of ``poly`` that are corners of the part
    (:data:`CORNER_CREASE_DEG`); the ends of an open polyline are never corners. The points on
    either side of a corner lie on a flat wall, or are corners themselves when every point of the
    curve is one or the other (a level through the vertex ring of a coarse prism has no point
    between its edges). A level through a mesh vertex repeats the
    point (to round-off); a run of repeats counts once, at its first index, between the faces on
    either side of it."""
    P, f = poly.points, poly.faces
    none = np.zeros(0, np.int64)
    if f is None or len(P) < 3:
        return none
    X = P[:-1] if poly.closed else P
    # point i differs from point i - 1 (beyond round-off: a level through a vertex meets it twice)
    step = np.linalg.norm(X - np.roll(X, 1, axis=0), axis=1) > 1e-9 * mesh.bbox_diagonal
    if not poly.closed:
        step[0] = True
    first = np.flatnonzero(step)  # the first index of each run of equal points
    k = first.size
    if k < 3:
        return none
    last = (np.r_[first[1:], len(X) if not poly.closed else first[0] + len(X)] - 1) % len(X)
    Y = X[first]
    N = mesh.face_normals
    if poly.closed:
        before, after = f[first - 1], f[last]  # the pieces entering and leaving each run
        a, b = Y - np.roll(Y, 1, axis=0), np.roll(Y, -1, axis=0) - Y
    else:
        first, last = first[1:-1], last[1:-1]
        before, after = f[first - 1], f[last]
        a, b = Y[1:-1] - Y[:-2], Y[2:] - Y[1:-1]
    crease = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", N[before], N[after]), -1.0, 1.0)))
    cos_turn = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    turn = np.degrees(np.arccos(np.clip(cos_turn, -1.0, 1.0)))
    sharp = (crease >= CORNER_CREASE_DEG) & (turn >= CORNER_TURN_DEG)
    flat = crease < CORNER_FLAT_DEG
    # beside a corner: a flat wall, or another corner where the whole curve is walls and corners
    # (a level through the vertex ring of a coarse prism); noise leaves creases in between
    clean = sharp | flat if bool((sharp | flat).all()) else flat
    if poly.closed:
        sides = np.roll(clean, 1) & np.roll(clean, -1)
    else:
        sides = np.r_[True, clean[:-1]] & np.r_[clean[1:], True]
    return first[sharp & sides]


def _smooth_between(poly: Polyline, corners: np.ndarray, config: CurvesConfig) -> tuple[np.ndarray, np.ndarray]:
    """``poly`` smoothed piece by piece between its ``corners`` (each piece as an open polyline, ends
    pinned), and the indices of the corners in the result. A closed polyline starts at its first corner."""
    P = poly.points
    if poly.closed:
        X = np.roll(P[:-1], -int(corners[0]), axis=0)
        P = np.vstack([X, X[:1]])
        breaks = np.r_[corners - corners[0], len(X)]
    else:
        breaks = np.unique(np.r_[0, corners, len(P) - 1])
    pieces, at = [], [0]
    for a, b in zip(breaks[:-1], breaks[1:]):
        piece = P[a : b + 1]
        R = resample_polyline(piece, len(piece))
        pieces.append(smooth_polyline(R, False, config.savgol_window, config.savgol_order)[:-1])
        at.append(at[-1] + len(piece) - 1)
    return np.vstack(pieces + [P[-1:]]), np.array(at, dtype=np.int64)


def resample_between(points, breaks, s: int) -> tuple[np.ndarray, np.ndarray]:
    """``s`` points along a polyline that keep its points ``breaks`` (ascending, first and last
    included): each piece between two of them gets a share of the ``s - 1`` intervals in proportion
    to its length (largest remainders; at least one), uniform in arc length within the piece.
    Returns the points and the indices of the kept ones among them."""
    Q, at, _ = _resample_between(points, breaks, s)
    return Q, at


def _resample_between(points, breaks, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`resample_between`, and the arc-length position of every point along the polyline."""
    P = np.asarray(points, dtype=np.float64)
    breaks = np.asarray(breaks, dtype=np.int64)
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    length = np.diff(cum[breaks])
    share = (s - 1) * length / max(float(length.sum()), 1e-300)
    m = np.floor(share).astype(np.int64)
    rest = (s - 1) - int(m.sum())
    if rest > 0:
        m[np.argsort(-(share - np.floor(share)), kind="stable")[:rest]] += 1
    for i in np.flatnonzero(m == 0):  # every piece keeps at least one interval (s - 1 >= pieces)
        m[i] = 1
        m[int(np.argmax(m))] -= 1
    at = np.r_[0, np.cumsum(m)]
    lam = np.concatenate([np.linspace(cum[a], cum[b], c + 1)[:-1] for a, b, c in zip(breaks[:-1], breaks[1:], m)]
                         + [cum[-1:]])
    Q = np.empty((s, P.shape[1]))
    for j in range(P.shape[1]):
        Q[:, j] = np.interp(lam, cum, P[:, j])
    Q[at] = P[breaks]
    return Q, at, lam


def _distinct(mesh: Mesh, poly: Polyline) -> np.ndarray:
    """Indices of the distinct points of ``poly`` (the first of each run of repeats; a closed
    polyline's last point, its first repeated, left out)."""
    X = poly.points[:-1] if poly.closed else poly.points
    if len(X) == 0:
        return np.zeros(0, np.int64)
    step = np.linalg.norm(X - np.roll(X, 1, axis=0), axis=1) > 1e-9 * mesh.bbox_diagonal
    if not poly.closed:
        step[0] = True
    return np.flatnonzero(step)


def _loop_curve(mesh: Mesh, poly: Polyline, s: int, projector: SurfaceProjector) -> Curve:
    """A polyline on boundary vertices, resampled along itself (a terminal level).

    A terminal level is its interface loop, which is not smoothed: every distinct vertex of the
    loop is a sample, so the layer is the loop (with more than ``s`` points where the loop has more
    vertices; the other samples lie on its edges). (A lattice cut by the bed plane turns by 30-130
    degrees between its walls; resampled across, the first layer of a gyroid column missed the
    interface by 0.35 mm, 0.18 h; a fluted 400-vertex loop at 20 samples by 12.8 mm.)
    """
    P, closed = poly.points, poly.closed
    corners = _distinct(mesh, poly)
    if corners.size:
        if closed:
            X = np.roll(P[:-1], -int(corners[0]), axis=0)
            faces_in = np.roll(poly.faces, -int(corners[0]))
            P = np.vstack([X, X[:1]])
            poly = Polyline(P, closed, poly.component, None, faces_in)
            breaks = np.r_[corners - corners[0], len(X)]
        else:
            breaks = np.unique(np.r_[0, corners, len(P) - 1])
        # every piece between two vertices keeps at least one interval
        Q, _, lam = _resample_between(P, breaks, max(s, breaks.size))
        cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    else:  # one point repeated: nothing to keep
        lam, cum = _arclength_grid(P, s)
        Q = resample_polyline(P, s)
    piece = np.clip(np.searchsorted(cum, lam, side="right") - 1, 0, P.shape[0] - 2)
    faces = poly.faces[piece]
    if closed:
        faces[-1] = faces[0]
    bary = projector.barycentric(Q, faces)
    return _make_curve(poly, Q, faces, projector.normals(faces, bary))


class _AllowedFaces:
    """Per polyline, the faces that share a vertex with the faces its raw curve crosses."""

    def __init__(self, mesh: Mesh, polys):
        self._F = mesh.F
        self._n = np.int64(mesh.n_vertices)
        keys = [j * self._n + np.unique(mesh.F[p.faces]) for j, p in enumerate(polys)]
        self._keys = np.concatenate(keys)  # sorted: j ascending, vertices ascending within j

    def test(self, curve: np.ndarray, faces: np.ndarray) -> np.ndarray:
        q = curve[:, None] * self._n + self._F[faces]  # (k, 3) keys of the faces' corners
        pos = np.minimum(np.searchsorted(self._keys, q), self._keys.size - 1)
        return (self._keys[pos] == q).any(axis=1)


def _project_guarded(S: np.ndarray, polys, allowed: _AllowedFaces, projector: SurfaceProjector):
    """Closest surface points of ``S`` (k, s, 3), rejecting sheet jumps and folds (see finish_polylines).

    Open curves keep their two ends (on boundary edges); closed ones stay explicitly closed.
    """
    k, s, _ = S.shape
    closed = np.array([p.closed for p in polys])
    inner = np.ones((k, s), dtype=bool)
    inner[:, -1] = False
    inner[~closed, 0] = False
    Qi, fi, _ = projector.project(S[inner])
    curve = np.nonzero(inner)[0]
    ok = allowed.test(curve, fi)
    Q = S.copy()
    Q[inner] = Qi
    Q[closed, -1] = Q[closed, 0]
    # fold test: each projected step must keep the direction of its unprojected step
    back = np.einsum("kij,kij->ki", np.diff(Q, axis=1), np.diff(S, axis=1)) <= 0.0
    flip = np.zeros((k, s), dtype=bool)
    flip[:, :-1] |= back
    flip[:, 1:] |= back
    flip[closed, 0] |= flip[closed, -1]
    bad = (~ok) | flip[inner]
    faces = np.zeros((k, s), dtype=np.int64)
    if bad.any():
        log.debug("%d of %d projections replaced by raw-curve points", int(bad.sum()), bad.size)
        rows = np.nonzero(inner)
        for j in np.unique(curve[bad]):
            sel = bad & (curve == j)
            _, _, Qr, piece = closest_on_polylines(S[j, rows[1][sel]], [polys[j].points])
            Qi[sel], fi[sel] = Qr, polys[j].faces[piece]
    Q = S.copy()
    Q[inner], faces[inner] = Qi, fi
    Q[closed, -1], faces[closed, -1] = Q[closed, 0], faces[closed, 0]
    for j in np.flatnonzero(~closed):
        faces[j, 0], faces[j, -1] = polys[j].faces[0], polys[j].faces[-1]
    return Q, faces


def _make_curve(poly: Polyline, Q: np.ndarray, faces: np.ndarray, N: np.ndarray) -> Curve:
    return Curve(Q, N, bool(poly.closed), faces, int(poly.component))


def _follow_loop(mesh: Mesh, poly: Polyline) -> Polyline:
    """A closed polyline on the vertices of one boundary loop, with the loop vertices it skips put back.

    The level set at a loop's value runs through the loop's vertices, except round an *ear*: a face
    whose three corners lie on the loop (a flap left by a jagged cut). There it crosses the face's
    inner edge, and the ear's corner stays unprinted next to the interface layer. The interface is
    the loop, so the polyline becomes the whole loop, in the polyline's direction, starting at its
    lexicographically smallest point as every closed curve does; a polyline that skips nothing is
    returned as it is.
    """
    if not poly.closed:
        return poly
    v = _boundary_vertices_of(mesh, poly)[:-1]
    loops = mesh.boundary_loops
    loop = next((loop for loop in loops if np.any(loop == v[0])), None)
    if loop is None:
        return poly
    if v.size >= loop.size or not np.isin(v, loop).all():
        return poly  # the whole loop already (or not one loop's vertices)
    pos = np.full(mesh.n_vertices, -1, dtype=np.int64)
    pos[loop] = np.arange(loop.size)
    step = (pos[v[1]] - pos[v[0]]) % loop.size if v.size > 1 else 1
    seq = loop if step <= loop.size // 2 else loop[::-1]  # the polyline's direction along the loop
    P = mesh.V[seq]
    start = int(np.lexsort(P.T[::-1])[0])
    seq = np.roll(seq, -start)
    seq = np.r_[seq, seq[:1]]
    a, b = seq[:-1], seq[1:]
    key = np.minimum(a, b) * mesh.n_vertices + np.maximum(a, b)
    E = mesh.edges
    ids = np.searchsorted(E[:, 0] * mesh.n_vertices + E[:, 1], key)
    faces = mesh.edge_faces[ids].max(axis=1)  # a boundary edge has one face (the other entry is -1)
    return Polyline(mesh.V[seq], True, poly.component, np.r_[ids, ids[:1]], faces)


def _boundary_vertices_of(mesh: Mesh, poly: Polyline) -> np.ndarray:
    """The vertex each point of a polyline on boundary vertices sits at (see :func:`_on_boundary`)."""
    E = mesh.edges[poly.edge_ids]
    at_a = np.all(poly.points == mesh.V[E[:, 0]], axis=1)
    return np.where(at_a, E[:, 0], E[:, 1])


def _on_boundary(mesh: Mesh, poly: Polyline) -> bool:
    """True if every point of ``poly`` is a boundary vertex (crossing at t = 0 or 1)."""
    e0 = mesh.edges[poly.edge_ids[0]]
    if not any(mesh.boundary_vertices[v] and np.array_equal(poly.points[0], mesh.V[v]) for v in e0):
        return False  # the first point already is not (the usual case: one test, not the whole curve)
    E = mesh.edges[poly.edge_ids]
    P = poly.points
    at_a = np.all(P == mesh.V[E[:, 0]], axis=1)
    at_b = np.all(P == mesh.V[E[:, 1]], axis=1)
    v = np.where(at_a, E[:, 0], np.where(at_b, E[:, 1], -1))
    return bool(np.all(v >= 0) and mesh.boundary_vertices[v].all())


def curves_at_level(
    mesh: Mesh,
    f,
    tau: float,
    config: CurvesConfig | None = None,
    projector: SurfaceProjector | None = None,
    extractor: SegmentExtractor | None = None,
) -> LevelCurves:
    """All phases of sec. 2.3.3 for one level: the layer's curves, on the surface.

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        Per-vertex field.
    tau : float
        The level; ``min(f)`` and ``max(f)`` give the loops on which ``f`` takes those values.
    config : CurvesConfig
        Samples, Savitzky-Golay window and order, eq. 41 thresholds (``min_length_mm`` in mm).
    projector : SurfaceProjector, optional
        Built once per mesh and reused over the levels (built here if None).
    extractor : SegmentExtractor, optional
        Built once per field to make phase 1 visit only the faces near each level.

    Returns
    -------
    LevelCurves
        ``curves`` in the order of :func:`assemble`, those failing eq. 41 removed.
    """
    config = config if config is not None else CurvesConfig()
    if projector is None:
        projector = SurfaceProjector(mesh)
    elif not projector.serves(mesh):
        raise MeshFormatError("the SurfaceProjector was built for another mesh; build one with SurfaceProjector(mesh)")
    segments, kept = level_polylines(mesh, f, tau, config, extractor)
    curves = tuple(finish_polylines(mesh, kept, config, projector))
    return LevelCurves(segments.tau, segments, curves)


def level_polylines(
    mesh: Mesh,
    f,
    tau: float,
    config: CurvesConfig | None = None,
    extractor: SegmentExtractor | None = None,
) -> tuple[Segments, list[Polyline]]:
    """Phases 1-4 for one level: its raw segments and the assembled polylines that pass eq. 41.

    The pipeline calls this once per level (the TAGAS controller needs the segments at once) and
    finishes the polylines of all levels together with :func:`finish_polylines`.
    """
    config = config if config is not None else CurvesConfig()
    if extractor is not None:
        if extractor.mesh is not mesh or not np.array_equal(extractor.f, np.asarray(f, dtype=np.float64)):
            raise FieldError(
                "the SegmentExtractor was built for another mesh or field; build one with SegmentExtractor(mesh, f)"
            )
        segments = extractor.extract(tau)
    else:
        segments = extract_segments(mesh, f, tau)
    return segments, kept_polylines(mesh, [segments], config)[0]


def kept_polylines(mesh: Mesh, segments: Sequence[Segments], config: CurvesConfig | None = None) -> list[list[Polyline]]:
    """Phases 2-4 for several levels (of any fields): per level, the polylines of :func:`assemble`
    that pass eq. 41, in its order (assembled together, :func:`assemble_batch`)."""
    config = config if config is not None else CurvesConfig()
    eps = mesh.to_units(config.min_length_mm)
    out = []
    for seg, polys in zip(segments, assemble_batch(mesh, segments)):
        kept = [p for p in polys if passes_filters(p, config.min_points, eps)]
        if len(kept) < len(polys):
            dropped = len(polys) - len(kept)
            log.debug("level %g: %d of %d components below eq. 41 thresholds", seg.tau, dropped, len(polys))
        out.append(kept)
    return out


def length_weighted_gradient(segments: Segments, face_gradient_norm) -> float:
    """g_m of eq. 28: the mean of |grad F| over the crossed faces, weighted by segment length.

    Parameters
    ----------
    segments : Segments
    face_gradient_norm : (m,) float64
        |grad F| per face (appendix 2); NaN on a face without one (a sliver), whose segments are
        left out.

    Returns
    -------
    float
        NaN when the level has no segment of positive length on a face with a gradient.
    """
    g = np.asarray(face_gradient_norm, dtype=np.float64).reshape(-1)
    if segments.n_segments and g.size <= int(segments.faces.max()):
        raise FieldError(
            f"face_gradient_norm has {g.size} entries but the segments use face {int(segments.faces.max())}; "
            "pass one value per mesh face"
        )
    g, lengths = g[segments.faces], segments.lengths
    if np.isnan(g).any():
        keep = ~np.isnan(g)
        g, lengths = g[keep], lengths[keep]
    total = float(lengths.sum())
    if total <= 0.0:
        return float("nan")
    return float(np.dot(g, lengths) / total)


# ==================================================================================== helpers
def _as_field(mesh: Mesh, f) -> np.ndarray:
    f = np.ascontiguousarray(f, dtype=np.float64)
    if f.shape != (mesh.n_vertices,):
        raise FieldError(f"field has shape {f.shape}, expected ({mesh.n_vertices},): one value per vertex")
    bad = ~np.isfinite(f)
    if bad.any():
        raise FieldError(f"field has {int(bad.sum())} non-finite values (vertices {first_indices(bad)}); fix the field")
    return f


def _as_level(tau) -> float:
    tau = float(tau)
    if not np.isfinite(tau):
        raise FieldError(f"level tau = {tau} is not finite")
    return tau

"""Partial layers: extra curves where two consecutive full layers lie too far apart (issue 12).

The TAGAS controller (:mod:`igl_slicer.levels`) takes one field step per level, so wherever the
field is flatter than along the level's mean (horizontal struts, crotches near saddles) the
physical gap between full layers k and k+1 exceeds the layer height h, up to 2.5-4.4 h. A bead of
about h cannot bridge that. This stage fills such gaps with *partial layers*: pieces of
iso-curves of the same field at intermediate levels, kept only where the gap is too wide.

Gap measure
    The local spacing at a point p between full layers k and k+1 is
    ``s(p) = d_k(p) + d_{k+1}(p)``, the exact distances from p to the polylines of the two layers
    (:func:`igl_slicer.model.closest_on_polylines`, the distance the coverage metric uses; the
    nearest vertex-to-layer distance is at most ``s / 2``). It is evaluated at the mesh vertices
    whose value lies in ``[tau_k, tau_{k+1}]`` to decide which gaps need work, and at every point of
    every candidate curve to decide where to keep it. Measured between the curves rather than as
    ``(tau_{k+1} - tau_k) / |grad F|``, it stays finite at saddles and flat spots, where the gradient
    vanishes. The stage indexes each full layer's polylines once and asks each (layer, vertex)
    pair once (:class:`LayerDistances`); the answers are those of ``closest_on_polylines``.

Placement (dyadic, so that finer levels nest in coarser ones)
    A gap is a candidate when its widest vertex spacing exceeds ``h_max * h`` minus one mean edge
    length (vertices sample the gap only at the mesh resolution). Where the spacing is ``s``, the
    gap is halved once if ``s > h_max h`` (default 1.5 h) and d times if ``s > 2^(d-1) h_split h``
    (default 1.25 h; :func:`halvings`, :func:`threshold`), so every sub-gap lies in about
    ``[0.6, 1.25] h``: the coverage target (every vertex within 0.75 h) keeps a margin. The levels
    of depth d are the odd multiples of ``1 / 2^d`` (1/2; 1/4, 3/4; 1/8, ...), up to
    ``max_depth``. Halving nests:
    the region that needs the depth-2 levels lies inside the one that needs 1/2, so the pieces
    never fragment where the spacing changes (a ``j / (n + 1)`` subdivision, tried first, changes
    its whole set of levels each time ``n`` does and broke into pieces too short to print at
    crotches, where the gap widens fast). The curve at fraction ``phi`` is an iso-curve of
    ``placement``:

    * ``"auto"`` (default): ``"distance"`` where the mesh resolves h (mean edge <= h and at most
      1% of the area on faces longer than 2 h), else ``"field"`` (:func:`resolve_placement`);
    * ``"distance"``: the gap interpolant ``u = d_lo / (d_lo + d_up)``
      (:func:`gap_interpolant`), so the curve lies at the fraction ``phi`` of the local distance
      from the lower full layer to the upper one: equal physical sub-gaps even where the field is
      far from linear across the gap (near saddles the field's level ``tau_k + phi Dtau`` can sit
      at a quarter of the distance);
    * ``"field"``: the field itself at ``tau_k + phi (tau_{k+1} - tau_k)``, the literal reading of
      "intermediate levels"; measured worse on the trusses, better on coarse meshes
      (benchmarks/results/partial_layers.md).

    The curves come from the existing curve machinery through an ``extract([(values, levels, screen[, faces]), ...])``
    callable that the caller passes (the stage does not import :mod:`igl_slicer.curves`).

Clipping
    A curve of depth d is needed where ``s > threshold(d)`` and kept on the maximal runs of
    points where ``s >= 2^(d-1) end_spacing h`` that contain a needed point: the piece does not
    stop where the gap first drops below ``h_max * h`` but runs on until the gap is back to about
    ``end_spacing * h`` (1.2 h by default; the sub-gaps there are 0.6 h), so the bead ends where the
    layer above can pass from it to the full layer below within the band. Each run is cut out of
    the finished curve; its ends move from the last kept sample towards the first dropped one, to
    where ``s`` (interpolated linearly) reaches the threshold, and from that chord point to the
    closest surface point (:func:`place_ends`, one projector query per clipping stage; a
    projection that jumps sheets, folds back or leaves the band keeps the end at the last kept
    sample), so every printed point lies on the surface as the full layers' do. Points whose field
    value lies outside the band ``[tau_k, tau_{k+1}]`` are dropped whatever the placement (a curve
    of gap k never crosses a full layer). Points closer than
    ``min_spacing * h`` (0.5 h) to either full layer are dropped too (the placement strays there,
    e.g. on faces larger than h, and the bead would be squashed). Pieces shorter than
    ``min_length * h`` are dropped. A closed curve needed all round stays closed; every other piece
    is open.

Hole filling
    Dyadic levels of the interpolant miss a spot where the interpolant is flat or extremal (the far
    side of a crotch, a local maximum of the distance to both layers). Up to ``fill_passes`` times,
    the worst vertex of each candidate gap that is still farther than ``cover_max * h`` (0.7 h)
    from every curve of the gap gets the *field's* iso-curve through it, kept on the run of points
    at least 0.5 h from every curve of the gap that holds the curve's point nearest the vertex
    (pieces down to ``min(min_length, 0.25) h``: holes can be small). Its level is the vertex's
    field value and it is printed in level order with the gap's other partial layers.

Print order
    Full layer k, then the partial layers of gap k by increasing level, then full layer k+1.
    :func:`interleave` numbers the layers by print position; full layers keep their curves
    unchanged.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .config import PartialConfig
from .mesh import Mesh
from .model import Curve, Layer, PolylineIndex, closest_on_polylines
from .surface import SurfaceProjector

log = logging.getLogger(__name__)

#: a raw polyline is finished only if the gap somewhere along it exceeds this fraction of its
#: level's threshold (finishing moves the points a little, so the test keeps a margin)
SCREEN_MARGIN = 0.9

#: a partial point whose field value lies outside its gap's band ``[tau_k, tau_{k+1}]`` by more than
#: this fraction of the band's width is dropped like a point of a narrow gap
BAND_TOL = 1e-6

#: ``placement = "auto"`` reads ``"field"`` when more than COARSE_SHARE of the surface area lies on
#: faces whose longest edge exceeds COARSE_FACE * h (:func:`resolve_placement`)
COARSE_FACE = 2.0
COARSE_SHARE = 0.01

__all__ = [
    "GapPlan", "LayerDistances", "PartialPlan", "clip_curve", "clip_runs", "depth_of", "field_at", "gap_interpolant", "halvings", "interleave",
    "partial_layers", "place_ends", "plan_gaps", "resolve_placement", "spacing_at", "threshold",
]


@dataclass(frozen=True)
class GapPlan:
    """The candidate levels of one gap between full layers ``gap`` and ``gap + 1``.

    Attributes
    ----------
    gap : int
        Index of the lower full layer (position among the full layers).
    max_spacing : float
        Widest spacing ``d_k + d_{k+1}`` at the gap's vertices (mesh units).
    depth : int
        Most halvings needed anywhere in the gap (``max_depth`` at most).
    fractions : tuple of Fraction
        The odd multiples of ``1 / 2^d`` for ``d <= depth``, ascending.
    levels : tuple of float
        ``tau_k + phi (tau_{k+1} - tau_k)`` for each fraction.
    needed : int
        The halvings the widest spot needs, ``max_depth`` or not: more than ``depth`` leaves it
        wider than ``h_max`` layer heights (the slice warns).
    widest_at : int
        A vertex at the widest spot (-1 if unknown).
    """

    gap: int
    max_spacing: float
    depth: int
    fractions: tuple[Fraction, ...]
    levels: tuple[float, ...]
    needed: int = 0
    widest_at: int = -1


@dataclass(frozen=True)
class PartialPlan:
    """What the stage decided: candidate gaps and the partial layers kept, per gap."""

    gaps: tuple[GapPlan, ...]
    layers: dict  #: gap index -> tuple of partial Layer (ascending level; index -1 until interleaved)
    filled: int = 0  #: partial layers added by hole filling
    #: (gap, median spacing / h, median dihedral angle, centroid) of the gaps where a rough surface
    #: squashes the full layers together (:func:`rough_gaps`)
    rough: tuple = ()

    @property
    def n_layers(self) -> int:
        return sum(len(v) for v in self.layers.values())

    def to_dict(self) -> dict:
        return {
            "candidate_gaps": [
                {"gap": g.gap, "max_spacing": g.max_spacing, "depth": g.depth,
                 "fractions": [str(f) for f in g.fractions], "levels": list(g.levels),
                 "kept_layers": len(self.layers.get(g.gap, ()))}
                for g in self.gaps
            ],
            "partial_layers": self.n_layers,
            "hole_fills": self.filled,
        }


class LayerDistances:
    """Exact distances to layers' polylines, each layer's :class:`igl_slicer.model.PolylineIndex`
    built once and each (layer, mesh vertex) pair queried once.

    The answers are those of :func:`igl_slicer.model.closest_on_polylines` bit for bit; the stage
    asks the same layers again and again (per gap, per level, per screen), so it keeps one of these.

    Parameters
    ----------
    mesh : Mesh
        The mesh whose vertices :meth:`at_vertices` takes by index.
    """

    def __init__(self, mesh: Mesh):
        self.mesh = mesh
        self._index: dict[int, tuple[object, PolylineIndex]] = {}  # id(layer) -> (layer, index)
        # id(layer) -> (vertices asked so far, ascending; their distances): memory grows with the
        # questions (about 2 n in all for the stage), not with n per layer
        self._vertex: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def index(self, layer: Sequence[Curve]) -> PolylineIndex:
        """The index of ``layer``'s polylines (a Layer or any sequence of curves; by identity)."""
        got = self._index.get(id(layer))
        if got is None:  # the layer is kept with its index, so its id is not reused while cached
            got = self._index[id(layer)] = (layer, PolylineIndex([c.points for c in layer]))
        return got[1]

    def at(self, layer: Sequence[Curve], X: np.ndarray) -> np.ndarray:
        """(q,) distances from points ``X`` (q, 3) to ``layer``; ``inf`` if it has no curve."""
        return self.index(layer).distance(X)

    def at_vertices(self, layer: Sequence[Curve], idx: np.ndarray) -> np.ndarray:
        """(len(idx),) distances from the mesh vertices ``idx`` to ``layer``, each vertex queried once."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        ids, d = self._vertex.get(id(layer), (np.zeros(0, np.int64), np.zeros(0)))
        pos = np.searchsorted(ids, idx)
        if ids.size:
            new = np.unique(idx[(pos == ids.size) | (ids[np.minimum(pos, ids.size - 1)] != idx)])
        else:
            new = np.unique(idx)
        if new.size:
            ids, d = np.concatenate([ids, new]), np.concatenate([d, self.at(layer, self.mesh.V[new])])
            order = np.argsort(ids, kind="stable")
            ids, d = ids[order], d[order]
            self._vertex[id(layer)] = (ids, d)
            self.index(layer)  # keeps the layer alive with its id
            pos = np.searchsorted(ids, idx)
        return d[pos]


def halvings(spacing, h: float, h_max: float, h_split: float) -> np.ndarray:
    """How often a gap ``s`` is halved: 0 where ``s <= h_max h``, else the largest d with
    ``s > threshold(d)`` (:func:`threshold`)."""
    s = np.asarray(spacing, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.ceil(np.log2(s / (h_split * h)) - 1e-12)
    d = np.where(np.isfinite(s) & (s > h_max * h), np.maximum(d, 1.0), 0.0)
    return d.astype(np.int64)


def threshold(depth: int, h: float, h_max: float, h_split: float) -> float:
    """The gap above which the levels of depth d are needed: ``h_max h`` for d = 1, ``2^(d-1) h_split h`` after."""
    return h_max * h if depth <= 1 else 2.0 ** (depth - 1) * h_split * h


def depth_of(fraction: Fraction) -> int:
    """d of a dyadic fraction ``odd / 2^d``."""
    return int(fraction.denominator).bit_length() - 1


def spacing_at(X: np.ndarray, lower: Sequence[Curve], upper: Sequence[Curve]) -> np.ndarray:
    """``d(X, lower) + d(X, upper)``: the local gap between two layers at points ``X`` (q, 3).

    ``inf`` where either layer has no curve.
    """
    d_lo = closest_on_polylines(X, [c.points for c in lower])[0]
    d_up = closest_on_polylines(X, [c.points for c in upper])[0]
    return d_lo + d_up


def plan_gaps(
    mesh: Mesh, f: np.ndarray, full_layers: Sequence[Layer], h: float, config: PartialConfig,
    distances: LayerDistances | None = None,
) -> tuple[GapPlan, ...]:
    """The gaps that may need partial layers and their candidate levels (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        The field the full layers are iso-curves of.
    full_layers : sequence of Layer
        The TAGAS layers, ascending level.
    h : float
        Target layer height in mesh units.
    config : PartialConfig
    distances : LayerDistances, optional
        Where to ask (and keep) the vertex distances; a fresh one if None.
    """
    L = len(full_layers)
    if L < 2:
        return ()
    taus = np.array([layer.level for layer in full_layers])
    f = np.asarray(f, dtype=np.float64)
    dist = distances if distances is not None else LayerDistances(mesh)
    gap_of = np.clip(np.searchsorted(taus, f, side="right") - 1, 0, L - 2)
    inside = (f >= taus[0]) & (f <= taus[-1])
    # distances to each layer from the vertices of the gaps below and above it (each vertex is
    # queried against its gap's two layers only: ~2 n point queries in all)
    d_lo = np.full(mesh.n_vertices, np.inf)
    d_up = np.full(mesh.n_vertices, np.inf)
    order = np.argsort(gap_of, kind="stable")
    bounds = np.searchsorted(gap_of[order], np.arange(L))
    bounds = np.r_[bounds, mesh.n_vertices]
    for k in range(L):
        below = order[bounds[k - 1] : bounds[k]] if k >= 1 else np.zeros(0, np.int64)  # gap k-1: layer k is its upper
        above = order[bounds[k] : bounds[k + 1]] if k <= L - 2 else np.zeros(0, np.int64)  # gap k: layer k is its lower
        idx = np.concatenate([below, above])
        is_up = np.arange(idx.size) < below.size  # the two gaps' vertices are disjoint
        keep = inside[idx]
        idx, is_up = idx[keep], is_up[keep]
        if idx.size == 0:
            continue
        d = dist.at_vertices(full_layers[k], idx)
        d_up[idx[is_up]] = d[is_up]
        d_lo[idx[~is_up]] = d[~is_up]
    s = d_lo + d_up
    s[~inside] = 0.0
    s[~np.isfinite(s)] = 0.0  # a gap with an empty layer has nothing to measure against
    edge = mesh.mean_edge_length
    widest = np.zeros(L - 1)
    np.maximum.at(widest, gap_of, s)
    plans = []
    for k in np.flatnonzero(widest > config.h_max * h - edge):
        depth = int(min(max(halvings(widest[k] + edge, h, config.h_max, config.h_split), 1), config.max_depth))
        fr = sorted(Fraction(j, 2**d) for d in range(1, depth + 1) for j in range(1, 2**d, 2))
        t0, t1 = float(taus[k]), float(taus[k + 1])
        levels = tuple(t0 + float(p) * (t1 - t0) for p in fr)
        # what the measured spacing itself needs (the edge margin above is for the mesh's resolution)
        needed = int(max(halvings(widest[k], h, config.h_max, config.h_split), 1))
        members = np.flatnonzero(gap_of == k) if needed > depth else np.zeros(0, np.int64)
        at = int(members[np.argmax(s[members])]) if members.size else -1
        plans.append(GapPlan(int(k), float(widest[k]), depth, tuple(fr), levels, needed, at))
    return tuple(plans)


def capped_note(mesh: Mesh, plans: Sequence[GapPlan], h: float, config: PartialConfig) -> str | None:
    """One line on the gaps wider than ``config.max_depth`` halvings fill, or None."""
    capped = [g for g in plans if g.needed > g.depth]
    if not capped:
        return None
    worst = max(capped, key=lambda g: g.max_spacing)
    left = worst.max_spacing / 2**worst.depth / h
    at = [round(float(x) * mesh.mm_per_unit, 1) for x in mesh.V[worst.widest_at]] if worst.widest_at >= 0 else "?"
    return (f"{mesh.name}: in {len(capped)} gap(s) the full layers lie up to {worst.max_spacing / h:.1f} h apart, more "
            f"than partial.max_depth = {config.max_depth} halvings fill: gaps up to {left:.1f} h are left, first near "
            f"{at} mm; raise partial.max_depth (a config's [partial] max_depth, up to 8; {worst.needed} here), or check "
            "the interface loops: a loop in the middle of the build range made upper packs the layers below it "
            "and spreads those above")


#: A gap whose median spacing is below this many layer heights holds layers squashed together
#: (measured: 0.44-0.6 h on a vase with a jittered scan band, 0.76 h and more on every other part of
#: the sweeps and of ../shared/data but the last gaps, whose step is what is left up to tau = 1)
CLOSE_SPACING = 0.6
#: ... and the surface is rough there when the median angle between neighbouring faces exceeds this
#: (degrees; 33-66 on the jittered bands, 5-10 on smooth parts)
ROUGH_DIHEDRAL_DEG = 20.0


def rough_gaps(mesh: Mesh, f: np.ndarray, full_layers: Sequence[Layer], h: float, dist: LayerDistances) -> tuple:
    """The gaps where the surface is rough at the scale of the layer height and the full layers come
    out squashed: ``(gap, median spacing / h, median dihedral angle in degrees, centroid)``, closest first.

    The level controller spaces the layers by the field, i.e. by distances along the surface; where
    the surface is crumpled at the scale of h (a noisy scan) those are longer than the way it climbs.
    A gap counts when its median spacing (a vertex's distances to the gap's two full layers, as
    :func:`plan_gaps` measures them; ``dist`` answers from its cache) is below :data:`CLOSE_SPACING`
    ``h`` and the median angle between the faces on its edges exceeds :data:`ROUGH_DIHEDRAL_DEG`.
    The last gap is left out: its step is what remains up to the top loops.
    """
    L = len(full_layers)
    if L < 3:
        return ()
    taus = np.array([layer.level for layer in full_layers])
    gap_of = np.clip(np.searchsorted(taus, f, side="right") - 1, 0, L - 2)
    inside = np.flatnonzero((f >= taus[0]) & (f <= taus[-1]))
    order = inside[np.argsort(gap_of[inside], kind="stable")]
    bounds = np.searchsorted(gap_of[order], np.arange(L))
    close = []
    for k in range(L - 2):
        idx = order[bounds[k] : bounds[k + 1]]
        if idx.size < 5:
            continue
        s = dist.at_vertices(full_layers[k], idx) + dist.at_vertices(full_layers[k + 1], idx)
        s = s[np.isfinite(s)]
        if s.size >= 5 and float(np.median(s)) < CLOSE_SPACING * h:
            close.append((k, float(np.median(s)) / h, idx))
    if not close:
        return ()
    E, EF, N = mesh.edges, mesh.edge_faces, mesh.face_normals
    two = np.flatnonzero((EF >= 0).all(axis=1))
    cos = np.einsum("ij,ij->i", N[EF[two, 0]], N[EF[two, 1]])
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    out = []
    for k, rel, idx in close:
        member = np.zeros(mesh.n_vertices, dtype=bool)
        member[idx] = True
        a = angle[member[E[two, 0]] & member[E[two, 1]]]
        if a.size and float(np.median(a)) > ROUGH_DIHEDRAL_DEG:
            out.append((k, rel, float(np.median(a)), tuple(float(x) for x in mesh.V[idx].mean(axis=0))))
    return tuple(sorted(out, key=lambda g: g[1]))


def clip_curve(
    curve: Curve, spacing: np.ndarray, depth: int, h: float, config: PartialConfig, min_length: float,
    *, projector: SurfaceProjector | None = None,
) -> list[Curve]:
    """The pieces of ``curve`` (a level of depth ``depth`` in its gap) where it is needed.

    Parameters
    ----------
    curve : Curve
        A finished curve at the intermediate level.
    spacing : (s,) float64
        Local gap at each of its points (:func:`spacing_at`).
    depth : int
        d of its level ``odd / 2^d``: needed where ``s > threshold(d)``, kept down to
        ``s >= 2^(d-1) end_spacing h``.
    h : float
        Layer height, mesh units.
    config : PartialConfig
    min_length : float
        Shortest piece kept, mesh units.
    projector : SurfaceProjector, optional
        Puts the pieces' new ends on the surface (:func:`clip_runs`).

    Returns
    -------
    list of Curve
        Open pieces (a curve needed all round stays closed), in order along the curve.
    """
    need = threshold(depth, h, config.h_max, config.h_split)
    end = _end_value(depth, h, config)
    return clip_runs(curve, spacing, need, end, min_length, projector=projector)


def clip_runs(
    curve: Curve, value: np.ndarray, need: float, end: float, min_length: float, core=None,
    *, projector: SurfaceProjector | None = None,
) -> list[Curve]:
    """The maximal runs of ``curve`` where ``value >= end`` that hold a point with ``value > need``
    (or, if ``core`` (s,) bool is given, a point where ``core`` is True).

    Each run's ends move towards the first dropped neighbour, to where ``value`` (interpolated
    linearly) reaches ``end``; runs shorter than ``min_length`` are dropped; a closed curve kept
    all round is returned as it is. With a ``projector`` the moved ends are put on the surface
    (:func:`place_ends`), else they stay on the chord between the two samples.
    """
    return [c for c in place_ends(_runs(curve, value, need, end, core), min_length, projector) if c is not None]


@dataclass(frozen=True)
class _Run:
    """One kept run of a curve before its ends are placed (see :func:`clip_runs`)."""

    curve: Curve
    idx: np.ndarray  #: the kept samples, in order (indices into the curve's distinct points)
    ends: tuple  #: per side (before idx[0], after idx[-1]): (dropped neighbour, fraction t) or None
    whole: bool = False  #: a closed curve kept all round: returned as it is
    band: tuple[float, float] | None = None  #: (tau_lo, tau_hi): a placed end must keep its field value there


def _runs(curve: Curve, value: np.ndarray, need: float, end: float, core=None, band=None) -> list[_Run]:
    """The runs of :func:`clip_runs`, their ends not yet placed (``band``: see :class:`_Run`)."""
    s = np.asarray(value, dtype=np.float64)
    m = len(curve.points) - 1 if curve.closed else len(curve.points)
    s = s[:m]  # a closed curve: the distinct points (the closing repeat is re-added for a full loop)
    cand = np.isfinite(s) & (s >= end)
    if core is None:
        core = np.isfinite(s) & (s > need)
    else:
        core = np.asarray(core, dtype=bool)[:m] & cand
    if not core.any():
        return []
    if curve.closed and cand.all():
        return [_Run(curve, np.arange(m), (None, None), whole=True, band=band)]
    # runs of candidates; on a closed curve start at a dropped point so no run wraps past the end
    shift = int(np.flatnonzero(~cand)[0]) if curve.closed else 0
    roll = (np.arange(m) + shift) % m
    edges = np.diff(np.r_[0, cand[roll].astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # [start, stop)
    out = []
    for a, b in zip(starts, stops):
        run = roll[a:b]
        if not core[run].any():
            continue
        ends = []
        # ends: move towards the first dropped neighbour, to where s crosses its threshold
        for inner, pos in ((run[0], a - 1), (run[-1], b)):
            if not curve.closed and (pos < 0 or pos >= m):
                ends.append(None)
                continue
            outer = int(roll[pos % m])
            ends.append((outer, _crossing(s[inner], s[outer], end)))
        out.append(_Run(curve, run, tuple(ends), band=band))
    return out


def place_ends(runs: Sequence[_Run], min_length: float, projector: SurfaceProjector | None = None,
               field: np.ndarray | None = None) -> list[Curve | None]:
    """The pieces of ``runs`` with their ends placed; None for a piece shorter than ``min_length``.

    An end lies at the fraction ``t`` of the way from its run's last kept sample to the first
    dropped one. With a ``projector`` the chord point is taken to the closest surface point, all
    ends of all runs in one query, with that face and the interpolated surface normal. A
    projection is rejected, as :func:`igl_slicer.curves.finish_polylines` rejects them, when it
    lands on a face that shares no vertex with the two samples' faces (a jump to another sheet) or
    reverses the step from the kept sample; with ``field`` (per-vertex) also when its field value
    leaves the run's band. A rejected end stays at the kept sample (on the surface). Without a
    projector the end stays on the chord (curves that are not on a mesh).
    """
    # gather every end: (run, side, inner sample, outer sample, t)
    spec = [(r, side, int(run.idx[0] if side == 0 else run.idx[-1]), *e)
            for r, run in enumerate(runs) if not run.whole
            for side, e in enumerate(run.ends) if e is not None]
    placed: dict[tuple[int, int], tuple] = {}  # (run, side) -> (point, normal, face or None)
    if spec:
        r_of = np.array([x[0] for x in spec])
        inner = np.array([x[2] for x in spec])
        outer = np.array([x[3] for x in spec])
        t = np.array([x[4] for x in spec])
        P_in = np.array([runs[r].curve.points[i] for r, i in zip(r_of, inner)])
        P_out = np.array([runs[r].curve.points[i] for r, i in zip(r_of, outer)])
        N_in = np.array([runs[r].curve.normals[i] for r, i in zip(r_of, inner)])
        N_out = np.array([runs[r].curve.normals[i] for r, i in zip(r_of, outer)])
        has_f = np.array([runs[r].curve.faces is not None for r in r_of])
        F_in = np.array([runs[r].curve.faces[i] if h else -1 for r, i, h in zip(r_of, inner, has_f)], dtype=np.int64)
        F_out = np.array([runs[r].curve.faces[i] if h else -1 for r, i, h in zip(r_of, outer, has_f)], dtype=np.int64)
        Q = P_in + t[:, None] * (P_out - P_in)
        NQ = N_in + t[:, None] * (N_out - N_in)
        NQ = NQ / np.maximum(np.linalg.norm(NQ, axis=1), 1e-300)[:, None]
        FQ = F_in.copy()
        go = np.flatnonzero((t > 0.0) & has_f) if projector is not None else np.zeros(0, np.int64)
        if go.size:
            X, fx, bary = projector.project(Q[go])
            F = projector.mesh.F
            # sheet jump: the face must share a vertex with a face of one of the two samples
            near = np.concatenate([F[F_in[go]], F[F_out[go]]], axis=1)
            ok = (F[fx][:, :, None] == near[:, None, :]).any(axis=(1, 2))
            # fold: the step from the kept sample must keep the chord's direction
            ok &= np.einsum("ij,ij->i", X - P_in[go], Q[go] - P_in[go]) > 0.0
            if field is not None:
                fv = np.einsum("ij,ij->i", bary, np.asarray(field)[F[fx]])
                band = np.array([runs[r].band if runs[r].band is not None else (-np.inf, np.inf) for r in r_of[go]])
                ok &= _in_band(fv, band[:, 0], band[:, 1])
            nx = projector.normals(fx, bary)
            bad = go[~ok]
            good = go[ok]
            Q[good], NQ[good], FQ[good] = X[ok], nx[ok], fx[ok]
            Q[bad], FQ[bad] = P_in[bad], F_in[bad]
            NQ[bad] = N_in[bad] / np.maximum(np.linalg.norm(N_in[bad], axis=1), 1e-300)[:, None]
            if bad.size:
                log.debug("partial ends: %d of %d projections rejected, kept at their last sample", bad.size, go.size)
        for j, (r, side, *_rest) in enumerate(spec):
            placed[(r, side)] = (Q[j], NQ[j], FQ[j] if has_f[j] else None)
    out: list[Curve | None] = []
    for r, run in enumerate(runs):
        c = run.curve
        if run.whole:
            out.append(c if c.length >= min_length else None)
            continue
        P, N, Fc = c.points[run.idx], c.normals[run.idx], (c.faces[run.idx] if c.faces is not None else None)
        first, last = placed.get((r, 0)), placed.get((r, 1))
        if first is not None:
            P, N = np.vstack([first[0], P]), np.vstack([first[1], N])
            Fc = np.concatenate([[first[2]], Fc]) if Fc is not None else None
        if last is not None:
            P, N = np.vstack([P, last[0]]), np.vstack([N, last[1]])
            Fc = np.concatenate([Fc, [last[2]]]) if Fc is not None else None
        keep = np.concatenate([[True], np.any(P[1:] != P[:-1], axis=1)])  # an end at t = 0 repeats a point
        if keep.sum() < 2:
            out.append(None)
            continue
        piece = Curve(P[keep], N[keep], False, None if Fc is None else np.asarray(Fc, dtype=np.int64)[keep], c.component)
        out.append(piece if piece.length >= min_length else None)
    return out


def _crossing(s_in: float, s_out: float, end: float) -> float:
    """Fraction of the way from a kept sample to a dropped one where ``s`` falls to ``end``."""
    if not (np.isfinite(s_in) and np.isfinite(s_out)) or s_in <= s_out or s_in < end:
        return 0.0 if np.isfinite(s_out) else 0.5
    return float(np.clip((s_in - end) / (s_in - s_out), 0.0, 1.0))


def _end_value(depth: int, h: float, config: PartialConfig) -> float:
    """The gap down to which a piece of depth d runs on: ``2^(d-1) end_spacing h``."""
    return 2.0 ** (int(depth) - 1) * config.end_spacing * h


def _in_band(values: np.ndarray, lo, hi) -> np.ndarray:
    """``values`` within ``[lo, hi]``, give or take :data:`BAND_TOL` of the band's width."""
    tol = BAND_TOL * np.abs(np.asarray(hi, dtype=np.float64) - lo)
    return (values >= lo - tol) & (values <= hi + tol)


def field_at(projector: SurfaceProjector, f: np.ndarray, X: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(k,) the per-vertex field ``f`` at surface points ``X`` (k, 3) of ``faces`` (k,), interpolated
    with their barycentric coordinates."""
    faces = np.asarray(faces, dtype=np.int64)
    bary = projector.barycentric(X, faces)
    return np.einsum("ij,ij->i", bary, np.asarray(f, dtype=np.float64)[projector.mesh.F[faces]])


def resolve_placement(mesh: Mesh, h: float, config: PartialConfig) -> str:
    """``config.placement``, with ``"auto"`` read as ``"distance"`` where the mesh resolves the
    layer height and ``"field"`` elsewhere.

    The interpolant is linear over faces: on faces larger than h its iso-curves stray from the
    fraction they stand for (and from the band between the two full layers), while the field's
    iso-curves stay consistent with the full layers (measured on the vases of ``../shared/data``,
    edges 2.5 h: h_eff band 0.96-0.99 with distance, 1.0 with field). The mesh resolves h if its
    typical face does (mean edge length <= h) and no more than :data:`COARSE_SHARE` of its area
    lies on faces whose longest edge exceeds :data:`COARSE_FACE` ``* h`` (a wall of huge slivers on
    an otherwise fine mesh passes the mean test alone). Faces up to 1.5 h cover half the area of
    parts that slice well with ``"distance"`` (tilted tubes, noisy scans); faces over 2 h cover
    none of the area of the reference parts and trusses where the mean test picks it.
    """
    if config.placement != "auto":
        return config.placement
    if mesh.mean_edge_length > h:
        return "field"
    longest = mesh.edge_lengths[mesh.face_edges].max(axis=1)
    area = mesh.face_areas
    total = float(area.sum())
    coarse = float(area[longest > COARSE_FACE * h].sum())
    if total > 0 and coarse > COARSE_SHARE * total:
        log.info("partial placement: %.1f%% of the area lies on faces longer than %g h: field", 100 * coarse / total, COARSE_FACE)
        return "field"
    return "distance"


def gap_interpolant(
    mesh: Mesh, f: np.ndarray, lower: Layer, upper: Layer, distances: LayerDistances | None = None
) -> np.ndarray:
    """``u = d_lo / (d_lo + d_up)`` at the vertices of the gap between two full layers.

    ``d_lo``, ``d_up``: exact distances to the two layers' polylines. Vertices of faces that touch
    the band ``[tau_lo, tau_up]`` get it (extended as ``-d_lo / (d_lo + d_up)`` below the band and
    ``1 + d_up / (d_lo + d_up)`` above, so that a face straddling a full layer interpolates across
    it); every other vertex gets -1 below and 2 above. The iso-curve ``u = phi`` lies at the
    fraction ``phi`` of the local distance from the lower layer to the upper one. ``distances``
    (:class:`LayerDistances`) keeps the vertex distances for other gaps of the same layers.

    A level ``0 < phi < 1`` crosses only faces on which ``f`` meets ``[tau_lo, tau_up]``: on a
    face below the band every vertex has ``u <= 0``, on one above it ``u >= 1``.
    """
    f = np.asarray(f, dtype=np.float64)
    t0, t1 = lower.level, upper.level
    band = (f >= t0) & (f <= t1)
    near = np.zeros(mesh.n_vertices, dtype=bool)
    near[mesh.F[_faces_at(mesh, np.flatnonzero(band))].reshape(-1)] = True
    u = np.where(f < t0, -1.0, 2.0)
    u[band] = 0.5
    idx = np.flatnonzero(near)
    if idx.size == 0:
        return u
    dist = distances if distances is not None else LayerDistances(mesh)
    d_lo = dist.at_vertices(lower, idx)
    d_up = dist.at_vertices(upper, idx)
    tot = d_lo + d_up
    ok = np.isfinite(tot) & (tot > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(ok, d_lo / np.where(ok, tot, 1.0), 0.5)
        below = np.where(ok, -d_lo / np.where(ok, tot, 1.0), -1.0)
        above = np.where(ok, 1.0 + d_up / np.where(ok, tot, 1.0), 2.0)
    fi = f[idx]
    u[idx] = np.where(fi < t0, below, np.where(fi > t1, above, r))
    return u


def partial_layers(
    mesh: Mesh,
    f: np.ndarray,
    full_layers: Sequence[Layer],
    h: float,
    config: PartialConfig,
    extract: Callable[[Sequence[tuple]], Sequence[Sequence[Sequence[Curve]]]],
    projector: SurfaceProjector | None = None,
) -> PartialPlan:
    """The partial layers of every gap that needs them (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
        The field of the full layers.
    full_layers : sequence of Layer
        The TAGAS layers, ascending level (print order).
    h : float
        Target layer height, mesh units.
    config : PartialConfig
    extract : callable
        ``extract([(values, levels, screen[, faces]), ...]) -> per request, per level, the finished
        curves``: iso-curves of per-vertex ``values``, keeping only the raw polylines that
        ``screen([points, ...]) -> [bool]`` accepts (None: all); ``faces`` (ascending), when
        given, holds every face the levels cross. The slicer passes the curve stage and finishes every
        kept polyline in one batch. The requests are, per candidate gap and depth d, ``f`` and the
        gap's field levels of that depth (``placement = "field"``) or its :func:`gap_interpolant`,
        the fractions and the faces on which ``f`` meets the gap (``"distance"``), screened for a point where the gap exceeds
        :data:`SCREEN_MARGIN` ``* threshold(d)`` (a level of depth d is kept only where the gap
        exceeds ``threshold(d)``, so about half the finishing work is saved); hole filling asks
        for the field level of each hole, screened for polylines within 2 h of it.
    projector : SurfaceProjector, optional
        The slicer's closest-point projector for ``mesh`` (built here if None): the pieces' new
        ends go to the surface with it (:func:`place_ends`, one query per clipping stage), and
        the field is read at the curves' points with its barycentric coordinates.

    Every point of a partial layer of gap k has its field value in ``[tau_k, tau_{k+1}]``
    (:data:`BAND_TOL`): points outside the band are dropped like those of a narrow gap, whatever
    the placement (on faces larger than h the interpolant's iso-curves can leave the band and
    cross full layers).

    Returns
    -------
    PartialPlan
        ``layers[k]``: the partial layers of gap k, ascending level (``index`` -1; see
        :func:`interleave`). A partial layer's ``level`` is ``tau_k + phi (tau_{k+1} - tau_k)``.
    """
    if not config.enabled:
        return PartialPlan((), {})
    dist = LayerDistances(mesh)  # every full layer's tree is built once for the whole stage
    f = np.asarray(f, dtype=np.float64)
    if projector is None:
        projector = SurfaceProjector(mesh)
    plans = plan_gaps(mesh, f, full_layers, h, config, dist)
    rough = rough_gaps(mesh, f, full_layers, h, dist)  # the distances plan_gaps asked, from the cache
    if not plans:
        return PartialPlan((), {}, rough=rough)
    min_length = config.min_length * h
    placement = resolve_placement(mesh, h, config)
    # raw polylines without a point where the gap needs their level (a level of depth d is needed
    # where the gap exceeds threshold(d)) are not finished; one request per gap and depth
    requests, where = [], []
    face_lo, face_hi = ranges = _face_ranges(mesh, f)
    for i, g in enumerate(plans):
        lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
        if placement == "field":
            values, faces = f, ()
        else:  # the interpolant's levels in (0, 1) cross only faces on which f meets the gap
            values = gap_interpolant(mesh, f, lower, upper, dist)
            faces = (np.flatnonzero((face_lo <= upper.level) & (face_hi >= lower.level)),)
        for d in range(1, g.depth + 1):
            at = [j for j, phi in enumerate(g.fractions) if depth_of(phi) == d]
            levels = [g.levels[j] if placement == "field" else float(g.fractions[j]) for j in at]
            limit = SCREEN_MARGIN * threshold(d, h, config.h_max, config.h_split)
            requests.append((values, levels, _screen(lower, upper, limit, dist), *faces))
            where.append((i, at))
    per_gap = [[()] * len(g.fractions) for g in plans]
    for (i, at), level_curves in zip(where, extract(requests)):
        for j, cs in zip(at, level_curves):
            per_gap[i][j] = cs
    # every level's runs first, then all their ends placed on the surface in one query
    runs: list[_Run] = []
    owner: list[tuple[int, int]] = []  # (plan, level) of each run
    for i, (g, level_curves) in enumerate(zip(plans, per_gap)):
        lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
        for j, (phi, cs) in enumerate(zip(g.fractions, level_curves)):
            got = _level_runs(cs, lower, upper, depth_of(phi), h, config, dist, projector, f, ranges)
            runs += got
            owner += [(i, j)] * len(got)
    kept: dict[tuple[int, int], list[Curve]] = {}
    for key, piece in zip(owner, place_ends(runs, min_length, projector, f)):
        if piece is not None:
            kept.setdefault(key, []).append(piece)
    stacks: dict[int, list[tuple[float, float, tuple[Curve, ...]]]] = {}  # gap -> (tau, phi, pieces)
    for i, g in enumerate(plans):
        stacks[g.gap] = [(tau, float(phi), tuple(kept[i, j]))
                         for j, (phi, tau) in enumerate(zip(g.fractions, g.levels)) if (i, j) in kept]
    n_fill = _fill_holes(mesh, f, full_layers, plans, stacks, h, config, extract, min_length, dist, projector, ranges)
    out = {k: tuple(Layer(-1, tau, pieces, partial=True) for tau, _, pieces in sorted(st, key=lambda x: x[0]))
           for k, st in sorted(stacks.items()) if st}
    plan = PartialPlan(plans, out, n_fill, rough)
    log.info("partial layers: %d candidate gaps, %d partial layers", len(plans), plan.n_layers)
    return plan


def _fill_holes(mesh, f, full_layers, plans, stacks, h, config, extract, min_length, dist: LayerDistances,
                projector: SurfaceProjector, ranges) -> int:
    """Hole filling: curves through the vertices still farther than ``cover_max * h`` from every curve of their gap.

    Per pass and candidate gap, the worst such vertex v gets the field's iso-curve through it,
    kept on the run of points at least ``0.5 h`` from every curve of the gap that holds the
    curve's point nearest v (at least ``min(min_length, 0.25) h`` long: a hole can be small). The
    dyadic levels miss such spots where the interpolant is flat or extremal (the far side of a
    crotch, a local maximum of the distance to both layers). Returns the number of curves added.
    """
    added = 0
    f = np.asarray(f, dtype=np.float64)
    tried = np.zeros(mesh.n_vertices, dtype=bool)
    limit = config.cover_max * h
    bands = {}
    for g in plans:
        lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
        band = np.flatnonzero((f >= lower.level) & (f <= upper.level))
        # the gap's curves include both full layers, so no band vertex is farther from them than
        # from the nearer full layer (to rounding, far inside the 1e-9 margin): a gap whose band
        # lies within the limit of its full layers never has a hole, whatever the passes add
        near = np.minimum(dist.at_vertices(lower, band), dist.at_vertices(upper, band))
        if band.size and float(near.max()) * (1.0 + 1e-9) > limit:
            bands[g.gap] = band
    # gap -> (size of its stack, index of all its curves, distances of its band vertices to them):
    # the stacks only grow, so a gap whose stack did not change since is not queried again
    known: dict[int, tuple[int, PolylineIndex, np.ndarray]] = {}
    for _ in range(config.fill_passes):
        todo = []
        for g in plans:
            band = bands.get(g.gap)
            if band is None:
                continue
            cached = known.get(g.gap)
            if cached is None or cached[0] != len(stacks[g.gap]):
                lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
                curves = [c.points for c in lower] + [c.points for c in upper]
                curves += [c.points for _, _, pieces in stacks[g.gap] for c in pieces]
                index = PolylineIndex(curves)
                cached = known[g.gap] = (len(stacks[g.gap]), index, index.distance(mesh.V[band]))
            d = cached[2]
            d[tried[band]] = 0.0  # a vertex whose curve gave nothing is not retried (tried only grows)
            worst = int(np.argmax(d))
            if d[worst] > limit:
                todo.append((g, int(band[worst])))
                tried[band[worst]] = True
        if not todo:
            break
        fresh = 0
        # the field's level through v: v is often a local extremum of the interpolant (the point
        # farthest from both layers), whose level set there shrinks to v itself
        found = extract([(f, [float(f[v])], _near(mesh.V[v], 2.0 * h)) for _, v in todo])
        runs: list[_Run] = []
        owner: list[int] = []
        for n, ((g, v), got) in enumerate(zip(todo, found)):
            cs = got[0]
            if not cs:
                continue
            lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
            near = [float(np.min(np.linalg.norm(c.points - mesh.V[v], axis=1))) for c in cs]
            c = cs[int(np.argmin(near))]
            d = known[g.gap][1].distance(c.points)  # every curve of the gap (its stack is as queried above)
            d = np.where(_band_mask([c], lower, upper, projector, f, ranges), d, 0.0)
            core = np.zeros(len(c.points), dtype=bool)
            core[int(np.argmin(np.linalg.norm(c.points - mesh.V[v], axis=1)))] = True
            got_runs = _runs(c, d, np.inf, 0.5 * h, core=core, band=(lower.level, upper.level))
            runs += got_runs
            owner += [n] * len(got_runs)
        pieces_of: dict[int, list[Curve]] = {}
        for n, piece in zip(owner, place_ends(runs, min(min_length, 0.25 * h), projector, f)):
            if piece is not None:
                pieces_of.setdefault(n, []).append(piece)
        for n, (g, v) in enumerate(todo):
            pieces = pieces_of.get(n)
            if pieces:
                lower, upper = full_layers[g.gap], full_layers[g.gap + 1]
                dtau = upper.level - lower.level
                phi = float(np.clip((float(f[v]) - lower.level) / dtau, 1e-6, 1.0 - 1e-6))
                stacks[g.gap].append((lower.level + phi * dtau, phi, tuple(pieces)))
                fresh += 1
        added += fresh
        log.debug("hole filling: %d of %d holes got a curve", fresh, len(todo))
    return added


def _face_ranges(mesh: Mesh, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) smallest and largest value of ``f`` on each face."""
    fF = f[mesh.F]
    return (np.minimum(np.minimum(fF[:, 0], fF[:, 1]), fF[:, 2]),
            np.maximum(np.maximum(fF[:, 0], fF[:, 1]), fF[:, 2]))


def _faces_at(mesh: Mesh, vertices: np.ndarray) -> np.ndarray:
    """The faces around ``vertices`` (with repeats), from the mesh's vertex-face adjacency."""
    ptr, faces = mesh.vertex_faces
    start, count = ptr[vertices], ptr[vertices + 1] - ptr[vertices]
    pos = np.repeat(start - (np.cumsum(count) - count), count) + np.arange(int(count.sum()))
    return faces[pos]


def _screen(lower: Layer, upper: Layer, limit: float, dist: LayerDistances):
    """``[points] -> [bool]``: which raw polylines have a point where the gap exceeds ``limit``?

    Every 8th point of each polyline is asked first; only the polylines without a hit there have
    their other points asked (a polyline is kept on any one point, so the answer is the same).
    """

    def wide(polylines) -> list[bool]:
        sizes = np.array([len(P) for P in polylines], dtype=np.int64)
        X = np.concatenate(polylines)
        owner = np.repeat(np.arange(len(polylines)), sizes)
        pos = np.arange(len(X)) - np.repeat(np.cumsum(sizes) - sizes, sizes)  # position along its polyline
        hit = np.zeros(len(polylines), dtype=bool)
        for idx in (np.flatnonzero(pos % 8 == 0), np.flatnonzero(pos % 8 != 0)):
            idx = idx[~hit[owner[idx]]]
            if idx.size:
                s = dist.at(lower, X[idx]) + dist.at(upper, X[idx])
                hit[owner[idx[np.isfinite(s) & (s > limit)]]] = True
        return hit.tolist()

    return wide


def _near(x: np.ndarray, r: float):
    """``[points] -> [bool]``: which raw polylines come within ``r`` of ``x``?"""
    return lambda polylines: [bool(np.min(np.linalg.norm(P - x, axis=1)) <= r) for P in polylines]


def _level_runs(cs, lower, upper, depth, h, config, dist: LayerDistances, projector: SurfaceProjector, f, ranges) -> list[_Run]:
    """The runs of the curves ``cs`` of one level of depth ``depth`` between the curve sets
    ``lower`` and ``upper`` (:func:`clip_curve`'s rule, ends not yet placed)."""
    if not cs:
        return []
    sizes = [len(c.points) for c in cs]
    X = np.concatenate([c.points for c in cs])
    d_lo = dist.at(lower, X)
    d_up = dist.at(upper, X)
    # a point closer than min_spacing * h to either full layer would be a squashed bead (the
    # placement is off there, e.g. on faces much larger than h): it is dropped like a narrow gap,
    # and so is a point outside the band between the two full layers (it would cross one)
    s = np.where(np.minimum(d_lo, d_up) >= config.min_spacing * h, d_lo + d_up, 0.0)
    s = np.where(_band_mask(cs, lower, upper, projector, f, ranges), s, 0.0)
    need, end, band = threshold(depth, h, config.h_max, config.h_split), _end_value(depth, h, config), (lower.level, upper.level)
    runs: list[_Run] = []
    for c, sp in zip(cs, np.split(s, np.cumsum(sizes)[:-1])):
        runs += _runs(c, sp, need, end, band=band)
    return runs


def _band_mask(cs: Sequence[Curve], lower: Layer, upper: Layer, projector: SurfaceProjector, f: np.ndarray,
               ranges: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(total points,) True at the points of the curves ``cs`` (concatenated) whose field value
    lies in ``[lower.level, upper.level]`` (:data:`BAND_TOL`); True on curves without faces.

    ``ranges``: each face's smallest and largest field value (:func:`_face_ranges`); only the
    points on faces that straddle an end of the band are interpolated.
    """
    lo, hi = lower.level, upper.level
    ok = np.ones(sum(len(c.points) for c in cs), dtype=bool)
    on = [c.faces is not None for c in cs]
    if any(on):
        mask = np.repeat(on, [len(c.points) for c in cs])
        faces = np.concatenate([c.faces for c, o in zip(cs, on) if o])
        flo, fhi = ranges[0][faces], ranges[1][faces]
        inside = _in_band(flo, lo, hi) & _in_band(fhi, lo, hi)  # the whole face in the band
        outside = (fhi < lo - BAND_TOL * abs(hi - lo)) | (flo > hi + BAND_TOL * abs(hi - lo))  # the whole face out
        got = inside
        ask = np.flatnonzero(~inside & ~outside)
        if ask.size:
            X = np.concatenate([c.points for c, o in zip(cs, on) if o])
            got[ask] = _in_band(field_at(projector, f, X[ask], faces[ask]), lo, hi)
        ok[mask] = got
    return ok


def interleave(full_layers: Sequence[Layer], partial: dict) -> tuple[Layer, ...]:
    """Full and partial layers in print order, ``index`` = print position.

    Full layer k, then ``partial[k]`` (ascending level), then full layer k+1. The full layers'
    curves are kept as they are.
    """
    out: list[Layer] = []
    for k, layer in enumerate(full_layers):
        out.append(Layer(len(out), layer.level, layer.curves, layer.partial))
        for p in partial.get(k, ()):
            out.append(Layer(len(out), p.level, p.curves, True))
    return tuple(out)

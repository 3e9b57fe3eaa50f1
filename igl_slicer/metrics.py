"""Evaluation metrics of a layer set (paper sec. 3.4, eq. 43-47, and a few beyond the paper).

Input is the one layer model (:mod:`igl_slicer.model`): :func:`evaluate` takes a
:class:`~igl_slicer.model.Slices` (from the pipeline or :func:`igl_slicer.slices.read_slices`) or a
sequence of layers; the per-metric functions take a sequence of layers, each a sequence of
:class:`~igl_slicer.model.Curve` (a :class:`~igl_slicer.model.Layer` is one). Points are in the
mesh's units; every reported length is converted to mm (``mesh.mm_per_unit``) and also given as a
fraction of the target layer height h.

Definitions
-----------
Effective layer height (sec. 3.4.1, eq. 43)
    At a point p of layer k with unit surface normal n and unit tangent t (central differences of
    the polyline, periodic on closed curves, one-sided at the ends of open ones) the binormal is
    b = n x t. The paper's formula ``min over q in s_{k-1} with (q - p).b > 0 of (q - p).b`` is
    degenerate: any point of the previous layer far along the curve with a tiny positive projection
    makes it vanish. Its intent is the distance from p to the previous layer *along b on the
    surface*. We compute exactly that: the plane through p spanned by b and n (normal
    ``m = t - (t.n) n``, normalised) cuts the surface in the normal section through p in
    direction b; it cuts the previous layer's polylines (every curve of layer k-1) at points q,
    found exactly per segment (segments within ``search_radius * h`` of p are the candidates, via a
    cKDTree of segment midpoints). A crossing counts only if its chord direction is within
    ``max_angle_deg`` of +-b, which rejects crossings on other walls of the part that the plane
    also meets. The previous layer lies on one side of a curve, so the side is chosen once per
    curve: every point votes for the side (+b or -b) of its nearest crossing, the majority wins
    (ties: -b), and h_eff(p) = |q - p| for the nearest crossing q on that side. This is a chord of
    the normal section; it equals the arc for developable walls cut straight and differs from it
    by a relative O((kappa h)^2 / 24) for normal curvature kappa. Points without a crossing within
    the radius get NaN and are counted (every point of the first layer, by definition).
Support of a layer (what "the previous layer" is when there are partial layers)
    The material a point rests on is the nearest layer printed before it that lies below it. A
    partial layer covers only part of the gap between full layers k and k+1, so for a point of
    layer k+1 above a partial piece the support is that piece, elsewhere full layer k. We take as
    the candidate set of a layer every layer printed since the latest full layer before it, that
    full layer included: for full layer k+1, full layer k and the partial layers of gap k; for a
    partial layer of gap k, full layer k and the partial layers of gap k printed before it. Their
    crossings are pooled and the side vote and the nearest crossing above decide, so the nearest
    of them below the point is its support. Layers printed earlier lie below full layer k and are
    farther. Without partial layers this is layer k-1, the paper's s_{k-1}.
Gradient (eq. 44, 45)
    Per segment (p_i, p_{i+1}) of a curve's polyline (closed curves repeat their first point, so
    the segments already wrap around): ``|h_{i+1} - h_i| / |p_{i+1} - p_i|``, dimensionless.
    Eq. 45 divides it by the mean h_eff of the current slice (the layer, as the paper says), which
    gives a value in 1/length although the paper calls it dimensionless; it is reported in 1/mm,
    the paper's unit. Eq. 44 itself is already scale-free and is reported too.
Interface boundary conformance (eq. 46, 47)
    ``1 - N_open / N_total`` over every curve of every layer, with the open curves listed as
    (layer position, curve position).
Coverage, boundary adherence, on-surface error (not in the paper)
    Coverage: the distance from every mesh vertex to the nearest layer polyline. Boundary
    adherence: the distance from every lower-interface vertex to the first full layer's polylines
    and from every upper-interface vertex to the last full layer's. Both are exact point-to-segment
    distances (:func:`igl_slicer.model.closest_on_polylines`). On-surface error: the distance of
    every layer point to the mesh (the mesh's AABB tree), and of every segment's midpoint (a chord
    through a corner or across a coarsely sampled bend leaves the surface between points on it).

Statistics are over points (the unique points of closed curves), unweighted: the pipeline's curves
are resampled uniformly in arc length.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .boundaries import classify_as_configured, recorded_settings
from .surface import SurfaceProjector
from .errors import BoundaryError, ConfigError, PairingError, SlicesFileError, first_indices
from .mesh import Mesh, axis_vector
from .model import Curve, Layer, PolylineIndex, Slices, closest_on_polylines, unit_rows

log = logging.getLogger(__name__)

__all__ = [
    "check_pairing",
    "Evaluation",
    "boundary_distances",
    "effective_layer_height",
    "evaluate",
    "format_table",
    "interface_conformance",
    "layer_height_gradient",
    "polyline_distance",
    "surface_distance",
    "with_surface_normals",
]

#: Band of h_eff / h counted as "on target".
H_BAND = (0.5, 1.5)
#: Summary lengths (keys ``<prefix>..._mm``) that also get a ``..._rel`` entry (h_eff has its own).
_REL_PREFIXES = ("coverage_", "lower_adherence_", "upper_adherence_", "surface_error_", "chord_error_", "support_")


# ============================================================================ geometry helpers
def _unit(X: np.ndarray) -> np.ndarray:
    """Rows of ``X`` scaled to unit length; zero rows become NaN."""
    return unit_rows(X, zero=np.nan)


def _segments(curves: Sequence[Curve]) -> tuple[np.ndarray, np.ndarray]:
    """(M, 3) start and end points of every polyline segment of ``curves``."""
    if not curves:
        return np.zeros((0, 3)), np.zeros((0, 3))
    A = np.concatenate([c.points[:-1] for c in curves])
    C = np.concatenate([c.points[1:] for c in curves])
    return A, C


def _point_segment_distance(X: np.ndarray, A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Row-wise distance from ``X[i]`` to the segment ``A[i] C[i]``."""
    D = C - A
    dd = np.einsum("ij,ij->i", D, D)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(dd > 0, np.einsum("ij,ij->i", X - A, D) / dd, 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    return np.linalg.norm(X - (A + lam[:, None] * D), axis=1)


# ============================================================================ metric 1
def effective_layer_height(
    layers: Sequence[Sequence[Curve]],
    layer_height: float,
    *,
    search_radius: float = 3.0,
    max_angle_deg: float = 60.0,
    chunk: int = 1024,
    partial: Sequence[bool] | None = None,
) -> tuple[tuple[np.ndarray, ...], ...]:
    """Effective layer height h_eff at every point (paper sec. 3.4.1; see the module docstring).

    Parameters
    ----------
    layers : sequence of sequence of Curve
        In print order (layers of curves); points in mesh units.
    layer_height : float
        Target layer height h, in the same units as the points.
    search_radius : float
        Crossings farther than ``search_radius * h`` from p are ignored.
    max_angle_deg : float
        Largest angle between the chord q - p and the line of b for a crossing to count.
    chunk : int
        Points per batch of the candidate search (bounds memory).
    partial : sequence of bool, optional
        Partial flag per layer; default: each layer's ``partial`` attribute (False for plain
        sequences of curves). It decides each layer's support (module docstring).

    Returns
    -------
    tuple of tuple of (s,) float64
        Per layer, per curve, aligned with ``points`` (a closed curve's last value repeats its
        first); same units as the points; NaN where no crossing was found (all of layer 0).
    """
    if not (np.isfinite(layer_height) and layer_height > 0):
        raise ConfigError(f"layer height {layer_height!r} must be a positive number")
    if not search_radius > 0:
        raise ConfigError(f"search_radius={search_radius!r} must be positive (a multiple of the layer height)")
    if not 0 < max_angle_deg <= 90:
        raise ConfigError(f"max_angle_deg={max_angle_deg!r} must be in (0, 90]")
    r = float(search_radius) * float(layer_height)
    cos_max = float(np.cos(np.radians(max_angle_deg)))
    if partial is None:
        partial = [bool(getattr(layer, "partial", False)) for layer in layers]
    partial = [bool(p) for p in partial]
    if len(partial) != len(layers):
        raise ConfigError(f"{len(partial)} partial flags for {len(layers)} layers; give one per layer")
    out = []
    last_full = -1  # print position of the latest full layer before k
    for k, curves in enumerate(layers):
        nan = tuple(np.full(len(c.points), np.nan) for c in curves)
        support = [c for layer in layers[max(last_full, 0) : k] for c in layer] if last_full >= 0 else []
        if not partial[k]:
            last_full = k
        A, C = _segments(support)
        if k == 0 or not curves or len(A) == 0:
            out.append(nan)
            continue
        sizes = [len(c.unique_points) for c in curves]
        U = np.concatenate([c.unique_points for c in curves])
        N = np.concatenate([c.unique_normals for c in curves])
        T = np.concatenate([c.tangents[: len(c.unique_points)] for c in curves])
        cid = np.repeat(np.arange(len(curves)), sizes)
        B = _unit(np.cross(N, T))  # eq. 43
        M = _unit(T - np.einsum("ij,ij->i", T, N)[:, None] * N)  # normal of span(b, n)
        d_plus, d_minus = _crossings(U, B, M, A, C, r, cos_max, chunk)
        # one side per curve: the side of each point's nearest crossing, by majority
        vote = np.where(d_minus < d_plus, -1, np.where(d_plus < d_minus, 1, 0))
        n_minus = np.bincount(cid, weights=vote < 0, minlength=len(curves))
        n_plus = np.bincount(cid, weights=vote > 0, minlength=len(curves))
        side_minus = (n_minus >= n_plus)[cid]
        h = np.where(side_minus, d_minus, d_plus)
        h[~np.isfinite(h)] = np.nan
        parts = np.split(h, np.cumsum(sizes)[:-1])
        out.append(tuple(np.append(p, p[0]) if c.closed else p for p, c in zip(parts, curves)))
    return tuple(out)


#: Length of a group of consecutive segments in the candidate search of :func:`_crossings`, as a
#: fraction of the search radius, and the bounds on its number of segments (measured on the
#: shipped example at 200 and 1800 samples per curve).
_GROUP_LENGTH = 1.0 / 12.0
_GROUP_SEGMENTS = (4, 64)


def _crossings(U, B, M, A, C, r, cos_max, chunk):
    """Nearest valid plane/segment crossing on the +b and -b side of every point (inf if none).

    The candidate search is exact but pruned in two steps, so that the per-pair work is done only
    for segments the plane can cut: (1) the previous layer's segments are grouped in runs of
    :data:`_GROUP_LENGTH` times r (never across a gap between curves), each bounded by a
    ball (centre c, radius rho), and the groups whose ball comes within r of p are found with a
    cKDTree; (2) a group is kept only if the
    plane through p with normal m meets its ball, ``|(c - p).m| <= rho``. A segment with a crossing
    q within r of p lies in a kept group (|c - p| <= |q - p| + rho and |(c - p).m| = |(c - q).m| <=
    rho), so the result equals testing every segment within r (the tests compare with that brute
    force); the per-segment test below is unchanged. Without step (2) a ball of radius r around p
    holds hundreds of segments of which one or two cross the plane.

    Per-pair work gathers coordinates from separate contiguous x/y/z arrays, which numpy does
    several times faster than gathering rows of an (n, 3) array.
    """
    n = len(U)
    d_plus = np.full(n, np.inf)
    d_minus = np.full(n, np.inf)
    ok = np.all(np.isfinite(B), axis=1) & np.all(np.isfinite(M), axis=1)
    o = U.mean(axis=0)  # local origin: p.m and A.m then cancel without losing digits
    U, A, C = U - o, A - o, C - o
    n_seg = len(A)
    if n_seg == 0:
        return d_plus, d_minus
    # groups: runs of consecutive segments about r / 12 long, never across a gap between curves
    seg = float(np.median(np.linalg.norm(C - A, axis=1)))
    K = int(np.clip(_GROUP_LENGTH * r / seg, *_GROUP_SEGMENTS)) if seg > 0 else _GROUP_SEGMENTS[0]
    gap = np.ones(n_seg, dtype=bool)
    gap[1:] = np.any(A[1:] != C[:-1], axis=1)
    run = np.cumsum(gap) - 1
    pos = np.arange(n_seg) - np.flatnonzero(gap)[run]
    first = gap | (pos % K == 0)
    start = np.flatnonzero(first)  # first segment of each group
    size = np.diff(np.append(start, n_seg))
    g_of = np.cumsum(first) - 1  # group of each segment
    lo = np.minimum.reduceat(np.minimum(A, C), start, axis=0)
    hi = np.maximum.reduceat(np.maximum(A, C), start, axis=0)
    centre = 0.5 * (lo + hi)
    rho = np.maximum(np.linalg.norm(A - centre[g_of], axis=1), np.linalg.norm(C - centre[g_of], axis=1))
    rho = np.maximum.reduceat(rho, start)
    scale = float(np.abs(U).max() + np.abs(centre).max() + rho.max())
    rho = rho * (1.0 + 1e-9) + 1e-12 * scale  # round-off margin: the pruning must stay conservative
    tree = cKDTree(centre)
    rho_max = float(rho.max())
    pm = np.einsum("ij,ij->i", U, M)  # plane offsets p.m
    Ut, Bt, Mt = (np.ascontiguousarray(X.T) for X in (U, B, M))
    At, Ct, Dt = (np.ascontiguousarray(X.T) for X in (A, C, C - A))
    Gt = np.ascontiguousarray(centre.T)
    offsets = np.arange(K)
    for s in range(0, n, chunk):
        idx = np.arange(s, min(s + chunk, n))
        idx = idx[ok[idx]]
        if idx.size == 0:
            continue
        pairs = cKDTree(U[idx]).sparse_distance_matrix(tree, r + rho_max, output_type="ndarray")
        if pairs.size == 0:
            continue
        i = idx[pairs["i"]]
        g = pairs["j"].astype(np.int64)
        # (1) the group's own ball within r of p, (2) the plane meets the ball
        dist = pairs["v"]
        gm = Gt[0][g] * Mt[0][i] + Gt[1][g] * Mt[1][i] + Gt[2][g] * Mt[2][i] - pm[i]
        near = (dist <= r + rho[g]) & (np.abs(gm) <= rho[g])
        i, g = i[near], g[near]
        j = (start[g][:, None] + offsets).reshape(-1)
        real = (offsets < size[g][:, None]).reshape(-1)
        i, j = np.repeat(i, K)[real], j[real]
        # signed distances of the segment ends to the plane; a vertex shared by two segments gets
        # the same value in both, so a plane through a vertex is never missed
        mi = [Mt[k][i] for k in range(3)]
        da = At[0][j] * mi[0] + At[1][j] * mi[1] + At[2][j] * mi[2] - pm[i]
        dc = Ct[0][j] * mi[0] + Ct[1][j] * mi[1] + Ct[2][j] * mi[2] - pm[i]
        cross = (da * dc <= 0) & (da != dc)
        i, j, da, dc = i[cross], j[cross], da[cross], dc[cross]
        lam = da / (da - dc)
        W = [At[k][j] + lam * Dt[k][j] - Ut[k][i] for k in range(3)]  # q - p
        d = np.sqrt(W[0] ** 2 + W[1] ** 2 + W[2] ** 2)
        wb = W[0] * Bt[0][i] + W[1] * Bt[1][i] + W[2] * Bt[2][i]
        keep = (d <= r) & (np.abs(wb) >= cos_max * d)
        i, d, wb = i[keep], d[keep], wb[keep]
        np.minimum.at(d_plus, i[wb >= 0], d[wb >= 0])
        np.minimum.at(d_minus, i[wb <= 0], d[wb <= 0])
    return d_plus, d_minus


def layer_height_gradient(
    layers: Sequence[Sequence[Curve]], h_eff: Sequence[Sequence[np.ndarray]]
) -> tuple[tuple[tuple[np.ndarray, ...], ...], tuple[tuple[np.ndarray, ...], ...], np.ndarray]:
    """Eq. 44 per segment and its normalisation eq. 45 by the layer's mean h_eff.

    Parameters
    ----------
    layers : sequence of sequence of Curve
    h_eff : per layer, per curve (s,) float64
        From :func:`effective_layer_height` (any length unit, the same as the points).

    Returns
    -------
    gradient : per layer, per curve (s - 1,) float64
        ``|h_{i+1} - h_i| / |p_{i+1} - p_i|`` (dimensionless); NaN where either h is NaN or the
        segment has zero length.
    normalised : per layer, per curve (s - 1,) float64
        ``gradient / mean h_eff of the layer``, in 1/(unit of h_eff).
    layer_mean : (L,) float64
        Mean h_eff of each layer over its unique points (NaN if it has none).
    """
    grads, norms, means = [], [], []
    for curves, hs in zip(layers, h_eff):
        vals = [h[:-1] if c.closed else h for c, h in zip(curves, hs)]
        vals = np.concatenate(vals) if vals else np.zeros(0)
        mean = float(np.mean(vals[np.isfinite(vals)])) if np.isfinite(vals).any() else np.nan
        g_layer, n_layer = [], []
        for c, h in zip(curves, hs):
            ds = np.linalg.norm(np.diff(c.points, axis=0), axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                g = np.where(ds > 0, np.abs(np.diff(h)) / ds, np.nan)
                nrm = g / mean if mean > 0 else np.full_like(g, np.nan)
            g_layer.append(g)
            n_layer.append(nrm)
        grads.append(tuple(g_layer))
        norms.append(tuple(n_layer))
        means.append(mean)
    return tuple(grads), tuple(norms), np.asarray(means, dtype=np.float64)


# ============================================================================ metric 2
def interface_conformance(layers: Sequence[Sequence[Curve]]) -> tuple[float, tuple[tuple[int, int], ...]]:
    """Interface boundary conformance ``1 - N_open / N_total`` (eq. 46-47).

    Returns
    -------
    score : float
        1.0 for a layer set without curves.
    open_curves : tuple of (int, int)
        (layer position, curve position) of every open curve, in order.
    """
    open_ids = tuple((k, c) for k, curves in enumerate(layers) for c, cv in enumerate(curves) if not cv.closed)
    total = sum(len(curves) for curves in layers)
    return (1.0 - len(open_ids) / total if total else 1.0), open_ids


# ============================================================================ beyond the paper
def polyline_distance(X: np.ndarray, curves: Sequence[Curve]) -> np.ndarray:
    """Exact distance from every point of ``X`` (n, 3) to the nearest polyline of ``curves``.

    Returns
    -------
    (n,) float64
        ``inf`` everywhere if there are no segments.
    """
    return closest_on_polylines(X, [c.points for c in curves])[0]


def boundary_distances(
    mesh: Mesh, layers: Sequence[Sequence[Curve]], lower, upper
) -> tuple[np.ndarray, np.ndarray]:
    """Distances of lower-interface vertices to the first layer and upper ones to the last (mesh units).

    First and last mean the first and last layers that have curves (pass the full layers).

    Parameters
    ----------
    mesh : Mesh
    layers : sequence of sequence of Curve
    lower, upper : (k,) int or sequence of (k_i,) int
        Vertex indices (one array or a list of loops).

    Returns
    -------
    d_lower, d_upper : (k,) float64
    """
    lo, up = _indices(lower, mesh, "lower"), _indices(upper, mesh, "upper")
    filled = [curves for curves in layers if len(curves)]
    first = filled[0] if filled else []
    last = filled[-1] if filled else []
    return polyline_distance(mesh.V[lo], first), polyline_distance(mesh.V[up], last)


def _indices(idx, mesh: Mesh, side: str) -> np.ndarray:
    if isinstance(idx, (list, tuple)) and idx and np.ndim(idx[0]) == 1:
        idx = np.concatenate([np.asarray(i).reshape(-1) for i in idx])
    a = np.asarray(idx).reshape(-1)
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.issubdtype(a.dtype, np.integer):
        raise BoundaryError(f"{side} loop vertices must be integer indices, got dtype {a.dtype}")
    bad = (a < 0) | (a >= mesh.n_vertices)
    if bad.any():
        raise BoundaryError(
            f"{int(bad.sum())} {side} loop vertex index(es) outside [0, {mesh.n_vertices}), first at "
            f"positions {first_indices(bad)}; pass indices of this mesh's vertices"
        )
    return np.unique(a.astype(np.int64))


def surface_distance(mesh: Mesh, P: np.ndarray) -> np.ndarray:
    """(n,) float64 distance of every point of ``P`` (n, 3) to the mesh surface (mesh units)."""
    P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(0)
    sqrD, _, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, P)
    return np.sqrt(np.maximum(np.asarray(sqrD).reshape(-1), 0.0))


#: the layers printed just before a layer in which its points look for support (older ones lie lower)
SUPPORT_WINDOW = 6
#: a point farther than this many layer heights from what was printed before it is printed over nothing
UNSUPPORTED_H = 2.0
#: points within this many layer heights of the part's lowest point stand on the bed
BED_BAND = 0.5


def support_distances(layers: Sequence[Layer], mesh: Mesh, axis: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
    """Per layer in print order, each unique point's distance to the curves of the
    :data:`SUPPORT_WINDOW` layers before it (mesh units): how far it is printed from what holds it
    up. Points within :data:`BED_BAND` ``h`` of the part's lowest point stand on the bed (0); the
    first layer gets an empty array. The vertex coverage cannot see a curve printed over a gap that
    a later layer fills; this can.
    """
    bed = float((mesh.V @ axis).min()) + BED_BAND * h
    out: list[np.ndarray] = []
    for k, layer in enumerate(layers):
        P = np.concatenate([c.unique_points for c in layer]) if len(layer) else np.zeros((0, 3))
        before = [c.points for prev in layers[max(0, k - SUPPORT_WINDOW) : k] for c in prev]
        if k == 0 or P.shape[0] == 0:
            out.append(np.zeros(0))
            continue
        d = PolylineIndex(before).distance(P) if before else np.full(P.shape[0], np.inf)
        d[P @ axis <= bed] = 0.0
        out.append(d)
    return tuple(out)


def with_surface_normals(layers: Sequence[Layer], mesh: Mesh) -> tuple[Layer, ...]:
    """The layers with every curve that has no normals (all zero) given the mesh's normals.

    Normals are the mesh's vertex normals interpolated at the closest surface point, as the
    pipeline computes them; curves read from other slicers usually carry none.
    """
    projector = SurfaceProjector(mesh)
    out = []
    for layer in layers:
        curves = []
        for c in layer.curves:
            if np.any(c.normals):
                curves.append(c)
                continue
            _, faces, bary = projector.project(c.points)
            curves.append(c.replace(normals=projector.normals(faces, bary), faces=faces))
        out.append(Layer(layer.index, layer.level, tuple(curves), layer.partial))
    return tuple(out)


# ============================================================================ evaluation
def _flat(per_layer, closed_flags=None) -> np.ndarray:
    """Concatenate per-layer per-curve arrays (dropping closing duplicates when flags are given)."""
    parts = []
    for k, arrs in enumerate(per_layer):
        for c, a in enumerate(arrs):
            parts.append(a[:-1] if closed_flags is not None and closed_flags[k][c] else a)
    return np.concatenate(parts) if parts else np.zeros(0)


def _pct(x: np.ndarray, q) -> float | None:
    return float(np.percentile(x, q)) if x.size else None


def _finite_or_none(v):
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Every metric of one layer set on one mesh. Lengths in mm unless stated.

    Attributes
    ----------
    layer_height_mm : float
        Target layer height h.
    h_eff : per layer, per curve (s,) float64
        Effective layer height (mm), aligned with the curve's points; NaN where undefined.
    gradient : per layer, per curve (s - 1,) float64
        Eq. 44 per segment, dimensionless.
    normalised_gradient : per layer, per curve (s - 1,) float64
        Eq. 45 per segment, in 1/mm.
    layer_mean_h_eff : (L,) float64
        Mean h_eff per layer (mm), the normaliser of eq. 45.
    conformance : float
        Eq. 47.
    open_curves : tuple of (int, int)
        (full layer, curve) positions of the open curves among the full layers.
    n_curves : int
        Curves of the full layers.
    coverage : (n,) float64
        Distance of every mesh vertex to the nearest layer polyline (mm).
    lower_distance, upper_distance : (k,) float64
        Distance of lower (upper) interface vertices to the first (last) layer (mm); empty if
        no loops were given.
    surface_error : (P,) float64
        Distance of every unique layer point to the mesh (mm).
    chord_error : (S,) float64
        Distance of the midpoint of every segment between consecutive points to the mesh (mm): the
        straight moves between points, which cut corners and chords of a curve sampled too coarsely
        even when every point lies on the surface.
    support : tuple of (p_i,) float64
        Per layer in print order, each unique point's distance to the curves of the
        :data:`SUPPORT_WINDOW` layers printed before it (mm; 0 on the bed, the part's lowest
        :data:`BED_BAND` h; empty for the first layer): more than :data:`UNSUPPORTED_H` h is printed
        over nothing.
    path_length_mm : float
    closed : tuple of tuple of bool
        Closed flag of every curve.
    partial : tuple of bool
        Partial flag of every layer (print order).
    """

    layer_height_mm: float
    h_eff: tuple
    gradient: tuple
    normalised_gradient: tuple
    layer_mean_h_eff: np.ndarray
    conformance: float
    open_curves: tuple
    n_curves: int
    coverage: np.ndarray
    lower_distance: np.ndarray
    upper_distance: np.ndarray
    surface_error: np.ndarray
    path_length_mm: float
    closed: tuple
    partial: tuple = ()
    chord_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    support: tuple = ()

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"Evaluation(layers={s['layers']}, partial_layers={s['partial_layers']}, curves={s['curves']}, "
            f"conformance={_f(s['conformance'])}, h_eff/h median={_f(s['h_eff_rel_median'])}, "
            f"in [{H_BAND[0]}h, {H_BAND[1]}h]={_f(s['h_eff_rel_in_band'])}, "
            f"coverage max={_f(s['coverage_max_mm'])} mm, h={_f(self.layer_height_mm)} mm)"
        )

    def __str__(self) -> str:
        return format_table(self.summary())

    @property
    def n_layers(self) -> int:
        """Full layers (the controller's levels)."""
        return len(self.h_eff) - sum(self.partial)

    @property
    def n_partial_layers(self) -> int:
        return int(sum(self.partial))

    def h_eff_points(self) -> np.ndarray:
        """(P,) float64 h_eff (mm) at the unique points of layers 1.. (NaN where undefined)."""
        return _flat(self.h_eff[1:], self.closed[1:])

    def summary(self) -> dict:
        """A flat, JSON-ready dict of every number (``None`` where a value is undefined).

        Keys ending in ``_mm`` are lengths in mm, ``_rel`` the same divided by the target layer
        height; ``h_eff_rel_*`` are statistics of h_eff / h; ``gradient_*`` of eq. 44
        (dimensionless); ``normalised_gradient_*_per_mm`` of eq. 45.
        """
        h = self.layer_height_mm
        s: dict = {
            "layer_height_mm": h,
            "layers": self.n_layers,
            "partial_layers": self.n_partial_layers,
            "curves": self.n_curves,
            "open_curves": len(self.open_curves),
            "conformance": self.conformance,
            "open_curve_ids": [list(map(int, ij)) for ij in self.open_curves],
            "path_length_mm": self.path_length_mm,
            "path_length_rel": self.path_length_mm / h,
        }
        he = self.h_eff_points()
        ok = he[np.isfinite(he)]
        rel = ok / h
        s["h_eff_points"] = int(he.size)
        s["h_eff_missing"] = int(he.size - ok.size)
        s["h_eff_missing_fraction"] = (he.size - ok.size) / he.size if he.size else None
        for name, q in (("median", 50), ("p5", 5), ("p95", 95)):
            s[f"h_eff_{name}_mm"] = _pct(ok, q)
            s[f"h_eff_rel_{name}"] = _pct(rel, q)
        iqr = _pct(rel, 75) - _pct(rel, 25) if rel.size else None
        s["h_eff_rel_iqr"] = iqr
        s["h_eff_iqr_mm"] = iqr * h if iqr is not None else None
        s["h_eff_rel_in_band"] = float(np.mean((rel >= H_BAND[0]) & (rel <= H_BAND[1]))) if rel.size else None
        for key, arrs in (("gradient", self.gradient), ("normalised_gradient", self.normalised_gradient)):
            g = _flat(arrs)
            g = g[np.isfinite(g)]
            unit = "_per_mm" if key == "normalised_gradient" else ""
            s[f"{key}_median{unit}"] = _pct(g, 50)
            s[f"{key}_iqr{unit}"] = _pct(g, 75) - _pct(g, 25) if g.size else None
            s[f"{key}_p95{unit}"] = _pct(g, 95)
            s[f"{key}_mean{unit}"] = float(g.mean()) if g.size else None
        cov = self.coverage
        s["coverage_max_mm"] = float(cov.max()) if cov.size else None
        s["coverage_p95_mm"] = _pct(cov, 95)
        s["coverage_within_h"] = float(np.mean(cov <= h)) if cov.size else None
        for side, d in (("lower", self.lower_distance), ("upper", self.upper_distance)):
            s[f"{side}_adherence_max_mm"] = float(d.max()) if d.size else None
            s[f"{side}_adherence_mean_mm"] = float(d.mean()) if d.size else None
        e = self.surface_error
        s["surface_error_max_mm"] = float(e.max()) if e.size else None
        s["surface_error_mean_mm"] = float(e.mean()) if e.size else None
        c = self.chord_error
        s["chord_error_max_mm"] = float(c.max()) if c.size else None
        s["chord_error_p95_mm"] = _pct(c, 95)
        sup = np.concatenate(self.support) if self.support else np.zeros(0)
        over = [k for k, d in enumerate(self.support) if d.size and d.max() > UNSUPPORTED_H * h]
        s["support_max_mm"] = float(sup.max()) if sup.size else None
        s["unsupported_points"] = int(np.count_nonzero(sup > UNSUPPORTED_H * h))
        s["unsupported_layers"] = over
        for key in [k for k in s if k.startswith(_REL_PREFIXES) and k.endswith("_mm")]:
            s[key[: -len("_mm")] + "_rel"] = s[key] / h if s[key] is not None else None
        return {k: _finite_or_none(v) for k, v in s.items()}


def evaluate(
    slices: Slices | Sequence[Layer],
    mesh: Mesh,
    layer_height_mm: float | None = None,
    *,
    lower=None,
    upper=None,
    axis=None,
    search_radius: float = 3.0,
    max_angle_deg: float = 60.0,
) -> Evaluation:
    """Evaluate a layer set on its mesh (paper sec. 3.4 and the metrics beyond it).

    Parameters
    ----------
    slices : Slices, or sequence of Layer (or of sequences of Curve)
        In print order; points in ``mesh.units``. Curves without normals get the mesh's.
    mesh : Mesh
        The sliced surface.
    layer_height_mm : float, optional
        Target layer height in mm; default: the slices' own.
    lower, upper : (k,) int or list of (k_i,) int, optional
        Interface loop vertices. Default: :func:`igl_slicer.boundaries.classify_boundaries`
        ``(mesh, axis)``. Pass ``[]`` to skip boundary adherence.
    axis : str or (3,) float, optional
        Build axis, used only to classify the loops; default: the slices' axis, else z.
    search_radius, max_angle_deg : float
        See :func:`effective_layer_height`.

    Returns
    -------
    Evaluation
        Closure, conformance and adherence are judged on the full layers; h_eff, gradients and
        coverage on every layer in print order.

    Raises
    ------
    ConfigError
        No usable layer height, or the slices' units differ from ``mesh.units``.
    SlicesFileError
        No layers at all.
    """
    if isinstance(slices, Slices):
        if slices.units != mesh.units:
            raise ConfigError(
                f"the slices are in {slices.units!r} but the mesh is declared in {mesh.units!r}; load the mesh "
                f"with units={slices.units!r}"
            )
        if layer_height_mm is None:
            layer_height_mm = slices.layer_height_mm
        axis = slices.axis if axis is None else axis
        layers = slices.layers
    else:
        layers = tuple(layer if isinstance(layer, Layer) else Layer(k, np.nan, tuple(layer)) for k, layer in enumerate(slices))
    axis = "z" if axis is None else axis
    try:
        h_mm = float(layer_height_mm)
    except (TypeError, ValueError):
        raise ConfigError(f"layer height {layer_height_mm!r} is not a number; pass it in mm") from None
    if not (np.isfinite(h_mm) and h_mm > 0):
        raise ConfigError(f"layer height {layer_height_mm!r} mm must be a positive number; pass it in mm")
    if not layers:
        raise SlicesFileError("the layer set has no layers; slice the mesh first")
    layers = with_surface_normals(layers, mesh)
    if lower is None or upper is None:  # the loops as the slice run classified them (its rules and overrides)
        b = classify_as_configured(mesh, recorded_settings(getattr(slices, "config", None)), axis)
        lower = b.lower if lower is None else lower
        upper = b.upper if upper is None else upper

    full = [layer for layer in layers if not layer.partial]
    mpu = mesh.mm_per_unit
    h = mesh.to_units(h_mm)
    closed = tuple(tuple(c.closed for c in layer) for layer in layers)
    h_eff = effective_layer_height(layers, h, search_radius=search_radius, max_angle_deg=max_angle_deg,
                                   partial=[layer.partial for layer in layers])
    h_eff_mm = tuple(tuple(a * mpu for a in arrs) for arrs in h_eff)
    # eq. 44 over the points' own units (dimensionless); eq. 45 and the means then in mm
    grad, norm, means = layer_height_gradient(layers, h_eff)
    norm = tuple(tuple(a / mpu for a in arrs) for arrs in norm)
    means = means * mpu
    score, open_ids = interface_conformance(full)
    all_curves = [c for layer in layers for c in layer]
    coverage = polyline_distance(mesh.V, all_curves) * mpu
    d_lo, d_up = boundary_distances(mesh, full, lower, upper)
    P = np.concatenate([c.unique_points for c in all_curves]) if all_curves else np.zeros((0, 3))
    surf = surface_distance(mesh, P) * mpu
    mids = np.concatenate([0.5 * (c.points[1:] + c.points[:-1]) for c in all_curves]) if all_curves else P
    chord = surface_distance(mesh, mids) * mpu
    support = tuple(d * mpu for d in support_distances(layers, mesh, axis_vector(axis), h))
    path = sum(c.length for c in all_curves) * mpu
    ev = Evaluation(
        layer_height_mm=h_mm,
        h_eff=h_eff_mm,
        gradient=grad,
        normalised_gradient=norm,
        layer_mean_h_eff=means,
        conformance=score,
        open_curves=open_ids,
        n_curves=sum(len(layer) for layer in full),
        coverage=coverage,
        lower_distance=d_lo * mpu,
        upper_distance=d_up * mpu,
        surface_error=surf,
        path_length_mm=path,
        closed=closed,
        partial=tuple(layer.partial for layer in layers),
        chord_error=chord,
        support=support,
    )
    he = ev.h_eff_points()
    log.info(
        "evaluated %d layers, %d curves: %d of %d points past layer 0 without h_eff",
        len(layers), len(all_curves), int(np.isnan(he).sum()), he.size,
    )
    return ev


# ============================================================================ reporting
def _f(v, fmt=".4g") -> str:
    return "-" if v is None else format(v, fmt)


def _mm(s, key) -> str:
    v, r = s.get(f"{key}_mm"), s.get(f"{key}_rel")
    return "-" if v is None else f"{v:.4g} mm ({_f(r, '.3g')} h)"


def _first(ids, n: int = 5) -> str:
    """A short list of positions: ``none``, ``3, 17`` or ``3, 17, 20, 21, 40, ... (9)``."""
    if not ids:
        return "none"
    head = ", ".join(str(i) for i in ids[:n])
    return head if len(ids) <= n else f"{head}, ... ({len(ids)})"


def _four(s, key, unit="") -> str:
    return " / ".join(_f(s.get(f"{key}_{q}{unit}")) for q in ("median", "iqr", "p95", "mean"))


def format_table(summary: dict) -> str:
    """A compact two-column text table of :meth:`Evaluation.summary`."""
    s = summary
    rows = [
        ("full layers / curves / open", f"{s['layers']} / {s['curves']} / {s['open_curves']}"),
        ("partial layers", f"{s['partial_layers']}"),
        ("conformance (eq. 47)", _f(s["conformance"])),
        ("path length", f"{_f(s['path_length_mm'], '.6g')} mm"),
        ("h_eff / h median", _f(s["h_eff_rel_median"])),
        ("h_eff / h IQR", _f(s["h_eff_rel_iqr"])),
        ("h_eff / h p5 .. p95", f"{_f(s['h_eff_rel_p5'])} .. {_f(s['h_eff_rel_p95'])}"),
        (f"h_eff in [{H_BAND[0]}h, {H_BAND[1]}h]", _f(s["h_eff_rel_in_band"])),
        ("points without h_eff", f"{s['h_eff_missing']} of {s['h_eff_points']} (layers 1..)"),
        ("gradient eq. 44 median / IQR / p95 / mean", _four(s, "gradient")),
        ("normalised eq. 45 (1/mm) median / IQR / p95 / mean", _four(s, "normalised_gradient", "_per_mm")),
        ("coverage max / p95", f"{_mm(s, 'coverage_max')} / {_mm(s, 'coverage_p95')}"),
        ("vertices within h of a layer", _f(s["coverage_within_h"])),
        ("lower interface to first layer max / mean",
         f"{_mm(s, 'lower_adherence_max')} / {_mm(s, 'lower_adherence_mean')}"),
        ("upper interface to last layer max / mean",
         f"{_mm(s, 'upper_adherence_max')} / {_mm(s, 'upper_adherence_mean')}"),
        ("on-surface error max / mean", f"{_mm(s, 'surface_error_max')} / {_mm(s, 'surface_error_mean')}"),
        ("segment midpoints off the surface max / p95", f"{_mm(s, 'chord_error_max')} / {_mm(s, 'chord_error_p95')}"),
        (f"points over nothing (> {UNSUPPORTED_H:g} h from the {SUPPORT_WINDOW} layers before) / farthest",
         f"{s['unsupported_points']} in layers {_first(s['unsupported_layers'])} / {_mm(s, 'support_max')}"),
    ]
    width = max(len(label) for label, _ in rows)
    lines = [f"target layer height h = {_f(s['layer_height_mm'])} mm"]
    lines += [f"  {label:<{width}}  {value}" for label, value in rows]
    return "\n".join(lines)


# ============================================================================ pairing
#: points farther than this fraction of the layer height from the surface are "off the mesh"
PAIRING_TOLERANCE = 0.1
#: a slices file is refused when more than this fraction of its points is off the mesh
PAIRING_OFF_FRACTION = 0.01


def check_pairing(slices: Slices, mesh: Mesh, layer_height_mm: float | None = None, *, force: bool = False) -> list[str]:
    """Check that ``slices`` were made from ``mesh``; return warnings, raise :class:`PairingError`.

    The mesh fingerprint recorded in the file (``slices.mesh``, from :meth:`Mesh.identity`) equal
    to ``mesh.fingerprint``: fine. Otherwise (another fingerprint, or none: a file from another
    slicer) every point must lie on the surface: within :data:`PAIRING_TOLERANCE` of the layer
    height (mm; default: the file's, else 1e-3 of the bounding-box diagonal). More than
    :data:`PAIRING_OFF_FRACTION` of the points farther away is a :class:`PairingError` (another
    part, or the part moved), unless ``force``, which turns it into a warning. A different
    fingerprint with points on the surface (a re-exported mesh) is a warning.
    """
    rec = slices.mesh if isinstance(slices.mesh, dict) else {}
    recorded = rec.get("fingerprint")
    if recorded is not None and recorded == mesh.fingerprint:
        return []
    P = np.concatenate([c.unique_points for c in slices.curves]) if slices.curves else np.zeros((0, 3))
    if not len(P):
        return []
    h_mm = layer_height_mm if layer_height_mm is not None else slices.layer_height_mm
    if h_mm is not None and np.isfinite(h_mm) and h_mm > 0:
        tol = PAIRING_TOLERANCE * mesh.to_units(float(h_mm))
        what = f"{PAIRING_TOLERANCE:g} of the layer height"
    else:
        lo, hi = mesh.bbox
        tol = 1e-3 * float(np.linalg.norm(hi - lo))
        what = "1e-3 of the mesh's size"
    d = surface_distance(mesh, P)
    off = d > tol
    u = mesh.units
    made_from = (f"made from {rec.get('name', 'another mesh')!r} (fingerprint {recorded})" if recorded
                 else "without a mesh fingerprint (another slicer?)")
    if off.mean() > PAIRING_OFF_FRACTION:
        msg = (f"the slices do not lie on {mesh.name!r}: {int(off.sum())} of {len(P)} points are farther than "
               f"{tol:.3g} {u} ({what}) from its surface, up to {d.max():.4g} {u}; they were {made_from}, "
               f"this mesh has fingerprint {mesh.fingerprint}: another part, or the part moved?")
        if not force:
            raise PairingError(msg + "; --force (force=True) goes on anyway")
        return [msg + " (going on anyway: force)"]
    if recorded is not None:
        return [f"the slices were {made_from}, not from {mesh.name!r} (fingerprint {mesh.fingerprint}), but "
                f"their points lie on its surface (within {d.max():.3g} {u}): a re-exported mesh? evaluating"]
    return []

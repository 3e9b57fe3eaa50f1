"""Evaluation metrics of a layer set (paper sec. 3.4, eq. 43-47, and a few beyond the paper).

Input is duck-typed: a :class:`~igl_slicer.slicer.SliceResult`, a slices dict as returned by
:func:`igl_slicer.io.read_slices_json`, or any sequence of layers, each a sequence of curves (or an
object/dict with ``curves``), each curve an object or dict with ``points (s, 3)``,
``normals (s, 3)`` and ``closed``. :func:`layer_curves` turns any of them into plain arrays.
Points are in the mesh's units; every reported length is converted to mm (``mesh.mm_per_unit``)
and also given as a fraction of the target layer height h.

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
    adherence: the distance from every lower-interface vertex to the first layer's polylines and
    from every upper-interface vertex to the last layer's (the first and last layers that have
    curves). Both use exact point-segment distances to the segment of the nearest of the polyline
    samples spaced h/20 apart (error below ``s^2 / (8 d)`` for spacing s at distance d, and never
    above s/2). On-surface error: the distance of every layer point to the mesh (libigl AABB
    tree).

Statistics are over points (the unique points of closed curves), unweighted: the pipeline's curves
are resampled uniformly in arc length.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from .errors import BoundaryError, ConfigError, SlicesFileError, first_indices
from .mesh import Mesh

log = logging.getLogger(__name__)

__all__ = [
    "CurveData",
    "Evaluation",
    "add_evaluate_command",
    "boundary_distances",
    "effective_layer_height",
    "evaluate",
    "format_table",
    "interface_conformance",
    "layer_curves",
    "layer_height_gradient",
    "polyline_distance",
    "surface_distance",
]

#: Band of h_eff / h counted as "on target".
H_BAND = (0.5, 1.5)
#: Summary lengths (keys ``<prefix>..._mm``) that also get a ``..._rel`` entry (h_eff has its own).
_REL_PREFIXES = ("coverage_", "lower_adherence_", "upper_adherence_", "surface_error_")
#: Polyline samples per target layer height for the distance queries.
SAMPLES_PER_H = 20


class CurveData(NamedTuple):
    """One curve as plain arrays.

    Attributes
    ----------
    points : (s, 3) float64
        Closed curves repeat their first point at the end.
    normals : (s, 3) float64
        Unit surface normals (zero where the input normal was zero).
    closed : bool
    """

    points: np.ndarray
    normals: np.ndarray
    closed: bool


# ============================================================================ input adapter
def _get(obj, name: str, where: str):
    if isinstance(obj, Mapping):
        if name not in obj:
            raise SlicesFileError(f"{where} has no {name!r}; every curve needs points, normals and closed")
        return obj[name]
    if not hasattr(obj, name):
        raise SlicesFileError(
            f"{where} ({type(obj).__name__}) has no {name!r}; every curve needs points, normals and closed"
        )
    return getattr(obj, name)


def _curves_of(layer):
    if isinstance(layer, Mapping):
        return layer.get("curves", ())
    if hasattr(layer, "curves"):
        return layer.curves
    return layer


def layer_curves(obj) -> list[list[CurveData]]:
    """Normalise any supported layer set to ``list`` (layers) of ``list`` (curves) of :class:`CurveData`.

    Parameters
    ----------
    obj : SliceResult, dict or sequence
        A result of :func:`igl_slicer.slicer.slice_mesh`, a slices dict (``{"layers": [{"curves":
        [{"points", "normals", "closed"}, ...]}, ...]}``), or a sequence of layers, each a sequence
        of curves or an object with ``curves``.

    Returns
    -------
    list of list of CurveData
        A closed curve whose last point differs from its first gets the first point (and normal)
        appended, so its polyline closes.

    Raises
    ------
    SlicesFileError
        A curve lacks a field, has fewer than 2 points, shapes that are not (s, 3), different
        point and normal counts, or non-finite coordinates.
    """
    if isinstance(obj, Mapping):
        if "layers" not in obj:
            raise SlicesFileError("the slices dict has no 'layers'; read it with igl_slicer.io.read_slices_json")
        layers = obj["layers"]
    elif hasattr(obj, "layers"):
        layers = obj.layers
    else:
        layers = obj
    out: list[list[CurveData]] = []
    for k, layer in enumerate(layers):
        curves = []
        for c, curve in enumerate(_curves_of(layer)):
            where = f"layer {k}, curve {c}"
            P = np.asarray(_get(curve, "points", where), dtype=np.float64)
            N = np.asarray(_get(curve, "normals", where), dtype=np.float64)
            closed = bool(_get(curve, "closed", where))
            if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
                raise SlicesFileError(f"{where}: points have shape {P.shape}, expected (s, 3) with s >= 2")
            if N.shape != P.shape:
                raise SlicesFileError(
                    f"{where}: normals have shape {N.shape} but points {P.shape}; give one normal per point"
                )
            bad = ~np.all(np.isfinite(P), axis=1) | ~np.all(np.isfinite(N), axis=1)
            if bad.any():
                raise SlicesFileError(
                    f"{where}: {int(bad.sum())} point(s)/normal(s) are NaN or infinite, first at "
                    f"{first_indices(bad)}; drop or repair them"
                )
            norm = np.linalg.norm(N, axis=1, keepdims=True)
            N = np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)
            if closed:
                tol = 1e-9 * (1.0 + float(np.abs(P).max()))
                if np.abs(P[0] - P[-1]).max() > tol:
                    P = np.vstack([P, P[:1]])
                    N = np.vstack([N, N[:1]])
            curves.append(CurveData(P, N, closed))
        out.append(curves)
    return out


# ============================================================================ geometry helpers
def _unit(X: np.ndarray) -> np.ndarray:
    """Rows of ``X`` scaled to unit length; zero rows become NaN."""
    n = np.linalg.norm(X, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, X / n, np.nan)


def _unique(curve: CurveData) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals without the repeated closing point."""
    if curve.closed:
        return curve.points[:-1], curve.normals[:-1]
    return curve.points, curve.normals


def _tangents(U: np.ndarray, closed: bool) -> np.ndarray:
    """(s, 3) unit tangents by central differences (periodic if closed, one-sided at open ends)."""
    if closed:
        T = np.roll(U, -1, axis=0) - np.roll(U, 1, axis=0)
    else:
        T = np.zeros_like(U)
        T[1:-1] = U[2:] - U[:-2]
        T[0] = U[1] - U[0]
        T[-1] = U[-1] - U[-2]
    return _unit(T)


def _segments(curves: Sequence[CurveData]) -> tuple[np.ndarray, np.ndarray]:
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
    layers: Sequence[Sequence[CurveData]],
    layer_height: float,
    *,
    search_radius: float = 3.0,
    max_angle_deg: float = 60.0,
    chunk: int = 1024,
) -> tuple[tuple[np.ndarray, ...], ...]:
    """Effective layer height h_eff at every point (paper sec. 3.4.1; see the module docstring).

    Parameters
    ----------
    layers : sequence of sequence of CurveData
        As returned by :func:`layer_curves`, in print order; points in mesh units.
    layer_height : float
        Target layer height h, in the same units as the points.
    search_radius : float
        Crossings farther than ``search_radius * h`` from p are ignored.
    max_angle_deg : float
        Largest angle between the chord q - p and the line of b for a crossing to count.
    chunk : int
        Points per batch of the candidate search (bounds memory).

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
    out = []
    for k, curves in enumerate(layers):
        nan = tuple(np.full(len(c.points), np.nan) for c in curves)
        A, C = _segments(layers[k - 1]) if k > 0 else (np.zeros((0, 3)), np.zeros((0, 3)))
        if k == 0 or not curves or len(A) == 0:
            out.append(nan)
            continue
        uniq = [_unique(c) for c in curves]
        U = np.concatenate([u for u, _ in uniq])
        N = np.concatenate([n for _, n in uniq])
        T = np.concatenate([_tangents(u, c.closed) for (u, _), c in zip(uniq, curves)])
        cid = np.repeat(np.arange(len(curves)), [len(u) for u, _ in uniq])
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
        parts = np.split(h, np.cumsum([len(u) for u, _ in uniq])[:-1])
        out.append(tuple(np.append(p, p[0]) if c.closed else p for p, c in zip(parts, curves)))
    return tuple(out)


def _crossings(U, B, M, A, C, r, cos_max, chunk):
    """Nearest valid plane/segment crossing on the +b and -b side of every point (inf if none).

    Per-pair work gathers coordinates from separate contiguous x/y/z arrays, which numpy does
    several times faster than gathering rows of an (n, 3) array.
    """
    n = len(U)
    d_plus = np.full(n, np.inf)
    d_minus = np.full(n, np.inf)
    ok = np.all(np.isfinite(B), axis=1) & np.all(np.isfinite(M), axis=1)
    o = U.mean(axis=0)  # local origin: p.m and A.m then cancel without losing digits
    U, A, C = U - o, A - o, C - o
    half = 0.5 * float(np.linalg.norm(C - A, axis=1).max())
    tree = cKDTree(0.5 * (A + C))
    pm = np.einsum("ij,ij->i", U, M)  # plane offsets p.m
    Ut, Bt, Mt = (np.ascontiguousarray(X.T) for X in (U, B, M))
    At, Ct, Dt = (np.ascontiguousarray(X.T) for X in (A, C, C - A))
    for s in range(0, n, chunk):
        idx = np.arange(s, min(s + chunk, n))
        idx = idx[ok[idx]]
        if idx.size == 0:
            continue
        pairs = cKDTree(U[idx]).sparse_distance_matrix(tree, r + half, output_type="ndarray")
        if pairs.size == 0:
            continue
        i = idx[pairs["i"]]
        j = pairs["j"].astype(np.int64)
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
    layers: Sequence[Sequence[CurveData]], h_eff: Sequence[Sequence[np.ndarray]]
) -> tuple[tuple[tuple[np.ndarray, ...], ...], tuple[tuple[np.ndarray, ...], ...], np.ndarray]:
    """Eq. 44 per segment and its normalisation eq. 45 by the layer's mean h_eff.

    Parameters
    ----------
    layers : sequence of sequence of CurveData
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
def interface_conformance(layers: Sequence[Sequence[CurveData]]) -> tuple[float, tuple[tuple[int, int], ...]]:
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
def polyline_distance(X: np.ndarray, curves: Sequence[CurveData], spacing: float) -> np.ndarray:
    """Distance from every point of ``X`` to the nearest polyline of ``curves``.

    Parameters
    ----------
    X : (n, 3) float64
    curves : sequence of CurveData
    spacing : float
        Sample spacing along the polylines; the result is the exact distance to the segment of
        the nearest sample, at most ``spacing / 2`` above the true distance.

    Returns
    -------
    (n,) float64
        ``inf`` everywhere if there are no segments.
    """
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    A, C = _segments(curves)
    if len(A) == 0 or len(X) == 0:
        return np.full(len(X), np.inf)
    L = np.linalg.norm(C - A, axis=1)
    n_sub = np.maximum(1, np.ceil(L / spacing)).astype(np.int64)
    seg = np.repeat(np.arange(len(A)), n_sub + 1)
    start = np.repeat(np.cumsum(n_sub + 1) - (n_sub + 1), n_sub + 1)
    lam = (np.arange(seg.size) - start) / n_sub[seg]
    S = A[seg] + lam[:, None] * (C[seg] - A[seg])
    _, nearest = cKDTree(S).query(X)
    j = seg[nearest]
    return _point_segment_distance(X, A[j], C[j])


def boundary_distances(
    mesh: Mesh, layers: Sequence[Sequence[CurveData]], lower, upper, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distances of lower-interface vertices to the first layer and upper ones to the last (mesh units).

    First and last mean the first and last layers that have curves.

    Parameters
    ----------
    mesh : Mesh
    layers : sequence of sequence of CurveData
    lower, upper : (k,) int or sequence of (k_i,) int
        Vertex indices (one array or a list of loops).
    spacing : float
        See :func:`polyline_distance`.

    Returns
    -------
    d_lower, d_upper : (k,) float64
    """
    lo, up = _indices(lower, mesh, "lower"), _indices(upper, mesh, "upper")
    filled = [curves for curves in layers if len(curves)]
    first = filled[0] if filled else []
    last = filled[-1] if filled else []
    return polyline_distance(mesh.V[lo], first, spacing), polyline_distance(mesh.V[up], last, spacing)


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
    import igl

    P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(0)
    tree = igl.AABB()
    tree.init(mesh.V, mesh.F)
    sqrD, _, _ = tree.squared_distance(mesh.V, mesh.F, P)
    return np.sqrt(np.maximum(np.asarray(sqrD).reshape(-1), 0.0))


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
        (layer, curve) positions of the open curves.
    n_curves : int
    coverage : (n,) float64
        Distance of every mesh vertex to the nearest layer polyline (mm).
    lower_distance, upper_distance : (k,) float64
        Distance of lower (upper) interface vertices to the first (last) layer (mm); empty if
        no loops were given.
    surface_error : (P,) float64
        Distance of every unique layer point to the mesh (mm).
    path_length_mm : float
    closed : tuple of tuple of bool
        Closed flag of every curve.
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

    @property
    def n_layers(self) -> int:
        return len(self.h_eff)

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
        for key in [k for k in s if k.startswith(_REL_PREFIXES) and k.endswith("_mm")]:
            s[key[: -len("_mm")] + "_rel"] = s[key] / h if s[key] is not None else None
        return {k: _finite_or_none(v) for k, v in s.items()}


def evaluate(
    layers_or_result,
    mesh: Mesh,
    layer_height_mm: float | None = None,
    *,
    lower=None,
    upper=None,
    axis="z",
    search_radius: float = 3.0,
    max_angle_deg: float = 60.0,
) -> Evaluation:
    """Evaluate a layer set on its mesh (paper sec. 3.4 and the metrics beyond it).

    Parameters
    ----------
    layers_or_result : SliceResult, slices dict or sequence of layers
        See :func:`layer_curves`; points in ``mesh.units``.
    mesh : Mesh
        The sliced surface.
    layer_height_mm : float, optional
        Target layer height in mm; default: the result's config or the dict's ``layer_height``.
    lower, upper : (k,) int or list of (k_i,) int, optional
        Interface loop vertices. Default: the result's boundaries, else
        :func:`igl_slicer.boundaries.classify_boundaries` ``(mesh, axis)``. Pass ``[]`` to skip
        boundary adherence.
    axis : str or (3,) float
        Build axis, used only to classify the loops.
    search_radius, max_angle_deg : float
        See :func:`effective_layer_height`.

    Returns
    -------
    Evaluation

    Raises
    ------
    ConfigError
        No usable layer height, or the dict's units differ from ``mesh.units``.
    SlicesFileError
        Malformed layers or no layers at all.
    """
    obj = layers_or_result
    if isinstance(obj, Mapping):
        units = obj.get("units")
        if units is not None and units != mesh.units:
            raise ConfigError(
                f"the slices are in {units!r} but the mesh is declared in {mesh.units!r}; load the mesh "
                f"with units={units!r}"
            )
        if layer_height_mm is None:
            layer_height_mm = obj.get("layer_height")
    elif layer_height_mm is None and hasattr(obj, "config"):
        layer_height_mm = obj.config.levels.layer_height_mm
    try:
        h_mm = float(layer_height_mm)
    except (TypeError, ValueError):
        raise ConfigError(f"layer height {layer_height_mm!r} is not a number; pass it in mm") from None
    if not (np.isfinite(h_mm) and h_mm > 0):
        raise ConfigError(f"layer height {layer_height_mm!r} mm must be positive")
    if (lower is None or upper is None) and hasattr(obj, "boundaries") and not isinstance(obj, Mapping):
        lower = obj.boundaries.lower if lower is None else lower
        upper = obj.boundaries.upper if upper is None else upper
    layers = layer_curves(obj)
    if not layers:
        raise SlicesFileError("the layer set has no layers; slice the mesh first")
    if lower is None or upper is None:
        from .boundaries import classify_boundaries

        b = classify_boundaries(mesh, axis)
        lower = b.lower if lower is None else lower
        upper = b.upper if upper is None else upper

    mpu = mesh.mm_per_unit
    h = mesh.to_units(h_mm)
    closed = tuple(tuple(c.closed for c in curves) for curves in layers)
    h_eff = effective_layer_height(layers, h, search_radius=search_radius, max_angle_deg=max_angle_deg)
    h_eff_mm = tuple(tuple(a * mpu for a in arrs) for arrs in h_eff)
    grad, norm, means = layer_height_gradient(layers, h_eff_mm)
    score, open_ids = interface_conformance(layers)
    all_curves = [c for curves in layers for c in curves]
    spacing = h / SAMPLES_PER_H
    coverage = polyline_distance(mesh.V, all_curves, spacing) * mpu
    d_lo, d_up = boundary_distances(mesh, layers, lower, upper, spacing)
    P = np.concatenate([_unique(c)[0] for c in all_curves]) if all_curves else np.zeros((0, 3))
    surf = surface_distance(mesh, P) * mpu
    path = sum(float(np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum()) for c in all_curves) * mpu
    ev = Evaluation(
        layer_height_mm=h_mm,
        h_eff=h_eff_mm,
        gradient=grad,
        normalised_gradient=norm,
        layer_mean_h_eff=means,
        conformance=score,
        open_curves=open_ids,
        n_curves=len(all_curves),
        coverage=coverage,
        lower_distance=d_lo * mpu,
        upper_distance=d_up * mpu,
        surface_error=surf,
        path_length_mm=path,
        closed=closed,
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


def _four(s, key, unit="") -> str:
    return " / ".join(_f(s.get(f"{key}_{q}{unit}")) for q in ("median", "iqr", "p95", "mean"))


def format_table(summary: dict) -> str:
    """A compact two-column text table of :meth:`Evaluation.summary`."""
    s = summary
    rows = [
        ("layers / curves / open", f"{s['layers']} / {s['curves']} / {s['open_curves']}"),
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
    ]
    width = max(len(label) for label, _ in rows)
    lines = [f"target layer height h = {_f(s['layer_height_mm'])} mm"]
    lines += [f"  {label:<{width}}  {value}" for label, value in rows]
    return "\n".join(lines)


# ============================================================================ command line
def cmd_evaluate(args) -> int:
    """``igl-slicer evaluate``: print the table; with ``--json`` also write the summary."""
    from .cli import _axis
    from .intake import load_mesh
    from .io import atomic_write_text, read_slices_json

    data = read_slices_json(args.slices)
    units = args.units if args.units is not None else data["units"]
    if units != data["units"]:
        raise ConfigError(
            f"{args.slices!r} is in {data['units']!r} but --units says {units!r}; omit --units to use the "
            "slices file's units"
        )
    mesh = load_mesh(args.mesh, units=units)
    ev = evaluate(data, mesh, data["layer_height"], axis=_axis(args.axis))
    summary = ev.summary()
    print(format_table(summary))
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def add_evaluate_command(subparsers) -> None:
    """Register ``igl-slicer evaluate SLICES.json MESH [--units U] [--axis z] [--json OUT]``."""
    q = subparsers.add_parser("evaluate", help="evaluate a slices file: h_eff, gradients, conformance, coverage")
    q.add_argument("slices", help="slices JSON written by igl-slicer slice")
    q.add_argument("mesh", help="the mesh that was sliced")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--axis", default="z", help="build axis for classifying the interface loops (default z)")
    q.add_argument("--json", metavar="OUT", help="also write the summary as JSON (atomically)")
    q.set_defaults(func=cmd_evaluate)

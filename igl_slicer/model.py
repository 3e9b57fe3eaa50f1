"""The one layer/curve model every stage, writer and metric speaks, and its polyline helpers.

A :class:`Curve` is a polyline on the surface, a :class:`Layer` the curves printed at one field
level (a *full* layer, from the TAGAS controller) or between two levels where the gap is too wide
(a *partial* layer), and :class:`Slices` a whole layer set in print order with what is needed to
read it back: units, target layer height, build axis, and where it came from. The pipeline returns
them (inside :class:`igl_slicer.slicer.SliceResult`), :func:`igl_slicer.slices.read_slices` reads
them from a file, and metrics and exporters take nothing else.

Conventions: points are in the mesh's units; a closed curve repeats its first point at the end
(``points[0] == points[-1]``), so its polyline's segments already wrap around.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import igl
import numpy as np

from .errors import SlicesFileError, first_indices

__all__ = [
    "Curve",
    "Layer",
    "PolylineIndex",
    "Slices",
    "closest_on_polylines",
    "polyline_length",
    "tangents",
    "unit_rows",
]


# ==================================================================================== helpers
def unit_rows(X: np.ndarray, zero=0.0) -> np.ndarray:
    """Rows of ``X`` (k, d) scaled to unit length; rows of zero length become ``zero`` (0 or NaN)."""
    X = np.asarray(X, dtype=np.float64)
    n = np.linalg.norm(X, axis=-1, keepdims=True)
    out = np.full_like(X, zero)
    np.divide(X, n, out=out, where=n > 0)
    return out


def polyline_length(P: np.ndarray) -> float:
    """Length of the polyline through ``P`` (n, 3)."""
    P = np.asarray(P, dtype=np.float64)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if P.shape[0] > 1 else 0.0


def tangents(P: np.ndarray, closed: bool) -> np.ndarray:
    """(n, 3) unit tangents of the polyline ``P`` (n, 3) by central differences.

    Periodic on a closed polyline (whose last point repeats the first: the repeat gets the first
    point's tangent), one-sided at the ends of an open one; zero where the neighbours coincide.
    """
    P = np.asarray(P, dtype=np.float64)
    if P.shape[0] < 2:
        return np.zeros_like(P)
    if closed:
        Q = P[:-1]
        T = np.roll(Q, -1, axis=0) - np.roll(Q, 1, axis=0)
        T = np.vstack([T, T[:1]])
    else:
        T = np.empty_like(P)
        T[1:-1] = P[2:] - P[:-2]
        T[0] = P[1] - P[0]
        T[-1] = P[-1] - P[-2]
    return unit_rows(T)


def closest_on_polylines(
    X: np.ndarray, polylines: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact closest points of ``X`` (q, 3) on a set of polylines.

    Builds a :class:`PolylineIndex` for the one call; to query the same polylines again, keep one.

    Parameters
    ----------
    X : (q, 3) float64
    polylines : sequence of (n_i, 3) float64
        Each an ordered polyline (closed ones repeat their first point).

    Returns
    -------
    distance : (q,) float64
        ``inf`` everywhere when there is no segment.
    which : (q,) int64
        Index of the polyline holding the closest point (-1 without segments).
    closest : (q, 3) float64
    segment : (q,) int64
        Index of the segment (from point i to i + 1) of that polyline holding the closest point.
    """
    X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
    if len(X) == 0:  # nothing to ask: no tree
        return PolylineIndex(()).closest(X)
    return PolylineIndex(polylines).closest(X)


class PolylineIndex:
    """A set of polylines prepared for many closest-point queries: the libigl AABB tree over their
    segments is built once.

    ``PolylineIndex(polylines).closest(X)`` is :func:`closest_on_polylines` ``(X, polylines)`` bit
    for bit (the same tree over the same segments; each point is queried on its own, so the answer
    does not depend on which other points are asked with it).

    Parameters
    ----------
    polylines : sequence of (n_i, 3) float64
        Each an ordered polyline (closed ones repeat their first point); copied.
    """

    def __init__(self, polylines: Sequence[np.ndarray]):
        polylines = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in polylines]
        counts = np.array([max(len(p) - 1, 0) for p in polylines], dtype=np.int64)
        self.n_polylines = len(polylines)
        self.n_segments = int(counts.sum())
        if self.n_segments == 0:
            self._tree = None
            return
        V = np.ascontiguousarray(np.concatenate(polylines))
        starts = np.cumsum([0] + [len(p) for p in polylines])[:-1]
        a = np.concatenate([s + np.arange(c) for s, c in zip(starts, counts)]).astype(np.int64)
        E = np.ascontiguousarray(np.stack([a, a + 1], axis=1))
        for arr in (V, E):
            arr.setflags(write=False)
        self._V, self._E = V, E
        self._tree = igl.AABB()
        self._tree.init(V, E)  # edges as elements: exact, the tree igl.point_mesh_squared_distance builds
        self._owner = np.repeat(np.arange(len(polylines)), counts)
        self._first = np.cumsum(counts) - counts  # global index of each polyline's first segment

    def _query(self, X: np.ndarray):
        X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
        if self._tree is None or len(X) == 0:
            return X, None, None, None
        sqrD, seg, C = self._tree.squared_distance(self._V, self._E, X)
        return X, sqrD, np.asarray(seg, dtype=np.int64), C

    def distance(self, X: np.ndarray) -> np.ndarray:
        """(q,) exact distances from ``X`` (q, 3) to the nearest polyline; ``inf`` without segments."""
        X, sqrD, _, _ = self._query(X)
        if sqrD is None:
            return np.full(len(X), np.inf)
        return np.sqrt(np.maximum(sqrD, 0.0))

    def closest(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(distance, which, closest, segment)`` of ``X`` (q, 3), as :func:`closest_on_polylines`."""
        X, sqrD, seg, C = self._query(X)
        if sqrD is None:
            none = np.full(len(X), -1, np.int64)
            return np.full(len(X), np.inf), none, np.full((len(X), 3), np.nan), none.copy()
        owner = self._owner[seg]
        return np.sqrt(np.maximum(sqrD, 0.0)), owner, np.asarray(C), seg - self._first[owner]


# ==================================================================================== model
@dataclass(frozen=True, eq=False)
class Curve:
    """One curve of a layer: a polyline on the surface.

    Attributes
    ----------
    points : (s, 3) float64
        In the mesh's units; a closed curve repeats its first point at the end.
    normals : (s, 3) float64
        Unit surface normals at the points.
    closed : bool
    faces : (s,) int64 or None
        The mesh face each point lies on (None for curves read from other slicers).
    component : int
        Rank of the curve's connected piece among its level's pieces.
    """

    points: np.ndarray
    normals: np.ndarray
    closed: bool
    faces: np.ndarray | None = None
    component: int = 0

    def __post_init__(self):
        P = np.ascontiguousarray(self.points, dtype=np.float64)
        N = np.ascontiguousarray(self.normals, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise SlicesFileError(f"a curve needs (s, 3) points with s >= 2, got shape {P.shape}")
        if N.shape != P.shape:
            raise SlicesFileError(f"a curve has {N.shape} normals for {P.shape} points; give one normal per point")
        bad = ~np.isfinite(P).all(axis=1) | ~np.isfinite(N).all(axis=1)
        if bad.any():
            raise SlicesFileError(
                f"a curve has {int(bad.sum())} non-finite point(s) or normal(s), first at {first_indices(bad)}"
            )
        Fc = None if self.faces is None else np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1)
        if Fc is not None and Fc.shape[0] != P.shape[0]:
            raise SlicesFileError(f"a curve has {Fc.shape[0]} face indices for {P.shape[0]} points")
        for a in (P, N) + ((Fc,) if Fc is not None else ()):
            a.setflags(write=False)
        object.__setattr__(self, "points", P)
        object.__setattr__(self, "normals", N)
        object.__setattr__(self, "faces", Fc)
        object.__setattr__(self, "closed", bool(self.closed))
        object.__setattr__(self, "component", int(self.component))

    @classmethod
    def from_points(cls, points, normals=None, closed: bool | None = None, **kw) -> Curve:
        """A curve from its points; ``closed`` defaults to "first point equals last".

        A closed curve whose last point differs from its first gets the first point appended.
        Missing normals are zero (fill them from the mesh with
        :func:`igl_slicer.metrics.with_surface_normals`).
        """
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise SlicesFileError(f"a curve needs (s, 3) points with s >= 2, got shape {P.shape}")
        N = np.zeros_like(P) if normals is None else np.asarray(normals, dtype=np.float64)
        tol = 1e-9 * (1.0 + float(np.abs(P).max()))
        ends_meet = bool(np.abs(P[0] - P[-1]).max() <= tol)
        closed = ends_meet if closed is None else bool(closed)
        if closed and not ends_meet:
            P, N = np.vstack([P, P[:1]]), np.vstack([N, N[:1]])
        n = np.linalg.norm(N, axis=1)
        # rows unit to 1e-8 are kept bit for bit: normals read from a slices file are unit to their 9
        # written decimals, and normalising them again would move the last digit (a file written
        # again would then differ from the one read)
        off = (n > 0) & (np.abs(n - 1.0) > 1e-8)
        if off.any():
            N = N.copy()
            N[off] /= n[off, None]
        return cls(P, N, closed, **kw)

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @cached_property
    def length(self) -> float:
        """Polyline length, in the mesh's units."""
        return polyline_length(self.points)

    @cached_property
    def tangents(self) -> np.ndarray:
        """(s, 3) unit tangents (:func:`tangents`)."""
        T = tangents(self.points, self.closed)
        T.setflags(write=False)
        return T

    @property
    def unique_points(self) -> np.ndarray:
        """Points without the closing repeat."""
        return self.points[:-1] if self.closed else self.points

    @property
    def unique_normals(self) -> np.ndarray:
        return self.normals[:-1] if self.closed else self.normals

    def replace(self, **changes) -> Curve:
        return replace(self, **changes)

    def __repr__(self) -> str:  # a summary: the points are what numpy would print in full (s * 3 > 1000)
        shape = "closed" if self.closed else "open"
        return f"Curve({self.n_points} points, {shape}, length {self.length:.6g}, component {self.component})"


@dataclass(frozen=True, eq=False)
class Layer:
    """The curves printed in one go: a field level's curves, or a partial layer between two.

    Attributes
    ----------
    index : int
        Position in print order.
    level : float
        The field value tau of the layer's curves.
    curves : tuple of Curve
    partial : bool
        True for a partial layer (printed between full layers to fill a gap); the full layers are
        the TAGAS levels.
    """

    index: int
    level: float
    curves: tuple[Curve, ...]
    partial: bool = False

    def __post_init__(self):
        object.__setattr__(self, "curves", tuple(self.curves))
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "level", float(self.level))
        object.__setattr__(self, "partial", bool(self.partial))

    @property
    def closed(self) -> bool:
        return all(c.closed for c in self.curves)

    def __repr__(self) -> str:
        kind = "partial" if self.partial else "full"
        points = sum(c.n_points for c in self.curves)
        return f"Layer(index {self.index}, level {self.level:.6g}, {kind}, {len(self.curves)} curves, {points} points)"

    @property
    def length(self) -> float:
        return float(sum(c.length for c in self.curves))

    # a layer is the sequence of its curves, so metrics take layers or plain lists of curves alike
    def __len__(self) -> int:
        return len(self.curves)

    def __iter__(self):
        return iter(self.curves)

    def __getitem__(self, i):
        return self.curves[i]


@dataclass(frozen=True, eq=False)
class Slices:
    """A layer set in print order and what is needed to use it without the pipeline.

    Attributes
    ----------
    layers : tuple of Layer
    units : str
        Units of every point (the mesh's declared units).
    layer_height_mm : float
        Target layer height h.
    axis : (3,) float
        Unit build axis.
    method, geodesic : str or None
        The field variant and geodesic backend that made the layers (None for other slicers).
    config : dict or None
        The full configuration, as :meth:`igl_slicer.config.SliceConfig.to_dict`.
    mesh : dict or None
        The sliced mesh's identity: ``name``, ``vertices``, ``faces``, ``fingerprint``, ``bbox``.
    """

    layers: tuple[Layer, ...]
    units: str = "mm"
    layer_height_mm: float = 15.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    method: str | None = None
    geodesic: str | None = None
    config: dict | None = None
    mesh: dict | None = field(default=None)

    def __post_init__(self):
        object.__setattr__(self, "layers", tuple(self.layers))
        object.__setattr__(self, "axis", tuple(float(x) for x in np.asarray(self.axis, dtype=np.float64).reshape(3)))
        object.__setattr__(self, "layer_height_mm", float(self.layer_height_mm))

    @property
    def curves(self) -> list[Curve]:
        """Every curve, in print order."""
        return [c for layer in self.layers for c in layer.curves]

    @property
    def full_layers(self) -> tuple[Layer, ...]:
        return tuple(layer for layer in self.layers if not layer.partial)

    @property
    def partial_layers(self) -> tuple[Layer, ...]:
        return tuple(layer for layer in self.layers if layer.partial)

    def summary(self) -> dict:
        curves = self.curves
        full = [c for layer in self.full_layers for c in layer.curves]
        n_closed = sum(c.closed for c in full)
        return {
            "layers": len(self.full_layers),
            "partial_layers": len(self.partial_layers),
            "curves": len(curves),
            "closed_curves": n_closed,
            "open_curves": len(full) - n_closed,
            "closed_fraction": n_closed / len(full) if full else 1.0,
            "path_length": float(sum(c.length for c in curves)),
        }

    def __repr__(self) -> str:
        s = self.summary()
        made = ", ".join(f"{k} {v}" for k, v in (("method", self.method), ("geodesic", self.geodesic)) if v)
        return (f"Slices({s['layers']} full + {s['partial_layers']} partial layers, {s['curves']} curves, "
                f"path {s['path_length']:.6g} {self.units}, layer height {self.layer_height_mm:g} mm"
                + (f", {made}" if made else "") + ")")

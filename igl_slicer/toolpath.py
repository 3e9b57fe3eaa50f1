"""Toolpaths a robot can use: seam-aligned, ordered print points with frames, as CSV.

Layers from :func:`igl_slicer.slicer.slice_mesh` are geometry: every closed curve starts at its
lowest point along -x (then -y, -z), so the seams (where the nozzle starts and stops a loop)
scatter over the part, and the curves of a layer come in component order. A printer wants the opposite:

* **Aligned seams.** Each closed curve is rotated to start at its point nearest the previous
  layer's seam (the nearest previous seam to the curve), distances measured across the build axis
  (as seen from above), so seams stack into one line per branch instead of a scatter of weak
  spots or a drift along tilted layers; the first layer's seams start at their lowest point along
  -x then -y (deterministic).
* **Short travels.** Inside a layer the curves are ordered greedily: next is the curve whose
  start is nearest to where the nozzle is.
* **Frames.** Per point: position, surface normal ``n`` (tool approach is usually ``n`` or a
  blend towards the build axis - the robot program decides), print direction ``t`` (unit tangent)
  and the layer height below the point (the effective layer height of :mod:`igl_slicer.metrics`,
  in mesh units; empty on the first layer).

Files are written atomically; column names carry the mesh's units.
"""

from __future__ import annotations

import io as _io
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .io import atomic_write_text
from .mesh import axis_vector


@dataclass(frozen=True)
class PathCurve:
    """One curve of a toolpath: ``points`` (s, 3), ``normals`` (s, 3), ``tangents`` (s, 3), ``closed``."""

    layer: int
    points: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    closed: bool


def _rotate(curve_points: np.ndarray, curve_normals: np.ndarray, k: int, closed: bool):
    if not closed or k == 0:
        return curve_points, curve_normals
    P, N = curve_points[:-1], curve_normals[:-1]
    P, N = np.roll(P, -k, axis=0), np.roll(N, -k, axis=0)
    return np.vstack([P, P[:1]]), np.vstack([N, N[:1]])


def _tangents(P: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        Q = P[:-1]
        T = np.roll(Q, -1, axis=0) - np.roll(Q, 1, axis=0)
        T = np.vstack([T, T[:1]])
    else:
        T = np.gradient(P, axis=0)
    norm = np.linalg.norm(T, axis=1, keepdims=True)
    return np.divide(T, norm, out=np.zeros_like(T), where=norm > 0)


def _first_seam(P: np.ndarray) -> int:
    """Deterministic start on the first layer: lowest x, then lowest y."""
    return int(np.lexsort((P[:-1, 1], P[:-1, 0]))[0])


def plan_toolpath(layers, axis="z") -> list[list[PathCurve]]:
    """Seam-aligned, travel-ordered curves per layer.

    Parameters
    ----------
    layers : sequence of layers
        ``SliceResult.layers`` (or anything whose layers have ``.curves`` with ``points``,
        ``normals`` and ``closed``).
    axis : str or (3,) float
        Build axis; seams are aligned in the plane across it.

    Returns
    -------
    list of list of PathCurve
        In print order.
    """
    a = axis_vector(axis)
    across = np.eye(3) - np.outer(a, a)  # projection onto the plane across the build axis
    out: list[list[PathCurve]] = []
    prev_seams = np.zeros((0, 3))
    nozzle = None
    for index, layer in enumerate(layers):
        curves = list(getattr(layer, "curves", layer))
        planned = []
        for c in curves:
            P, N, closed = np.asarray(c.points, float), np.asarray(c.normals, float), bool(c.closed)
            if closed:
                if prev_seams.shape[0]:
                    flat = P[:-1] @ across
                    d, _ = cKDTree(flat).query(prev_seams @ across)
                    target = prev_seams[int(np.argmin(d))] @ across
                    k = int(np.argmin(np.linalg.norm(flat - target, axis=1)))
                else:
                    k = _first_seam(P)
                P, N = _rotate(P, N, k, True)
            planned.append(PathCurve(index, P, N, _tangents(P, closed), closed))
        # greedy travel order from where the nozzle is
        ordered = []
        todo = list(range(len(planned)))
        while todo:
            if nozzle is None:
                pick = 0
            else:
                starts = np.array([planned[i].points[0] for i in todo])
                pick = int(np.argmin(np.linalg.norm(starts - nozzle, axis=1)))
            i = todo.pop(pick)
            ordered.append(planned[i])
            nozzle = planned[i].points[-1]
        out.append(ordered)
        prev_seams = np.array([c.points[0] for c in ordered if c.closed]).reshape(-1, 3)
    return out


def printpoints_csv(path_layers, units: str, layer_height: float | None = None) -> str:
    """The toolpath as CSV text: one row per print point, in print order.

    Columns: ``layer, curve, point, travel`` (1 on the first point of a curve: the nozzle travels
    there with the extruder off), ``closed``, position ``x_<u>, y_<u>, z_<u>``, normal
    ``nx, ny, nz``, direction ``tx, ty, tz`` and, when ``layer_height`` (mesh units) is given, the
    effective layer height below the point ``h_<u>`` (empty where there is none).
    """
    heights = None
    if layer_height is not None:
        from .metrics import effective_layer_height, layer_curves

        heights = effective_layer_height(layer_curves(path_layers), layer_height)
    u = units
    cols = ["layer", "curve", "point", "travel", "closed", f"x_{u}", f"y_{u}", f"z_{u}",
            "nx", "ny", "nz", "tx", "ty", "tz"] + ([f"h_{u}"] if heights is not None else [])
    blocks = []
    for li, layer in enumerate(path_layers):
        for ci, c in enumerate(layer):
            n = c.points.shape[0]
            ids = np.stack([np.full(n, li), np.full(n, ci), np.arange(n), np.arange(n) == 0, np.full(n, c.closed)], axis=1)
            parts = [ids.astype(np.float64), c.points, c.normals, c.tangents]
            if heights is not None:
                parts.append(np.asarray(heights[li][ci], dtype=np.float64)[:, None])
            blocks.append(np.hstack(parts))
    table = np.vstack(blocks) if blocks else np.zeros((0, len(cols)))
    buf = _io.StringIO()
    np.savetxt(buf, table, delimiter=",", fmt=["%d"] * 5 + ["%.17g"] * (len(cols) - 5),
               header=",".join(cols), comments="")
    return buf.getvalue().replace(",nan", ",")


def write_printpoints_csv(result, path, with_layer_height: bool = True):
    """Plan the toolpath of a :class:`~igl_slicer.slicer.SliceResult` and write it as CSV, atomically."""
    planned = plan_toolpath(result.layers, axis=result.boundaries.axis)
    h = result.mesh.to_units(result.config.levels.layer_height_mm) if with_layer_height else None
    return atomic_write_text(path, printpoints_csv(planned, result.mesh.units, h))

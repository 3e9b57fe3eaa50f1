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
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..files import atomic_write_text
from ..mesh import axis_vector, mm_per_unit
from ..metrics import effective_layer_height
from ..model import Curve, Layer, Slices


def _rotate(curve: Curve, k: int) -> Curve:
    """The closed ``curve`` starting at its point ``k`` (same geometry)."""
    if not curve.closed or k == 0:
        return curve

    def roll(A):
        A = np.roll(A[:-1], -k, axis=0)
        return np.concatenate([A, A[:1]])

    faces = None if curve.faces is None else roll(curve.faces)
    return curve.replace(points=roll(curve.points), normals=roll(curve.normals), faces=faces)


def _first_seam(P: np.ndarray) -> int:
    """Deterministic start on the first layer: lowest x, then lowest y."""
    return int(np.lexsort((P[:-1, 1], P[:-1, 0]))[0])


def plan_toolpath(layers: Sequence[Layer], axis="z") -> list[Layer]:
    """Seam-aligned, travel-ordered curves per layer.

    Parameters
    ----------
    layers : sequence of Layer
        In print order.
    axis : str or (3,) float
        Build axis; seams are aligned in the plane across it.

    Returns
    -------
    list of Layer
        The same layers, each closed curve starting at its seam, curves in travel order.
    """
    a = axis_vector(axis)
    across = np.eye(3) - np.outer(a, a)  # projection onto the plane across the build axis
    out: list[Layer] = []
    prev_seams = np.zeros((0, 3))
    nozzle = None
    for layer in layers:
        planned = []
        for c in layer.curves:
            if c.closed:
                P = c.points
                if prev_seams.shape[0]:
                    flat = P[:-1] @ across
                    d, _ = cKDTree(flat).query(prev_seams @ across)
                    target = prev_seams[int(np.argmin(d))] @ across
                    k = int(np.argmin(np.linalg.norm(flat - target, axis=1)))
                else:
                    k = _first_seam(P)
                c = _rotate(c, k)
            planned.append(c)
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
        out.append(Layer(layer.index, layer.level, tuple(ordered), layer.partial))
        prev_seams = np.array([c.points[0] for c in ordered if c.closed]).reshape(-1, 3)
    return out


def printpoints_csv(path_layers: Sequence[Layer], units: str, layer_height: float | None = None) -> str:
    """The toolpath as CSV text: one row per print point, in print order.

    Columns: ``layer, curve, point, travel`` (1 on the first point of a curve: the nozzle travels
    there with the extruder off), ``closed``, position ``x_<u>, y_<u>, z_<u>``, normal
    ``nx, ny, nz``, direction ``tx, ty, tz`` and, when ``layer_height`` (mesh units) is given, the
    effective layer height below the point ``h_<u>`` (empty where there is none).
    """
    heights = None if layer_height is None else effective_layer_height(path_layers, layer_height)
    u = units
    cols = ["layer", "curve", "point", "travel", "closed", f"x_{u}", f"y_{u}", f"z_{u}",
            "nx", "ny", "nz", "tx", "ty", "tz"] + ([f"h_{u}"] if heights is not None else [])
    blocks = []
    for li, layer in enumerate(path_layers):
        for ci, c in enumerate(layer.curves):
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


def write_printpoints_csv(slices: Slices, path, with_layer_height: bool = True):
    """Plan the toolpath of a layer set and write it as CSV, atomically."""
    planned = plan_toolpath(slices.layers, axis=slices.axis)
    h = slices.layer_height_mm / mm_per_unit(slices.units) if with_layer_height else None
    return atomic_write_text(path, printpoints_csv(planned, slices.units, h))

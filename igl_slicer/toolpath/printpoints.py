"""compas_slicer print points: the JSON that compas_slicer 0.7 writes and its Grasshopper tools read.

Layout (compas_slicer's ``output_printpoints_dict``): one flat object over every point in print
order, keyed ``"0"``, ``"1"``, ...; each value is what ``PrintPoint.to_data`` gives:

``point`` [x, y, z]; ``layer_height``; ``mesh_normal`` [x, y, z]; ``up_vector`` [x, y, z];
``frame`` {``point``, ``xaxis``, ``yaxis``}; ``extruder_toggle``; ``velocity`` (mm/s);
``wait_time`` (s); ``blend_radius``; ``closest_support_pt`` [x, y, z] (always filled, also on the
first layer, since ``PrintPoint.from_data`` fails on null); ``distance_to_support``;
``is_feasible``; ``attributes`` {``layer``, ``path``, ``branch``, ``partial``, ``tool_axis``,
``overhang_deg``, ``flow``}.

With ``nested=True`` the layout of ``output_nested_printpoints_dict``:
``{"layer_i": {"path_j": {"0": {...}, ...}}}``, where "layer" i is the i-th run of consecutive
paths (in print order) of one slice layer (order ``"layers"``) or of one branch (order
``"branches"``, compas_slicer's vertical layers), and path j its j-th path: iterating the keys in
order visits the points in print order.

Lengths are in ``units`` (default: the toolpath's, i.e. the mesh's units, so points lie on the
mesh); velocities in mm/s. The frame's z axis is the tool axis (x = travel direction, y = z x x);
``up_vector`` is the tool axis too, the surface's own up direction is ``attributes.surface_up``.
"""

from __future__ import annotations

import json

import numpy as np

from ..files import atomic_write_text
from ..mesh import mm_per_unit
from .organize import Toolpath, require_finite

__all__ = ["printpoints_dict", "printpoints_json", "write_printpoints_json"]


def _vec(X: np.ndarray, digits: int) -> list:
    return np.round(X, digits).tolist()


def _records(tp: Toolpath, units: str | None) -> list[dict]:
    s = tp.mm_per_unit / mm_per_unit(units) if units else 1.0
    require_finite(tp, {"point": tp.points * s, "closest_support_pt": tp.support * s, "mesh_normal": tp.normals,
                        "up_vector": tp.zaxis, "frame xaxis": tp.xaxis, "frame yaxis": tp.yaxis,
                        "surface_up": tp.up, "layer_height": tp.layer_height * s,
                        "distance_to_support": tp.support_distance * s, "velocity": tp.speed,
                        "wait_time": tp.wait_time, "blend_radius": tp.blend_radius * s, "flow": tp.flow,
                        "overhang_deg": tp.overhang_deg}, "print points JSON")
    P = _vec(tp.points * s, 6)
    S = _vec(tp.support * s, 6)
    N, Z, X, Y, U = (_vec(A, 10) for A in (tp.normals, tp.zaxis, tp.xaxis, tp.yaxis, tp.up))
    H = np.round(tp.layer_height * s, 6).tolist()
    D = np.round(tp.support_distance * s, 6).tolist()
    V = np.round(tp.speed, 6).tolist()
    W = np.round(tp.wait_time, 6).tolist()
    B = np.round(tp.blend_radius * s, 6).tolist()
    F = np.round(tp.flow, 6).tolist()
    O = np.round(tp.overhang_deg, 4).tolist()
    feasible = (tp.overhang_deg <= tp.options.max_overhang_deg).tolist()
    ext = tp.extrude.tolist()
    layer = tp.layer.tolist()
    path = tp.path.tolist()
    branch = tp.path_branch[tp.path].tolist()
    partial = tp.path_partial[tp.path].tolist()
    out = []
    for i in range(tp.n_points):
        out.append({
            "point": P[i],
            "layer_height": H[i],
            "mesh_normal": N[i],
            "up_vector": Z[i],
            "frame": {"point": P[i], "xaxis": X[i], "yaxis": Y[i]},
            "extruder_toggle": ext[i],
            "velocity": V[i],
            "wait_time": W[i],
            "blend_radius": B[i],
            "closest_support_pt": S[i],
            "distance_to_support": D[i],
            "is_feasible": feasible[i],
            "attributes": {"layer": layer[i], "path": path[i], "branch": branch[i], "partial": partial[i],
                           "surface_up": U[i], "overhang_deg": O[i], "flow": F[i]},
        })
    return out


def printpoints_dict(tp: Toolpath, nested: bool = False, units: str | None = None) -> dict:
    """The print points as compas_slicer's flat (or, ``nested``, layer/path) dictionary."""
    recs = _records(tp, units)
    if not nested:
        return {str(i): r for i, r in enumerate(recs)}
    group = tp.path_layer if tp.options.order == "layers" else tp.path_branch
    data: dict = {}
    paths: dict = {}
    for j, sl in enumerate(tp.paths()):
        if j == 0 or group[j] != group[j - 1]:
            paths = data[f"layer_{len(data)}"] = {}
        paths[f"path_{len(paths)}"] = {str(i): r for i, r in enumerate(recs[sl])}
    return data


def printpoints_json(tp: Toolpath, nested: bool = False, units: str | None = None, indent: int | None = None) -> str:
    sep = None if indent else (",", ":")
    return json.dumps(printpoints_dict(tp, nested, units), indent=indent, separators=sep, allow_nan=False)


def write_printpoints_json(tp: Toolpath, path, nested: bool = False, units: str | None = None,
                           indent: int | None = None):
    """Write the compas_slicer print points JSON atomically; returns the path."""
    return atomic_write_text(path, printpoints_json(tp, nested, units, indent) + "\n")

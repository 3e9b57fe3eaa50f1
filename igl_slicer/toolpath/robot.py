"""Robot targets as CSV: one row per target (print points and lifted travel waypoints), in order.

Header: comment lines (``#``) with the format version, units, source mesh and configuration, then
one line of column names. Values have 7 significant digits. Columns (docs/toolpath_formats.md):

``layer, path, point`` (point index in its path; -1 on travel waypoints), ``travel`` (1 on the
waypoints of a travel move), ``extrude`` (1 while the move from this target to the next extrudes),
``x, y, z`` (position, ``units``), ``q1, q2, q3, q4`` (frame orientation as a unit quaternion in
ABB RAPID order w, x, y, z), ``a, b, c`` (KUKA Euler angles in degrees: R = Rz(a) Ry(b) Rx(c)),
``nx, ny, nz`` (surface normal), ``speed`` (mm/s; the travel speed on waypoints),
``layer_height`` (``units``), ``flow`` (relative volume flow), ``wait_time`` (s),
``blend_radius`` (``units``). The frame is x = travel direction, z = tool axis, y = z x x; a
waypoint takes the frame of the print point it leaves from or goes to.
"""

from __future__ import annotations

import io
import json

import numpy as np
from scipy.spatial.transform import Rotation

from ..files import atomic_write_text
from ..mesh import mm_per_unit
from .organize import Toolpath, require_finite

__all__ = ["COLUMNS", "FORMAT", "robot_csv", "robot_rows", "write_robot_csv"]

FORMAT = "igl_slicer.robot-csv/1"
COLUMNS = ("layer", "path", "point", "travel", "extrude", "x", "y", "z", "q1", "q2", "q3", "q4", "a", "b", "c",
           "nx", "ny", "nz", "speed", "layer_height", "flow", "wait_time", "blend_radius")


def robot_rows(tp: Toolpath, units: str = "mm") -> np.ndarray:
    """(r, len(COLUMNS)) float64 table of every target in order (positions in ``units``)."""
    s = tp.mm_per_unit / mm_per_unit(units)
    R = np.stack([tp.xaxis, tp.yaxis, tp.zaxis], axis=2)  # columns are the frame axes
    rot = Rotation.from_matrix(R)
    q = rot.as_quat(scalar_first=True)
    abc = rot.as_euler("ZYX", degrees=True)
    pts = np.column_stack([
        tp.layer, tp.path, np.arange(tp.n_points) - tp.path_start[tp.path], np.zeros(tp.n_points), tp.extrude,
        tp.points * s, q, abc, tp.normals, tp.speed, tp.layer_height * s, tp.flow, tp.wait_time, tp.blend_radius * s,
    ]).astype(np.float64)
    blocks = []
    travel_speed = tp.options.travel_speed_mm_s
    for j, sl in enumerate(tp.paths()):
        W = tp.travels[j]
        first = pts[sl.start]
        prev = pts[sl.start - 1] if j > 0 else first
        n_way = len(W) - 1  # the last waypoint is the path's first point
        way = np.repeat(first[None], n_way, axis=0)
        if j > 0:  # waypoints e, e lifted, s lifted: leaving ones keep the frame of the point left
            way[:2] = prev
            way[:2, 0:2] = first[0:2]
        way[:, 5:8] = W[:-1] * s
        way[:, 2] = -1
        way[:, 3] = 1
        way[:, 4] = 0
        way[:, 18] = travel_speed
        way[:, 21] = 0.0
        way[:, 22] = 0.0
        if j > 0:
            way = way[1:]  # the first waypoint is the previous path's last point, already a row
        blocks.append(way)
        blocks.append(pts[sl])
    table = np.vstack(blocks)
    Q = table[:, 8:12]
    flip = np.cumprod(np.where(np.einsum("ij,ij->i", Q[1:], Q[:-1]) < 0, -1.0, 1.0))
    Q[1:] *= flip[:, None]  # q and -q are one rotation: keep consecutive targets on one side
    return table


def _require_finite_rows(tp: Toolpath, table: np.ndarray) -> None:
    """No NaN or infinity in the CSV: the print-point rows are named by point, path and layer, then the
    travel waypoints (rows with travel = 1) by their position among the waypoints."""
    on_points = table[:, 3] == 0  # in toolpath order
    require_finite(tp, {c: table[on_points, k] for k, c in enumerate(COLUMNS)}, "robot CSV")
    require_finite(tp, {f"{c} of a travel waypoint": table[~on_points, k] for k, c in enumerate(COLUMNS)},
                   "robot CSV", per="waypoint")


def robot_csv(tp: Toolpath, units: str = "mm") -> str:
    # the frames first: a rotation of NaN axes cannot be made at all
    require_finite(tp, {"frame xaxis": tp.xaxis, "frame yaxis": tp.yaxis, "tool axis": tp.zaxis}, "robot CSV")
    table = robot_rows(tp, units)
    _require_finite_rows(tp, table)
    src = tp.source or {}
    header = [
        f"format: {FORMAT}",
        f"units: {units} (positions, layer_height, blend_radius); speed mm/s; wait_time s; angles deg",
        "frame: x = travel direction, z = tool axis, y = z x x; q1..q4 = quaternion w, x, y, z (ABB RAPID); "
        "a, b, c = KUKA ZYX Euler (R = Rz(a) Ry(b) Rx(c))",
        f"source mesh: {json.dumps(src, sort_keys=True, allow_nan=False)}",
        f"toolpath: {json.dumps(tp.options.to_dict(), sort_keys=True, allow_nan=False)}",
        f"config: {json.dumps(tp.config, sort_keys=True, allow_nan=False)}",
        f"targets: {len(table)} ({tp.n_points} print points, {tp.n_paths} paths)",
    ]
    buf = io.StringIO()
    for line in header:
        buf.write("# " + line + "\n")
    buf.write(",".join(COLUMNS) + "\n")
    ints = ["%d"] * 5
    np.savetxt(buf, table, delimiter=",", fmt=ints + ["%.7g"] * (len(COLUMNS) - 5))
    return buf.getvalue()


def write_robot_csv(tp: Toolpath, path, units: str = "mm"):
    """Write the robot CSV atomically; returns the path."""
    return atomic_write_text(path, robot_csv(tp, units))

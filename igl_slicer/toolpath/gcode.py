"""Non-planar G-code (Marlin dialect, millimetres) from a :class:`~.organize.Toolpath`.

Absolute positions (G90) and relative extrusion (M83). Every motion is ``G1`` with X, Y and Z (Z
changes along a non-planar layer). An extrusion move to point i extrudes
``E = h_i * w * ds / (pi d^2 / 4) * flow`` mm of filament: h_i the layer height at the move's end,
w the bead width, ds the move's length, d the filament diameter and flow the profile's extrusion
multiplier; its feed is the toolpath's speed at point i (times the profile's first-layer factor on
the first layer). Between paths: retract (when the straight travel is at least
``retraction.min_travel_mm``), lift to the travel's safe height, travel, descend, unretract.

Machine coordinates: mesh units are converted to mm; the build axis becomes +Z (a rotation when it
is not z); the toolpath's bed plane (:attr:`Toolpath.bed_height`) becomes Z = 0, plus the profile's
``z_offset_mm``; the centre of the print points' bounding box across the axis goes to
``bed_center_mm``. :func:`machine_transform` gives that map, so tests and tools can compare G-code
positions with print points.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from ..files import atomic_write_text
from .organize import BuildVolumeError, Toolpath, require_finite
from .printer import PrinterProfile, load_printer, template_values

log = logging.getLogger(__name__)

__all__ = ["gcode_text", "machine_transform", "to_machine", "write_gcode"]

FORMAT = "igl_slicer.gcode/1"
#: No machine coordinate beyond 1 km (mm): past it a program is a unit slip, not a print.
MAX_MACHINE_MM = 1e6
#: a layer higher than this fraction of the nozzle diameter is warned about (FDM practice: 0.75-0.8)
MAX_LAYER_PER_NOZZLE = 0.8


def machine_transform(tp: Toolpath, profile: PrinterProfile) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with machine = R @ (p * mm_per_unit) + t for a toolpath point p (mesh units)."""
    a = np.asarray(tp.axis, dtype=np.float64)
    z = np.array([0.0, 0.0, 1.0])
    if np.allclose(a, z):
        R = np.eye(3)
    elif np.allclose(a, -z):
        R = Rotation.from_rotvec([np.pi, 0.0, 0.0]).as_matrix()
    else:
        R = Rotation.align_vectors([z], [a])[0].as_matrix()
    u = tp.mm_per_unit
    Q = tp.points * u @ R.T
    lo, hi = Q.min(axis=0), Q.max(axis=0)
    centre = (lo + hi) / 2
    t = np.array([profile.bed_center_mm[0] - centre[0], profile.bed_center_mm[1] - centre[1],
                  -tp.bed_height * u + profile.z_offset_mm])
    return R, t


def to_machine(tp: Toolpath, profile: PrinterProfile, X: np.ndarray) -> np.ndarray:
    R, t = machine_transform(tp, profile)
    return np.asarray(X, dtype=np.float64) * tp.mm_per_unit @ R.T + t


def _comment(text) -> str:
    """``text`` made safe for the rest of a ``;`` comment line: a line break (a file may be named
    ``"part\\nG1 Z-50"``) would end the comment and make the rest a command the machine runs, so
    every non-printable character is written as its Python escape."""
    text = str(text)
    return text if text.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _xyz(q) -> str:
    return f"X{q[0]:.3f} Y{q[1]:.3f} Z{q[2]:.3f}"


def _check_volume(tp: Toolpath, pr: PrinterProfile, M: np.ndarray, W: np.ndarray, final: bool = False) -> None:
    """Every move inside ``printer.build_volume_mm`` ([0, x] x [0, y] x [0, z]), when the profile gives one."""
    if pr.build_volume_mm is None:
        return
    size = np.asarray(pr.build_volume_mm)
    tol = 1e-6
    for what, X in (("print point", M), ("travel waypoint", W)):
        out = ((X < -tol) | (X > size + tol)).any(axis=1)
        if not out.any():
            continue
        i = int(np.flatnonzero(out)[0])
        if final:
            where = "the final lift above the part"
        elif what == "print point":
            j = int(tp.path[i])
            where = f"print point {i} (path {j}, slices layer {int(tp.layer[i])})"
        else:
            where = f"travel waypoint {i}"
        lo, hi = M.min(axis=0), M.max(axis=0)
        raise BuildVolumeError(
            f"G-code: {where} at X{X[i, 0]:.3f} Y{X[i, 1]:.3f} Z{X[i, 2]:.3f} lies outside the printer's "
            f"build_volume_mm = [{size[0]:g}, {size[1]:g}, {size[2]:g}] ({int(out.sum())} of {len(X)} {what}s "
            f"outside; the print spans X {lo[0]:.1f}..{hi[0]:.1f}, Y {lo[1]:.1f}..{hi[1]:.1f}, "
            f"Z {lo[2]:.1f}..{hi[2]:.1f}"
            f" mm): move printer.bed_center_mm, lower the lift (--lift) or use a larger printer")


def gcode_text(tp: Toolpath, profile: PrinterProfile | None = None) -> str:
    """The whole G-code program as text."""
    pr = profile or load_printer()
    u = tp.mm_per_unit
    # before its bounding box places the part: a bad point would move every other one
    require_finite(tp, {"print point": tp.points}, "G-code")
    spread = (tp.points - np.median(tp.points, axis=0)) * u
    require_finite(tp, {"print point's distance from the median point (mm)": spread}, "G-code",
                   limit=MAX_MACHINE_MM, unit=" mm")
    R, t = machine_transform(tp, pr)  # once: it is a bounding box over every point
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        M = tp.points * u @ R.T + t
    # every travel's waypoints in one product, split back per path (travels[j] leads into path j)
    n_way = np.array([len(w) for w in tp.travels], dtype=np.int64)
    W_raw = np.concatenate(tp.travels) if tp.travels else np.zeros((0, 3))
    require_finite(tp, {"travel waypoint": W_raw}, "G-code", per="waypoint")
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        W_all = W_raw * u @ R.T + t
    Ws = np.split(W_all, np.cumsum(n_way)[:-1])
    H = tp.layer_height * u
    e_per_mm = pr.bead_width_mm / pr.filament_area_mm2 * pr.flow
    # extrusion of the move into every point (the first point of a path is reached by a travel)
    with np.errstate(over="ignore", invalid="ignore"):
        E_all = np.concatenate([[0.0], H[1:] * np.linalg.norm(np.diff(M, axis=0), axis=1) * e_per_mm])
    E_all[tp.path_start[:-1]] = 0.0
    require_finite(tp, {"machine position (mm)": M}, "G-code", limit=MAX_MACHINE_MM, unit=" mm")
    require_finite(tp, {"travel waypoint (mm)": W_all}, "G-code", per="waypoint", limit=MAX_MACHINE_MM, unit=" mm")
    require_finite(tp, {"extrusion E (mm of filament)": E_all, "feed (mm/s)": tp.speed}, "G-code")
    _check_volume(tp, pr, M, W_all)
    h_mm = float(np.median(H)) if H.size else 0.0
    if h_mm > MAX_LAYER_PER_NOZZLE * pr.nozzle_diameter_mm:
        log.warning("the layers are %.3g mm high (median), but the printer's nozzle is %g mm: a bead is at most "
                    "about %g of the nozzle wide in height (%.3g mm); slice with a layer height for this printer "
                    "(--layer-height, in mm) or give the profile of the nozzle that prints these beads (--printer)",
                    h_mm, pr.nozzle_diameter_mm, MAX_LAYER_PER_NOZZLE, MAX_LAYER_PER_NOZZLE * pr.nozzle_diameter_mm)
    over = int((tp.overhang_deg > pr.max_overhang_deg).sum())
    if over:
        log.warning("%d of %d print points overhang more than the printer's max_overhang_deg = %g",
                    over, tp.n_points, pr.max_overhang_deg)
    layer_rank = {}
    for k in tp.path_layer.tolist():
        layer_rank.setdefault(k, len(layer_rank))
    first_layer = int(tp.path_layer[0])
    src = tp.source or {}
    out = [
        ";FLAVOR:Marlin",
        f"; {FORMAT} written by igl_slicer: non-planar toolpath",
        "; units mm, absolute XYZ (G90), relative E (M83)",
        f"; printer {_comment(pr.name)}; bead width {pr.bead_width_mm} mm, filament {pr.filament_diameter_mm} mm, "
        f"flow {pr.flow}",
        f"; source mesh {_comment(src.get('name', '?'))} fingerprint {_comment(src.get('fingerprint', '?'))}; "
        f"units {tp.units}",
        f"; {tp.n_points} print points, {tp.n_paths} paths; order {tp.options.order}",
        f"; points beyond max overhang {pr.max_overhang_deg} deg: {over}",
    ]
    fmt = template_values(pr)
    out += [line for line in pr.start.format(**fmt).strip().splitlines() if line.strip()]
    out.append("M107")
    travel_f = pr.travel_mm_s * 60
    z_f = pr.z_mm_s * 60
    retract_f = pr.retract_mm_s * 60
    fan_on = False
    for j, sl in enumerate(tp.paths()):
        k = int(tp.path_layer[j])
        rank = layer_rank[k]
        out.append(f";PATH:{j} LAYER:{k} CURVE:{int(tp.path_curve[j])}")
        if not fan_on and rank >= pr.fan_from_layer and pr.fan_percent > 0:
            out.append(f"M106 S{round(255 * min(pr.fan_percent, 100) / 100)}")
            fan_on = True
        W = Ws[j]
        if j == 0:
            out.append(f"G1 {_xyz(W[0])} F{travel_f:.0f}")
            out.append(f"G1 {_xyz(W[1])} F{z_f:.0f}")
        else:
            retract = pr.retract_mm > 0 and np.linalg.norm(W[-1] - W[0]) >= pr.retract_min_travel_mm
            if retract:
                out.append(f"G1 {_xyz(W[0])} E{-pr.retract_mm:.5f} F{retract_f:.0f}")
            out.append(f"G1 {_xyz(W[1])} F{z_f:.0f}")
            out.append(f"G1 {_xyz(W[2])} F{travel_f:.0f}")
            out.append(f"G1 {_xyz(W[3])} F{z_f:.0f}")
            if retract:
                out.append(f"G1 {_xyz(W[3])} E{pr.retract_mm:.5f} F{retract_f:.0f}")
        Q = M[sl]
        E = E_all[sl][1:]
        F = tp.speed[sl][1:] * 60 * (pr.first_layer_factor if k == first_layer else 1.0)
        out += [f"G1 X{q[0]:.3f} Y{q[1]:.3f} Z{q[2]:.3f} E{e:.5f} F{f:.0f}" for q, e, f in zip(Q[1:], E, F)]
    last = M[-1]
    if pr.retract_mm > 0:
        out.append(f"G1 {_xyz(last)} E{-pr.retract_mm:.5f} F{retract_f:.0f}")
    top = last.copy()
    top[2] = float(M[:, 2].max()) + tp.lift * u
    require_finite(tp, {"final lift (mm)": top[None]}, "G-code", per="final move", limit=MAX_MACHINE_MM, unit=" mm")
    _check_volume(tp, pr, top[None], np.zeros((0, 3)), final=True)
    out.append(f"G1 {_xyz(top)} F{z_f:.0f}")
    out += [line for line in pr.end.format(**fmt).strip().splitlines() if line.strip()]
    return "\n".join(out) + "\n"


def write_gcode(tp: Toolpath, path, profile: PrinterProfile | None = None):
    """Write the G-code atomically; returns the path."""
    return atomic_write_text(path, gcode_text(tp, profile))

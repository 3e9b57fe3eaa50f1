"""Print organisation: a layer set becomes a toolpath a printer or a robot can run.

:func:`organize` reads the one layer model (:class:`~igl_slicer.model.Slices`, and the
:class:`~igl_slicer.mesh.Mesh` only when curves carry no normals) and returns a :class:`Toolpath`:
ordered paths with per-point arrays and lifted travel moves. Every writer of this package
(:mod:`.printpoints`, :mod:`.gcode`, :mod:`.robot`) reads a Toolpath and nothing else.

Rules (docs/toolpath_formats.md has the same text for users)
-----------------------------------------------------------
Up direction g
    The field is not in a slices file, so the direction in which layers grow is measured from the
    layers themselves: at a point p of layer k, g is the chord to the closest point of layer k+1
    (q - p) and from the closest point of layer k-1 (p - q), both normalised and summed (layers in
    print order, which is the field's order). A layer without neighbours uses the build axis.
Direction
    With n the surface normal (the mesh's orientation; the examples' normals point out of the
    material) and t the unit tangent, the curve runs so that ``(g x n) . t > 0`` on average (arc
    length weighted): the direction g x n, counter-clockwise seen from +axis on a vertical tube
    with outward normals (``direction="ccw"``, the default; ``"cw"`` reverses it). It is intrinsic
    (normal and layer-to-layer direction only), so it holds on tilted, horizontal and branched
    parts alike. (The iso-curve direction n x grad F is the opposite, clockwise, one.)
Spacing
    Each curve is resampled uniformly in arc length, ``ceil(L / spacing)`` segments (at least 3 on
    a closed curve, 1 on an open one), from its seam. Normals are interpolated and renormalised.
Seams
    A closed curve starts at the point (anywhere on the polyline, not only at a sample) nearest,
    across the build axis, to the nearest seam of the last layer that had closed curves, when that
    seam is within ``seam_follow_mm``; otherwise (first layer, new branches far from any seam) at
    its extreme point in the seam direction across the axis (``seam_angle_deg`` from the first
    in-plane axis, 180 = towards -x for a z axis, which gives the previous "lowest x" seam).
Order
    ``"layers"``: layer by layer in print order (partial layers where the layer order puts them),
    inside a layer greedily the curve whose start is nearest to the nozzle. ``"branches"``: curves
    of consecutive layers are linked when some point of the upper one is within ``link_distance_mm``
    of the lower one (the lower layer is the previous layer, and through partial layers back to the
    last full one); a curve is printable when all the curves it rests on are printed. The nozzle
    stays on its branch (the single child of the curve it just printed, if that child rests on
    nothing else) while the child's top is at most ``clearance_height_mm`` above the bottom of
    every other printable curve; otherwise it goes to the lowest printable curve (earliest layer,
    then nearest).
Travels
    From the end of a path e to the start of the next s: up to the safe height, across, down. The
    safe height is ``lift_mm`` above the highest point among e, s and every point already printed
    within ``clearance_radius_mm`` (across the axis) of the segment e-s (a cKDTree over the printed
    points), so the horizontal move clears everything printed near it by at least ``lift_mm``.
    The first path is approached from above its start. The vertical legs cannot clear material
    printed *over* e or s: such points (material of an earlier path within the clearance radius
    across the axis and higher than the point by more than ``max(h, distance across / tan(c))``,
    the nozzle's cone of half-angle c = ``nozzle_cone_deg``) are ``Toolpath.under_printed`` and
    :func:`organize` logs a warning
    with their count and the first of them; a vertical nozzle cannot print them at all.
Per point
    Surface normal n; up vector u = unit(n x t) oriented along g (the in-surface direction across
    the bead towards the next layer); tool axis z = u turned towards the build axis by
    ``tool_blend`` (0: u, 1: the axis) and then to at most ``max_tilt_deg`` from the axis; frame
    x = t projected orthogonal to z, y = z x x (orthonormal to 1e-12); overhang = angle(u, axis).
    Layer height: the effective layer height of :func:`igl_slicer.metrics.effective_layer_height`;
    where it finds no crossing, the distance to the supporting point. Supporting point: the closest
    point on the layer below (the previous layer, and through partial layers back to the last full
    one). First layer (and points more than ``3 h`` from anything below): the bed is the plane
    across the axis ``first_layer_height_mm`` (default: the target h) below the lowest first-layer
    point; a curve whose lowest point is within h of the lowest first-layer point rests on the bed
    (supporting point: the foot of p on the bed plane, layer height: the distance along -axis to
    it); a curve higher up rests on a previous segment, modelled as the loop itself moved down by
    ``first_layer_height_mm`` (supporting point p - h a, layer height h).
    Speed: ``"section"`` keeps the bead's cross-section for a constant volume flow: v = v_ref h_ref /
    h clamped to [v_min, v_max], flow = v h / (v_ref h_ref) (1 unless clamped); ``"flow"`` keeps
    v = v_ref and scales the flow h / h_ref. h_ref is the target layer height. Extruder: on for the
    move from a point to the next, off on the last point of every path (compas_slicer's toggle).
    Wait time: ``wait_time_s`` on the first point of every layer's first path. Blend radius:
    ``blend_radius_mm`` (default spacing / 2) inside paths, 0 on their first and last points.
All lengths of a Toolpath are in the mesh's units (``units``); speeds in mm/s.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ConfigError, SlicerInputError, SlicesFileError, first_indices
from ..mesh import Mesh, axis_vector, mm_per_unit
from ..metrics import effective_layer_height, with_surface_normals
from ..model import Curve, Layer, Slices, closest_on_polylines, unit_rows
from ..slices import MAX_LAYER_HEIGHT_MM

log = logging.getLogger(__name__)

__all__ = ["BuildVolumeError", "NonFiniteToolpathError", "Toolpath", "ToolpathOptions", "organize", "plane_basis",
           "require_finite"]

ORDERS = ("layers", "branches")
DIRECTIONS = ("ccw", "cw")
SPEED_MODES = ("section", "flow")


class NonFiniteToolpathError(SlicerInputError):
    """A toolpath value a writer would write is NaN or infinite (or, for G-code, beyond any machine):
    the toolpath was organised from an absurd layer height or option. No writer writes such a file."""


class BuildVolumeError(SlicerInputError):
    """A G-code move lies outside the printer profile's ``printer.build_volume_mm``."""


def require_finite(tp: Toolpath, arrays: dict, writer: str, *, per: str = "point", limit: float | None = None,
                   unit: str = "") -> None:
    """Raise :class:`NonFiniteToolpathError` when a row of one of ``arrays`` (name -> (r,) or (r, k)) is not
    finite, or (``limit``) has a value beyond +-limit. ``per`` says what a row is: ``"point"`` (rows are
    the toolpath's points: the message names the path and layer) or another word (rows are counted only)."""
    for name, A in arrays.items():
        A = np.asarray(A, dtype=np.float64)
        rows = A.reshape(A.shape[0], -1) if A.ndim else A.reshape(1, 1)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(rows).all(axis=1)
            if limit is not None:
                bad |= (np.abs(rows) > limit).any(axis=1)
        if not bad.any():
            continue
        i = int(np.flatnonzero(bad)[0])
        where = f"{per} {i}"
        if per == "point" and i < tp.n_points:
            j = int(tp.path[i])
            where = f"point {i} (point {i - int(tp.path_start[j])} of path {j}, slices layer {int(tp.layer[i])})"
        value = rows[i][~np.isfinite(rows[i])] if not np.isfinite(rows[i]).all() else rows[i][np.abs(rows[i]) > limit]
        what = "is not finite" if not np.isfinite(rows[i]).all() else f"exceeds {limit:g}{unit} in magnitude"
        h_mm = tp.layer_height_target * tp.mm_per_unit
        raise NonFiniteToolpathError(
            f"{writer}: {name} {what} ({float(value[0])!r}) at {int(bad.sum())} of {len(rows)} {per}s, "
            f"first at {where}, {per}s {first_indices(bad)}; the toolpath comes from an absurd layer height "
            f"({h_mm:g} mm) or toolpath option (lift {tp.lift * tp.mm_per_unit:g} mm): fix the slices file's layer_height, "
            f"pass layer_height_mm (CLI: --layer-height) or fix the option; nothing was written")


#: largest toolpath length (mm) or speed (mm/s) an option may take: 100 m, or 100 m/s
MAX_OPTION = 1e5


#: most print points a toolpath may have (each costs a few hundred bytes through the organiser):
#: 1e7 is a 5 km path at 0.5 mm; more is a spacing or layer height in the wrong units
MAX_PRINT_POINTS = 10_000_000


#: the options that are words, not numbers
_TEXT_OPTIONS = ("direction", "order", "speed_mode")


def _positive_or_none(name, value):
    unit = "mm/s" if name.endswith("_mm_s") else "mm"
    if value is not None and not (math.isfinite(value) and 0 < value <= MAX_OPTION):
        raise ConfigError(f"toolpath.{name} = {value!r} must be a positive number of {unit} up to {MAX_OPTION:g} "
                          "(or unset)")


@dataclass(frozen=True)
class ToolpathOptions:
    """How :func:`organize` orders and annotates a layer set (lengths in mm, speeds in mm/s).

    ``None`` lengths derive from the slices' target layer height h: spacing h, seam_follow 4 h,
    link_distance 2 h, lift 2 h, clearance_radius 3 spacing, first_layer_height h, blend radius
    spacing / 2.
    """

    spacing_mm: float | None = None
    direction: str = "ccw"
    seam_angle_deg: float = 180.0
    seam_follow_mm: float | None = None
    order: str = "layers"
    clearance_height_mm: float = 50.0
    link_distance_mm: float | None = None
    clearance_radius_mm: float | None = None
    lift_mm: float | None = None
    tool_blend: float = 0.0
    max_tilt_deg: float = 45.0
    speed_mode: str = "section"
    speed_mm_s: float = 30.0
    speed_min_mm_s: float = 5.0
    speed_max_mm_s: float = 120.0
    travel_speed_mm_s: float = 100.0
    wait_time_s: float = 0.0
    blend_radius_mm: float | None = None
    first_layer_height_mm: float | None = None
    max_overhang_deg: float = 60.0
    nozzle_cone_deg: float = 45.0

    def __post_init__(self):
        for f in fields(self):  # numbers of any real type (numpy scalars too) become floats first
            value = getattr(self, f.name)
            if f.name in _TEXT_OPTIONS or (value is None and f.default is None):
                continue
            if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
                raise ConfigError(f"toolpath.{f.name} = {value!r} must be a number"
                                  + (" (or unset)" if f.default is None else ""))
            object.__setattr__(self, f.name, float(value))
        if self.direction not in DIRECTIONS:
            raise ConfigError(f"toolpath.direction = {self.direction!r}: use one of {', '.join(DIRECTIONS)}")
        if self.order not in ORDERS:
            raise ConfigError(f"toolpath.order = {self.order!r}: use one of {', '.join(ORDERS)}")
        if self.speed_mode not in SPEED_MODES:
            raise ConfigError(f"toolpath.speed_mode = {self.speed_mode!r}: use one of {', '.join(SPEED_MODES)}")
        for name in ("spacing_mm", "seam_follow_mm", "link_distance_mm", "clearance_radius_mm", "lift_mm",
                     "first_layer_height_mm"):
            _positive_or_none(name, getattr(self, name))
        for name in ("clearance_height_mm", "speed_mm_s", "speed_min_mm_s", "speed_max_mm_s", "travel_speed_mm_s"):
            _positive_or_none(name, getattr(self, name))
        if self.blend_radius_mm is not None and not (math.isfinite(self.blend_radius_mm) and self.blend_radius_mm >= 0):
            raise ConfigError(f"toolpath.blend_radius_mm = {self.blend_radius_mm!r} must be >= 0")
        if not (math.isfinite(self.wait_time_s) and self.wait_time_s >= 0):
            raise ConfigError(f"toolpath.wait_time_s = {self.wait_time_s!r} must be >= 0 seconds")
        if not 0.0 <= self.tool_blend <= 1.0:
            raise ConfigError(f"toolpath.tool_blend = {self.tool_blend!r} must be in [0, 1]")
        if not 0.0 <= self.max_tilt_deg <= 180.0:
            raise ConfigError(f"toolpath.max_tilt_deg = {self.max_tilt_deg!r} must be in [0, 180] degrees")
        if not 0.0 < self.max_overhang_deg <= 180.0:
            raise ConfigError(f"toolpath.max_overhang_deg = {self.max_overhang_deg!r} must be in (0, 180] degrees")
        if not 0.0 < self.nozzle_cone_deg < 90.0:
            raise ConfigError(f"toolpath.nozzle_cone_deg = {self.nozzle_cone_deg!r} must be in (0, 90) degrees: the "
                              "half-angle of the nozzle's body around the axis above its tip")
        if not math.isfinite(self.seam_angle_deg):
            raise ConfigError(f"toolpath.seam_angle_deg = {self.seam_angle_deg!r} must be a finite angle")
        if self.speed_min_mm_s > self.speed_max_mm_s:
            raise ConfigError(f"toolpath.speed_min_mm_s = {self.speed_min_mm_s} exceeds speed_max_mm_s = "
                              f"{self.speed_max_mm_s}")

    def replace(self, **changes) -> ToolpathOptions:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ToolpathOptions:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown toolpath option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**data)


@dataclass(frozen=True, eq=False)
class Toolpath:
    """Ordered paths with per-point arrays and the travel moves between them.

    Per point (n rows, print order; a closed path repeats its first point at its end):
    ``points``, ``normals`` (surface), ``up`` (in-surface up vector u), ``zaxis`` (tool axis),
    ``xaxis``, ``yaxis`` (frame), ``tangents``, ``layer_height``, ``support`` (supporting point),
    ``support_distance``, ``overhang_deg``, ``speed`` (mm/s), ``flow`` (relative volume flow),
    ``extrude`` (on for the move to the next point), ``wait_time`` (s), ``blend_radius``,
    ``layer`` (position of the point's layer in ``Slices.layers``), ``path`` (path index).
    Per path (m): ``path_start`` (m + 1 offsets into the point arrays), ``path_layer``,
    ``path_curve`` (index in its layer), ``path_closed``, ``path_partial``, ``path_branch``
    (branch id: chains of curves each resting on the one below alone, numbered in layer order).
    ``under_printed`` (n,) bool: material of an earlier path lies over the point (see
    :func:`under_printed`): a vertical nozzle cannot reach it, and the travel into or out of its path
    passes through printed beads there.
    ``travels[j]`` (k, 3) waypoints leading into path j (from the end of path j - 1; for j = 0 from
    above its start), ``travel_height[j]`` the safe height along the axis. Lengths in ``units``.
    """

    points: np.ndarray
    normals: np.ndarray
    up: np.ndarray
    zaxis: np.ndarray
    xaxis: np.ndarray
    yaxis: np.ndarray
    tangents: np.ndarray
    layer_height: np.ndarray
    support: np.ndarray
    support_distance: np.ndarray
    overhang_deg: np.ndarray
    speed: np.ndarray
    flow: np.ndarray
    extrude: np.ndarray
    wait_time: np.ndarray
    blend_radius: np.ndarray
    layer: np.ndarray
    path: np.ndarray
    path_start: np.ndarray
    path_layer: np.ndarray
    path_curve: np.ndarray
    path_closed: np.ndarray
    path_partial: np.ndarray
    path_branch: np.ndarray
    under_printed: np.ndarray
    travels: tuple
    travel_height: np.ndarray
    units: str = "mm"
    axis: tuple = (0.0, 0.0, 1.0)
    layer_height_target: float = 15.0
    bed_height: float = 0.0
    clearance_radius: float = 1.0
    lift: float = 1.0
    options: ToolpathOptions = field(default_factory=ToolpathOptions)
    source: dict | None = None
    config: dict | None = None

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_paths(self) -> int:
        return int(self.path_start.shape[0] - 1)

    @property
    def mm_per_unit(self) -> float:
        return mm_per_unit(self.units)

    def __repr__(self) -> str:
        return (f"Toolpath({self.n_points} points, {self.n_paths} paths, {len(self.travels)} travels, "
                f"units {self.units!r}, order {self.options.order!r})")

    @property
    def travel(self) -> np.ndarray:
        """(n,) bool: True on the first point of every path (reached by a travel move)."""
        t = np.zeros(self.n_points, dtype=bool)
        t[self.path_start[:-1]] = True
        return t

    @property
    def seams(self) -> np.ndarray:
        """Indices of the first points of the closed paths (the seams)."""
        return self.path_start[:-1][self.path_closed]

    def path_slice(self, j: int) -> slice:
        return slice(int(self.path_start[j]), int(self.path_start[j + 1]))

    def paths(self) -> Iterator[slice]:
        """Slices of the per-point arrays, one per path, in print order."""
        for j in range(self.n_paths):
            yield self.path_slice(j)

    @property
    def travel_straight(self) -> np.ndarray:
        """(m - 1,) straight distance from the end of each path to the start of the next."""
        ends = self.points[self.path_start[1:-1] - 1]
        starts = self.points[self.path_start[1:-1]]
        return np.linalg.norm(starts - ends, axis=1)

    @property
    def travel_lengths(self) -> np.ndarray:
        """(m - 1,) length of the lifted travel moves between consecutive paths."""
        return np.array([float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) for w in self.travels[1:]])

    @property
    def print_length(self) -> float:
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return float(seg[self.extrude[:-1]].sum())

    def summary(self) -> dict:
        """Counts and lengths in mm (for tables and benchmarks)."""
        u = self.mm_per_unit
        straight = self.travel_straight * u
        lifted = self.travel_lengths * u
        return {
            "points": self.n_points,
            "paths": self.n_paths,
            "layers": int(len(np.unique(self.path_layer))),
            "travels": int(max(self.n_paths - 1, 0)),
            "print_length_mm": self.print_length * u,
            "travel_median_mm": float(np.median(straight)) if straight.size else 0.0,
            "travel_total_mm": float(straight.sum()),
            "travel_lifted_total_mm": float(lifted.sum()),
            "layer_height_min_mm": float(self.layer_height.min() * u) if self.n_points else 0.0,
            "layer_height_max_mm": float(self.layer_height.max() * u) if self.n_points else 0.0,
            "overhang_max_deg": float(self.overhang_deg.max()) if self.n_points else 0.0,
            "points_under_printed": int(self.under_printed.sum()),
        }


# ============================================================================ geometry helpers
def plane_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (e1, e2) across the axis ``a`` with e1 x e2 = a; e1 is the projection of
    x (of y when ``a`` is nearly x), so for a = +z they are x and y."""
    a = np.asarray(a, dtype=np.float64)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ a) * a
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def _cum(P: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])


def _interp_rows(s: np.ndarray, cum: np.ndarray, X: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(s, cum, X[:, k]) for k in range(X.shape[1])], axis=1)


def _closest_param(P: np.ndarray, target: np.ndarray, across: np.ndarray) -> float:
    """Arc-length parameter (on the 3-D polyline P) of its point nearest ``target`` across the axis."""
    A = P[:-1] @ across
    D = P[1:] @ across - A
    dd = np.einsum("ij,ij->i", D, D)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.clip(np.where(dd > 0, np.einsum("ij,ij->i", target @ across - A, D) / dd, 0.0), 0.0, 1.0)
    dist = np.linalg.norm(A + lam[:, None] * D - target @ across, axis=1)
    j = int(np.argmin(dist))
    seg = np.linalg.norm(P[j + 1] - P[j])
    return float(_cum(P)[j] + lam[j] * seg)


def _resample(c: Curve, spacing: float, start: float) -> tuple[np.ndarray, np.ndarray]:
    """Points and unit normals of ``c`` resampled uniformly in arc length from parameter ``start``."""
    P, N = c.points, c.normals
    cum = _cum(P)
    L = cum[-1]
    if L <= 0:
        return P[:1].repeat(2, axis=0), N[:1].repeat(2, axis=0)
    if c.closed:
        n = max(3, int(math.ceil(L / spacing - 1e-9)))
        s = (start + L * np.arange(n + 1) / n) % L
        s[-1] = s[0]
    else:
        n = max(1, int(math.ceil(L / spacing - 1e-9)))
        s = L * np.arange(n + 1) / n
    Q = _interp_rows(s, cum, P)
    M = unit_rows(_interp_rows(s, cum, N))
    if c.closed:
        Q[-1], M[-1] = Q[0], M[0]
    return Q, M


def _reverse(c: Curve) -> Curve:
    faces = None if c.faces is None else c.faces[::-1]
    return c.replace(points=c.points[::-1], normals=c.normals[::-1], faces=faces)


def _lengths_weights(P: np.ndarray) -> np.ndarray:
    """Per point the half length of its adjacent segments (arc-length weights)."""
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    w = np.zeros(len(P))
    w[:-1] += seg / 2
    w[1:] += seg / 2
    return w


def _below_sets(layers) -> list[list[int]]:
    """For each layer position, the positions of the layers it rests on: the previous one and, while
    that is partial, further back to the last full layer."""
    out = []
    for k in range(len(layers)):
        below = []
        j = k - 1
        while j >= 0:
            below.append(j)
            if not layers[j].partial:
                break
            j -= 1
        out.append(below)
    return out


# ============================================================================ the steps
def _orient(layers: list[list[Curve]], a: np.ndarray, ccw: bool) -> list[list[Curve]]:
    """Every curve running the same way round (module docstring, "Direction")."""
    out = []
    for k, curves in enumerate(layers):
        polys_up = [c.points for c in layers[k + 1]] if k + 1 < len(layers) else []
        polys_dn = [c.points for c in layers[k - 1]] if k > 0 else []
        if not curves:
            out.append([])
            continue
        sizes = [c.n_points for c in curves]
        P = np.concatenate([c.points for c in curves])
        G = np.zeros_like(P)
        if polys_up:
            Q = closest_on_polylines(P, polys_up)[2]
            G += unit_rows(Q - P)
        if polys_dn:
            Q = closest_on_polylines(P, polys_dn)[2]
            G += unit_rows(P - Q)
        oriented = []
        for c, g in zip(curves, np.split(G, np.cumsum(sizes)[:-1])):
            B = np.cross(c.normals, c.tangents)
            w = _lengths_weights(c.points)
            s = float(np.sum(w * np.einsum("ij,ij->i", g, B)))
            if abs(s) <= 1e-9 * max(c.length, 1e-300):  # no neighbour layers: the build axis
                s = float(np.sum(w * (B @ a)))
            if (s < 0) == ccw:
                c = _reverse(c)
            oriented.append(c)
        out.append(oriented)
    return out


def _place_seams_and_resample(layers, a, spacing, seam_dir, follow) -> list[list[Curve]]:
    across = np.eye(3) - np.outer(a, a)
    prev_seams = np.zeros((0, 3))
    out = []
    for curves in layers:
        new, seams = [], []
        for c in curves:
            start = 0.0
            if c.closed:
                P = c.points
                target = None
                if prev_seams.shape[0]:
                    flat = P[:-1] @ across
                    d, _ = cKDTree(flat).query(prev_seams @ across)
                    # distance from each previous seam to the curve (to its samples; refined below)
                    i = int(np.argmin(d))
                    if d[i] <= follow + spacing:
                        target = prev_seams[i]
                if target is None:
                    score = P[:-1] @ seam_dir
                    target = P[int(np.argmax(score))]
                start = _closest_param(P, target, across)
            Q, M = _resample(c, spacing, start)
            new.append(Curve(Q, M, c.closed, None, c.component))
            if c.closed:
                seams.append(Q[0])
        out.append(new)
        if seams:
            prev_seams = np.array(seams)
    return out


def _order_layers(layers) -> list[tuple[int, int]]:
    order, nozzle = [], None
    for k, curves in enumerate(layers):
        todo = list(range(len(curves)))
        while todo:
            if nozzle is None:
                pick = 0
            else:
                starts = np.array([curves[i].points[0] for i in todo])
                pick = int(np.argmin(np.linalg.norm(starts - nozzle, axis=1)))
            i = todo.pop(pick)
            order.append((k, i))
            nozzle = curves[i].points[-1]
    return order


def _link(layers, below, link) -> tuple[dict, dict]:
    """Parents (the curves a curve rests on) and children of every curve ``(layer, index)``."""
    nodes = [(k, i) for k, curves in enumerate(layers) for i in range(len(curves))]
    parents: dict = {n: [] for n in nodes}
    children: dict = {n: [] for n in nodes}
    for k, curves in enumerate(layers):
        lower = [(j, i) for j in below[k] for i in range(len(layers[j]))]
        if not lower or not curves:
            continue
        polys = [layers[j][i].points for j, i in lower]
        for i, c in enumerate(curves):
            d, which = closest_on_polylines(c.points, polys)[:2]
            for w in np.unique(which[d <= link]):
                parents[(k, i)].append(lower[int(w)])
                children[lower[int(w)]].append((k, i))
    return parents, children


def _continuation(n, parents, children):
    """The curve that continues ``n``'s branch: its only child, when that rests on ``n`` alone."""
    if len(children[n]) == 1:
        ch = children[n][0]
        if parents[ch] == [n]:
            return ch
    return None


def _branches(parents, children) -> dict:
    """Branch id of every curve: chains of continuations, numbered in layer order."""
    branch, next_id = {}, 0
    for n in sorted(parents):
        if n in branch:
            continue
        m = n
        while m is not None and m not in branch:
            branch[m] = next_id
            m = _continuation(m, parents, children)
        next_id += 1
    return branch


def _order_branches(layers, parents, children, a, clearance) -> list[tuple[int, int]]:
    nodes = list(parents)
    bottom = {n: float((layers[n[0]][n[1]].points @ a).min()) for n in nodes}
    top = {n: float((layers[n[0]][n[1]].points @ a).max()) for n in nodes}
    waiting = {n: len(parents[n]) for n in nodes}
    frontier = {n for n in nodes if waiting[n] == 0}
    order, current, nozzle = [], None, None
    while frontier:
        cont = None if current is None else _continuation(current, parents, children)
        if cont is not None and cont not in frontier:
            cont = None
        others = [bottom[f] for f in frontier if f != cont]
        if cont is not None and (not others or top[cont] - min(others) <= clearance):
            pick = cont
        else:
            def key(n):
                dist = 0.0 if nozzle is None else float(np.linalg.norm(layers[n[0]][n[1]].points[0] - nozzle))
                return (n[0], dist, n[1])
            pick = min(frontier, key=key)
        frontier.remove(pick)
        order.append(pick)
        current = pick
        nozzle = layers[pick[0]][pick[1]].points[-1]
        for ch in children[pick]:
            waiting[ch] -= 1
            if waiting[ch] == 0:
                frontier.add(ch)
    return order


def _supports(layers, below, a, h, h_first) -> tuple[list, list, float]:
    """Per layer, per curve: supporting points (s, 3) and distances (s,) (module docstring)."""
    first = [c.points for c in layers[0]] if layers else []
    z0 = min(float((P @ a).min()) for P in first) if first else 0.0
    bed = z0 - h_first
    sup, dist = [], []
    for k, curves in enumerate(layers):
        polys = [c.points for j in below[k] for c in layers[j]]
        S_l, D_l = [], []
        for c in curves:
            P = c.points
            if polys:
                found = closest_on_polylines(P, polys)
                D, S = found[0], found[2]
            else:
                D, S = np.full(len(P), np.inf), np.full_like(P, np.nan)
            far = ~(D <= 3.0 * h)
            if far.any():
                z = P @ a
                if float(z.min()) <= z0 + h:  # rests on the bed
                    Sb = P - (z - bed)[:, None] * a
                    Db = z - bed
                else:  # rests on a previous segment
                    Sb = P - h_first * a
                    Db = np.full(len(P), h_first)
                S = np.where(far[:, None], Sb, S)
                D = np.where(far, Db, D)
            S_l.append(S)
            D_l.append(D)
        sup.append(S_l)
        dist.append(D_l)
    return sup, dist, bed


def _travels(P, a, starts, r, lift) -> tuple[tuple, np.ndarray]:
    e1, e2 = plane_basis(a)
    flat = np.stack([P @ e1, P @ e2], axis=1)
    height = P @ a
    tree = cKDTree(flat)
    moves, safe = [], []
    m = len(starts) - 1
    for j in range(m):
        s = P[starts[j]]
        if j == 0:
            zs = float(height[starts[0]]) + lift
            moves.append(np.stack([s + (zs - s @ a) * a, s]))
            safe.append(zs)
            continue
        e = P[starts[j] - 1]
        fe, fs = flat[starts[j] - 1], flat[starts[j]]
        n = max(2, int(math.ceil(np.linalg.norm(fs - fe) / (r / 2))) + 1)
        samples = fe + np.linspace(0.0, 1.0, n)[:, None] * (fs - fe)
        hits = tree.query_ball_point(samples, r, return_sorted=False)
        idx = np.unique(np.concatenate([np.asarray(x, dtype=np.int64) for x in hits]))
        idx = idx[idx < starts[j]]  # printed already
        top = max(float(e @ a), float(s @ a), float(height[idx].max()) if idx.size else -np.inf)
        zs = top + lift
        moves.append(np.stack([e, e + (zs - e @ a) * a, s + (zs - s @ a) * a, s]))
        safe.append(zs)
    return tuple(moves), np.array(safe)


def under_printed(P: np.ndarray, a: np.ndarray, start: np.ndarray, radius: float, h: float,
                  cone_deg: float = 45.0) -> np.ndarray:
    """(n,) bool: points over which material of an earlier path lies, inside the nozzle's cone.

    Point p (row of ``P`` (n, 3), paths ``start`` offsets in print order) is under printed
    material when a point q of an earlier path lies within ``radius`` of p across the axis ``a``
    and higher along it than p by more than ``max(h, d / tan(cone_deg))``, d the distance across:
    the nozzle at p (its tip one layer height ``h`` above the bead, its body a cone of half-angle
    ``cone_deg`` widening upwards) would run through q's bead, and so would the vertical lift or
    descent of a travel at p.

    Two grids across the axis bound the answer from both sides with one sort each, whatever the
    number of layers stacked in a column (:func:`_earlier_max`): the highest earlier-path point in
    the 3 x 3 cells of size ``radius`` around p (no more than ``h`` above p: not under), and in
    p's own cell of size ``radius / 2`` (within ``radius / sqrt 2`` of p: more than
    ``max(h, radius / sqrt 2 / tan(cone_deg))`` above it is under). Only the points left between the two are
    checked exactly against the earlier points within ``radius``.
    """
    n = len(P)
    out = np.zeros(n, dtype=bool)
    if n == 0 or len(start) < 3:
        return out
    e1, e2 = plane_basis(a)
    flat = np.stack([P @ e1, P @ e2], axis=1)
    z = P @ a
    first = np.repeat(start[:-1], np.diff(start))  # a point sees the points before its path's first
    around = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=np.int64)
    near = _earlier_max(flat, z, first, radius, around)
    close = _earlier_max(flat, z, first, radius / 2.0, np.zeros((1, 2), dtype=np.int64))
    slope = 1.0 / math.tan(math.radians(cone_deg))  # height the cone needs per unit across
    out[close > z + max(h, radius / math.sqrt(2.0) * slope)] = True
    cand = np.flatnonzero((near > z + h) & ~out)
    if cand.size:
        tree = cKDTree(flat)
        sizes = tree.query_ball_point(flat[cand], radius, return_length=True)
        pairs = np.cumsum(sizes)
        # in chunks of about 2M candidate pairs: bounded memory however many layers a column holds
        cuts = np.unique(np.r_[0, np.searchsorted(pairs, np.arange(2_000_000, pairs[-1], 2_000_000)), cand.size])
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            chunk = cand[lo:hi]
            hits = tree.query_ball_point(flat[chunk], radius, return_sorted=False)
            q = np.fromiter(chain.from_iterable(hits), dtype=np.int64, count=int(sizes[lo:hi].sum()))
            p = np.repeat(chunk, sizes[lo:hi])
            d = np.linalg.norm(flat[q] - flat[p], axis=1)
            out[p[(q < first[p]) & (z[q] - z[p] > np.maximum(h, d * slope))]] = True
    return out


def _earlier_max(flat: np.ndarray, z: np.ndarray, first: np.ndarray, size: float, offsets: np.ndarray) -> np.ndarray:
    """(n,) per point, the largest ``z`` of the points before ``first`` (its path's first point)
    that lie in the grid cells ``offsets`` (k, 2) around its own cell (cells of ``size`` across the
    axis); ``-inf`` if there is none.

    The points (sources, at their index) and their cell queries (at their path's start) are sorted
    by cell, then time, a query before a source at the same time; a running maximum over the sorted
    sources, each cell shifted above every earlier one, then gives each query the highest source
    printed before it in that cell, for all cells in one pass.
    """
    n, k = len(z), len(offsets)
    cell = np.floor((flat - flat.min(axis=0)) / size).astype(np.int64) + 1  # >= 1: neighbours stay >= 0
    width = int(cell[:, 1].max()) + 2
    q_cell = (cell[None, :, :] + offsets[:, None, :]).reshape(-1, 2)
    keys = np.concatenate([cell[:, 0] * width + cell[:, 1], q_cell[:, 0] * width + q_cell[:, 1]])
    times = np.concatenate([np.arange(n), np.tile(first, k)])
    is_source = np.concatenate([np.ones(n, dtype=np.int8), np.zeros(k * n, dtype=np.int8)])
    order = np.argsort((keys * (n + 1) + times) * 2 + is_source, kind="stable")  # one int64 key
    sorted_keys = keys[order]
    segment = np.cumsum(np.r_[0, sorted_keys[1:] != sorted_keys[:-1]])
    span = 2.0 * (float(z.max() - z.min()) + 1.0)
    base = segment * span  # shifts each cell above every earlier one: one running maximum for all
    zs = np.concatenate([z - z.min(), np.zeros(k * n)])[order]
    src = is_source[order] == 1
    best = np.maximum.accumulate(np.where(src, base + zs, base - 1.0)) - base  # < 0: no source yet
    got = np.full(k * n, -np.inf)
    got[order[~src] - n] = np.where(best[~src] >= 0.0, best[~src], -np.inf)
    return got.reshape(k, n).max(axis=0) + z.min()


def _tool_axis(U, a, blend, max_tilt) -> np.ndarray:
    cos_t = np.clip(U @ a, -1.0, 1.0)
    theta = np.arccos(cos_t)
    target = np.minimum((1.0 - blend) * theta, np.radians(max_tilt))
    W = U - cos_t[:, None] * a
    wn = np.linalg.norm(W, axis=1)
    W = np.where(wn[:, None] > 1e-12, W / np.maximum(wn, 1e-300)[:, None], 0.0)
    Z = np.cos(target)[:, None] * a + np.sin(target)[:, None] * W
    return unit_rows(Z)


def _frames(T, Z, N) -> tuple[np.ndarray, np.ndarray]:
    X = T - np.einsum("ij,ij->i", T, Z)[:, None] * Z
    bad = np.linalg.norm(X, axis=1) < 1e-9
    if bad.any():  # travel direction along the tool axis: use the normal
        Y = N[bad] - np.einsum("ij,ij->i", N[bad], Z[bad])[:, None] * Z[bad]
        X[bad] = Y
    X = unit_rows(X)
    Y = np.cross(Z, X)
    return X, unit_rows(Y)


# ============================================================================ the front
def as_options(options) -> ToolpathOptions:
    """``options`` as :class:`ToolpathOptions`: ``None`` gives the defaults, a mapping its fields
    (``{"spacing_mm": 1}``); an unknown key or anything else is a :class:`ConfigError`."""
    if options is None:
        return ToolpathOptions()
    if isinstance(options, ToolpathOptions):
        return options
    if isinstance(options, Mapping):
        known = {f.name for f in fields(ToolpathOptions)}
        unknown = sorted(str(k) for k in options if k not in known)
        if unknown:
            raise ConfigError(f"unknown toolpath option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return ToolpathOptions(**options)
    raise ConfigError(f"toolpath options must be ToolpathOptions (or a dict of its fields), got {type(options).__name__}")


def _check_point_count(curves, spacing: float, u: float) -> None:
    """A :class:`ConfigError` before resampling if the path at ``spacing`` (mesh units) would take
    more than :data:`MAX_PRINT_POINTS` points (a tiny spacing or layer height would fill memory)."""
    length = float(sum(np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum() for layer in curves for c in layer))
    n = length / spacing
    if n > MAX_PRINT_POINTS:
        raise ConfigError(
            f"the toolpath would have about {n:.3g} print points ({length * u:.6g} mm of path at a spacing of "
            f"{spacing * u:.3g} mm), more than {MAX_PRINT_POINTS:.0e}: raise the spacing (toolpath.spacing_mm, CLI "
            "--spacing, in mm; by default the layer height) or check the layer height and the units"
        )


def _layer_height_mm(slices: Slices, override: float | None) -> float:
    """The target layer height in mm: ``override`` or the slices'; checked (module docstring of
    :mod:`igl_slicer.slices` for the bound, and against the extent of the layers)."""
    if override is not None:
        ok = isinstance(override, (int, float, np.floating)) and not isinstance(override, bool)
        if not (ok and math.isfinite(override) and 0 < override <= MAX_LAYER_HEIGHT_MM):
            raise ConfigError(f"layer_height_mm = {override!r} must be a positive number of mm, at most "
                              f"{MAX_LAYER_HEIGHT_MM:g} (CLI: --layer-height)")
        h_mm, source, err = float(override), "layer_height_mm", ConfigError
    else:
        h_mm, source, err = slices.layer_height_mm, "the slices' layer height", SlicesFileError
        if h_mm is None or (isinstance(h_mm, float) and math.isnan(h_mm)):
            raise SlicesFileError("the slices file gives no layer height (a file of another slicer?): pass "
                                  "layer_height_mm (CLI: --layer-height) with the layer height in mm")
        if not (math.isfinite(h_mm) and 0 < h_mm <= MAX_LAYER_HEIGHT_MM):
            raise SlicesFileError(f"the slices' layer height {h_mm!r} mm must be a positive number of mm, at most "
                                  f"{MAX_LAYER_HEIGHT_MM:g}: pass layer_height_mm (CLI: --layer-height)")
    # A layer is one bead on the part: a bead taller than the whole part (the diagonal of the bounding
    # box of every point) is a wrong file or a unit slip, and its lifts and volumes leave the machine.
    P = np.concatenate([c.points for layer in slices.layers for c in layer])
    extent_mm = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0))) * mm_per_unit(slices.units)
    if extent_mm > 0 and h_mm > extent_mm:
        raise err(f"{source} {h_mm:g} mm exceeds the extent of the layers themselves ({extent_mm:.6g} mm, the "
                  f"diagonal of their bounding box, units {slices.units}): a layer is one bead of the part; "
                  f"check the units or pass a plausible layer_height_mm (CLI: --layer-height)")
    return h_mm


def organize(slices: Slices, mesh: Mesh | None = None, options: ToolpathOptions | None = None, *,
             layer_height_mm: float | None = None) -> Toolpath:
    """Order, resample and annotate a layer set into a :class:`Toolpath` (module docstring).

    Parameters
    ----------
    slices : Slices
        In print order (the pipeline's result or :func:`igl_slicer.slices.read_slices`).
    mesh : Mesh, optional
        Needed only when some curves carry no normals (they are taken from the mesh).
    options : ToolpathOptions, optional
    layer_height_mm : float, optional
        The target layer height h in mm (``None``: the slices'). Needed for layers of another
        slicer, whose file gives none (:class:`~igl_slicer.errors.SlicesFileError` without it).
        At most :data:`igl_slicer.slices.MAX_LAYER_HEIGHT_MM` and the extent of the layers.
    """
    opt = as_options(options)
    if not slices.layers or not any(len(layer) for layer in slices.layers):
        raise ConfigError("the slices have no curves to organise into a toolpath")
    h_mm = _layer_height_mm(slices, layer_height_mm)
    u = mm_per_unit(slices.units)
    a = axis_vector(slices.axis)
    h = h_mm / u
    spacing = (opt.spacing_mm if opt.spacing_mm is not None else h_mm) / u
    follow = (opt.seam_follow_mm / u) if opt.seam_follow_mm is not None else 4.0 * h
    link = (opt.link_distance_mm / u) if opt.link_distance_mm is not None else 2.0 * h
    radius = (opt.clearance_radius_mm / u) if opt.clearance_radius_mm is not None else 3.0 * spacing
    lift = (opt.lift_mm / u) if opt.lift_mm is not None else 2.0 * h
    h_first = (opt.first_layer_height_mm / u) if opt.first_layer_height_mm is not None else h
    blend = (opt.blend_radius_mm / u) if opt.blend_radius_mm is not None else spacing / 2

    layers: tuple[Layer, ...] = slices.layers
    if any(not np.any(c.normals) for layer in layers for c in layer):
        if mesh is None:
            raise ConfigError("some curves carry no surface normals; pass the mesh so they can be taken from it")
        layers = with_surface_normals(layers, mesh)
    curves = [list(layer.curves) for layer in layers]
    _check_point_count(curves, spacing, u)
    curves = _orient(curves, a, opt.direction == "ccw")
    e1, e2 = plane_basis(a)
    ang = math.radians(opt.seam_angle_deg)
    seam_dir = math.cos(ang) * e1 + math.sin(ang) * e2
    curves = _place_seams_and_resample(curves, a, spacing, seam_dir, follow)
    below = _below_sets(layers)

    parents, children = _link(curves, below, link)
    branch = _branches(parents, children)
    if opt.order == "layers":
        order = _order_layers(curves)
    else:
        order = _order_branches(curves, parents, children, a, opt.clearance_height_mm / u)

    # per-point quantities on the resampled layers (in layer order), gathered in print order
    heff = effective_layer_height([Layer(k, lay.level, tuple(cs), lay.partial) for k, (lay, cs) in
                                   enumerate(zip(layers, curves))], h)
    sup, sdist, bed = _supports(curves, below, a, h, h_first)

    sizes = [curves[k][i].n_points for k, i in order]
    start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    P = np.concatenate([curves[k][i].points for k, i in order])
    N = np.concatenate([curves[k][i].normals for k, i in order])
    T = np.concatenate([curves[k][i].tangents for k, i in order])
    H = np.concatenate([heff[k][i] for k, i in order])
    S = np.concatenate([sup[k][i] for k, i in order])
    D = np.concatenate([sdist[k][i] for k, i in order])
    H = np.where(np.isfinite(H) & (H > 0), H, D)
    H = np.where(np.isfinite(H) & (H > 0), H, h)
    layer_of = np.repeat([k for k, _ in order], sizes).astype(np.int64)
    path_of = np.repeat(np.arange(len(order)), sizes).astype(np.int64)

    sign = 1.0 if opt.direction == "ccw" else -1.0
    U = unit_rows(sign * np.cross(N, T))
    none = np.linalg.norm(U, axis=1) < 0.5
    if none.any():
        U[none] = a
    overhang = np.degrees(np.arccos(np.clip(U @ a, -1.0, 1.0)))
    Z = _tool_axis(U, a, opt.tool_blend, opt.max_tilt_deg)
    X, Y = _frames(T, Z, N)

    h_ref_mm = h_mm
    H_mm = H * u
    if opt.speed_mode == "section":
        V = np.clip(opt.speed_mm_s * h_ref_mm / H_mm, opt.speed_min_mm_s, opt.speed_max_mm_s)
        flow = V * H_mm / (opt.speed_mm_s * h_ref_mm)
    else:
        V = np.full(len(P), float(opt.speed_mm_s))
        flow = H_mm / h_ref_mm
    extrude = np.ones(len(P), dtype=bool)
    extrude[start[1:] - 1] = False
    wait = np.zeros(len(P))
    first_of_layer = [j for j in range(len(order)) if j == 0 or order[j][0] != order[j - 1][0]]
    wait[start[first_of_layer]] = opt.wait_time_s
    br = np.full(len(P), blend)
    br[start[:-1]] = 0.0
    br[start[1:] - 1] = 0.0

    travels, safe = _travels(P, a, start, radius, lift)
    buried = under_printed(P, a, start, radius, h, opt.nozzle_cone_deg)
    if buried.any():
        i = int(np.flatnonzero(buried)[0])
        log.warning(
            "%d of %d print points (in %d of %d paths; the first in layer %d at %s mm) lie under material printed "
            "before them (within the clearance radius, inside the nozzle's %g-degree cone): a vertical nozzle "
            "cannot reach them and the travels there pass through printed beads; print them in another order "
            "(--order branches, a lower --clearance-height), with a tilted tool or along another build axis, or "
            "give the nozzle's own cone (--nozzle-cone)", int(buried.sum()), len(P), np.unique(path_of[buried]).size,
            len(order), int(layer_of[i]), np.array2string(P[i] * u, precision=1, separator=", "), opt.nozzle_cone_deg)
    arrays = dict(points=P, normals=N, up=U, zaxis=Z, xaxis=X, yaxis=Y, tangents=T, layer_height=H, support=S,
                  support_distance=D, overhang_deg=overhang, speed=V, flow=flow, extrude=extrude, wait_time=wait,
                  blend_radius=br, layer=layer_of, path=path_of, path_start=start,
                  path_layer=np.array([k for k, _ in order], dtype=np.int64),
                  path_curve=np.array([i for _, i in order], dtype=np.int64),
                  path_closed=np.array([curves[k][i].closed for k, i in order], dtype=bool),
                  path_partial=np.array([layers[k].partial for k, _ in order], dtype=bool),
                  path_branch=np.array([branch[n] for n in order], dtype=np.int64),
                  under_printed=buried, travel_height=safe)
    for v in arrays.values():
        v.setflags(write=False)
    tp = Toolpath(**arrays, travels=travels, units=slices.units, axis=tuple(float(x) for x in a),
                  layer_height_target=h, bed_height=bed, clearance_radius=radius, lift=lift, options=opt,
                  source=slices.mesh, config=slices.config)
    log.info("toolpath: %d points, %d paths, %d travels", tp.n_points, tp.n_paths, max(tp.n_paths - 1, 0))
    return tp

"""Boundary loops as lower and upper interfaces (paper sec. 2.1.2-2.1.3, eq. 11-14).

Every loop's mean position along the build axis (eq. 12) is compared with the range of loop means:
a loop within ``delta`` of the highest mean is an upper interface (eq. 13, rule ``top``), within
``delta`` of the lowest a lower interface (eq. 14, rule ``bottom``). A loop in the middle range is
decided by the ``middle`` rule:

``printable`` (default)
    A lower interface is a loop a print can *start* on: the surface leaves it upwards, within
    ``max_rise_deg`` (45) of +axis, and nothing of the part lies directly below it. The *rise* of
    a loop is the length-weighted mean, over its edges, of the angle between +axis and the inward
    conormal (the direction in the surface, perpendicular to the edge, into the surface): 0 for
    the bottom cut of a vertical tube, 90 for a flange rim or a side outlet, 180 for a top cut.
    *Below* is measured by casting a ray from every loop vertex along -axis against the mesh
    (``mesh.aabb``); hits within two rings of the loop or closer than two mean edge lengths are
    the loop's own neighbourhood and ignored (a ray that grazes a wall lying exactly below the
    loop's own wall, i.e. in the plane of its facets, may miss it). The loop is lower iff ``rise < max_rise_deg`` and
    at most ``max_below_fraction`` (5 %) of its rays hit the part: a staggered bottom cut of a
    chord (it rests on the segment below) is lower; a flange rim, a sideways outlet, a drooping
    arm's rim and a staggered top cut are upper. ``margin`` is ``|rise - max_rise_deg|`` in
    degrees, or the fraction of rays that hit when the part below decided it.
``material``
    The side the surface leaves the loop towards: down (mean height of the interior neighbours
    below the loop's) is upper, otherwise lower. ``margin``: the mean height step to the interior
    neighbours over their mean distance (a slope in [0, 1]).
``geodesic``
    The paper's: the side of the geodesically nearest classified loop. ``margin``:
    ``|d_up - d_lo| / (d_up + d_lo)``.

For eq. 13-14 ``margin`` is the distance of the loop's mean height inside its band, over the
spread of loop means. Loops get stable ``id`` s: their position in a geometric order (mean height,
then the loop's first vertex in :attr:`Mesh.vertex_rank`), not libigl's order, which depends on
the vertex numbering; :attr:`Boundaries.loops` is in id order.

Overrides: ``lower=[ids]``, ``upper=[ids]`` and compas_slicer boundary files
``boundary_files=(LOW.json, HIGH.json)`` (each a JSON list of vertex indices). Every vertex of a
file must lie on a boundary loop; a loop is named by a file when any of its vertices is listed
(a loop is one interface and is never split; a partly listed loop is logged with its coverage).
Loops no override names keep the automatic side. A loop id that does not exist, a loop named both
lower and upper, or overrides that leave no lower or no upper loop are a :class:`BoundaryError`.

A part whose heights give one side only, its one loop (a dome, a cup, a vase with a base) or loops
all at one mean height (an arch on its feet, a table on its legs), has every loop on the side the
part lies on (``bottom`` below it, ``top`` above, margin unit ``part``); the single-distance and
planar fields slice it, the two-sided ones refuse it (:func:`igl_slicer.field.check_sides`).

A lower interface a print cannot start on (not rule ``bottom``, and rising steeper than
``max_rise_deg`` or with part of the surface below it) gets a ``logging.warning`` naming its id;
the messages are also kept in :attr:`Boundaries.warnings`.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .config import BoundaryConfig, MiddleRule, as_enum
from .errors import BoundaryError, first_indices
from .files import read_regular_file
from .mesh import Mesh, axis_vector
from .tolerances import TOL

log = logging.getLogger(__name__)

LOWER, UPPER = "lower", "upper"
#: which rule decided a loop's side
BOTTOM, TOP, PRINTABLE, MATERIAL, GEODESIC, OVERRIDE = "bottom", "top", "printable", "material", "geodesic", "override"
MIDDLE_RULES = (PRINTABLE, MATERIAL, GEODESIC)


@dataclass(frozen=True, eq=False)  # identity equality: it holds an array
class BoundaryLoop:
    """One boundary loop: ordered vertex indices, its side and its mean height (mesh units).

    ``id`` is the loop's position in the geometric order (module docstring); ``rule`` says what
    decided ``side`` (``bottom``/``top`` for eq. 14/13, ``printable``, ``material``, ``geodesic``
    or ``override``), ``margin`` how clearly (NaN for an override); ``rise_deg`` is the angle
    between +axis and the direction the surface leaves the loop, ``below_fraction`` the fraction of
    its vertices with part of the surface directly below them (``below``: more than the rule's
    tolerance), ``printable`` whether a print can start on it (rule ``bottom``, or rising within
    the angle with nothing below).
    """

    vertices: np.ndarray
    side: str
    mean_height: float
    middle_range: bool = False  #: in the middle range of eq. 13-14: side set by the middle rule
    id: int = -1
    rule: str = ""
    margin: float = float("nan")
    rise_deg: float = float("nan")
    below_fraction: float = 0.0
    below: bool = False
    printable: bool = False
    centroid: tuple = ()
    #: "spread" (eq. 13/14), "deg" or "fraction" (printable), "slope", "relative"; "part" for the
    #: loops of a one-sided part (their distance from the part's mean height, over its extent)
    margin_unit: str = ""
    defect: str = ""  #: for a middle-range loop that is a crack or a pinhole, what it is (see :func:`loop_defect`)

    def __repr__(self) -> str:
        return (f"BoundaryLoop(id {self.id}, {self.side}, rule {self.rule}, {self.vertices.size} vertices, "
                f"mean height {self.mean_height:.6g})")


@dataclass(frozen=True, eq=False)  # identity equality: the fields hold arrays
class Boundaries:
    """All boundary loops of a mesh, classified, in id order. ``axis`` is the unit build axis."""

    loops: tuple[BoundaryLoop, ...]
    axis: np.ndarray
    warnings: tuple[str, ...] = ()

    def side_vertices(self, side: str) -> np.ndarray:
        """Sorted vertex indices of every loop on ``side`` (``"lower"`` or ``"upper"``)."""
        parts = [loop.vertices for loop in self.loops if loop.side == side]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)

    @property
    def lower(self) -> np.ndarray:
        return self.side_vertices(LOWER)

    @property
    def upper(self) -> np.ndarray:
        return self.side_vertices(UPPER)

    def loops_on(self, side: str) -> list[BoundaryLoop]:
        return [loop for loop in self.loops if loop.side == side]

    def __repr__(self) -> str:
        sides = ", ".join(f"{loop.id}: {loop.side}" for loop in self.loops)
        return f"Boundaries({len(self.loops)} loops {{{sides}}}, axis {np.round(self.axis, 6).tolist()})"

    def loop(self, loop_id: int) -> BoundaryLoop:
        """The loop with id ``loop_id``."""
        return self.loops[int(loop_id)]

    def to_dict(self) -> list[dict]:
        def num(x):
            return None if not math.isfinite(x) else round(float(x), 6)

        return [
            {"id": int(loop.id), "side": loop.side, "rule": loop.rule, "margin": num(loop.margin),
             "mean_height": float(loop.mean_height), "n_vertices": int(loop.vertices.size),
             "middle_range": bool(loop.middle_range), "rise_deg": num(loop.rise_deg),
             "below": bool(loop.below), "below_fraction": num(loop.below_fraction),
             "printable": bool(loop.printable), "centroid": [float(c) for c in loop.centroid],
             "margin_unit": loop.margin_unit, "defect": loop.defect}
            for loop in self.loops
        ]


def classify_boundaries(
    mesh: Mesh,
    axis="z",
    delta: float = 0.05,
    solver=None,
    middle: MiddleRule | str = MiddleRule.PRINTABLE,
    *,
    lower=(),
    upper=(),
    boundary_files=(),
    max_rise_deg: float = 45.0,
    max_below_fraction: float = 0.05,
) -> Boundaries:
    """Find and classify the boundary loops of ``mesh``.

    Parameters
    ----------
    mesh : Mesh
    axis : str or (3,) float
        Build axis (``"x"``, ``"y"``, ``"z"`` or a vector).
    delta : float
        Tolerance of eq. 13-14, a fraction of the spread of loop means, in (0, 0.5).
    solver : GeodesicSolver, optional
        Used only by the ``"geodesic"`` rule for middle-range loops; graph Dijkstra otherwise.
    middle : MiddleRule or {"printable", "material", "geodesic"}
        Rule for loops in the middle range (see the module docstring).
    lower, upper : sequence of int
        Loop ids forced to either side (overrides).
    boundary_files : (str, str), optional
        compas_slicer ``(LOW.json, HIGH.json)`` vertex lists; either may be ``""`` / ``None``.
    max_rise_deg, max_below_fraction : float
        Parameters of the printable rule.

    Returns
    -------
    Boundaries
        Loops in id order: a geometric order (by mean height, then by their lexicographically
        smallest vertex, where each loop starts; direction as libigl gives it), each with side,
        rule, margin and the printability facts.

    Raises
    ------
    BoundaryError
        No loop, or a bad override.
    """
    a = axis_vector(axis)
    middle = as_enum(MiddleRule, middle, "boundaries.middle").value
    # numbering-independent order: each loop starts at its first vertex in the geometric order
    # (Mesh.vertex_rank); loops are sorted by mean height (eq. 12, to 1e-9 of the diagonal), then
    # by that vertex. A loop's id is its position in this order.
    rk = mesh.vertex_rank
    loops = [np.roll(loop, -int(np.argmin(rk[loop]))) for loop in mesh.boundary_loops]
    quantum = 1e-9 * max(mesh.bbox_diagonal, 1e-300)
    loops.sort(key=lambda loop: (round(float((mesh.V[loop] @ a).mean()) / quantum), int(rk[loop[0]])))
    if not loops:
        raise BoundaryError(
            f"{mesh.name}: the mesh has no boundary loop; the method slices open surfaces: cut the part "
            "open where it meets the print bed or its neighbours"
        )
    heights = mesh.V @ a
    mu = np.array([heights[loop].mean() for loop in loops])  # eq. 12
    corners = _face_corners(mesh)
    rise = np.array([_rise_deg(mesh, loop, a, corners) for loop in loops])
    if len(loops) == 1:
        return _one_sided(mesh, loops, a, heights, mu, rise, _overrides(mesh, loops, lower, upper, boundary_files),
                          delta, max_rise_deg, max_below_fraction)
    lo, hi = mu.min(), mu.max()
    spread = hi - lo
    forced = _overrides(mesh, loops, lower, upper, boundary_files)
    up, down = (rise < 90.0 - ONE_SIDE_DEG).all(), (rise > 90.0 + ONE_SIDE_DEG).all()
    if not forced and (up or down):
        # the part rises from every loop (an arch on feet of slightly different heights, a table
        # on its legs), or hangs below every one: one side, whatever eq. 13-14 make of the heights
        return _one_sided(mesh, loops, a, heights, mu, rise, {}, delta, max_rise_deg, max_below_fraction,
                          side=LOWER if up else UPPER)
    flat = spread <= TOL.flat_spread * max(mesh.bbox_diagonal, TOL.tiny)
    if flat:
        if not forced:  # no height tells the sides apart: all on the side the part lies on (a flat ring)
            return _one_sided(mesh, loops, a, heights, mu, rise, {}, delta, max_rise_deg, max_below_fraction)
        log.info("all loops at one mean height: the overrides and the %s rule set the sides", middle)
        spread = 1.0  # for the margins below; the bands have zero width, so every loop is in the middle range
    n = len(loops)
    band = 0.0 if flat else delta * spread
    upper_band = mu > hi - band  # eq. 13
    lower_band = mu < lo + band  # eq. 14
    side = np.where(upper_band, UPPER, np.where(lower_band, LOWER, "")).astype(object)
    rule = np.where(upper_band, TOP, np.where(lower_band, BOTTOM, middle)).astype(object)
    margin = np.where(upper_band, (mu - (hi - band)) / spread, (lo + band - mu) / spread)
    below_fraction = _below_fractions(mesh, loops, a)
    blocked = below_fraction > max_below_fraction
    can_start = (rise < max_rise_deg) & ~blocked
    middle_loops = np.flatnonzero(side == "")
    in_middle = np.zeros(n, dtype=bool)
    in_middle[middle_loops] = True
    if middle_loops.size:
        if middle == GEODESIC:
            side, m = _assign_by_distance(mesh, loops, side, middle_loops, solver)
        elif middle == MATERIAL:
            side, m = _assign_by_material(mesh, loops, side, middle_loops, heights)
        else:
            side = side.copy()
            side[middle_loops] = np.where(can_start[middle_loops], LOWER, UPPER)
            m = np.where(blocked[middle_loops] & (rise[middle_loops] < max_rise_deg), below_fraction[middle_loops],
                         np.abs(rise[middle_loops] - max_rise_deg))
        margin[middle_loops] = m
        log.info("%d middle-range loop(s) assigned by the %s rule", middle_loops.size, middle)
    unit = np.where(in_middle, {PRINTABLE: "deg", MATERIAL: "slope", GEODESIC: "relative"}[middle], "spread").astype(object)
    if middle == PRINTABLE:
        unit[in_middle & blocked & (rise < max_rise_deg)] = "fraction"
    for j, s in forced.items():
        side[j], rule[j], margin[j], unit[j] = s, OVERRIDE, np.nan, ""
    n_lo, n_up = int(np.sum(side == LOWER)), int(np.sum(side == UPPER))
    if n_lo == 0 or n_up == 0:
        missing = LOWER if n_lo == 0 else UPPER
        raise BoundaryError(
            f"{mesh.name}: the overrides leave no {missing} loop ({n_lo} lower, {n_up} upper of {n} loops, "
            f"overridden ids {sorted(forced)}); name at least one loop {missing} "
            f"(--{missing} ID, or boundaries.{missing}_ids)"
        )
    printable = (rule == BOTTOM) | can_start
    warnings = []
    defect = [""] * n
    for j in middle_loops:
        if j in forced:
            continue
        defect[j] = loop_defect(mesh, loops[j])
        if defect[j]:
            msg = (f"{mesh.name}: loop {j} is {defect[j]}: a defect of the mesh, not an interface, but the {rule[j]} "
                   f"rule made it {side[j]} and the layers bend towards it: close it (MeshLab: Filters > Remeshing, "
                   "Simplification and Reconstruction > Close Holes) or, if its sides are unwelded copies, weld them "
                   "(--weld-tolerance)")
            warnings.append(msg)
            log.warning(msg)
    for j in range(n):
        if side[j] == LOWER and not printable[j]:
            why = []
            if rise[j] >= max_rise_deg:
                why.append(f"the surface leaves it at {rise[j]:.0f} deg from the build axis (more than {max_rise_deg:g})")
            if blocked[j]:
                why.append(f"part of the surface lies directly below {below_fraction[j]:.0%} of its points")
            msg = (f"loop {j} is a lower interface (rule {rule[j]}) but a print cannot start on it: "
                   f"{' and '.join(why)}; at mean height {mu[j]:.4g} {mesh.units} it has nothing below it at the start "
                   f"of the print (make it upper: --upper {j} / boundaries.upper_ids, or print it on a support)")
            warnings.append(msg)
            log.warning(msg)
    out = tuple(
        BoundaryLoop(
            np.asarray(loop, dtype=np.int64), str(side[j]), float(mu[j]), bool(in_middle[j]), j, str(rule[j]),
            float(margin[j]), float(rise[j]), float(below_fraction[j]), bool(blocked[j]), bool(printable[j]),
            tuple(float(c) for c in mesh.V[loop].mean(axis=0)), str(unit[j]), defect[j],
        )
        for j, loop in enumerate(loops)
    )
    return Boundaries(out, a, tuple(warnings))


#: every loop's surface rising this far below horizontal (or falling this far beyond it) makes the
#: part one-sided: all its loops lower (upper); a flat ring's loops, at 90 degrees, are left to the heights
ONE_SIDE_DEG = 5.0


def _one_sided(mesh, loops, a, heights, mu, rise, forced, delta, max_rise_deg, max_below_fraction,
               side: str | None = None) -> Boundaries:
    """The loops of a part with one interface side: its one loop (a dome, a cup, a vase with a
    base), loops the part rises from (or hangs below) every one (an arch on its feet, a table on its
    legs), or loops all at one height (a flat ring).

    Each loop is on ``side`` or, if None, lower (rule ``bottom``) when the part rises from the loops
    (its area-weighted mean height lies above theirs), else upper (``top``); an override names a
    single loop's side. A lower loop a print cannot start on (not within ``delta`` of the part's
    extent from its lowest point, and rising steeper than ``max_rise_deg`` or with surface below
    it: a sphere with a hole at its equator, a cup on its side) gets a warning. The other side has
    no loop: only the single-distance fields and ``planar`` slice such a part
    (:func:`igl_slicer.field.check_sides` says so, and how the part could get a second side).
    """
    area = mesh.face_areas
    centre = float(heights[mesh.F].mean(axis=1) @ area / area.sum()) if area.sum() > 0 else float(heights.mean())
    extent = float(heights.max() - heights.min())
    if side is None:
        side = LOWER if centre >= float(np.mean(mu)) else UPPER
    below_fraction = _below_fractions(mesh, loops, a)
    warnings, out = [], []
    for j, loop in enumerate(loops):
        s, rule = (forced[j], OVERRIDE) if j in forced else (side, BOTTOM if side == LOWER else TOP)
        below = float(below_fraction[j])
        blocked = below > max_below_fraction
        on_bed = mu[j] - float(heights.min()) <= delta * extent
        printable = bool(on_bed or (rise[j] < max_rise_deg and not blocked))
        if s == LOWER and not printable:
            why = []
            if rise[j] >= max_rise_deg:
                why.append(f"the surface leaves it at {rise[j]:.0f} deg from the build axis (more than {max_rise_deg:g})")
            if blocked:
                why.append(f"part of the surface lies directly below {below:.0%} of its points")
            msg = (f"loop {j} is a lower interface (rule {rule}) but a print cannot start on it: {' and '.join(why)}; "
                   f"at mean height {mu[j]:.4g} {mesh.units}, {(mu[j] - heights.min()) / max(extent, 1e-300):.0%} of the "
                   "part's height up, it has nothing below it at the start of the print (print it on a support, or "
                   "choose another build axis)")
            warnings.append(msg)
            log.warning(msg)
        margin = float("nan") if rule == OVERRIDE else (abs(centre - mu[j]) / extent if extent > 0 else 0.0)
        out.append(BoundaryLoop(np.asarray(loop, dtype=np.int64), s, float(mu[j]), False, j, rule, margin,
                                float(rise[j]), below, bool(blocked), printable,
                                tuple(float(c) for c in mesh.V[loop].mean(axis=0)),
                                "" if rule == OVERRIDE else "part", ""))
    log.info("%d boundary loop(s), all %s by where the part lies", len(loops), side)
    return Boundaries(tuple(out), a, tuple(warnings))


#: a loop narrower than this fraction of its mean edge length (twice its vector area over its
#: perimeter) encloses no area: a crack
CRACK_WIDTH = 0.01
#: a loop of at most this many vertices, no wider than PINHOLE_EDGES mean mesh edges and than
#: PINHOLE_PART of the part's bounding-box diagonal, is a pinhole
PINHOLE_VERTICES, PINHOLE_EDGES, PINHOLE_PART = 6, 2.5, 0.1


def loop_defect(mesh: Mesh, loop: np.ndarray) -> str:
    """What a boundary loop is if it cannot be a print interface, else ``""``.

    * A *crack* encloses no area: its width, twice its vector area over its perimeter, is below
      :data:`CRACK_WIDTH` of its mean edge (the two sides of a seam exported unwelded, a missed
      T-junction). A slot as narrow as a hundredth of its edges is one too.
    * A *pinhole* has at most :data:`PINHOLE_VERTICES` vertices and spans at most
      :data:`PINHOLE_EDGES` mean mesh edges (a few missing faces) and at most :data:`PINHOLE_PART` of
      the part (on a coarse CAD mesh, whose few edges are long, a 4-vertex window or outlet is an
      opening, not a defect).

    Either is a hole in the mesh that an exporter or a boolean left, not an opening a print ends at.
    """
    P = mesh.V[loop]
    D = np.roll(P, -1, axis=0) - P
    perimeter = float(np.linalg.norm(D, axis=1).sum())
    if not perimeter > 0:
        return ""
    c = P.mean(axis=0)
    area = 0.5 * float(np.linalg.norm(np.cross(P - c, np.roll(P, -1, axis=0) - c).sum(axis=0)))
    width = 2.0 * area / perimeter
    u = mesh.units
    if width < CRACK_WIDTH * perimeter / loop.size:
        return f"a crack ({loop.size} vertices, {perimeter:.3g} {u} around, enclosing no area: {width:.2g} {u} wide)"
    if loop.size <= PINHOLE_VERTICES:
        across = float(np.linalg.norm(P[:, None] - P[None], axis=2).max())
        if across <= min(PINHOLE_EDGES * mesh.mean_edge_length, PINHOLE_PART * mesh.bbox_diagonal):
            return f"a pinhole ({loop.size} vertices, {across:.3g} {u} across, the size of a few mesh faces)"
    return ""


def classify_as_configured(mesh: Mesh, settings: BoundaryConfig, axis="z", solver=None) -> Boundaries:
    """:func:`classify_boundaries` under a configuration's rules and overrides (``[boundaries]``)."""
    return classify_boundaries(mesh, axis, settings.delta, solver=solver, middle=settings.middle,
                               lower=settings.lower_ids, upper=settings.upper_ids,
                               boundary_files=settings.boundary_files, max_rise_deg=settings.max_rise_deg,
                               max_below_fraction=settings.max_below_fraction)


def recorded_settings(config: dict | None) -> BoundaryConfig:
    """The ``[boundaries]`` settings a slices file records in its ``config`` (defaults if none), so
    that a file's loops are classified again the way its slice run classified them."""
    table = (config or {}).get("boundaries") or {}
    return BoundaryConfig.from_dict(table)


def _face_corners(mesh):
    """Undirected edge keys of every face corner's opposite edge, sorted, and the corner vertex."""
    F, n = mesh.F, mesh.n_vertices
    u, w, o = F.ravel(), np.roll(F, -1, axis=1).ravel(), np.roll(F, -2, axis=1).ravel()
    key = np.minimum(u, w).astype(np.int64) * n + np.maximum(u, w)
    srt = np.argsort(key, kind="stable")
    return key[srt], o[srt]


def _rise_deg(mesh, loop, a, corners) -> float:
    """Length-weighted mean angle (degrees) between +axis and the inward conormal along ``loop``."""
    V = mesh.V
    nxt = np.roll(loop, -1)
    keys, opposite = corners
    want = np.minimum(loop, nxt).astype(np.int64) * mesh.n_vertices + np.maximum(loop, nxt)
    pos = np.minimum(np.searchsorted(keys, want), keys.size - 1)
    third = np.where(keys[pos] == want, opposite[pos], -1)  # a boundary edge has one face
    ok = third >= 0
    if not ok.any():
        return float("nan")
    p, q, r = V[loop[ok]], V[nxt[ok]], V[third[ok]]
    e = q - p
    length = np.linalg.norm(e, axis=1)
    t = e / np.maximum(length, 1e-300)[:, None]
    c = r - p
    c -= (c * t).sum(axis=1, keepdims=True) * t
    c /= np.maximum(np.linalg.norm(c, axis=1), 1e-300)[:, None]
    ang = np.degrees(np.arccos(np.clip(c @ a, -1.0, 1.0)))
    return float(np.sum(ang * length) / max(np.sum(length), 1e-300))


def _below_fractions(mesh, loops, a) -> np.ndarray:
    """Per loop: fraction of its vertices whose ray along -axis hits the part away from the loop."""
    V, F = mesh.V, mesh.F
    E = mesh.edges
    A = sp.csr_matrix((np.ones(2 * len(E)), (np.concatenate([E[:, 0], E[:, 1]]), np.concatenate([E[:, 1], E[:, 0]]))),
                      shape=(mesh.n_vertices, mesh.n_vertices))
    reach = 2.0 * mesh.mean_edge_length
    tree = mesh.aabb
    out = np.zeros(len(loops))
    for j, loop in enumerate(loops):
        near = np.zeros(mesh.n_vertices, dtype=bool)
        near[loop] = True
        for _ in range(2):
            near = near | (A @ near.astype(np.float64) > 0)
        near_face = near[F].any(axis=1)
        orig = np.ascontiguousarray(V[loop])
        dirs = np.ascontiguousarray(np.broadcast_to(-a, orig.shape))
        hits = tree.intersect_ray(V, F, orig, dirs)
        blocked = np.array([any(t > reach and not near_face[f] for f, t, *_ in h) for h in hits], dtype=bool)
        out[j] = float(blocked.mean()) if blocked.size else 0.0
    return out


def _overrides(mesh, loops, lower, upper, boundary_files) -> dict:
    """``{loop id: side}`` from the id lists and the compas_slicer vertex files."""
    n = len(loops)
    named: dict[str, set] = {LOWER: set(), UPPER: set()}
    for s, ids in ((LOWER, lower), (UPPER, upper)):
        ids = [] if ids is None else list(ids)
        bad = [i for i in ids if isinstance(i, bool) or not float(i).is_integer() or not 0 <= int(i) < n]
        if bad:
            raise BoundaryError(
                f"{mesh.name}: {s} loop id(s) {bad} do not exist: the mesh has {n} boundary loops with ids 0-{n - 1} "
                "(see `igl-slicer info`)"
            )
        named[s].update(int(i) for i in ids)
    files = [f for f in (boundary_files or ())]
    if files:
        if len(files) != 2:
            raise BoundaryError(f"boundary_files must be (LOW.json, HIGH.json), got {len(files)} file(s)")
        owner = np.full(mesh.n_vertices, -1, dtype=np.int64)
        for j, loop in enumerate(loops):
            owner[loop] = j
        for s, path in zip((LOWER, UPPER), files):
            if not path:
                continue
            idx = _read_vertex_list(path)
            out_of_range = (idx < 0) | (idx >= mesh.n_vertices)
            if out_of_range.any():
                raise BoundaryError(
                    f"{path}: {int(out_of_range.sum())} vertex index(es) outside 0-{mesh.n_vertices - 1} "
                    f"(first {first_indices(idx[out_of_range])}); the file belongs to another mesh or numbering"
                )
            on = owner[idx]
            if (on < 0).any():
                raise BoundaryError(
                    f"{path}: {int((on < 0).sum())} of {idx.size} vertices lie on no boundary loop "
                    f"(first {first_indices(idx[on < 0])}); a boundary file lists vertices of the mesh's boundary loops"
                )
            for j in np.unique(on):
                cover = np.unique(idx[on == j]).size / loops[j].size
                if cover < 1.0:
                    log.warning("%s lists %.0f%% of loop %d's vertices; the whole loop is taken as %s", path,
                                100 * cover, j, s)
                named[s].add(int(j))
    both = sorted(named[LOWER] & named[UPPER])
    if both:
        raise BoundaryError(
            f"{mesh.name}: loop id(s) {both} are named both lower and upper; name each loop on one side only"
        )
    return {**{j: LOWER for j in named[LOWER]}, **{j: UPPER for j in named[UPPER]}}


def _read_vertex_list(path) -> np.ndarray:
    raw = read_regular_file(path, "boundary", BoundaryError, 1 << 28)  # 256 MB: tens of millions of indices
    try:
        data = json.loads(raw.decode("utf-8"))
    except (RecursionError, ValueError) as err:
        raise BoundaryError(f"boundary file {str(path)!r} is not readable JSON: {err}") from None
    if not isinstance(data, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in data):
        raise BoundaryError(f"boundary file {str(path)!r} must be a JSON list of vertex indices (integers)")
    if not data:
        raise BoundaryError(f"boundary file {str(path)!r} lists no vertices")
    return np.asarray(data, dtype=np.int64)


def _assign_by_material(mesh, loops, side, middle, heights):
    """Upper where the surface leaves the loop downwards along the axis, lower otherwise."""
    side = side.copy()
    margins = []
    E = mesh.edges
    on_boundary = mesh.boundary_vertices
    for j in middle:
        on_loop = np.zeros(mesh.n_vertices, dtype=bool)
        on_loop[loops[j]] = True
        a, b = E[:, 0], E[:, 1]
        out = (on_loop[a] & ~on_boundary[b]) | (on_loop[b] & ~on_boundary[a])
        inner = np.where(on_loop[E[out, 0]], E[out, 1], E[out, 0])
        rim = np.where(on_loop[E[out, 0]], E[out, 0], E[out, 1])
        step = heights[inner] - heights[rim]
        side[j] = UPPER if np.mean(step) < 0 else LOWER
        dist = np.linalg.norm(mesh.V[inner] - mesh.V[rim], axis=1)
        margins.append(abs(float(np.mean(step))) / max(float(np.mean(dist)), 1e-300))
    return side, np.asarray(margins)


def _assign_by_distance(mesh, loops, side, middle, solver):
    """Give each middle loop the side of the geodesically nearest classified loop."""
    side = side.copy()
    margins = []
    dist = {}
    for s in (LOWER, UPPER):
        src = np.concatenate([loops[j] for j in np.flatnonzero(side == s)])
        dist[s] = _distance(mesh, src, solver)
    for j in middle:
        d_lo = dist[LOWER][loops[j]].min()
        d_up = dist[UPPER][loops[j]].min()
        side[j] = LOWER if d_lo <= d_up else UPPER
        margins.append(abs(d_up - d_lo) / max(d_up + d_lo, 1e-300))
    return side, np.asarray(margins)


def _distance(mesh, sources, solver):
    if solver is not None:
        return solver.distance(sources)
    from scipy.sparse.csgraph import dijkstra

    return dijkstra(mesh.edge_graph, directed=False, indices=np.asarray(sources), min_only=True)

r"""The geometry-conforming scalar field and the comparison fields (paper sec. 2.2 and 3.2).

Orientation: every field here is 0 on the lower interface loops and 1 on the upper ones (eq. 23 as
printed is the other way round; see METHOD_NOTES), so layer 0 is printed first.

Distances
---------
All geodesic queries go through one solver object (:mod:`igl_slicer.geodesics`):

* ``d_lo``, ``d_up``: multi-source distances to the lower / upper loops (eq. 17-18 without bias:
  the minimum over boundary vertices *is* the multi-source distance), 2 queries;
* ``D_vs``: one query per saddle (eq. A2), truncated at twice the saddle's radius for the conformal
  variant (its weights have compact support); ``D_sn`` (eq. A3) is read off ``D_vs`` at the
  boundary vertices, and its minimum per side off ``d_lo`` / ``d_up`` at the saddle (distances are
  symmetric), so no distance is computed twice;
* the per-boundary-vertex tensor ``D_vn`` (eq. A1) only for the literal ``paper`` variant with the
  ``vertices`` reading, processed in chunks of sources under ``memory_budget_mb`` with a running
  minimum, so the |V| x |N_b| x 2 tensor is never materialised.

Variants
--------
``both``   F = d_lo / (d_lo + d_up)                        (paper 3.2 (5), eq. 15 with B = 0)
``lower``  F = d_lo / max d_lo;   ``upper``  F = 1 - d_up / max d_up;   ``planar`` normalised height.

``paper``  the literal eq. 20-23, evaluated stably: distances in millimetres (the paper's unit,
whatever the mesh's declared units), ``W~ = csch(sqrt(max(D_vs + R^n - R, 0)))`` normalised over the
saddles in log space (a softmax of ``log csch``; no ``+1e-12`` in a denominator, so the weights never
vanish), ``B[i,j,b] = sum_k W_ik D_sn[k,j,b]``, ``T = D_vn + B`` reduced by the minimum over j per
side. Because W is a partition of unity, B is non-zero everywhere, including on the loops: the loops
leave their iso-levels (F != 0 on lower loops). Kept for comparison.

``conformal`` keeps the paper's idea (saddles bias the perceived distance to each side by
their own distance to that side, with a csch profile) and fixes its three defects:

1. *Unit-free*: a saddle's reach is its influence radius ``R_k = min_b D_sn[k, b]`` (eq. 20's
   radius) and every distance enters the profile as ``rho = D_vs / R_k``; the profile is
   ``w(rho) = csch(c + kappa * rho^(n/2)) / csch(c)`` (1 at the saddle, ~e^-kappa at one radius;
   ``n`` plays the paper's role: larger n concentrates the influence near the saddle core), shifted
   to reach 0 exactly at ``rho = 2`` (compact support: each saddle's query stops at ``2 R_k``).
2. *Local*: weights are normalised only where saddles overlap, ``W_ik = w_ik / max(1, sum_k w_ik)``,
   so the bias fades to 0 away from saddles instead of shifting the whole field.
3. *Interface-exact*: each side's bias is switched off on that side's loops by a ramp
   ``phi_b = smoothstep(d_b / R_b)``, ``R_b = min_k D_sn[k, b]``:

   .. math:: T_b = d_b + \phi_b \sum_k W_{ik} D_{sn}[k, b], \qquad F = T_{lo} / (T_{lo} + T_{up})

   On a lower loop ``d_lo = 0`` and ``phi_lo = 0``, so ``T_lo = 0`` and F = 0 exactly; likewise
   F = 1 on upper loops, for any number of saddles and any (non-coplanar) loops.

At a saddle both sides are raised by the saddle's own distance to them, so F(s) keeps its ``both``
value ``d_lo(s) / (d_lo(s) + d_up(s))`` while F around it is drawn towards F(s): the field flattens
near saddles (lower |grad F|), which widens the layer spacing there. Its measured effect on the
layer-height gradient, against ``both``, is in ``benchmarks/results/`` (see ``measurements.md``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from .config import BoundaryReading, FieldConfig, FieldMethod
from .errors import BoundaryError, FieldError, first_indices
from .morse import basin_tree, symbolic_rank

log = logging.getLogger(__name__)

#: csch profile constants of the conformal weight (see module docstring)
PROFILE_C = 0.5
PROFILE_KAPPA = 3.0
PROFILE_RHO_MAX = 2.0  #: support of the profile, in saddle radii

#: the spurious minima are lifted in at most this many passes (a pass can leave new minima on the
#: rim of a lifted basin, which the next pass takes; the measured lattices need 3-8)
LIFT_PASSES = 32
#: rings of rim vertices one lift pass may add to its regions (:func:`_fill_growing`)
RIM_STEPS = 8


@dataclass(frozen=True, eq=False)
class MinimaLift:
    """What :func:`lift_minima` did to a field, and the interior minima it left.

    Attributes
    ----------
    lifted : int
        Spurious interior minima of the input field that are gone.
    vertices : int
        Vertices whose value changed.
    passes : int
        Harmonic solves run (0: nothing to lift, or lifting switched off).
    remaining : (r,) int64
        The interior minima of the result (a vertex lower than its whole one-ring, in the
        ``(value, Mesh.vertex_rank)`` order), by ascending value: each starts a layer curve with
        nothing printed under it.
    at_height_minimum : (r,) bool
        Whether each of ``remaining`` lies at, or in the one-ring of, a local minimum of the height
        along the build axis (a real overhang the part cannot avoid: a bridge that needs support).
    enabled : bool
        Whether lifting was on (``field.lift_minima``): spurious minima left with it on are those
        a harmonic fill cannot raise (no anchor below them, or a fill that changes nothing).
    on_bed : (r,) bool
        Whether each of ``remaining`` stands on the print bed (:func:`on_bed`: the centre of a
        cup's flat base, where a layer starts on the bed, not in mid-air).
    """

    lifted: int
    vertices: int
    passes: int
    remaining: np.ndarray
    at_height_minimum: np.ndarray
    enabled: bool = True
    on_bed: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def spurious(self) -> np.ndarray:
        """The remaining minima that are not at a height minimum (none unless lifting is off or failed)."""
        return self.remaining[~self.at_height_minimum]

    def to_dict(self) -> dict:
        return {
            "lifted": int(self.lifted),
            "vertices": int(self.vertices),
            "passes": int(self.passes),
            "remaining": self.remaining.tolist(),
            "at_height_minimum": self.at_height_minimum.tolist(),
        }


@dataclass(frozen=True, eq=False)  # identity equality: the fields hold arrays
class ScalarField:
    """A per-vertex field in [0, 1] and how it was made."""

    values: np.ndarray  #: (n,) float64
    method: str
    n: float
    reading: str
    saddles: np.ndarray  #: vertex indices of the saddles used
    radii: np.ndarray  #: (|S|,) R_k in mesh units
    d_lower: np.ndarray | None = None
    d_upper: np.ndarray | None = None
    timings: dict = field(default_factory=dict)
    #: the spurious interior minima lifted and the interior minima left (:func:`lift_minima`)
    minima: MinimaLift | None = None

    def __repr__(self) -> str:
        lifted = f", {self.minima.lifted} minima lifted" if self.minima is not None and self.minima.lifted else ""
        return (f"ScalarField({self.method}, {self.values.size} vertices, {self.saddles.size} saddles, "
                f"reading {self.reading}{lifted})")

    def to_dict(self) -> dict:
        out = {
            "method": self.method,
            "n": float(self.n),
            "reading": self.reading,
            "saddles": self.saddles.tolist(),
            "radii": self.radii.tolist(),
        }
        if self.minima is not None:
            out["minima"] = self.minima.to_dict()
        return out


def log_csch(y: np.ndarray) -> np.ndarray:
    """``log(csch(y))`` for y >= 0, without overflow or underflow (``+inf`` at 0)."""
    y = np.asarray(y, dtype=np.float64)
    out = np.full(y.shape, np.inf)
    pos = y > 0
    yp = y[pos]
    # csch(y) = 2 e^-y / (1 - e^-2y)
    out[pos] = np.log(2.0) - yp - np.log(-np.expm1(-2.0 * yp))
    return out


def softmax_rows(logw: np.ndarray) -> np.ndarray:
    """Row-normalise ``exp(logw)``; rows with ``+inf`` entries share the weight among those."""
    logw = np.atleast_2d(logw)
    inf = np.isposinf(logw)
    m = np.where(inf.any(axis=1, keepdims=True), 0.0, np.max(logw, axis=1, keepdims=True))
    w = np.exp(np.where(inf, 0.0, logw) - m)
    w = np.where(inf.any(axis=1, keepdims=True), inf.astype(np.float64), w)
    return w / w.sum(axis=1, keepdims=True)


def paper_weights(D_vs_mm: np.ndarray, R_mm: np.ndarray, n: float) -> np.ndarray:
    """Eq. 20-21 in millimetres: ``W~ = csch(sqrt(max(D_vs + R^n - R, 0)))``, normalised stably.

    Parameters
    ----------
    D_vs_mm : (n_v, |S|) float64
        Vertex-to-saddle distances in mm.
    R_mm : (|S|,) float64
        Influence radii in mm.
    """
    x = np.maximum(D_vs_mm + R_mm**n - R_mm, 0.0)
    return softmax_rows(log_csch(np.sqrt(x)))


def conformal_profile(rho: np.ndarray, n: float) -> np.ndarray:
    """The conformal variant's saddle profile ``w(rho)``: 1 at rho = 0, 0 for rho >= PROFILE_RHO_MAX.

    ``csch(c + kappa rho^(n/2)) / csch(c)``, shifted and rescaled so it reaches 0 exactly at
    ``PROFILE_RHO_MAX`` (where the unshifted profile is already ~1e-3): compact support lets the
    saddle queries stop at ``PROFILE_RHO_MAX * R_k``. ``rho = inf`` (beyond a truncated query) gives 0.
    """
    rho = np.asarray(rho, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        y = PROFILE_C + PROFILE_KAPPA * np.where(np.isfinite(rho), rho, PROFILE_RHO_MAX) ** (n / 2.0)
    tail = np.exp(log_csch(np.array(PROFILE_C + PROFILE_KAPPA * PROFILE_RHO_MAX ** (n / 2.0))))
    head = np.exp(log_csch(np.array(PROFILE_C)))
    w = (np.exp(log_csch(y)) - tail) / (head - tail)
    return np.clip(np.where(rho < PROFILE_RHO_MAX, w, 0.0), 0.0, 1.0)


def conformal_weights(D_vs: np.ndarray, R: np.ndarray, n: float) -> np.ndarray:
    """Local, unit-free saddle weights of the conformal variant (see module docstring)."""
    w = conformal_profile(D_vs / R, n)
    return w / np.maximum(1.0, w.sum(axis=1, keepdims=True))


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C1 ramp from 0 (x <= 0) to 1 (x >= 1)."""
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def normalise(T_lo: np.ndarray, T_up: np.ndarray) -> np.ndarray:
    """``psi`` of eq. 19 in our orientation: ``T_lo / (T_lo + T_up)``; exactly 0 where T_lo = 0."""
    den = T_lo + T_up
    return np.divide(T_lo, den, out=np.zeros_like(T_lo), where=den > 0)


def build_field(mesh, boundaries, saddles, solver, config: FieldConfig = FieldConfig(), axis=None) -> ScalarField:
    """Compute the scalar field of ``config.method`` on ``mesh``.

    Parameters
    ----------
    mesh : Mesh
    boundaries : Boundaries
        Classified loops (:func:`igl_slicer.boundaries.classify_boundaries`).
    saddles : (k,) int64
        Saddle vertices (the refined set of :mod:`igl_slicer.critical`).
    solver : GeodesicSolver
        One solver for the mesh; every distance comes from it.
    config : FieldConfig
    axis : build axis for the ``planar`` field (defaults to ``boundaries.axis``).

    Returns
    -------
    ScalarField
        ``values`` in [0, 1]: 0 on lower loops, 1 on upper loops (exactly, for every variant but
        ``paper``, ``planar``, ``lower`` and ``upper``). With ``config.lift_minima`` (the default)
        its spurious interior minima are lifted (:func:`lift_minima`); ``minima`` records what was
        done and the interior minima left.
    """
    fld = _assemble(mesh, boundaries, saddles, solver, config, axis)
    t = time.perf_counter()
    height_axis = boundaries.axis if axis is None else np.asarray(axis, dtype=np.float64)
    values, lift = lift_minima(mesh, fld.values, height_axis, enabled=config.lift_minima)
    fld.timings["lift_minima"] = time.perf_counter() - t
    if lift.passes:
        log.info("field: lifted %d spurious interior minima (%d vertices changed, %d pass(es))",
                 lift.lifted, lift.vertices, lift.passes)
    if lift.remaining.size:
        log.info("field: %d interior minima left, %d of them at minima of the height", lift.remaining.size,
                 int(lift.at_height_minimum.sum()))
    return dataclasses.replace(fld, values=values, minima=lift)


def check_sides(mesh, boundaries, method) -> None:
    """A :class:`BoundaryError` when ``method`` needs an interface side that has no loop (a dome,
    cup or vase with a base has one loop: ``lower`` or ``upper``, and ``planar``, slice it)."""
    method = FieldMethod(method)
    need = {FieldMethod.PLANAR: (), FieldMethod.LOWER: ("lower",), FieldMethod.UPPER: ("upper",)}.get(
        method, ("lower", "upper"))
    has = {side: bool(boundaries.loops_on(side)) for side in ("lower", "upper")}
    missing = [side for side in need if not has[side]]
    if not missing:
        return
    sides = [side for side in ("lower", "upper") if has[side]]
    n = len(boundaries.loops)
    what = (f"{n} boundary loop{'s' if n > 1 else ''}, {'all ' if n > 1 else ''}{sides[0]} interface{'s' if n > 1 else ''}"
            if sides else "no interface loop")
    other = {"lower": "bottom", "upper": "top"}[missing[0]]
    works = f"--method {sides[0]} (the distance from its {sides[0]} loop{'s' if n > 1 else ''}) or " if sides else ""
    def a(side: str) -> str:
        return f"an {side}" if side == "upper" else f"a {side}"

    name = (f", name one loop {missing[0]} (--{missing[0]} ID, ids in `igl-slicer info`) or choose another --axis"
            if n > 1 else "")
    raise BoundaryError(
        f"{mesh.name}: the part has {what}; the {method.value} field needs {' and '.join(a(m) for m in need)} "
        f"interface. Slice it with {works}--method planar (field.method in a config){name}, or cut a small "
        f"opening at its {other} for {a(missing[0])} interface"
    )


def _assemble(mesh, boundaries, saddles, solver, config: FieldConfig, axis) -> ScalarField:
    """The field of ``config.method`` as the variant defines it (before :func:`lift_minima`)."""
    method = FieldMethod(config.method)
    saddles = np.asarray(saddles, dtype=np.int64).reshape(-1)
    lower, upper = boundaries.lower, boundaries.upper
    check_sides(mesh, boundaries, method)
    timings: dict = {}
    t0 = time.perf_counter()
    empty = np.zeros(0)
    if method is FieldMethod.PLANAR:
        h = mesh.V @ (boundaries.axis if axis is None else np.asarray(axis, dtype=np.float64))
        values = _snap_extremes((h - h.min()) / (h.max() - h.min()))
        return ScalarField(values, method.value, config.n, "-", np.zeros(0, np.int64), empty, timings=timings)

    if method is FieldMethod.UPPER:
        d_lo, d_up = None, solver.distance(upper)
    elif method is FieldMethod.LOWER:
        d_lo, d_up = solver.distance(lower), None
    else:  # one batched call: the exact backend runs the two sides on both cores
        d_lo, d_up = solver.distances([lower, upper])
    timings["boundary_distances"] = time.perf_counter() - t0
    for name, d in (("lower", d_lo), ("upper", d_up)):
        if d is not None and not np.max(d, initial=0.0) > 0:
            raise FieldError(
                f"{mesh.name}: every vertex lies on a {name} loop (the distance from them is 0 everywhere), so the "
                f"{method.value} field has no range to slice: the part is a strip between its loops (a flat ring "
                "one face wide); remesh it finer or name its sides (--lower ID / --upper ID)"
            )
    if method is FieldMethod.LOWER:
        values = _snap_extremes(d_lo / d_lo.max())
        return _result(values, method, config, saddles[:0], empty, d_lo, d_up, timings)
    if method is FieldMethod.UPPER:
        values = _snap_extremes(1.0 - d_up / d_up.max())
        return _result(values, method, config, saddles[:0], empty, d_lo, d_up, timings)
    if method is FieldMethod.BOTH or saddles.size == 0:
        values = normalise(d_lo, d_up)
        return _result(values, method, config, saddles, empty, d_lo, d_up, timings)

    # each saddle's distance to each side: min_j D_sn[k, j, b] is the side's multi-source distance
    # read at the saddle (symmetry), so it costs no query
    c_lo, c_up = d_lo[saddles], d_up[saddles]
    R = np.minimum(c_lo, c_up)  # eq. 20's radius, mesh units
    on_loop = R <= 0
    if on_loop.any():
        # eq. 20's bias has radius R: as R -> 0 it vanishes, so such a saddle biases nothing
        log.warning(
            "%s: %d saddle(s) lie on an interface loop (distance 0), first at vertices %s; they bias "
            "nothing. A loop through a saddle is usually a crack (unwelded near-duplicate vertices or a "
            "T-junction): weld or repair the mesh (see `igl-slicer info`)",
            mesh.name, int(on_loop.sum()), first_indices(saddles[on_loop]),
        )  # fmt: skip
        saddles, c_lo, c_up, R = saddles[~on_loop], c_lo[~on_loop], c_up[~on_loop], R[~on_loop]
        if saddles.size == 0:
            values = normalise(d_lo, d_up)
            return _result(values, method, config, saddles, empty, d_lo, d_up, timings)

    t1 = time.perf_counter()
    if method is FieldMethod.CONFORMAL:
        # the profile has compact support (rho <= PROFILE_RHO_MAX): truncated queries suffice
        D_sv = solver.distances([[s] for s in saddles], max_distance=PROFILE_RHO_MAX * R)
        t2 = time.perf_counter()
        timings["saddle_distances"] = t2 - t1
        W = conformal_weights(D_sv.T, R, config.n)  # (n, |S|)
        phi_lo = smoothstep(d_lo / c_lo.min())
        phi_up = smoothstep(d_up / c_up.min())
        T_lo = d_lo + phi_lo * (W @ c_lo)
        T_up = d_up + phi_up * (W @ c_up)
        values = normalise(T_lo, T_up)
    else:  # PAPER: D_sn per boundary vertex needs the full rows (eq. A2-A3)
        D_sv = solver.distances([np.array([s]) for s in saddles])  # (|S|, n): eq. A2 transposed
        t2 = time.perf_counter()
        timings["saddle_distances"] = t2 - t1
        values = _paper_field(mesh, boundaries, saddles, solver, config, d_lo, d_up, D_sv, R)
    timings["bias"] = time.perf_counter() - t2  # (the paper variant's D_vn queries included)
    return _result(values, method, config, saddles, R, d_lo, d_up, timings)


#: a single-distance or planar field within this fraction of its range of an extreme is at it
EXTREME_SNAP = 1e-7


def _snap_extremes(values: np.ndarray) -> np.ndarray:
    """``values`` (in [0, 1]) with those within :data:`EXTREME_SNAP` of 0 or 1 set to it.

    The baselines' far interface is where one distance (or the height) is largest, so its loop's
    values equal the extreme only up to the round-off of the solve, the placement and the units:
    one vertex of a level ring is the minimum, and the terminal level is then a point (an empty
    layer) or, moved, a few fragments. Snapped, a loop level to 1e-7 of the field's range is the
    terminal level's whole loop, whatever the placement; a tilted one keeps its spread.
    """
    out = np.where(values < EXTREME_SNAP, 0.0, values)
    return np.where(out > 1.0 - EXTREME_SNAP, 1.0, out)


def _result(values, method, config, saddles, R, d_lo, d_up, timings):
    values = np.clip(values, 0.0, 1.0)
    if not np.all(np.isfinite(values)):
        raise FieldError(
            f"the {method.value} field has {int((~np.isfinite(values)).sum())} non-finite values; "
            "is every vertex reachable from both interfaces (one connected component)?"
        )
    return ScalarField(values, method.value, float(config.n), BoundaryReading(config.reading).value,
                       saddles, np.asarray(R, dtype=np.float64), d_lo, d_up, timings)


def _paper_field(mesh, boundaries, saddles, solver, config, d_lo, d_up, D_sv, R):
    """The literal eq. 20-23 (in mm, stable weights), in our orientation."""
    mm = mesh.mm_per_unit
    W = paper_weights(D_sv.T * mm, R * mm, config.n)  # (n, |S|)
    sides = {}
    for side in ("lower", "upper"):
        if BoundaryReading(config.reading) is BoundaryReading.LOOPS:
            groups = [loop.vertices for loop in boundaries.loops_on(side)]
        else:
            verts = boundaries.side_vertices(side)
            groups = [verts[j : j + 1] for j in range(verts.size)]
        sides[side] = _reduce_biased(mesh, solver, groups, W, D_sv, config.memory_budget_mb)
    return normalise(sides["lower"], sides["upper"])


def _reduce_biased(mesh, solver, groups, W, D_sv, budget_mb):
    """``min_j (D_vn[:, j] + sum_k W[:, k] D_sn[k, j])`` over source groups j, in bounded chunks."""
    n = mesh.n_vertices
    chunk = max(1, int(budget_mb * 2**20 // (8 * n * 3)))
    best = np.full(n, np.inf)
    for start in range(0, len(groups), chunk):
        block = groups[start : start + chunk]
        D = solver.distances(block)  # (c, n)
        D_sn = np.stack([D_sv[:, g].min(axis=1) for g in block], axis=1)  # (|S|, c)
        T = D + (W @ D_sn).T  # (c, n)
        np.minimum(best, T.min(axis=0), out=best)
    return best


# --------------------------------------------------------------------------------------- minima


def interior_minima(rings, rank: np.ndarray) -> np.ndarray:
    """Interior vertices (closed one-ring) below every neighbour in ``rank``; ascending by index."""
    n = rank.size
    owner = rings.owner
    below = np.bincount(owner[rank[rings.nbr] < rank[owner]], minlength=n)
    return np.flatnonzero(rings.closed & (rings.sizes > 0) & (below == 0))


#: vertices within this fraction of the bounding-box diagonal of the part's lowest height stand on
#: the print bed (a cup's or a vase's flat base)
BED_TOL = 1e-7


def on_bed(mesh, axis) -> np.ndarray:
    """(n,) bool: the vertices at the part's lowest height along ``axis`` (:data:`BED_TOL`)."""
    h = np.asarray(mesh.V, dtype=np.float64) @ np.asarray(axis, dtype=np.float64)
    return h <= h.min() + BED_TOL * max(mesh.bbox_diagonal, 1e-300)


def height_minimum_zone(mesh, axis) -> np.ndarray:
    """(n,) bool: the interior minima of the height along ``axis`` and their one-rings, and the
    vertices on the bed (:func:`on_bed`: a layer may start anywhere on a flat base)."""
    rings = mesh.one_rings
    h = np.asarray(mesh.V, dtype=np.float64) @ np.asarray(axis, dtype=np.float64)
    at = np.zeros(mesh.n_vertices, dtype=bool)
    at[interior_minima(rings, symbolic_rank(h, tiebreak=mesh.vertex_rank))] = True
    zone = at.copy()
    zone[rings.nbr[at[rings.owner]]] = True
    return zone | on_bed(mesh, axis)


def mean_value_weights(mesh, only: np.ndarray | None = None) -> sp.csr_matrix:
    """(n, n) mean-value weights ``w_ij = (tan(a/2) + tan(b/2)) / |p_i - p_j|`` (a, b: the angles at i
    beside edge ij), positive on every non-degenerate triangle; rows are not normalised.

    ``only`` (n,) bool: fill only the rows of those vertices (from the faces around them; the other
    rows are empty), each row as in the whole matrix.
    """
    V = np.asarray(mesh.V, dtype=np.float64)
    F = np.asarray(mesh.F, dtype=np.int64)
    if only is not None:
        F = F[only[F].any(axis=1)]
    rows, cols, vals = [], [], []
    for k in range(3):  # corner at F[:, k], its two edges to F[:, k+1] and F[:, k+2]
        a, b, c = F[:, k], F[:, (k + 1) % 3], F[:, (k + 2) % 3]
        u, v = V[b] - V[a], V[c] - V[a]
        lu, lv = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        den = lu * lv + np.einsum("ij,ij->i", u, v)  # tan(t/2) = |u x v| / (|u||v| + u.v)
        half = np.divide(cross, den, out=np.zeros_like(cross), where=den > 0)
        for end, length in ((b, lu), (c, lv)):
            rows.append(a)
            cols.append(end)
            vals.append(np.divide(half, length, out=np.zeros_like(half), where=length > 0))
    n = mesh.n_vertices
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    if only is not None:
        keep = only[rows]
        rows, cols, vals = rows[keep], cols[keep], vals[keep]
    W = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    W.sum_duplicates()
    if W.nnz:  # a degenerate corner adds 0 (or an unbounded tangent): keep every weight positive and finite
        big = W.data[np.isfinite(W.data)].max(initial=0.0)
        floor = TINY_WEIGHT * big if big > 0 else 1.0
        W.data = np.clip(np.nan_to_num(W.data, nan=floor, posinf=big / TINY_WEIGHT), floor, None)
    return W


#: the smallest mean-value weight relative to the largest (degenerate corners)
TINY_WEIGHT = 1e-12


def _lift_regions(rings, edges, rank, spurious, interior) -> np.ndarray:
    """(n,) bool: the interior vertices of the sublevel components to lift (step 2 above)."""
    tree = basin_tree(rings, edges, rank)
    B = tree.minima.size
    anchored = ~np.isin(tree.minima, spurious)
    parent = list(range(B))  # union-find over basins, compressed
    link = np.arange(B)  # the same merges, uncompressed: who each absorbed root joined
    has_anchor = anchored.tolist()
    escape = np.full(B, -1, dtype=np.int64)  # rank of the pass where an anchorless root met an anchor

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, j, w in zip(tree.i.tolist(), tree.j.tolist(), tree.w.tolist()):
        ri, rj = find(i), find(j)
        if ri == rj:
            continue
        if has_anchor[ri] != has_anchor[rj]:
            free, held = (rj, ri) if has_anchor[ri] else (ri, rj)
            escape[free] = w
        else:
            free, held = (ri, rj) if ri > rj else (rj, ri)
        parent[free] = held
        link[free] = held
    # each anchorless basin belongs to the first root on its link chain that met an anchor
    label = np.arange(B)
    while True:
        nxt = np.where(escape[label] >= 0, label, link[label])
        if np.array_equal(nxt, label):
            break
        label = nxt
    level = escape[label][tree.basin]  # per vertex: the escape rank of its component (-1: none)
    return interior & (level >= 0) & (rank < level)


def _harmonic_fill(W, f, region) -> np.ndarray:
    """``f`` with the vertices of ``region`` replaced by the W-harmonic interpolation of the rest."""
    R = np.flatnonzero(region)
    WR = W[R]
    A = sp.diags(np.asarray(WR.sum(axis=1)).ravel()) - WR[:, R]
    rhs = WR @ np.where(region, 0.0, f)
    x = spsolve(A.tocsc(), rhs)
    # the maximum principle bounds the fill by the values around it; keep round-off inside too
    ring = np.zeros(f.size, dtype=bool)
    ring[WR.indices] = True
    ring &= ~region
    out = f.copy()
    out[R] = np.clip(x, f[ring].min(), f[ring].max())
    return out


def _fill_growing(mesh, f, region, movable, geo, steps: int = RIM_STEPS) -> np.ndarray:
    """:func:`_harmonic_fill` of ``region``, grown by the rim vertices the fill leaves below their
    whole ring (``movable`` ones: interior, off the height minima) and filled again, until it leaves
    none (at most ``steps`` times). Only a rim vertex's ring changes with a fill, so these are the
    only minima a fill can make; growing the region here saves a global pass (a re-rank of the whole
    field and a new basin tree) per ring of them."""
    rings = mesh.one_rings
    owner, nbr = rings.owner, rings.nbr
    out = f
    for _ in range(steps):
        out = _harmonic_fill(mean_value_weights(mesh, only=region), f, region)  # f: the values outside
        rim = np.zeros(f.size, dtype=bool)
        rim[nbr[region[owner]]] = True
        rim &= movable & ~region
        at = rim[owner]
        o, b = owner[at], nbr[at]
        has_lower = np.zeros(f.size, dtype=bool)
        has_lower[o[(out[b] < out[o]) | ((out[b] == out[o]) & (geo[b] < geo[o]))]] = True
        new = rim & ~has_lower
        if not new.any():
            break
        region = region | new
    return out


def lift_minima(mesh, values, axis, *, enabled: bool = True, max_passes: int = LIFT_PASSES):
    """Remove the spurious interior minima of a vertex field (every variant).

    A layer curve is born wherever the field has an interior local minimum: the curve grows around it
    from a point, and everything around it is printed *after* it, so it is printed over nothing. A
    printer can start a layer only on a lower interface loop or, unavoidably, where the part itself has
    a local minimum of its height along the build axis (an overhang: a bridge that needs support). The
    distance fields of high-genus parts have many other minima (the ratio ``d_lo / (d_lo + d_up)`` dips
    where paths to both sides run round holes); those are the spurious ones, and they are removed:

    1. *Minima.* An interior vertex is a minimum when it is below its whole (closed) one-ring in the
       ``(value, Mesh.vertex_rank)`` order; it is *real* when it lies at, or in the one-ring of, an
       interior minimum of the height in the ``(height, Mesh.vertex_rank)`` order, else spurious.
    2. *Basins.* The sublevel components are tracked by the merge tree of the basins
       (:mod:`igl_slicer.morse`). Boundary sinks (the lower loops) and the real minima are *anchors*.
       A component without an anchor grows until, at the pass vertex ``m``, it meets one; the region
       to lift is that component just below ``m``: ``{v : rank(v) < rank(m)}`` within its basins. It
       holds no anchor, the regions of different components are disjoint, and nested spurious basins
       are lifted together in their enclosing one.
    3. *Fill.* The interior vertices of every region get the harmonic interpolation of the values
       around them (the region's outer one-ring: at or above ``f(m)``, or fixed boundary vertices),
       one sparse system for all regions, with mean-value weights (positive on any triangle, so the
       discrete maximum principle holds: no vertex of a region can end below all its neighbours, and
       the fill lies between the lowest and highest value around it). Every other vertex keeps its
       value bit for bit, the loops included; at ``m`` the field now rises on one side and falls into
       the anchor's component on the other, so the saddle goes with the minimum.
    4. A rim vertex of a region can end up below its whole ring (the fill rises past it): the region
       takes such vertices in and is filled again (:func:`_fill_growing`, up to :data:`RIM_STEPS`
       rings), and the passes repeat on the new field until no spurious minimum is left or
       :data:`LIFT_PASSES` are run (one pass on the 31.7k truss and the gyroid box, three on the
       open Schwarz-P, which needed 5, 4 and 9 without the growing).

    Parameters
    ----------
    mesh : Mesh
    values : (n,) float64
        The field (finite).
    axis : (3,) float
        The build direction: the real minima are those of the height along it.
    enabled : bool
        ``False`` only reports the minima (``field.lift_minima = false``).
    max_passes : int

    Returns
    -------
    values : (n,) float64
        A new array (the input is not modified); equal bit for bit to ``values`` outside the lifted
        regions, which hold no boundary vertex.
    lift : MinimaLift
    """
    rings = mesh.one_rings
    geo = mesh.vertex_rank
    f = np.array(values, dtype=np.float64)
    zone = height_minimum_zone(mesh, axis)
    interior = rings.closed & (rings.sizes > 0)
    rank = symbolic_rank(f, tiebreak=geo)
    minima = interior_minima(rings, rank)
    first = minima[~zone[minima]]
    passes = 0
    while enabled and passes < max_passes:
        spurious = minima[~zone[minima]]
        if spurious.size == 0:
            break
        region = _lift_regions(rings, mesh.edges, rank, spurious, interior)
        if not region.any():  # no anchor below them (a field whose global minimum is inside)
            break
        g = _fill_growing(mesh, f, region, interior & ~zone, geo)
        passes += 1
        if np.array_equal(g, f):  # the fill is already the field there: another pass would repeat it
            break
        f = g
        rank = symbolic_rank(f, tiebreak=geo)
        minima = interior_minima(rings, rank)
    lifted = int(np.setdiff1d(first, minima).size)
    remaining = minima[np.argsort(rank[minima], kind="stable")]
    changed = int(np.count_nonzero(f != np.asarray(values, dtype=np.float64)))
    lift = MinimaLift(lifted, changed, passes, remaining, zone[remaining], bool(enabled), on_bed(mesh, axis)[remaining])
    for a in (lift.remaining, lift.at_height_minimum, lift.on_bed):
        a.setflags(write=False)
    return f, lift

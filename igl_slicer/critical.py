"""Critical points of a vertex field by discrete Morse theory (paper sec. 2.1.1, eq. 2-10).

Pipeline (every step vectorised over vertices; Python loops run only over critical points)
---------------------------------------------------------------------------------------------
1. **Field** (eq. 2): ``f = p^a - min p^a`` along the build axis, or any finite (n,) array.
2. **Symbolic perturbation**: vertex ``u`` is *below* ``w`` iff ``(f_u, s_u, u) < (f_w, s_w, w)``
   lexicographically (simulation of simplicity; ``u`` stands for the vertex's position in the
   geometric order :attr:`Mesh.vertex_rank`, not its index), where ``s`` is -1 on boundary
   loops whose mean value is below mid-range, +1 on the others and 0 inside: at equal values a
   lower loop is below and an upper loop above its interior neighbours (an infinitesimal outward
   push). No difference ``d_i = f_v - f_i`` (eq. 3) is ever zero and the field is generic.
3. **Raw detector** (eq. 3-4) on the ordered one-rings of :mod:`igl_slicer.topology`. For an
   interior vertex, ``C`` = number of sign changes of ``d_i`` around the *cyclic* ring: maximum if
   ``C = 0`` and every ``d_i > 0``, minimum if ``C = 0`` and every ``d_i < 0``, saddle of
   multiplicity ``m = C/2 - 1`` if ``C >= 4``, regular if ``C = 2``.
4. **Refinement**: adaptive epsilon (eq. 5), the paper's filtered classification, confidence
   (eq. 6-9), cancellation of noise-born extremum/saddle pairs by topological persistence, and
   geodesic clustering of the remaining saddles (eq. 10).

Boundary vertices and the Euler balance
---------------------------------------
Banchoff's critical point theorem holds for *any* vertex field on *any* triangulated surface when
each vertex gets the index ``1 - chi(lower link)``: counting every simplex at its highest vertex
gives ``sum_v (1 - #lower neighbours + #ring edges with both ends lower) = V - E + F``. On a
cyclic ring this is ``1 - C/2`` for ``C > 0`` and ``+1`` for an extremum, i.e. exactly eq. 4 with
index ``+1`` for extrema and ``-m`` for saddles. On a boundary vertex the link is the *open* fan,
and the lower link is a union of runs of lower neighbours, so its index is ``1 - (#lower runs)``:
``+1`` when every neighbour is higher (a boundary minimum), ``0`` for one run, negative for a
boundary "saddle" (the classical count for a Morse function on a surface with boundary, which
adds the boundary points where ``-grad f`` leaves the surface).

**Rule.** Boundary vertices are reported as *regular*, as in the authors' code, and the sum of
their lower-link indices is kept as :attr:`CriticalPoints.boundary_index`, so that always::

    raw_balance + boundary_index == V - E + F          (any field, any mesh)

``boundary_index == 0`` whenever the field *enters* the surface from every loop: the interior
neighbours of each lower-loop vertex lie above it and those of each upper-loop vertex below it.
This holds when the loops are level sets at the field's extremes (lower loops at the minimum, upper
at the maximum: horizontal cuts with the default field), and also for loops at different levels or
tilted cuts of vertical members. Proof: an upper-loop vertex has all interior neighbours below,
one lower run, index 0; a lower-loop vertex has only its two loop neighbours (the ends of its fan)
as candidates for lower neighbours, index ``1 - #(lower loop neighbours)``, and summed over a loop
of ``L`` vertices and ``L`` edges, each edge counted once at its higher end, that is ``L - L = 0``.
(Also assumed: no interior edge joins two loop vertices, i.e. no "ear" triangle with two boundary
edges and no chord, so that each fan has an interior neighbour between its two ends.) Then ``#max + #min - sum(m) == V - E + F`` for
the raw interior points. The x^2 - y^2 field on a disk is an example where it fails: the rim is
no level set, its two lowest points are boundary minima (``boundary_index = 2``).

Loops in the middle range
-------------------------
A loop the field *leaves* breaks ``boundary_index == 0``: the rim of a horizontal side outlet or
of a flange at mid-height is no level set at an extreme, and the height function restricted to it
has boundary minima, maxima and saddles (on a T pipe the saddle under the outlet slides along the
outlet's horizontal bottom line onto the rim: 0 interior saddles, ``boundary_index = -1``,
``chi = -1``). Counting interior points only then misses the topology silently. Two remedies,
both kept: the boundary points are counted (:attr:`CriticalPoints.boundary_terms`, per loop
:meth:`CriticalPoints.loop_term`, and :attr:`CriticalPoints.balance` = interior + boundary, which
is always chi); and, as the slicer does, the classified interfaces are passed in
(``interfaces``): every lower loop is pushed before and every upper loop after all other
vertices, which is the orientation of the slicing field (0 on the lower loops, 1 on the upper
ones). Then the field enters the surface from every loop, ``refined_boundary_index == 0`` and
``euler_balance == chi`` (T pipe: one saddle, on the outlet's flat top line, where its two sides meet; a drooping arm's rim
as an upper loop: a minimum and a saddle next to it, where the height falls towards a loop the
slicing field rises to).

The paper's classification with ``|d_i| <= eps_v`` filtered out (eq. 4-5) is reported as well
(:attr:`CriticalPoints.paper`); it is not guaranteed to balance (filtered differences can hide
sign changes), which is why the refined set is built from the symbolic detector.

Refined set
-----------
* **Interface loops**: a loop whose values all lie within ``tol = config.persistence * (max f -
  min f)`` of the minimum (maximum) is an interface; the refined detector moves its vertices before
  (after) every other vertex in the order. Where the field enters the surface from every loop this
  changes nothing; where noise has pushed an interior vertex next to a cut across the cut's level,
  the spurious minimum (maximum) and the boundary saddle it makes with the loop vanish together, so
  :attr:`CriticalPoints.refined_boundary_index` returns to 0. In general ``euler_balance +
  refined_boundary_index == V - E + F``.
* **Persistence** (both sides together): a union-find sweep over vertices in the refined order
  pairs every interior minimum with the saddle where its sublevel component merges into an older one
  (elder rule), and likewise for maxima on superlevel sets. The sweep runs on the *basin graph*:
  every vertex descends to a minimum along its lowest neighbour (pointer jumping), each mesh edge
  between two basins is a pass at the height of its higher end, and Kruskal on the (few) basins
  with the elder rule gives exactly the 0-dimensional persistence pairs. Pairs of an interior
  extremum and an interior saddle with persistence ``< tol`` are cancelled together: the extremum
  is dropped and the saddle's multiplicity decreases by one (a saddle never loses more units than
  its multiplicity). Each cancellation removes +1 and -1, so the balance is kept exactly.
* **Clustering** (eq. 10): saddles closer than ``tau = config.cluster_radius_edges *
  mesh.mean_edge_length`` (geodesically: the solver's distances if one is given, else graph
  Dijkstra on :attr:`Mesh.edge_graph` truncated at ``tau``; candidate pairs come from a k-d tree,
  as the Euclidean distance bounds the geodesic one from below) form clusters (single linkage). The
  representative has the highest confidence, ties to the lowest field value then the lowest
  geometric rank (:attr:`Mesh.vertex_rank`),
  and carries the summed multiplicity, so the balance is kept.

Confidence (eq. 6-9), made unit-free
------------------------------------
``sigma_v`` (eq. 6) is the median of the significant ``|d_i|`` (field units); eq. 9's
``sigma / (sigma + 1)`` would depend on the units of the field and of the mesh. We use the
dimensionless signal strength ``sigma_hat = sigma_v / (l_v * g)``, where ``l_v`` is the mean
length of the edges at ``v`` and ``g`` the median of ``|f_a - f_b| / |p_a - p_b|`` over all mesh edges
(the field's typical slope): ``sigma_hat`` is the ring's median significant difference in units of
the typical difference across an edge of that length, unchanged when the field or the mesh is
rescaled. ``phi`` (eq. 7) uses the filtered sign changes ``C`` (its ``C = 0`` branch is clipped to
[0, 1], and its ``1e-10`` becomes ``1e-10 * (max f - min f)``), ``rho`` (eq. 8) is 1.0 for closed
and 0.7 for open rings, and ``confidence = min(1, sigma_hat * phi * rho / (sigma_hat + 1))``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .config import CriticalConfig
from .errors import ConfigError, FieldError, first_indices
from .morse import basin_tree, symbolic_rank
from .tolerances import TOL

log = logging.getLogger(__name__)

#: ring quality factor rho of eq. 8
RHO_CLOSED, RHO_OPEN = 1.0, 0.7


class RawCandidates(NamedTuple):
    """The unrefined saddles of the raw detector (symbolic perturbation, no epsilon).

    Attributes
    ----------
    vertex : (c,) int64
    sign_changes : (c,) int64
        ``C`` of eq. 4 (even, >= 4).
    multiplicity : (c,) int64
        ``C / 2 - 1``.
    confidence : (c,) float64
        Eq. 9 (unit-free form, see the module docstring).
    """

    vertex: np.ndarray
    sign_changes: np.ndarray
    multiplicity: np.ndarray
    confidence: np.ndarray


class PaperClassification(NamedTuple):
    """Eq. 4 with ``|d_i| <= eps_v`` filtered out, boundary vertices regular (the authors' rule).

    Attributes
    ----------
    saddles, multiplicity, maxima, minima : int64 arrays
    balance : int
        ``#maxima + #minima - sum(multiplicity)``; may differ from the Euler characteristic.
    """

    saddles: np.ndarray
    multiplicity: np.ndarray
    maxima: np.ndarray
    minima: np.ndarray
    balance: int


@dataclass(frozen=True, eq=False)
class CriticalPoints:
    """Critical points of a field on a mesh (see the module docstring for every step).

    Attributes
    ----------
    saddles : (s,) int64
        Refined saddle vertices, sorted by ``(field, index)``; these feed the field stage.
    multiplicity : (s,) int64
        Summed multiplicity of each refined saddle's cluster (after cancellation).
    confidence : (s,) float64
        Confidence (eq. 9) of each representative.
    maxima, minima : int64
        Refined interior extrema (not cancelled by persistence), sorted by vertex.
    eps : (n,) float64
        Adaptive epsilon of eq. 5 (field units).
    cluster_id : (c,) int64
        For each raw candidate, the index into ``saddles`` of its cluster; -1 if it was cancelled
        (persistence) or is no saddle of the refined detector (next to an interface loop).
    candidates : RawCandidates
        The raw saddles.
    raw_maxima, raw_minima : int64
        Interior extrema of the raw detector.
    euler_balance : int
        ``#maxima + #minima - sum(multiplicity)`` of the refined set.
    raw_balance : int
        The same for the raw detector.
    boundary_index : int
        Sum of the lower-link indices of the boundary vertices; ``raw_balance + boundary_index``
        is always the Euler characteristic, and ``boundary_index == 0`` when the boundary loops
        are level sets at the field's extremes.
    refined_boundary_index : int
        The same for the refined detector (interface loops pushed beyond the extremes);
        ``euler_balance + refined_boundary_index`` is always the Euler characteristic.
    euler_characteristic : int
        ``V - E + F`` of the mesh.
    paper : PaperClassification
        The eps-filtered classification of eq. 4-5.
    cancelled : (p, 2) int64
        Cancelled ``(extremum, saddle)`` vertex pairs.
    persistence : (p,) float64
        Their persistence (field units).
    field : (n,) float64
        The field used.
    boundary_terms : (n,) int64
        Lower-link index of every boundary vertex under the refined detector (0 inside); a loop's
        sum is its contribution to the balance (:meth:`loop_term`).
    """

    saddles: np.ndarray
    multiplicity: np.ndarray
    confidence: np.ndarray
    maxima: np.ndarray
    minima: np.ndarray
    eps: np.ndarray
    cluster_id: np.ndarray
    candidates: RawCandidates
    raw_maxima: np.ndarray
    raw_minima: np.ndarray
    euler_balance: int
    raw_balance: int
    boundary_index: int
    refined_boundary_index: int
    euler_characteristic: int
    paper: PaperClassification
    cancelled: np.ndarray
    persistence: np.ndarray
    field: np.ndarray
    boundary_terms: np.ndarray | None = None

    @property
    def balance(self) -> int:
        """``euler_balance + refined_boundary_index``: interior and boundary critical points; always chi."""
        return int(self.euler_balance + self.refined_boundary_index)

    @property
    def balanced(self) -> bool:
        """Whether the interior critical points alone account for the topology (``euler_balance == chi``)."""
        return int(self.euler_balance) == int(self.euler_characteristic)

    def loop_term(self, vertices) -> int:
        """The boundary critical points of one loop: the sum of its vertices' lower-link indices."""
        if self.boundary_terms is None:
            return 0
        return int(self.boundary_terms[np.asarray(vertices, dtype=np.int64)].sum())

    def to_dict(self, mesh) -> dict:
        """JSON-ready summary for ``info --json``.

        Parameters
        ----------
        mesh : Mesh
            The mesh the points were computed on (for positions, in mesh units).

        Returns
        -------
        dict
            ``{"saddles": [{"vertex", "position", "multiplicity", "confidence"}], "maxima": [...],
            "minima": [...], "euler_balance": int, "boundary_balance": int, "balance": int,
            "euler_characteristic": int}`` with plain Python types: ``euler_balance`` counts the
            interior points, ``boundary_balance`` the boundary ones, ``balance`` their sum.
        """
        V = np.asarray(mesh.V)

        def point(v):
            return {"vertex": int(v), "position": [float(x) for x in V[int(v)]]}

        return {
            "saddles": [
                {**point(v), "multiplicity": int(m), "confidence": float(c)}
                for v, m, c in zip(self.saddles, self.multiplicity, self.confidence)
            ],
            "maxima": [point(v) for v in self.maxima],
            "minima": [point(v) for v in self.minima],
            "euler_balance": int(self.euler_balance),
            "boundary_balance": int(self.refined_boundary_index),
            "balance": self.balance,
            "euler_characteristic": int(self.euler_characteristic),
        }


# --------------------------------------------------------------------------------------- field
def axis_distance_field(mesh, axis="z") -> np.ndarray:
    """Eq. 2: ``f_i = p_i^a - min_j p_j^a``.

    Parameters
    ----------
    mesh : Mesh
    axis : str or (3,) float
        ``"x"``, ``"y"``, ``"z"`` (optionally ``"-z"``) or a direction.

    Returns
    -------
    (n,) float64
    """
    h = np.asarray(mesh.heights(axis), dtype=np.float64)
    return h - h.min() if h.size else h


def validate_field(field, n_vertices: int) -> np.ndarray:
    """A float64 copy of ``field`` after checking its shape and finiteness.

    Raises
    ------
    FieldError
        Wrong length or shape, or NaN/inf values.
    """
    f = np.asarray(field)
    if f.ndim != 1 or f.shape[0] != n_vertices:
        raise FieldError(
            f"the field must be a (n,) array with one value per vertex (n = {n_vertices}), got shape {f.shape}"
        )
    if not (np.issubdtype(f.dtype, np.number) or f.dtype == bool):
        raise FieldError(f"the field must be numeric, got dtype {f.dtype}")
    f = f.astype(np.float64)
    bad = ~np.isfinite(f)
    if bad.any():
        raise FieldError(
            f"the field has {int(bad.sum())} non-finite values (first vertices {first_indices(bad)}); "
            "replace NaN/inf before looking for critical points"
        )
    return f


def boundary_sides(mesh, f: np.ndarray) -> np.ndarray:
    """-1 on boundary loops whose mean field value is below mid-range, +1 above, 0 on interior vertices.

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64

    Returns
    -------
    (n,) int8
    """
    side = np.zeros(f.size, dtype=np.int8)
    if f.size == 0:
        return side
    mid = 0.5 * (float(f.min()) + float(f.max()))
    for loop in mesh.boundary_loops:
        side[loop] = -1 if f[loop].mean() < mid else 1
    return side


# --------------------------------------------------------------------------------------- rings
def _cyclic_changes(owner: np.ndarray, pos: np.ndarray, n: int, cyclic: np.ndarray) -> np.ndarray:
    """Sign changes of ``pos`` within each owner group (entries grouped and ordered by owner).

    Parameters
    ----------
    owner : (e,) int64, non-decreasing
    pos : (e,) bool
    n : int
    cyclic : (n,) bool
        Count the wrap-around pair (last, first) too.

    Returns
    -------
    (n,) int64
    """
    C = np.zeros(n, dtype=np.int64)
    if owner.size == 0:
        return C
    same = owner[1:] == owner[:-1]
    change = same & (pos[1:] != pos[:-1])
    C += np.bincount(owner[1:][change], minlength=n)
    counts = np.bincount(owner, minlength=n)
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    wrap = cyclic & (counts >= 2)
    v = np.flatnonzero(wrap)
    C[v] += pos[start[v]] != pos[start[v + 1] - 1]
    return C


def _lower_runs(owner: np.ndarray, lower: np.ndarray, n: int) -> np.ndarray:
    """Maximal runs of ``lower`` entries in each (linear) group."""
    first = np.ones(owner.size, dtype=bool)
    first[1:] = owner[1:] != owner[:-1]
    starts = lower.copy()
    starts[1:] &= ~(lower[:-1] & ~first[1:])
    return np.bincount(owner[starts], minlength=n).astype(np.int64)


def _valence_classes(rings):
    """Yield ``(k, vertices, entries)`` with ``entries (n_k, k)`` the ring slots of vertices of valence k."""
    sizes = rings.sizes
    for k in np.unique(sizes):
        if k == 0:
            continue
        verts = np.flatnonzero(sizes == k)
        yield int(k), verts, rings.ptr[verts][:, None] + np.arange(k)


def adaptive_epsilon(rings, f: np.ndarray, eps_floor: float) -> np.ndarray:
    """Eq. 5: ``eps_v = max(eps_floor, min(0.1 Q_0.1(Delta_N), 0.01 (max_N f - min_N f)))``.

    ``Delta_N`` are the absolute differences of all pairs of distinct ring neighbours; ``Q_0.1``
    is numpy's linear-interpolation 10th percentile. Vertices with fewer than two neighbours get
    ``eps_floor``.

    Parameters
    ----------
    rings : OneRings
    f : (n,) float64
    eps_floor : float
        Absolute floor (field units): ``config.eps_global * (max f - min f)``.

    Returns
    -------
    (n,) float64
    """
    n = f.size
    eps = np.full(n, float(eps_floor))
    for k, verts, entries in _valence_classes(rings):
        if k < 2:
            continue
        vals = f[rings.nbr[entries]]  # (n_k, k)
        iu, ju = np.triu_indices(k, 1)
        diffs = np.abs(vals[:, iu] - vals[:, ju])
        q = np.quantile(diffs, 0.1, axis=1)
        spread = vals.max(axis=1) - vals.min(axis=1)
        eps[verts] = np.maximum(eps_floor, np.minimum(0.1 * q, 0.01 * spread))
    return eps


class _Morse(NamedTuple):
    sign_changes: np.ndarray  # (n,) C of every vertex (cyclic on closed rings, linear on open fans)
    maxima: np.ndarray
    minima: np.ndarray
    saddles: np.ndarray
    multiplicity: np.ndarray
    boundary_index: int  # sum over open fans of 1 - #lower runs
    boundary_terms: np.ndarray | None = None  # (n,) 1 - #lower runs on open fans, 0 on closed rings


def _detect(rings, rank: np.ndarray) -> _Morse:
    """Eq. 3-4 on the perturbed order ``rank``; lower-link indices of the boundary vertices."""
    n = rank.size
    owner = rings.owner
    lower = rank[owner] > rank[rings.nbr]  # d_i > 0: neighbour i is below v
    C = _cyclic_changes(owner, lower, n, rings.closed)
    n_lower = np.bincount(owner[lower], minlength=n)
    closed = rings.closed
    maxima = np.flatnonzero(closed & (C == 0) & (n_lower == rings.sizes))
    minima = np.flatnonzero(closed & (C == 0) & (n_lower == 0))
    saddles = np.flatnonzero(closed & (C >= 4))
    runs = _lower_runs(owner, lower, n)
    terms = np.where(closed, 0, 1 - runs).astype(np.int64)
    return _Morse(C, maxima, minima, saddles, C[saddles] // 2 - 1, int((1 - runs[~closed]).sum()), terms)


def interface_sides(mesh, f: np.ndarray, tol: float) -> np.ndarray:
    """-1 on loops within ``tol`` of the field's minimum, +1 within ``tol`` of its maximum, else 0.

    Parameters
    ----------
    mesh : Mesh
    f : (n,) float64
    tol : float
        Field units (``config.persistence * (max f - min f)``).

    Returns
    -------
    (n,) int8
    """
    out = np.zeros(f.size, dtype=np.int8)
    if f.size == 0:
        return out
    lo, hi = float(f.min()), float(f.max())
    mid = 0.5 * (lo + hi)
    for loop in mesh.boundary_loops:
        vals = f[loop]
        near_lo, near_hi = vals.max() - lo <= tol, hi - vals.min() <= tol
        if near_lo and (not near_hi or vals.mean() < mid):
            out[loop] = -1
        elif near_hi:
            out[loop] = 1
    return out


# --------------------------------------------------------------------------------------- confidence
def _confidence(mesh, rings, f, eps, vertices, filtered_C, slope, tiny):
    """Eq. 6-9 for ``vertices`` (unit-free signal strength, see the module docstring)."""
    out = np.zeros(vertices.size)
    if vertices.size == 0:
        return out
    where = np.full(f.size, -1, dtype=np.int64)
    where[vertices] = np.arange(vertices.size)
    sizes = rings.sizes
    for k in np.unique(sizes[vertices]):
        if k == 0:
            continue
        verts = vertices[sizes[vertices] == k]
        entries = rings.ptr[verts][:, None] + np.arange(k)
        nb = rings.nbr[entries]
        d = f[verts][:, None] - f[nb]  # (n_k, k), eq. 3
        sig = np.abs(d) > eps[verts][:, None]
        absd = np.where(sig, np.abs(d), np.nan)
        has = sig.any(axis=1)
        sigma = np.zeros(verts.size)
        if has.any():
            sigma[has] = np.nanmedian(absd[has], axis=1)  # eq. 6
        edge_len = np.linalg.norm(mesh.V[nb] - mesh.V[verts][:, None, :], axis=2).mean(axis=1)
        scale = edge_len * slope
        sigma_hat = np.divide(sigma, scale, out=np.zeros_like(sigma), where=scale > 0)
        C = filtered_C[verts]
        n_pos = (sig & (d > 0)).sum(axis=1)
        n_neg = (sig & (d < 0)).sum(axis=1)
        phi = np.zeros(verts.size)
        c0 = C == 0
        if c0.any():
            std = d[c0].std(axis=1)
            mean_abs = np.abs(d[c0]).mean(axis=1)
            phi[c0] = np.clip(1.0 - std / (mean_abs + tiny), 0.0, 1.0)
        c2 = C == 2
        hi = np.maximum(n_pos, n_neg)
        phi[c2] = np.divide(np.minimum(n_pos, n_neg), hi, out=np.zeros(verts.size), where=hi > 0)[c2]
        c4 = (C >= 4) & (C % 2 == 0)
        phi[c4] = 1.0 / (1.0 + 0.1 * np.abs(C[c4] - 4))
        rho = np.where(rings.closed[verts], RHO_CLOSED, RHO_OPEN)
        out[where[verts]] = np.minimum(1.0, sigma_hat * phi * rho / (sigma_hat + 1.0))  # eq. 9
    return out


# --------------------------------------------------------------------------------------- persistence
def persistence_pairs(rings, edges: np.ndarray, f: np.ndarray, rank: np.ndarray):
    """0-dimensional sublevel persistence pairs ``(minimum, merge vertex, persistence)``.

    Every vertex descends along its lowest neighbour to a minimum (a vertex with no lower
    neighbour: interior minima, boundary minima, isolated vertices); an edge between two basins is
    a pass at the rank of its higher end. Kruskal on the basin graph (scipy's minimum spanning
    tree, then a union-find over its edges in rank order) with the elder rule gives the pairs.

    Parameters
    ----------
    rings : OneRings
    edges : (e, 2) int64
    f : (n,) float64
    rank : (n,) int64
        :func:`symbolic_rank` of ``f`` (pass ``n - 1 - rank`` and ``-f`` for superlevel sets).

    Returns
    -------
    minima : (p,) int64
        The younger minimum of each merge.
    merge : (p,) int64
        The vertex where its component merges into an older one.
    persistence : (p,) float64
        ``f[merge] - f[minima]`` (>= 0).
    """
    n = f.size
    order = np.empty(n, dtype=np.int64)
    order[rank] = np.arange(n, dtype=np.int64)
    tree = basin_tree(rings, edges, rank)
    minima = tree.minima
    B = minima.size
    parent = list(range(B))
    birth = rank[minima].tolist()  # basins are indexed in vertex order; birth = rank of the minimum

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    dead, at = [], []
    for i, j, wk in zip(tree.i.tolist(), tree.j.tolist(), tree.w.tolist()):
        ri, rj = find(i), find(j)
        if ri == rj:  # cannot happen on a spanning forest; kept for safety
            continue
        young, old = (ri, rj) if birth[ri] > birth[rj] else (rj, ri)
        dead.append(young)
        at.append(wk)
        parent[young] = old
    dead_v = minima[np.asarray(dead, dtype=np.int64)]
    merge_v = order[np.asarray(at, dtype=np.int64)]
    return dead_v, merge_v, f[merge_v] - f[dead_v]


def _cancel_pairs(ext, sad, pers, capacity, threshold, tiebreak=None):
    """Accept pairs with persistence < threshold, at most ``capacity[saddle]`` per saddle.

    Equal persistences are decided by ``tiebreak[extremum]`` (a vertex order; default the index).
    """
    ok = pers < threshold
    ext, sad, pers = ext[ok], sad[ok], pers[ok]
    if ext.size == 0:
        return ext, sad, pers
    tb = ext if tiebreak is None else np.asarray(tiebreak)[ext]
    srt = np.lexsort((tb, pers, sad))  # by saddle, then persistence, then vertex order
    s_sorted = sad[srt]
    first = np.ones(srt.size, dtype=bool)
    first[1:] = s_sorted[1:] != s_sorted[:-1]
    start = np.maximum.accumulate(np.where(first, np.arange(srt.size), 0))
    within = np.arange(srt.size) - start
    take = srt[within < capacity[s_sorted]]
    take = take[np.lexsort((ext[take], pers[take]))]
    return ext[take], sad[take], pers[take]


def _significant(x: np.ndarray, digits: int) -> np.ndarray:
    """``x`` rounded to ``digits`` significant digits (0 stays 0)."""
    x = np.asarray(x, dtype=np.float64)
    mag = np.floor(np.log10(np.abs(np.where(x == 0, 1.0, x))))
    scale = 10.0 ** (digits - 1 - mag)
    return np.round(x * scale) / scale


# --------------------------------------------------------------------------------------- clustering
#: up to this many saddles, :func:`_with_neighbour` compares all pairs in numpy (a few ms) instead
#: of importing and building a kd-tree (importing ``scipy.spatial`` alone costs ~0.1 s at start-up)
DENSE_PAIRS_MAX = 2048


def _with_neighbour(X: np.ndarray, r: float) -> np.ndarray:
    """Indices (ascending) of the points of ``X`` (s, 3) with another point within distance ``r``."""
    s = X.shape[0]
    if s > DENSE_PAIRS_MAX:
        from scipy.spatial import cKDTree  # deferred: start-up time (see DENSE_PAIRS_MAX)

        return np.unique(cKDTree(X).query_pairs(r, output_type="ndarray"))
    has = np.zeros(s, dtype=bool)
    rows = max(1, (1 << 18) // max(s, 1))  # blocks of ~256k pairs
    for a in range(0, s, rows):
        Dx = X[a : a + rows, None, :] - X[None, :, :]
        near = np.einsum("ijk,ijk->ij", Dx, Dx) <= r * r
        near[np.arange(near.shape[0]), np.arange(a, a + near.shape[0])] = False  # not itself
        has[a : a + rows] = near.any(axis=1)
    return np.flatnonzero(has)


def _cluster(mesh, saddles, tau, solver):
    """Single-linkage clusters of ``saddles`` closer than ``tau`` (geodesic); labels (s,) int64."""
    s = saddles.size
    labels = np.arange(s, dtype=np.int64)
    if s < 2 or tau <= 0:
        return labels
    involved = _with_neighbour(mesh.V[saddles], tau)  # Euclid <= geodesic: only these can have a geodesic pair
    if involved.size == 0:
        return labels
    col = np.full(mesh.n_vertices, -1, dtype=np.int64)
    col[saddles] = np.arange(s)
    rows, cols = [], []
    chunk = max(1, int(2_000_000 // max(mesh.n_vertices, 1)))
    for start in range(0, involved.size, chunk):
        src = involved[start : start + chunk]
        if solver is not None:
            D = np.atleast_2d(solver.distances([np.array([v]) for v in saddles[src]], max_distance=tau))
        else:
            D = np.atleast_2d(csgraph.dijkstra(mesh.edge_graph, directed=False, indices=saddles[src], limit=tau))
        Ds = D[:, saddles]
        i, j = np.nonzero(Ds < tau)
        keep = src[i] != j
        rows.append(src[i][keep])
        cols.append(j[keep])
    r, c = np.concatenate(rows), np.concatenate(cols)
    A = sp.coo_matrix((np.ones(r.size), (r, c)), shape=(s, s))
    _, labels = csgraph.connected_components(A, directed=False)
    return labels.astype(np.int64)


# --------------------------------------------------------------------------------------- main
def find_critical_points(
    mesh, field=None, *, axis="z", config: CriticalConfig = CriticalConfig(), solver=None, interfaces=None
) -> CriticalPoints:
    """Saddles, maxima and minima of a vertex field (paper sec. 2.1.1).

    Parameters
    ----------
    mesh : Mesh
        A manifold, consistently oriented surface, possibly with boundary.
    field : (n,) float, optional
        Vertex field; default the axis-distance field of eq. 2 along ``axis``.
    axis : str or (3,) float
        Build axis for the default field.
    config : CriticalConfig
        ``eps_global`` (relative to the field range), ``cluster_radius_edges`` (in mean edge
        lengths), ``persistence`` (fraction of the field range).
    solver : GeodesicSolver, optional
        Geodesic distances for clustering (``solver.distances(source_sets, max_distance=tau)``);
        graph Dijkstra on mesh edges if omitted.
    interfaces : (n,) int, optional
        The classified interface loops: -1 on the vertices of lower loops, +1 on upper ones, 0
        elsewhere (the slicer passes its :class:`~igl_slicer.boundaries.Boundaries`). The refined
        detector pushes those loops beyond the field's extremes, as the slicing field does (0 on
        every lower loop, 1 on every upper one), so a loop the height field *leaves* (an upper
        loop at mid-height: a side outlet, a flange rim) is counted like a top cut and its
        boundary critical points become interior ones: ``euler_balance == chi`` (see "Loops in
        the middle range" in the module docstring). Without it, :func:`interface_sides` decides.

    Returns
    -------
    CriticalPoints

    Raises
    ------
    FieldError
        The field has the wrong length or non-finite values.
    ConfigError
        ``config`` is out of range.
    """
    if not isinstance(config, CriticalConfig):
        raise ConfigError(f"config must be a CriticalConfig, got {type(config).__name__}")
    config.validate()
    n = mesh.n_vertices
    f = axis_distance_field(mesh, axis) if field is None else validate_field(field, n)
    frange = float(f.max() - f.min()) if n else 0.0
    rings = mesh.one_rings
    owner = rings.owner
    closed = rings.closed

    # ---- raw detector with the symbolic perturbation (eq. 3-4)
    side = boundary_sides(mesh, f)
    geo = mesh.vertex_rank  # geometric tie-break: the result does not depend on the numbering
    rank = symbolic_rank(f, side, tiebreak=geo)
    raw = _detect(rings, rank)
    raw_balance = int(raw.maxima.size + raw.minima.size - raw.multiplicity.sum())
    chi = int(mesh.euler_characteristic)

    # ---- eq. 5 and the paper's filtered classification
    eps = adaptive_epsilon(rings, f, config.eps_global * frange)
    d = f[owner] - f[rings.nbr]
    keep = np.flatnonzero(np.abs(d) > eps[owner])
    C_f = _cyclic_changes(owner[keep], d[keep] > 0, n, closed)
    n_sig = np.bincount(owner[keep], minlength=n)
    n_pos = np.bincount(owner[keep][d[keep] > 0], minlength=n)
    sizes = rings.sizes
    full = closed & (n_sig == sizes) & (sizes > 0)
    p_max = np.flatnonzero(full & (C_f == 0) & (n_pos == sizes))
    p_min = np.flatnonzero(full & (C_f == 0) & (n_pos == 0))
    p_sad = np.flatnonzero(closed & (C_f >= 4) & (C_f % 2 == 0))
    p_mult = C_f[p_sad] // 2 - 1
    paper = PaperClassification(p_sad, p_mult, p_max, p_min, int(p_max.size + p_min.size - p_mult.sum()))

    # ---- refined detection: interface loops pushed beyond the field's extremes
    threshold = config.persistence * frange
    iface = interface_sides(mesh, f, threshold)
    if interfaces is not None:
        given = np.asarray(interfaces)
        if given.shape != (n,):
            raise FieldError(f"interfaces must have one entry per vertex (n = {n}), got shape {given.shape}")
        iface = np.where(given != 0, np.sign(given), iface).astype(np.int8)
    rank_rel = rank if not iface.any() else symbolic_rank(f, side, iface, tiebreak=geo)
    rel = raw if rank_rel is rank else _detect(rings, rank_rel)

    # ---- confidence (eq. 6-9) of raw and refined candidates
    E = mesh.edges
    slope = 0.0
    if E.size:
        L = mesh.edge_lengths
        ok = L > 0
        slope = float(np.median(np.abs(f[E[ok, 0]] - f[E[ok, 1]]) / L[ok])) if ok.any() else 0.0
        if slope == 0.0 and mesh.bbox_diagonal > 0:
            slope = frange / mesh.bbox_diagonal
    tiny = TOL.confidence_floor * frange if frange > 0 else TOL.tiny
    scored = np.union1d(raw.saddles, rel.saddles)
    conf_all = np.zeros(n)
    conf_all[scored] = _confidence(mesh, rings, f, eps, scored, C_f, slope, tiny)

    # ---- persistence: cancel noise-born extremum/saddle pairs together
    capacity = np.zeros(n, dtype=np.int64)
    capacity[rel.saddles] = rel.multiplicity
    is_min = np.zeros(n, dtype=bool)
    is_min[rel.minima] = True
    is_max = np.zeros(n, dtype=bool)
    is_max[rel.maxima] = True
    m_ext, m_sad, m_pers = persistence_pairs(rings, E, f, rank_rel)
    M_ext, M_sad, M_pers = persistence_pairs(rings, E, -f, n - 1 - rank_rel)
    ext = np.concatenate([m_ext, M_ext])
    sad = np.concatenate([m_sad, M_sad])
    pers = np.concatenate([m_pers, M_pers])
    interior = np.concatenate([is_min[m_ext], is_max[M_ext]]) & (capacity[sad] > 0)
    c_ext, c_sad, c_pers = _cancel_pairs(ext[interior], sad[interior], pers[interior], capacity, threshold, geo)
    remaining = capacity.copy()
    np.subtract.at(remaining, c_sad, 1)
    dropped = np.zeros(n, dtype=bool)
    dropped[c_ext] = True
    maxima = rel.maxima[~dropped[rel.maxima]]
    minima = rel.minima[~dropped[rel.minima]]

    # ---- clustering of the remaining saddles (eq. 10)
    live = rel.saddles[remaining[rel.saddles] > 0]
    live_conf = conf_all[live]
    tau = config.cluster_radius_edges * mesh.mean_edge_length if E.size else 0.0
    labels = _cluster(mesh, live, tau, solver)
    n_clusters = int(labels.max()) + 1 if labels.size else 0
    # representative: highest confidence (compared to 12 significant digits, so round-off from the
    # ring order cannot decide), then lowest field value, then the geometric vertex order
    pick = np.lexsort((geo[live], f[live], -_significant(live_conf, 12), labels))
    first = np.ones(pick.size, dtype=bool)
    first[1:] = labels[pick][1:] != labels[pick][:-1]
    reps = pick[first]  # one per cluster, in label order
    cluster_mult = np.bincount(labels, weights=remaining[live], minlength=n_clusters).astype(np.int64)
    out_order = np.argsort(rank[live[reps]], kind="stable")
    saddles = live[reps][out_order]
    multiplicity = cluster_mult[out_order]
    confidence = live_conf[reps][out_order]
    label_to_out = np.empty(n_clusters, dtype=np.int64)
    label_to_out[out_order] = np.arange(n_clusters)
    vertex_cluster = np.full(n, -1, dtype=np.int64)
    vertex_cluster[live] = label_to_out[labels]
    cluster_id = vertex_cluster[raw.saddles]
    euler_balance = int(maxima.size + minima.size - multiplicity.sum())
    if euler_balance != chi:
        loops_off = [j for j, lp in enumerate(mesh.boundary_loops) if rel.boundary_terms[lp].sum() != 0]
        log.info(
            "critical points: interior balance %d != chi %d; boundary critical points %+d on %d loop(s) the "
            "field leaves (pass the classified interfaces to count them as the slicing field does)",
            euler_balance, chi, rel.boundary_index, len(loops_off),
        )

    log.info(
        "critical points: raw %d max, %d min, %d saddles (balance %d + boundary %d = chi %d); refined %d max, "
        "%d min, %d saddles after %d cancellations and %d clusters (balance %d)",
        raw.maxima.size, raw.minima.size, raw.saddles.size, raw_balance, raw.boundary_index, chi, maxima.size,
        minima.size, saddles.size, c_ext.size, n_clusters, euler_balance,
    )
    for a in (saddles, multiplicity, confidence, maxima, minima, eps, cluster_id, f, rel.boundary_terms):
        a.setflags(write=False)
    return CriticalPoints(
        saddles=saddles,
        multiplicity=multiplicity,
        confidence=confidence,
        maxima=maxima,
        minima=minima,
        eps=eps,
        cluster_id=cluster_id,
        candidates=RawCandidates(raw.saddles, raw.sign_changes[raw.saddles], raw.multiplicity, conf_all[raw.saddles]),
        raw_maxima=raw.maxima,
        raw_minima=raw.minima,
        euler_balance=euler_balance,
        raw_balance=raw_balance,
        boundary_index=raw.boundary_index,
        refined_boundary_index=rel.boundary_index,
        euler_characteristic=chi,
        paper=paper,
        cancelled=np.stack([c_ext, c_sad], axis=1).astype(np.int64).reshape(-1, 2),
        persistence=c_pers,
        field=f,
        boundary_terms=rel.boundary_terms,
    )

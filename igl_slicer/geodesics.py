"""Geodesic distances on a mesh: one solver object per mesh, factored once (paper sec. 2.2 (1)).

Every stage that needs distances (boundary classification, saddle clustering, the distance tensors
D_vn, D_vs, D_sn of eq. A1-A3) receives the same :class:`GeodesicSolver`, built once by
:func:`make_solver`. Distances are in **mesh units** (the units of ``mesh.V``); convert with
:meth:`igl_slicer.mesh.Mesh.to_units` before comparing them with millimetre parameters.

Contract (all backends)
-----------------------
``solver.distance(sources, max_distance=None)`` returns, for every vertex, the distance to the
*nearest* source vertex: exactly 0 on the sources, ``inf`` on vertices that no path reaches (other
connected components, unreferenced vertices). With ``max_distance = r`` every value ``<= r`` is the
backend's distance and every value ``> r`` is ``inf``; backends that can stop early do so
(Dijkstra, exact), the heat method computes in full and masks. ``solver.distances(source_sets,
max_distance)`` is the batched form, ``(k, n)``, row ``i`` equal to
``solver.distance(source_sets[i], r_i)``; ``max_distance`` is None, one radius for every set, or
a sequence of k radii (None or inf entries: that set is not truncated), so a stage can hand over
all its truncated queries at once (the field stage's saddle queries at ``2 R_k`` are one call).

Backends
--------
``dijkstra``
    :func:`scipy.sparse.csgraph.dijkstra` on :attr:`Mesh.edge_graph` (what the paper and the
    authors' code use). Shortest *edge* paths over-estimate surface distances (zig-zag), by 4-5 %
    on average on a Delaunay mesh, more on sliver-rich ones. ``min_only=True`` gives a multi-source
    query in one sweep; a batch of singleton sets is one call with ``min_only=False``.
``heat``
    The heat method (Crane et al.) with the factorisation computed once and reused by every query:
    libigl's ``heat_geodesics_precompute`` / ``heat_geodesics_solve`` on the intrinsic Delaunay
    triangulation (``use_intrinsic_delaunay=True``) with time step ``t = t_coef * h^2``
    (h = libigl's mean edge length). libigl shifts its output so that the *mean* over the sources
    is 0; we then clamp negatives and set the sources to exactly 0. Option
    ``library="potpourri3d"`` selects :class:`potpourri3d.MeshHeatMethodDistanceSolver`
    (intrinsic Delaunay plus mollification) instead. Neither library solves several source sets
    in one call and neither releases the GIL, so a batch is a loop of single queries.
``exact``
    Exact polyhedral (MMP, Kirsanov's implementation) distances from
    :class:`pygeodesic.geodesic.PyGeodesicAlgorithmExact`, built once per connected component.
    ``igl.exact_geodesic`` runs the same algorithm but traces a full path back to every target.
    Truncation: any surface path of length <= r from a source stays inside the Euclidean ball of
    radius r, so a query with ``max_distance = r`` runs on the sub-mesh of faces that have a vertex
    within ``r + L_max`` (longest edge) of a source (non-manifold rim vertices split by
    ``igl.split_nonmanifold``, components without a source dropped). Sub-mesh distances are never
    shorter than the full mesh's, and every shortest path of length <= r survives in the sub-mesh,
    so the values <= r are the full-mesh values. (pygeodesic's own ``max_distance`` cannot be used:
    for vertices the propagation never reached its wrapper converts an uninitialised source index
    and may raise ``OverflowError``; its stop points only stop propagation once ``max_distance``
    is also reached.) The sub-mesh is used when it keeps at most ``truncate_fraction`` (0.8) of
    the part's faces: building it costs about as much as propagating over 5-10 % of the part.
    Batches run in a pool of ``workers`` (default 2) forked processes that inherit the built
    algorithm objects, longest task first (untruncated, then by decreasing radius) so that a
    short task ends the batch; a source set that occurs twice in a batch is computed once, to
    the larger radius, and masked per row (its truncated rows then agree with a single query's
    to round-off, 1e-16 relative). Small batches (fewer than 2 distinct sets or fewer than
    ``min_parallel_work`` vertex-queries) and platforms without ``fork`` run serially. Results
    do not depend on the pool: every row goes back to its place and every query is
    deterministic. MMP can leave a reachable vertex without a distance (pygeodesic did for 1 of
    the 80,089 vertices of the irregular benchmark cylinder); :func:`fill_unreached` gives it the
    edge-path bound from its neighbours and logs a warning.

Measurements (this 2-core machine)
----------------------------------
``benchmarks/geodesics.py`` measures every backend against analytic distances at 5k-300k
vertices, and their effect on slicing; its tables and figures are in
``benchmarks/results/geodesics/`` and its conclusions in ``benchmarks/results/README.md``
("Geodesic backends"). In short: heat (libigl) stays the default, its layers lie 0.07-0.08 layer
heights from the exact backend's on average; exact is affordable up to ~20-40k vertices (its
share of a 21k-vertex slicing run is ~10 s on two free cores, 17 s serially). The tables below
are the measurements that chose the libraries and options.

Open cylinders of radius 1 (mesh units), rings spaced like the columns (h = 0.045 at 20k,
0.023 at 80k). "regular": aligned rings, one diagonal per quad (every quad a planar rectangle, so
the polyhedral truth is known exactly). "irregular": every vertex jittered along the surface by up
to 25 % of the spacing (boundary rings stay at z = 0 and z = H), diagonals flipped at random.
Queries: "ring" = all bottom-ring vertices (truth: z); "single" = one vertex at mid-height (truth:
the unrolled distance sqrt((r dtheta)^2 + dz^2)). Relative error, sources excluded, mean / max.
Times are CPU seconds per query (best of 5; exact: one run); the machine was shared (load
average 3.2-3.7 on 2 cores), so wall times ran up to 2x longer. "r = 0.1 H" is a single query with
``max_distance = 0.1 H`` (2.5 % of the vertices within reach).

======================  =======  ==========================  ==========================  =========
mesh / backend          setup    ring: time, mean / max       single: time, mean / max     r = 0.1 H
======================  =======  ==========================  ==========================  =========
20k regular  dijkstra   0.003 s  1.6 ms    0 / 0              2.6 ms  16.5 % / 41.4 %      0.2 ms
20k regular  heat igl   0.59 s   8.8 ms    0 / 0              8.4 ms  1.36 % / 15.8 %      9.3 ms
20k regular  heat pp3d  0.34 s   10.2 ms   0.055 % / 0.07 %   9.5 ms  1.29 % / 15.6 %      9.6 ms
20k regular  exact      0.045 s  0.080 s   0 / 0              0.89 s  0.004 % / 0.01 %     13 ms
20k irreg.   dijkstra   0.003 s  3.6 ms    1.98 % / 14.1 %    3.4 ms  5.97 % / 47.2 %      0.2 ms
20k irreg.   heat igl   0.42 s   7.2 ms    0.32 % / 10.8 %    7.1 ms  0.85 % / 11.9 %      7.2 ms
20k irreg.   heat pp3d  0.26 s   9.7 ms    0.43 % / 11.2 %    9.6 ms  0.77 % / 11.8 %      9.7 ms
20k irreg.   exact      0.045 s  4.9 s     0.029 % / 14.1 %   3.1 s   0.004 % / 0.01 %     20 ms
80k regular  dijkstra   0.013 s  7.2 ms    0 / 0              15 ms   16.5 % / 41.4 %      0.8 ms
80k regular  heat igl   5.8 s    51 ms     0 / 0              53 ms   1.23 % / 12.2 %      53 ms
80k regular  heat pp3d  2.7 s    46 ms     0.22 % / 0.29 %    47 ms   1.30 % / 15.6 %      47 ms
80k regular  exact      0.19 s   0.39 s    0 / 0              10.9 s  0.001 % / <0.005 %   52 ms
80k irreg.   dijkstra   0.029 s  15 ms     1.92 % / 17.6 %    16 ms   5.49 % / 32.7 %      0.7 ms
80k irreg.   heat igl   3.7 s    45 ms     0.31 % / 14.5 %    44 ms   0.82 % / 13.3 %      43 ms
80k irreg.   heat pp3d  2.6 s    45 ms     0.58 % / 17.0 %    47 ms   0.82 % / 13.8 %      46 ms
80k irreg.   exact      0.19 s   80-106 s  0.015 % / 17.6 %   48-72 s 0.001 % / 0.26 %     0.10 s
======================  =======  ==========================  ==========================  =========

The irregular ring maxima (14-18 %, exact included) are the reference's, not the solvers': next
to the jittered bottom ring a vertex's distance to the nearest ring *vertex* exceeds its height z.
Dijkstra's 16.5 % / 41 % on the regular mesh is lattice anisotropy (one diagonal direction: paths
along the other diagonal are staircases, up to sqrt(2) too long). The heat maxima sit a few edges
from the source. Truncated values agreed with the full query to 2e-16. Under heavier load CPU
times grow too (shared caches): the two ranges for exact at 80k are runs at load 3.5 and 5.3.

Batches (20k, same load): one Dijkstra call for 64 singleton sets on the irregular cylinder took
0.35-0.40 s against 0.43-0.46 s for the loop (the per-call overhead is small next to the sweep). The exact pool
needs free cores: 4 single-source queries on the regular 20k cylinder took 6.4 s pooled against
10.8 s serially at load 2.0, 2.5 s against 4.3 s and 5.1 s against 6.4 s in two runs at load 3.5
(1.25-1.7x), and in one run at load 3.5 the pool was slower (7.0 s against 5.3 s); the workers' CPU
time per query equals the parent's, so the spread is the other jobs on the machine.

Choice of the heat default: libigl. Both take the same time per query; potpourri3d's setup is
faster (0.26-0.34 s vs 0.42-0.59 s CPU at 20k, 2.6-2.7 s vs 3.7-5.8 s at 80k). On single sources
on the cylinders they are within 0.1 percentage point of each other (either way round); libigl
is better on the multi-source ring of the irregular cylinders (0.31 % vs 0.43-0.58 %) and on
every real part below, most clearly for single sources, which decides it. Relative error against pygeodesic (exact) on the
meshes in ``shared/data`` (mean over the lower loop as source / mean of four single sources):

=============  ======  ===================  ===================  ===================
mesh           t_coef  heat libigl          heat potpourri3d     dijkstra
=============  ======  ===================  ===================  ===================
y_shape (2k)   1       0.49 % / 1.27 %      0.55 % / 1.46 %      1.88 % / 8.92 %
y_shape        4       0.96 % / 2.66 %      0.98 % / 3.61 %
vase (1.8k)    1       0.69 % / 1.25 %      0.76 % / 2.44 %      0.07 % / 12.7 %
vase           4       1.00 % / 1.88 %      1.00 % / 4.19 %
simple_vase    1       0.13 % / 1.16 %      0.19 % / 1.27 %      0.46 % / 7.37 %
simple_vase    4       0.05 % / 0.93 %      0.08 % / 2.49 %
=============  ======  ===================  ===================  ===================

A larger time step helps on finely tessellated smooth surfaces (irregular 20k cylinder, single
source: 0.85 % at t = h^2, 0.41 % at 4 h^2; 40k icosphere: 0.49 % vs 0.29 %) but hurts on the
real, coarser parts (y_shape single sources 1.27 % -> 2.66 %), so the default stays
``t_coef = 1`` (t = h^2, the heat method's own recommendation). The intrinsic Delaunay flag costs
nothing per query and halves the error on non-Delaunay meshes (irregular 20k cylinder, single
source, t = h^2: 0.85 % vs 1.53 %). The largest heat errors lie a few edges from the sources.

Choice of the exact library: pygeodesic. One full single-source query on the irregular cylinder
took 10.9 s CPU with ``igl.exact_geodesic`` (all vertices as targets) against 3.1 s with pygeodesic
at 20k vertices (3.5x), and 0.61 s against 0.23 s at 5k; the distances agreed to 6e-9. Building
pygeodesic's mesh costs 0.05 s at 20k and 0.2 s at 80k. On the 21k-vertex truss of the benchmark
one query took 1.23 s CPU with pygeodesic, 1.27 s with tvb-gdist 2.9.2 (the same MMP code; its
wheel works with numpy 2, but it rebuilds the mesh per call) and 5.64 s with ``igl.exact_geodesic``;
tvb-gdist's working ``max_distance`` stops at the geodesic radius, which beat our sub-mesh by
only ~10 % (1.20 s against 1.34 s CPU with 92 % of the vertices within the radius). No faster
exact implementation installs here (the Chen-Han packages on PyPI do not build).

Choice of ``truncate_fraction``: the field's saddle queries on that truss (radius 2 R_k) kept
37-100 % of the faces; the sub-mesh took 0.34 s against 1.30 s for the full query at 37 %, 0.75 s
against 1.23 s at 67 %, and the same time at 91 % (1.11 s), so the sub-mesh pays up to about 85 %.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from abc import ABC, abstractmethod
from typing import Any, Protocol, runtime_checkable

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .config import GeodesicBackend, as_enum, solver_options
from .errors import ConfigError, DegenerateMeshError, GeodesicSourceError, MeshFormatError, first_indices
from .mesh import Mesh

log = logging.getLogger(__name__)

__all__ = [
    "GeodesicSolver",
    "DijkstraSolver",
    "HeatSolver",
    "ExactSolver",
    "make_solver",
    "BACKENDS",
]


@runtime_checkable
class GeodesicSolver(Protocol):
    """What every stage needs from a geodesic backend.

    Attributes
    ----------
    name : str
        ``"dijkstra"``, ``"heat"`` or ``"exact"``.
    mesh : Mesh
        The mesh the solver was built for.
    """

    name: str
    mesh: Mesh

    def distance(self, sources, max_distance: float | None = None) -> np.ndarray:
        """(n,) float64 distance of every vertex to the nearest source (mesh units)."""
        ...

    def distances(self, source_sets, max_distance=None) -> np.ndarray:
        """(k, n) float64: row i is ``distance(source_sets[i], max_distance[i])``.

        ``max_distance`` is None, one radius for every set, or one radius per set.
        """
        ...


# --------------------------------------------------------------------------- validation
def _as_sources(sources, n: int, where: str = "sources") -> np.ndarray:
    """Validated, sorted, unique (s,) int64 vertex indices; raises :class:`GeodesicSourceError`."""
    arr = np.asarray(sources)
    if arr.size == 0:
        raise GeodesicSourceError(f"{where}: no source vertices given; pass at least one vertex index")
    if arr.dtype == bool:
        raise GeodesicSourceError(
            f"{where}: got a boolean array of {arr.size} entries; pass vertex indices, "
            "e.g. np.flatnonzero(mask)"
        )
    if arr.dtype.kind not in "iu":
        raise GeodesicSourceError(
            f"{where}: vertex indices must be integers, got dtype {arr.dtype} "
            f"(first values {arr.ravel()[:5].tolist()}); pass an int array such as np.array([0, 5])"
        )
    if arr.ndim > 1:
        raise GeodesicSourceError(
            f"{where}: expected a 1-D array of vertex indices, got shape {arr.shape}; "
            "use distances() for several source sets"
        )
    arr = arr.reshape(-1)
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        raise GeodesicSourceError(
            f"{where}: {int(bad.sum())} of {arr.size} indices lie outside [0, {n}), "
            f"e.g. {first_indices(arr[bad])}; the mesh has {n} vertices"
        )
    return np.unique(arr.astype(np.int64))


def _as_limit(max_distance) -> float | None:
    """``None`` for no truncation, else a finite float >= 0."""
    if max_distance is None:
        return None
    try:
        r = float(max_distance)
    except (TypeError, ValueError):
        raise ConfigError(f"max_distance must be a number or None, got {max_distance!r}") from None
    if np.isnan(r) or r < 0:
        raise ConfigError(f"max_distance must be >= 0 (mesh units) or None, got {max_distance!r}")
    return None if np.isinf(r) else r


def _as_limits(max_distance, k: int) -> list[float | None]:
    """One truncation radius per source set: ``None``, one number for all, or a length-k sequence."""
    if max_distance is None or np.ndim(max_distance) == 0:
        return [_as_limit(max_distance)] * k
    values = list(np.asarray(max_distance, dtype=object).reshape(-1)) if np.ndim(max_distance) == 1 else None
    if values is None or len(values) != k:
        raise ConfigError(
            f"max_distance must be None, one number or one number per source set ({k} sets); got "
            f"shape {np.shape(max_distance)}"
        )
    out = []
    for i, v in enumerate(values):
        try:
            out.append(_as_limit(v))
        except ConfigError as err:
            raise ConfigError(f"max_distance[{i}]: {err}") from None
    return out


# --------------------------------------------------------------------------- components
class _Part:
    """One connected component that has faces, in compact local indices."""

    __slots__ = ("vertices", "V", "F", "max_edge", "solver")

    def __init__(self, vertices: np.ndarray | None, V: np.ndarray, F: np.ndarray):
        self.vertices = vertices  # (p,) global indices, or None when the part is the whole mesh
        self.V = V
        self.F = F
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        self.max_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).max()) if len(F) else 0.0
        self.solver: Any = None


def _split_parts(mesh: Mesh) -> tuple[list[_Part], np.ndarray, np.ndarray]:
    """Components with faces, the part of every vertex (-1: no face) and its local index."""
    n = mesh.n_vertices
    if mesh.n_faces == 0:
        return [], np.full(n, -1, np.int64), np.full(n, -1, np.int64)
    labels = mesh.component_labels
    face_labels = labels[mesh.F[:, 0]]
    used = np.unique(face_labels)
    referenced = np.zeros(n, dtype=bool)
    referenced[mesh.F.reshape(-1)] = True
    if used.size == 1 and referenced.all():
        return [_Part(None, mesh.V, mesh.F)], np.zeros(n, np.int64), np.arange(n, dtype=np.int64)
    owner = np.full(n, -1, np.int64)
    local = np.full(n, -1, np.int64)
    parts = []
    order = np.argsort(face_labels, kind="stable")
    bounds = np.searchsorted(face_labels[order], used, side="left").tolist() + [len(order)]
    vorder = np.argsort(labels, kind="stable")  # vertices grouped by component, ascending inside
    vlo = np.searchsorted(labels[vorder], used, side="left")
    vhi = np.searchsorted(labels[vorder], used, side="right")
    for p in range(used.size):
        verts = vorder[vlo[p] : vhi[p]]
        owner[verts] = p
        local[verts] = np.arange(verts.size)
        F = local[mesh.F[order[bounds[p] : bounds[p + 1]]]]
        parts.append(_Part(verts, np.ascontiguousarray(mesh.V[verts]), np.ascontiguousarray(F)))
    return parts, owner, local


# --------------------------------------------------------------------------- base class
class _SolverBase(ABC):
    """Validation, truncation and the exact-zero guarantee shared by every backend."""

    name = "base"

    def __init__(self, mesh: Mesh):
        if not isinstance(mesh, Mesh):
            raise MeshFormatError(
                f"a geodesic solver needs an igl_slicer.mesh.Mesh, got {type(mesh).__name__}; "
                "wrap the arrays first: Mesh(V, F, units='mm')"
            )
        self.mesh = mesh
        self.setup_seconds = 0.0

    @property
    def n_vertices(self) -> int:
        return self.mesh.n_vertices

    def distance(self, sources, max_distance: float | None = None) -> np.ndarray:
        """Distance of every vertex to the nearest source vertex.

        Parameters
        ----------
        sources : int or (s,) int array-like
            Source vertex indices (duplicates allowed).
        max_distance : float, optional
            Truncation radius in mesh units: values above it are ``inf``.

        Returns
        -------
        d : (n,) float64
            Mesh units; exactly 0 on the sources, ``inf`` where unreachable or beyond
            ``max_distance``.

        Raises
        ------
        GeodesicSourceError
            Sources empty, out of range, boolean or non-integer.
        ConfigError
            ``max_distance`` negative or NaN.
        """
        src = _as_sources(sources, self.n_vertices)
        limit = _as_limit(max_distance)
        return self._finish(self._query(src, limit), src, limit)

    def distances(self, source_sets, max_distance=None) -> np.ndarray:
        """Batched :meth:`distance`: one row per source set.

        Parameters
        ----------
        source_sets : sequence of (s_i,) int array-like
            Each entry is one source set (an int is a singleton set).
        max_distance : float or (k,) float array-like, optional
            Truncation radius in mesh units, as in :meth:`distance`: one for every set, or one
            per set (``None`` / ``inf`` entries: no truncation for that set).

        Returns
        -------
        D : (k, n) float64
            ``D[i]`` equals ``distance(source_sets[i], max_distance[i])``.

        Raises
        ------
        GeodesicSourceError
            A source set is empty, out of range, boolean or non-integer (its position is named).
        ConfigError
            A radius is negative or NaN, or the radii do not match the sets in number.
        """
        sets = [_as_sources(s, self.n_vertices, where=f"source set {i}") for i, s in enumerate(source_sets)]
        limits = _as_limits(max_distance, len(sets))
        if not sets:
            return np.zeros((0, self.n_vertices))
        D = self._query_many(sets, limits)
        for i, src in enumerate(sets):
            self._finish(D[i], src, limits[i])
        return D

    # subclasses implement _query (and may override _query_many)
    @abstractmethod
    def _query(self, src: np.ndarray, limit: float | None) -> np.ndarray:
        """Distances from the source set ``src`` on the whole mesh, truncated at ``limit``."""

    def _query_many(self, sets: list[np.ndarray], limits: list[float | None]) -> np.ndarray:
        D = np.empty((len(sets), self.n_vertices))
        for i, (src, limit) in enumerate(zip(sets, limits)):
            D[i] = self._query(src, limit)
        return D

    @staticmethod
    def _finish(d: np.ndarray, src: np.ndarray, limit: float | None) -> np.ndarray:
        d[src] = 0.0
        if limit is not None:
            d[d > limit] = np.inf
        return d

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.mesh!r}, setup {self.setup_seconds:.3f} s)"


class _PartwiseSolver(_SolverBase):
    """A backend that runs per connected component (heat, exact)."""

    def __init__(self, mesh: Mesh):
        super().__init__(mesh)
        self._parts, self._owner, self._local = _split_parts(mesh)

    def _query(self, src: np.ndarray, limit: float | None) -> np.ndarray:
        out = np.full(self.n_vertices, np.inf)
        owner = self._owner[src]
        for p in np.unique(owner[owner >= 0]):
            part = self._parts[p]
            d = self._part_query(part, self._local[src[owner == p]], limit)
            if part.vertices is None:
                out[:] = d
            else:
                out[part.vertices] = d
        return out

    @abstractmethod
    def _part_query(self, part: _Part, src: np.ndarray, limit: float | None) -> np.ndarray:
        """Distances on one connected part from its local source indices ``src``."""


# --------------------------------------------------------------------------- dijkstra
class DijkstraSolver(_SolverBase):
    """Graph distances along mesh edges (``scipy.sparse.csgraph.dijkstra``).

    Parameters
    ----------
    mesh : Mesh
        The mesh; its cached :attr:`Mesh.edge_graph` (edge-length weights) is the graph.
    """

    name = "dijkstra"

    def __init__(self, mesh: Mesh):
        super().__init__(mesh)
        t = time.perf_counter()
        self._graph = sp.csr_matrix(mesh.edge_graph)
        self.setup_seconds = time.perf_counter() - t

    def _query(self, src, limit):
        lim = np.inf if limit is None else limit
        d = csgraph.dijkstra(self._graph, directed=True, indices=src, min_only=True, limit=lim)
        return np.asarray(d, dtype=np.float64)

    def _query_many(self, sets, limits):
        D = np.empty((len(sets), self.n_vertices))
        single = np.array([s.size == 1 for s in sets])
        if single.any():
            # one sweep for every singleton set, to the largest radius (each row is masked to its own)
            rows = np.flatnonzero(single)
            lims = [limits[i] for i in rows]
            lim = np.inf if any(x is None for x in lims) else max(lims)
            idx = np.array([sets[i][0] for i in rows], dtype=np.int64)
            D[rows] = csgraph.dijkstra(self._graph, directed=True, indices=idx, min_only=False, limit=lim)
        for i in np.flatnonzero(~single):
            D[i] = self._query(sets[i], limits[i])
        return D


# --------------------------------------------------------------------------- heat
class HeatSolver(_PartwiseSolver):
    """Heat-method distances, factored once per connected component.

    Parameters
    ----------
    mesh : Mesh
        The mesh.
    t_coef : float
        Time step ``t = t_coef * h^2`` with h the mean edge length (default 1, see module notes).
    library : {"igl", "potpourri3d"}
        ``"igl"`` (default): libigl's heat geodesics; ``"potpourri3d"``: geometry-central's.
    intrinsic_delaunay : bool
        Work on the intrinsic Delaunay triangulation (libigl ``use_intrinsic_delaunay``;
        potpourri3d ``use_robust``, which also mollifies). Default True.
    """

    name = "heat"

    def __init__(self, mesh: Mesh, t_coef: float = 1.0, library: str = "igl", intrinsic_delaunay: bool = True):
        super().__init__(mesh)
        if not (isinstance(t_coef, (int, float)) and np.isfinite(t_coef) and t_coef > 0):
            raise ConfigError(f"heat t_coef must be a finite number > 0, got {t_coef!r}")
        if library not in ("igl", "potpourri3d"):
            raise ConfigError(f"heat library must be 'igl' or 'potpourri3d', got {library!r}")
        self.t_coef = float(t_coef)
        self.library = library
        self.intrinsic_delaunay = bool(intrinsic_delaunay)
        t = time.perf_counter()
        for part in self._parts:
            part.solver = self._factor(part)
        self.setup_seconds = time.perf_counter() - t
        log.debug("heat (%s) factored %d part(s) in %.3f s", library, len(self._parts), self.setup_seconds)

    def _factor(self, part: _Part):
        if self.library == "potpourri3d":
            import potpourri3d as pp3d

            return pp3d.MeshHeatMethodDistanceSolver(
                part.V, part.F, t_coef=self.t_coef, use_robust=self.intrinsic_delaunay
            )
        data = igl.HeatGeodesicsData()
        data.use_intrinsic_delaunay = self.intrinsic_delaunay
        h = igl.avg_edge_length(part.V, part.F)
        igl.heat_geodesics_precompute(part.V, part.F, self.t_coef * h * h, data)
        return data

    def _part_query(self, part, src, limit):
        if self.library == "potpourri3d":
            s = part.solver
            d = s.compute_distance(int(src[0])) if src.size == 1 else s.compute_distance_multisource(src)
            d = np.array(d, dtype=np.float64)
        else:
            d = np.array(igl.heat_geodesics_solve(part.solver, src), dtype=np.float64)
        if not np.all(np.isfinite(d)):
            bad = ~np.isfinite(d)
            raise DegenerateMeshError(
                f"heat method returned {int(bad.sum())} non-finite distances (first local vertices "
                f"{first_indices(bad)}); the mesh likely has zero-area or sliver faces: clean it with "
                "igl_slicer.intake.load_mesh, or use the 'dijkstra' or 'exact' backend"
            )
        np.maximum(d, 0.0, out=d)
        d[src] = 0.0
        return d


# --------------------------------------------------------------------------- exact
_WORKER_SOLVER: ExactSolver | None = None


def _worker_init(solver: ExactSolver) -> None:
    global _WORKER_SOLVER
    _WORKER_SOLVER = solver


def _worker_query(task: tuple[np.ndarray, float | None]) -> np.ndarray:
    src, limit = task
    return _WORKER_SOLVER._query(src, limit)


def _exact_algorithm(V: np.ndarray, F: np.ndarray):
    import pygeodesic.geodesic as pygeodesic

    return pygeodesic.PyGeodesicAlgorithmExact(V, F)


def _exact_run(algorithm, src: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distances on one connected mesh (every vertex reachable); unreached vertices are filled."""
    d, _ = algorithm.geodesicDistances(src.astype(np.int32), None)
    if d is None:  # pygeodesic reports failures by printing and returning None
        raise RuntimeError("pygeodesic failed on a validated mesh part; report this mesh")
    return fill_unreached(V, F, np.asarray(d, dtype=np.float64))


def fill_unreached(V: np.ndarray, F: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Give vertices that a propagation left at ``inf`` the edge-path bound from their neighbours.

    On a connected mesh every vertex is reachable, but MMP can leave a vertex without a covering
    window (pygeodesic did so for 1 of 80,089 vertices of the irregular cylinder). Such a vertex
    gets ``min_u d(u) + |u v|`` over its finite neighbours u, repeated until none is left: an
    upper bound of its distance, too long by less than one edge. A warning names the count.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
        A connected mesh.
    d : (n,) float64
        Distances, modified in place.

    Returns
    -------
    d : (n,) float64
        The same array, finite wherever a path of edges reaches a finite vertex.
    """
    bad = ~np.isfinite(d)
    if not bad.any() or bad.all():
        return d
    count = int(bad.sum())
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = np.concatenate([E, E[:, ::-1]])
    E = E[bad[E[:, 1]]]  # edges into the unreached vertices
    L = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    while True:
        cand = np.full(d.size, np.inf)
        np.minimum.at(cand, E[:, 1], d[E[:, 0]] + L)
        better = cand < d
        if not better.any():
            break
        d[better] = cand[better]
    log.warning(
        "exact geodesics: the propagation left %d of %d reachable vertices without a distance "
        "(first %s); they got the shortest edge path from their neighbours (too long by < 1 edge)",
        count, d.size, first_indices(bad),
    )
    return d


class ExactSolver(_PartwiseSolver):
    """Exact polyhedral geodesics (MMP) from pygeodesic, built once per connected component.

    Parameters
    ----------
    mesh : Mesh
        The mesh (manifold, as :func:`igl_slicer.intake.load_mesh` guarantees).
    workers : int
        Processes for batched queries (default 2: both cores of the target machine).
    min_parallel_work : int
        Batches with fewer ``k * n`` vertex-queries than this run serially (starting the pool
        took 20-45 ms; a full exact query takes 0.9-3 s at 20k vertices).
    truncate_fraction : float
        A truncated query uses the sub-mesh only if it keeps at most this fraction of the part's
        faces (default 0.8); otherwise it runs on the whole part and masks.
    """

    name = "exact"

    def __init__(self, mesh: Mesh, workers: int = 2, min_parallel_work: int = 20_000, truncate_fraction: float = 0.8):
        super().__init__(mesh)
        if not (isinstance(workers, (int, np.integer)) and workers >= 1):
            raise ConfigError(f"exact workers must be an integer >= 1, got {workers!r}")
        if not (0.0 <= truncate_fraction <= 1.0):
            raise ConfigError(f"exact truncate_fraction must lie in [0, 1], got {truncate_fraction!r}")
        self.workers = int(workers)
        self.min_parallel_work = int(min_parallel_work)
        self.truncate_fraction = float(truncate_fraction)
        t = time.perf_counter()
        for part in self._parts:
            part.solver = _exact_algorithm(part.V, part.F)
        self.setup_seconds = time.perf_counter() - t

    def _part_query(self, part, src, limit):
        if limit is not None:
            d = self._truncated(part, src, limit)
            if d is not None:
                return d
        return _exact_run(part.solver, src, part.V, part.F)

    def _truncated(self, part: _Part, src: np.ndarray, limit: float) -> np.ndarray | None:
        """Distances on the sub-mesh that can hold every path of length <= limit, or None."""
        reach = limit + part.max_edge * (1.0 + 1e-9)
        near, _ = cKDTree(part.V[src]).query(part.V, k=1, distance_upper_bound=reach)
        keep = np.isfinite(near)[part.F].any(axis=1)
        if keep.sum() > self.truncate_fraction * len(part.F):
            return None
        SF, SVI = igl.split_nonmanifold(np.ascontiguousarray(part.F[keep]))
        # components of the sub-mesh that hold a source (the others lie beyond the limit)
        m = SVI.size
        E = np.concatenate([SF[:, [0, 1]], SF[:, [1, 2]], SF[:, [2, 0]]])
        A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(m, m)).tocsr()
        _, lab = csgraph.connected_components(A, directed=False)
        is_src = np.isin(SVI, src)
        live = np.isin(lab, np.unique(lab[is_src]))
        if not live.all():
            new = np.full(m, -1, np.int64)
            new[live] = np.arange(int(live.sum()))
            SF = new[SF[live[SF[:, 0]]]]
            SVI, is_src = SVI[live], is_src[live]
        SV = np.ascontiguousarray(part.V[SVI])
        SF = np.ascontiguousarray(SF)
        d_sub = _exact_run(_exact_algorithm(SV, SF), np.flatnonzero(is_src), SV, SF)
        d = np.full(len(part.V), np.inf)
        np.minimum.at(d, SVI, d_sub)
        return d

    def _query_many(self, sets, limits):
        # a source set asked for twice is computed once, to the larger of its radii (no radius wins)
        order: dict[bytes, int] = {}
        tasks: list[tuple[np.ndarray, float | None]] = []
        row_task = np.empty(len(sets), dtype=np.int64)
        for i, (src, limit) in enumerate(zip(sets, limits)):
            key = src.tobytes()
            if key not in order:
                order[key] = len(tasks)
                tasks.append((src, limit))
            t = order[key]
            row_task[i] = t
            old = tasks[t][1]
            tasks[t] = (src, None if old is None or limit is None else max(old, limit))
        rows = self._run_tasks(tasks)
        return rows[row_task]

    def _run_tasks(self, tasks: list[tuple[np.ndarray, float | None]]) -> np.ndarray:
        """(t, n) rows of distinct (sources, limit) tasks, in the pool when it pays."""
        D = np.empty((len(tasks), self.n_vertices))
        parallel = (
            self.workers > 1
            and len(tasks) >= 2
            and len(tasks) * self.n_vertices >= self.min_parallel_work
            and "fork" in multiprocessing.get_all_start_methods()
        )
        if not parallel:
            for i, (src, limit) in enumerate(tasks):
                D[i] = self._query(src, limit)
            return D
        # longest first (untruncated, then by radius): the last task to finish is a short one
        cost = np.array([np.inf if limit is None else limit for _, limit in tasks])
        first = np.argsort(-cost, kind="stable")
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(min(self.workers, len(tasks)), initializer=_worker_init, initargs=(self,)) as pool:
            for i, row in zip(first, pool.imap(_worker_query, [tasks[i] for i in first], chunksize=1)):
                D[i] = row
        return D


# --------------------------------------------------------------------------- factory
BACKENDS: dict[str, type[_SolverBase]] = {
    GeodesicBackend.DIJKSTRA.value: DijkstraSolver,
    GeodesicBackend.HEAT.value: HeatSolver,
    GeodesicBackend.EXACT.value: ExactSolver,
}


def make_solver(mesh: Mesh, name: str | GeodesicBackend = "heat", **options) -> GeodesicSolver:
    """Build the geodesic solver for ``mesh`` (factorisations happen here, once).

    Parameters
    ----------
    mesh : Mesh
        The mesh.
    name : {"heat", "dijkstra", "exact"} or GeodesicBackend
        The backend (see the module notes for accuracy and cost).
    **options
        Backend options, checked against the backend's options dataclass in
        :mod:`igl_slicer.config` (:class:`~igl_slicer.config.HeatOptions`: ``t_coef``, ``library``,
        ``intrinsic_delaunay``; :class:`~igl_slicer.config.ExactOptions`: ``workers``,
        ``min_parallel_work``, ``truncate_fraction``; dijkstra none). A configured backend's
        options are ``SliceConfig.geodesic.options()``.

    Returns
    -------
    GeodesicSolver
        With ``distance`` / ``distances`` in mesh units and ``setup_seconds``.

    Raises
    ------
    ConfigError
        Unknown backend or option, or an option value out of range.
    """
    backend = as_enum(GeodesicBackend, name, "geodesic backend")
    return BACKENDS[backend.value](mesh, **solver_options(backend, options))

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
    query in one sweep; a batch of untruncated singleton sets is one call with ``min_only=False``,
    truncated sets stop at their own radius.
``heat``
    The heat method (Crane et al.) on the intrinsic Delaunay triangulation
    (``intrinsic_delaunay=True``) with time step ``t = t_coef * h^2`` (h = mean edge length),
    everything that does not depend on the sources built once per connected component and reused
    by every query. ``library="scipy"``: our own implementation on libigl's operators with both
    linear systems factored by SuperLU in nested-dissection order (:func:`nested_dissection`), or
    the Poisson step by AMG-preconditioned CG (``linear_solver="amg"``, pyamg, relative residual
    ``tol``); natural (Neumann) boundary conditions. ``library="igl"``: libigl's
    ``heat_geodesics_precompute`` / ``heat_geodesics_solve`` (on meshes with boundary it averages
    the Neumann and Dirichlet solutions). ``library="potpourri3d"``:
    :class:`potpourri3d.MeshHeatMethodDistanceSolver` (intrinsic Delaunay plus mollification).
    The default ``"auto"`` takes libigl below ``auto_vertices`` vertices per part and scipy from
    there on, and on any part with a (nearly) degenerate face, which the scipy implementation
    mollifies (:func:`mollified_lengths`) and libigl cannot set up. Every library's output is shifted so that the *mean* over the sources is 0 and the
    sources are set to exactly 0; a vertex the method puts at 0 or below (next to a source set) gets
    its straight-line distance to the nearest source, a lower bound of its distance. A batch is a loop of single queries.
    Setup stages are logged at INFO with their elapsed time, and reported to an optional
    ``progress(stage, fraction)`` callback.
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
    the part's faces.
    Batches run in a pool of ``workers`` (default 2) forked processes that inherit the built
    algorithm objects, longest task first (untruncated, then by decreasing radius) so that a
    short task ends the batch; a source set that occurs twice in a batch is computed once, to
    the larger radius, and masked per row (its truncated rows then agree with a single query's
    to round-off, 1e-16 relative). Small batches (fewer than 2 distinct sets or fewer than
    ``min_parallel_work`` vertex-queries) and platforms without ``fork`` run serially. Results
    do not depend on the pool: every row goes back to its place and every query is
    deterministic. MMP can leave a reachable vertex without a distance; :func:`fill_unreached`
    gives it the edge-path bound from its neighbours and logs a warning.

Measurements
------------
Accuracy, cost and the choice of libraries and defaults are measured by ``benchmarks/geodesics.py``
and recorded in ``benchmarks/results/geodesics_notes.md`` (library choices, truncation),
``benchmarks/results/heat_solver.md`` (the heat method's linear solvers) and
``benchmarks/results/geodesics/``.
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

from .config import GeodesicBackend, as_enum, solver_options
from .errors import (
    ConfigError,
    DegenerateMeshError,
    GeodesicSetupError,
    GeodesicSourceError,
    MeshFormatError,
    SlicerInputError,
    first_indices,
)
from .mesh import Mesh
from .tolerances import TOL

log = logging.getLogger(__name__)

__all__ = [
    "GeodesicSolver",
    "DijkstraSolver",
    "HeatSolver",
    "ExactSolver",
    "make_solver",
    "nested_dissection",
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

    __slots__ = ("vertices", "V", "F", "max_edge", "solver", "library")

    def __init__(self, vertices: np.ndarray | None, V: np.ndarray, F: np.ndarray):
        self.vertices = vertices  # (p,) global indices, or None when the part is the whole mesh
        self.V = V
        self.F = F
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        self.max_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).max()) if len(F) else 0.0
        self.solver: Any = None
        self.library: str | None = None  # the heat library that serves the part, once set up

    def without_solver(self) -> _Part:
        """A copy sharing the arrays, without the (native, unpicklable) solver; the library stays."""
        part = object.__new__(_Part)
        for name in self.__slots__:
            setattr(part, name, getattr(self, name))
        part.solver = None
        return part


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

    def __getstate__(self) -> dict:
        """All but the parts' solvers (libigl, SuperLU, pyamg, pygeodesic objects: native, most of
        them unpicklable): a pickled or deep-copied solver sets a part up again, with the library
        that served it, on the part's first query (same distances: the setup is deterministic)."""
        state = self.__dict__.copy()
        state["_parts"] = [part.without_solver() for part in self._parts]
        return state

    def _ready(self, p: int) -> _Part:
        """Part ``p``, set up again if a copy dropped its solver (see :meth:`__getstate__`)."""
        part = self._parts[p]
        if part.solver is None:
            t = time.perf_counter()
            self._set_up_again(part, int(p))
            log.info("%s: part %d (%d vertices) set up again after a copy in %.2f s",
                     self.name, p, len(part.V), time.perf_counter() - t)
        return part

    @abstractmethod
    def _set_up_again(self, part: _Part, index: int) -> None:
        """Fill ``part.solver`` as ``__init__`` did."""

    def _query(self, src: np.ndarray, limit: float | None) -> np.ndarray:
        out = np.full(self.n_vertices, np.inf)
        owner = self._owner[src]
        for p in np.unique(owner[owner >= 0]):
            part = self._ready(p)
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
        # untruncated singleton sets: one sweep (min_only=False); a truncated set stops at its own
        # radius, which beats one sweep to the largest radius when the radii differ (saddles)
        single = np.array([s.size == 1 and limits[i] is None for i, s in enumerate(sets)])
        if single.sum() > 1:
            rows = np.flatnonzero(single)
            idx = np.array([sets[i][0] for i in rows], dtype=np.int64)
            D[rows] = csgraph.dijkstra(self._graph, directed=True, indices=idx, min_only=False)
        else:
            single[:] = False
        for i in np.flatnonzero(~single):
            D[i] = self._query(sets[i], limits[i])
        return D


# --------------------------------------------------------------------------- setup failures


def _diagnose(V: np.ndarray, F: np.ndarray) -> list[str]:
    """What is degenerate about one part, for the message of a failed setup (may be empty)."""
    facts = []
    with np.errstate(all="ignore"):
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        longest = np.max([np.einsum("ij,ij->i", e, e) for e in (b - a, c - b, a - c)], axis=0)
        width = area2 / longest
    zero = ~(area2 > 0)
    thin = ~zero & ~(width >= TOL.sliver_width)
    if zero.any():
        facts.append(f"{int(zero.sum())} of {len(F)} faces have zero area (first faces {first_indices(zero)})")
    if thin.any():
        facts.append(
            f"{int(thin.sum())} of {len(F)} faces are needles or slivers, narrower than {TOL.sliver_width:g} of their "
            f"longest edge (first faces {first_indices(thin)})"
        )
    half = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, inverse, counts = np.unique(half, axis=0, return_inverse=True, return_counts=True)
    on_boundary = np.zeros(len(V), dtype=bool)
    on_boundary[half[(counts[inverse.reshape(-1)] == 1)].reshape(-1)] = True
    if on_boundary.all():
        facts.append(f"every one of its {len(V)} vertices lies on the boundary (no interior vertex)")
    X = V - V.mean(axis=0)
    with np.errstate(all="ignore"):
        sv = np.linalg.svd(X, compute_uv=False) if len(V) >= 3 and np.isfinite(X).all() else None
    if sv is not None and sv[0] > 0:
        if sv[1] <= 1e-9 * sv[0]:
            facts.append("its vertices lie on a line")
        elif sv[2] <= 1e-12 * sv[0]:
            facts.append("it is flat (its vertices lie in one plane)")
    return facts


def _setup_error(mesh: Mesh, backend: str, part: _Part, index: int, parts: int, err: Exception) -> GeodesicSetupError:
    """The :class:`GeodesicSetupError` for a failed solver setup on one part of ``mesh``."""
    detail = " ".join(str(err).split()).rstrip(".") or "no detail"
    where = f"part {index} of {parts}" if parts > 1 else "the part"
    facts = _diagnose(part.V, part.F)
    why = ("; ".join(facts) + ": " if facts else "") + (
        "the solver's matrices are singular on zero-area, needle or sliver faces, or on a part collapsed to a curve"
    )
    other = (
        "the heat method's scipy library, which mollifies such faces ([geodesic.heat] library = \"scipy\"), or "
        if backend.startswith("heat (library igl") and "scipy" not in backend else ""
    )
    return GeodesicSetupError(
        f"{mesh.name}: the {backend} geodesic solver could not be set up on {where} ({len(part.V)} vertices, "
        f"{len(part.F)} faces): {type(err).__name__}: {detail}. Likely cause: {why}. Use {other}the Dijkstra backend, "
        "which needs no factorisation (slice --geodesic dijkstra; config geodesic = \"dijkstra\"; Python "
        "geodesic=\"dijkstra\"), or clean the mesh (remove or remesh the degenerate faces, e.g. MeshLab: "
        "Filters > Remeshing > Isotropic Explicit Remeshing)"
    )


# --------------------------------------------------------------------------- heat
def nested_dissection(A: sp.spmatrix, X: np.ndarray, leaf: int = 64) -> np.ndarray:
    """Fill-reducing order of a symmetric matrix on a mesh, by geometric nested dissection.

    The vertex set is split at the median of its longest coordinate extent; the vertices of the
    lower half that have a neighbour (a nonzero of ``A``) in the upper half form the separator.
    Both halves are ordered the same way, recursively, down to ``leaf`` vertices, and every
    separator comes after its two halves, so eliminating in this order keeps the fill of a
    surface mesh near ``n log n`` (SuperLU's own orderings give 2-5x more fill on meshes).

    Parameters
    ----------
    A : (n, n) sparse
        Symmetric sparsity pattern (the Laplacian's).
    X : (n, d) float64
        Vertex coordinates.
    leaf : int
        Blocks of at most this many vertices are not split further.

    Returns
    -------
    perm : (n,) int64
        A permutation of ``range(n)``: ``A[perm][:, perm]`` is the matrix to factor.
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    indptr, indices = A.indptr, A.indices
    side = np.zeros(n, np.int8)
    out: list[np.ndarray] = []
    # explicit stack of (block, separator-or-None): a block is split into [lower, upper, separator]
    stack: list[tuple[np.ndarray | None, np.ndarray | None]] = [(np.arange(n), None)]
    while stack:
        idx, sep = stack.pop()
        if idx is None:  # both halves of this separator are done
            out.append(sep)
            continue
        if idx.size <= leaf:
            out.append(idx)
            continue
        P = X[idx]
        ax = int(np.argmax(P.max(axis=0) - P.min(axis=0)))
        low = P[:, ax] <= np.median(P[:, ax])
        if low.all() or not low.any():
            out.append(idx)
            continue
        side[idx] = np.where(low, 1, 2)
        li = idx[low]
        starts, counts = indptr[li], indptr[li + 1] - indptr[li]
        flat = np.arange(int(counts.sum())) + np.repeat(starts - np.cumsum(counts) + counts, counts)
        touches = np.zeros(li.size, bool)
        np.logical_or.at(touches, np.repeat(np.arange(li.size), counts), side[indices[flat]] == 2)
        side[idx] = 0
        # pushed in reverse: lower half first, then upper, then the separator
        stack.append((None, li[touches]))
        stack.append((idx[~low], None))
        stack.append((li[~touches], None))
    return np.concatenate(out)


class _DirectSPD:
    """Sparse LU (SuperLU, no pivoting) of an SPD matrix in nested-dissection order; ``solve(b)``."""

    def __init__(self, A: sp.spmatrix, perm: np.ndarray, pin_last: bool = False):
        from scipy.sparse.linalg import splu

        if pin_last:  # a singular Laplacian: fix the last vertex in the order to 0
            perm = perm[:-1]
        self.perm = perm
        self.n = A.shape[0]
        Ap = sp.csr_matrix(A)[perm][:, perm].tocsc()
        self._lu = splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self.nnz = int(self._lu.nnz)  # (not lu.L / lu.U: those build CSC copies of the factors)

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = np.zeros(self.n)
        x[self.perm] = self._lu.solve(b[self.perm])
        return x


class _AMGPoisson:
    """Smoothed-aggregation AMG (pyamg) as CG preconditioner for the singular Laplacian."""

    def __init__(self, K: sp.spmatrix, tol: float):
        try:
            import pyamg
        except ImportError as err:
            raise ConfigError(
                "heat linear_solver='amg' needs pyamg (pip install pyamg); or use linear_solver='direct'"
            ) from err

        self._ml = pyamg.smoothed_aggregation_solver(sp.csr_matrix(K), symmetry="hermitian", max_coarse=500)
        self.tol = tol
        self.nnz = int(sum(level.A.nnz for level in self._ml.levels))
        self.iterations: list[int] = []

    def solve(self, b: np.ndarray) -> np.ndarray:
        res: list[float] = []
        x = self._ml.solve(b - b.mean(), tol=self.tol, accel="cg", maxiter=500, residuals=res)
        self.iterations.append(len(res))
        return x


#: Intrinsic mollification (Sharp and Crane 2020): each triangle must satisfy its triangle inequalities
#: with this margin, relative to the mean edge length, or every edge length grows by the shortfall.
#: A face whose corners are collinear to rounding (CAD exports and cut scans leave them; MeshLab's
#: null-face filter removes exact zeros only) otherwise has an infinite cotangent weight, and the
#: intrinsic Delaunay flips and the factorisation fail on it
MOLLIFY = 1e-6


def _margins(l: np.ndarray) -> np.ndarray:
    """(m,) each face's smallest triangle-inequality margin ``l_j + l_k - l_i`` (edge lengths (m, 3))."""
    return (l.sum(axis=1)[:, None] - 2.0 * l).min(axis=1)


def mollified_lengths(V: np.ndarray, F: np.ndarray, relative: float = MOLLIFY) -> tuple[np.ndarray, float]:
    """``(lengths, eps)``: the edge lengths (m, 3) of ``F`` (``igl.edge_lengths``, entry k opposite corner
    k), each lengthened by ``eps``, the smallest amount that gives every face a triangle-inequality
    margin of ``relative`` times the mean edge length (0, and the lengths unchanged, on a sound mesh).

    Adding one constant to every edge keeps the lengths of the two faces of an edge equal and
    changes a sound mesh not at all; the operators built on the lengths stay finite.
    """
    l = igl.edge_lengths(V, F)
    if l.size == 0:
        return l, 0.0
    eps = max(0.0, relative * float(l.mean()) - float(_margins(l).min()))
    return (l + eps if eps > 0 else l), eps


class _ScipyHeat:
    """The heat method of Crane et al. on one connected mesh, with scipy's sparse solvers.

    Built once, on the edge lengths (:func:`mollified_lengths`: unchanged on a sound mesh): the
    intrinsic Delaunay cotangent Laplacian ``L`` (``igl.intrinsic_delaunay_triangulation``, then
    ``igl.cotmatrix_intrinsic``; without the flips, the mesh's own cotangents), the intrinsic
    Voronoi mass matrix ``M``, a flat layout of every intrinsic
    triangle (for gradients without the embedding), the factorisation of ``M - t L`` and a solver
    for the Poisson system ``-L phi = b``. A query: heat step ``(M - t L) u = delta_sources``
    (natural, i.e. Neumann, boundary conditions), ``X = -grad u / |grad u|`` per face, the
    integrated divergence ``b = G^T A X``, then ``-L phi = b`` and the shift that makes the mean
    over the sources 0.
    """

    def __init__(self, V, F, t_coef, intrinsic_delaunay, linear_solver, tol, stage):
        lengths, eps = mollified_lengths(V, F)
        if eps > 0:
            log.info("heat method: %d faces (nearly) degenerate; every edge lengthened by %.3g (mollification)",
                     int(np.count_nonzero(_margins(igl.edge_lengths(V, F)) < MOLLIFY * lengths.mean())), eps)
        Fi = F
        if intrinsic_delaunay:
            lengths, Fi = igl.intrinsic_delaunay_triangulation(lengths, F)[:2]
        # the embedded cotangents where nothing is flipped or mollified (the same values to rounding)
        L = igl.cotmatrix_intrinsic(lengths, Fi) if intrinsic_delaunay or eps > 0 else igl.cotmatrix(V, F)
        M = igl.massmatrix_intrinsic(lengths, Fi)
        h = float(igl.avg_edge_length(V, F))
        self.t = t_coef * h * h
        # flat layout: corner 0 at (0, 0), corner 1 at (l2, 0), corner 2 at (x, y), y >= 0;
        # lengths[:, k] is the edge opposite corner k
        l0, l1, l2 = lengths[:, 0], lengths[:, 1], lengths[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (l1 * l1 + l2 * l2 - l0 * l0) / (2.0 * l2)
        y = np.sqrt(np.maximum(l1 * l1 - x * x, 0.0))
        P = np.zeros((len(Fi), 3, 2))
        P[:, 1, 0] = l2
        P[:, 2, 0] = x
        P[:, 2, 1] = y
        E = np.stack([P[:, 2] - P[:, 1], P[:, 0] - P[:, 2], P[:, 1] - P[:, 0]], axis=1)  # opposite corner k
        self.R = np.stack([-E[..., 1], E[..., 0]], axis=-1)  # rotated a quarter turn: inward normals * length
        self.F = np.ascontiguousarray(Fi)
        self.n = len(V)
        stage("operators")
        K = (-L).tocsr()
        perm = nested_dissection(K, V)  # one order for both systems: M is diagonal, the pattern is K's
        self._heat = _DirectSPD(M + self.t * K, perm)
        stage("heat factorisation")
        self._poisson = _DirectSPD(K, perm, pin_last=True) if linear_solver == "direct" else _AMGPoisson(K, tol)
        stage("poisson " + ("factorisation" if linear_solver == "direct" else "AMG hierarchy"))

    def query(self, src: np.ndarray) -> np.ndarray:
        delta = np.zeros(self.n)
        delta[src] = 1.0
        u = self._heat.solve(delta)
        if not u.all():
            log.warning(
                "heat method: the heat step underflowed to 0 on %d of %d vertices (too many edges from "
                "the sources for t = %.3g); their distances are unreliable: raise t_coef",
                int((u == 0).sum()), u.size, self.t,
            )
        g = np.einsum("fk,fkd->fd", u[self.F], self.R)  # 2A grad u, per face, in its layout
        # hypot, not sqrt(x^2 + y^2): far from the sources u falls below 1e-154 and its square
        # underflows (u spans ~200 orders of magnitude across a 300k-vertex cylinder)
        norm = np.hypot(g[:, 0], g[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            X = -g / norm[:, None]
        X[~(norm > 0)] = 0.0
        b = np.bincount(self.F.reshape(-1), 0.5 * np.einsum("fkd,fd->fk", self.R, X).reshape(-1), minlength=self.n)
        phi = self._poisson.solve(b)
        return phi - phi[src].mean()


class HeatSolver(_PartwiseSolver):
    """Heat-method distances, factored once per connected component.

    Parameters
    ----------
    mesh : Mesh
        The mesh.
    t_coef : float
        Time step ``t = t_coef * h^2`` with h the mean edge length (default 1).
    library : {"auto", "scipy", "igl", "potpourri3d"}
        ``"scipy"``: our own heat method on libigl's operators and scipy's sparse solvers (the
        factorisations in nested-dissection order, see :func:`nested_dissection`);
        ``"igl"``: libigl's ``heat_geodesics_precompute`` / ``heat_geodesics_solve``;
        ``"potpourri3d"``: geometry-central's. ``"auto"`` (default): ``"igl"`` for parts with
        fewer than ``auto_vertices`` vertices without a (nearly) degenerate face, ``"scipy"``
        otherwise (it mollifies such faces: :func:`mollified_lengths`).
    intrinsic_delaunay : bool
        Work on the intrinsic Delaunay triangulation (libigl ``use_intrinsic_delaunay``;
        potpourri3d ``use_robust``, which also mollifies). Default True.
    linear_solver : {"direct", "amg"}
        ``"scipy"`` only: how the Poisson step is solved. ``"direct"`` (default) factors it once;
        ``"amg"`` builds a smoothed-aggregation hierarchy (pyamg) once and runs preconditioned
        CG per query to the relative residual ``tol`` (less memory, slower queries). The heat
        step is always factored: its solution spans hundreds of orders of magnitude and an
        iterative solve loses the small values far from the sources.
    tol : float
        Relative residual of the AMG-CG Poisson solve (default 1e-6).
    auto_vertices : int
        Where ``library="auto"`` switches from libigl to scipy (default 30,000 vertices).
    progress : callable, optional
        ``progress(stage, fraction)`` after each setup stage, ``fraction`` in (0, 1] of the
        whole setup (estimated by vertex counts over the parts). Stages are also logged at
        INFO with their elapsed time.

    Distances follow the module contract; on every library the raw output is shifted so that
    its mean over the sources is 0 and the sources are set to 0. Where the method undershoots to 0
    or below at another vertex (next to a source set), that vertex gets its straight-line distance
    to the nearest source, a lower bound of its distance: only the sources are at distance 0.
    """

    name = "heat"

    def __init__(self, mesh: Mesh, t_coef: float = 1.0, library: str = "auto", intrinsic_delaunay: bool = True,
                 linear_solver: str = "direct", tol: float = 1e-6, auto_vertices: int = 30_000, progress=None):
        super().__init__(mesh)
        if not (isinstance(t_coef, (int, float)) and np.isfinite(t_coef) and t_coef > 0):
            raise ConfigError(f"heat t_coef must be a finite number > 0, got {t_coef!r}")
        if library not in ("auto", "scipy", "igl", "potpourri3d"):
            raise ConfigError(f"heat library must be 'auto', 'scipy', 'igl' or 'potpourri3d', got {library!r}")
        if linear_solver not in ("direct", "amg"):
            raise ConfigError(f"heat linear_solver must be 'direct' or 'amg', got {linear_solver!r}")
        if not (isinstance(tol, (int, float)) and 0 < tol < 1):
            raise ConfigError(f"heat tol must be a number in (0, 1), got {tol!r}")
        if not (isinstance(auto_vertices, (int, np.integer)) and auto_vertices >= 0):
            raise ConfigError(f"heat auto_vertices must be an integer >= 0, got {auto_vertices!r}")
        if progress is not None and not callable(progress):
            raise ConfigError(f"heat progress must be callable or None, got {type(progress).__name__}")
        self.t_coef = float(t_coef)
        self.library = library
        self.intrinsic_delaunay = bool(intrinsic_delaunay)
        self.linear_solver = linear_solver
        self.tol = float(tol)
        self.auto_vertices = int(auto_vertices)
        self._progress = progress
        t = time.perf_counter()
        total = max(sum(len(p.V) for p in self._parts), 1)
        done = 0
        for i, part in enumerate(self._parts):
            part.solver, part.library = self._set_up(part, i, done / total, len(part.V) / total, t)
            done += len(part.V)
        self.setup_seconds = time.perf_counter() - t
        log.info("heat: %d part(s), %d vertices, set up in %.2f s", len(self._parts), total, self.setup_seconds)

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state["_progress"] = None  # a copy sets parts up again silently (logged at INFO)
        return state

    def _set_up_again(self, part: _Part, index: int) -> None:
        part.solver, part.library = self._set_up(part, index, 0.0, 1.0, time.perf_counter())

    def part_library(self, part: _Part) -> str:
        """The library that serves ``part`` (resolves ``"auto"`` by its vertex count, or the library
        it fell back to)."""
        if part.library is not None:
            return part.library
        if self.library != "auto":
            return self.library
        if len(part.V) >= self.auto_vertices or mollified_lengths(part.V, part.F)[1] > 0:
            return "scipy"  # libigl's setup fails on (nearly) degenerate faces (std::bad_alloc)
        return "igl"

    def _set_up(self, part: _Part, index: int, before: float, share: float, t0: float):
        """``(solver, library)`` for one part; a failed setup is a :class:`GeodesicSetupError`.

        With ``library="auto"``, a part on which libigl's precomputation fails is set up with the
        scipy implementation instead (same method and operators; on the meshes where both work
        they agree to 1e-3). libigl fails on some valid but coarse flat parts, e.g. a planar
        two-ring annulus whose every vertex lies on the boundary.
        """
        library = self.part_library(part)
        try:
            return self._factor(part, library, index, before, share, t0), library
        except SlicerInputError:
            raise
        except (RuntimeError, ValueError, ArithmeticError, MemoryError, np.linalg.LinAlgError) as err:
            failure = err  # libigl reports degenerate input as std::bad_alloc (MemoryError)
        if self.library == "auto" and library == "igl":
            log.info("heat setup, part %d (%d vertices): libigl failed (%s); using the scipy implementation",
                     index, len(part.V), " ".join(str(failure).split()))
            try:
                return self._factor(part, "scipy", index, before, share, t0), "scipy"
            except SlicerInputError:
                raise
            except (RuntimeError, ValueError, ArithmeticError, MemoryError, np.linalg.LinAlgError) as err:
                failure, library = err, "igl, then scipy"
        raise _setup_error(self.mesh, f"heat (library {library})", part, index, len(self._parts), failure)

    def _factor(self, part: _Part, library: str, index: int, before: float, share: float, t0: float):
        weights = {"operators": 0.2, "heat factorisation": 0.6}  # of a part's setup, roughly as measured

        def stage(what: str, end: float | None = None):
            frac = before + share * (end if end is not None else weights.get(what, 1.0))
            elapsed = time.perf_counter() - t0
            log.info("heat setup (%s), part %d (%d vertices): %s done, %.2f s elapsed",
                     library, index, len(part.V), what, elapsed)
            if self._progress is not None:
                self._progress(what, min(frac, 1.0))

        if library == "scipy":
            return _ScipyHeat(part.V, part.F, self.t_coef, self.intrinsic_delaunay, self.linear_solver,
                              self.tol, lambda what: stage(what, weights.get(what, 1.0)))
        if library == "potpourri3d":
            import potpourri3d as pp3d

            solver = pp3d.MeshHeatMethodDistanceSolver(
                part.V, part.F, t_coef=self.t_coef, use_robust=self.intrinsic_delaunay
            )
        else:
            if mollified_lengths(part.V, part.F)[1] > 0:  # measured: 80 s and std::bad_alloc on one such face
                raise RuntimeError("libigl's heat setup cannot take (nearly) degenerate faces")
            solver = igl.HeatGeodesicsData()
            solver.use_intrinsic_delaunay = self.intrinsic_delaunay
            h = igl.avg_edge_length(part.V, part.F)
            igl.heat_geodesics_precompute(part.V, part.F, self.t_coef * h * h, solver)
        stage("factorisation", 1.0)
        return solver

    def _part_query(self, part, src, limit):
        library = self.part_library(part)
        if library == "scipy":
            d = part.solver.query(src)
        elif library == "potpourri3d":
            s = part.solver
            d = s.compute_distance(int(src[0])) if src.size == 1 else s.compute_distance_multisource(src)
            d = np.array(d, dtype=np.float64)
        else:
            d = np.array(igl.heat_geodesics_solve(part.solver, src), dtype=np.float64)
        if not np.all(np.isfinite(d)):
            bad = ~np.isfinite(d)
            raise DegenerateMeshError(
                f"{self.mesh.name}: the heat method (library {library}) returned {int(bad.sum())} non-finite "
                f"distances (first local vertices {first_indices(bad)}); the mesh likely has zero-area or sliver "
                "faces: clean it with igl_slicer.intake.load_mesh, or use --geodesic dijkstra (or 'exact')"
            )
        d[src] = 0.0
        off = d <= 0.0
        off[src] = False
        if off.any():
            # the heat method undershoots next to a source set, to 0 or below at a few vertices: a
            # distance no other vertex has, which ties them with the sources (a field value equal to
            # its interface loop's: a plateau that reads as a spurious minimum). The straight-line
            # distance to the nearest source is a lower bound of theirs, positive and exact in the limit
            from scipy.spatial import cKDTree  # deferred: start-up time

            d[off] = cKDTree(part.V[src]).query(part.V[off])[0]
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
        costs tens of milliseconds).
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
        for i, part in enumerate(self._parts):
            self._set_up_again(part, i)
        self.setup_seconds = time.perf_counter() - t

    def _set_up_again(self, part: _Part, index: int) -> None:
        try:
            part.solver = _exact_algorithm(part.V, part.F)
        except (RuntimeError, ValueError, ArithmeticError) as err:
            raise _setup_error(self.mesh, "exact (pygeodesic)", part, index, len(self._parts), err) from None

    def _part_query(self, part, src, limit):
        if limit is not None:
            d = self._truncated(part, src, limit)
            if d is not None:
                return d
        return _exact_run(part.solver, src, part.V, part.F)

    def _truncated(self, part: _Part, src: np.ndarray, limit: float) -> np.ndarray | None:
        """Distances on the sub-mesh that can hold every path of length <= limit, or None."""
        reach = limit + part.max_edge * (1.0 + 1e-9)
        from scipy.spatial import cKDTree  # deferred: start-up time (only the exact backend needs it)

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
        for p in range(len(self._parts)):  # a copy's parts: set up once here, not in every worker
            self._ready(p)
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


def make_solver(mesh: Mesh, name: str | GeodesicBackend = "heat", *, progress=None, **options) -> GeodesicSolver:
    """Build the geodesic solver for ``mesh`` (factorisations happen here, once).

    Parameters
    ----------
    mesh : Mesh
        The mesh.
    name : {"heat", "dijkstra", "exact"} or GeodesicBackend
        The backend (see the module notes for accuracy and cost).
    progress : callable, optional
        ``progress(stage, fraction)`` after each setup stage of the heat backend (the others set
        up in a fraction of a second and ignore it).
    **options
        Backend options, checked against the backend's options dataclass in
        :mod:`igl_slicer.config` (:class:`~igl_slicer.config.HeatOptions`: ``t_coef``, ``library``,
        ``intrinsic_delaunay``, ``linear_solver``, ``tol``, ``auto_vertices``;
        :class:`~igl_slicer.config.ExactOptions`: ``workers``,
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
    options = solver_options(backend, options)
    if progress is not None and backend is GeodesicBackend.HEAT:
        options["progress"] = progress  # the only backend with a long setup
    return BACKENDS[backend.value](mesh, **options)

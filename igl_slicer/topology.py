"""Ordered one-rings of a manifold triangle mesh (the neighbourhoods eq. 3 walks around).

Around a vertex ``v`` every incident face ``(v, b, c)`` (listed counter-clockwise, so ``v -> b -> c``
turns left seen from the normal side) contributes one *corner*: the arc from ``b`` to ``c`` in the
counter-clockwise direction around ``v``. The corner that follows it is the one whose face holds the
directed edge ``v -> c``, i.e. the face across the edge ``(v, c)``. That successor map over all
``3 m`` corners is a disjoint union of one cycle per interior vertex and one path per boundary
vertex. Ordering every cycle or path is a list-ranking problem, solved here for all vertices at
once by pointer jumping (``ceil(log2(max valence))`` vectorised passes), so no Python loop runs
per vertex.

Degenerate cases handled here:

* an unreferenced vertex has an empty ring and ``closed = False``;
* a boundary vertex lists its open fan from the boundary neighbour ``b_0`` (its face holds the
  directed boundary edge ``v -> b_0``) to the other boundary neighbour ``b_k`` (its face holds
  ``b_k -> v``), both included, so its ring has one entry more than its number of faces;
* a directed edge used by two faces (inconsistent orientation or an edge shared by three or more
  faces) and a vertex whose faces form more than one fan (a "bow-tie") raise a named error.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from .errors import FaceIndexError, MeshFormatError, NonManifoldError, NonOrientableError, first_indices

log = logging.getLogger(__name__)


class OneRings(NamedTuple):
    """Ordered one-rings of every vertex in CSR form.

    Attributes
    ----------
    ptr : (n + 1,) int64
        Ring of vertex ``v`` is ``nbr[ptr[v]:ptr[v + 1]]``.
    nbr : (ptr[-1],) int64
        Neighbours in counter-clockwise order around each vertex (seen from the normal side).
        A closed ring lists each neighbour once, without repeating the first one at the end.
    closed : (n,) bool
        ``True`` for interior vertices (cyclic ring); ``False`` for boundary vertices, whose ring is
        an open fan from one boundary neighbour to the other (both included), and for unreferenced
        vertices (empty ring).
    """

    ptr: np.ndarray
    nbr: np.ndarray
    closed: np.ndarray

    @property
    def n_vertices(self) -> int:
        return int(self.ptr.size - 1)

    @property
    def sizes(self) -> np.ndarray:
        """(n,) int64 number of ring entries per vertex (valence)."""
        return np.diff(self.ptr)

    @property
    def owner(self) -> np.ndarray:
        """(ptr[-1],) int64 the centre vertex of each ring entry."""
        return np.repeat(np.arange(self.n_vertices, dtype=np.int64), self.sizes)

    def ring(self, v: int) -> np.ndarray:
        """The ordered ring of vertex ``v`` (a view)."""
        return self.nbr[self.ptr[v] : self.ptr[v + 1]]


def ordered_one_rings(F: np.ndarray, n_vertices: int) -> OneRings:
    """Neighbours of every vertex in cyclic (counter-clockwise) order.

    Parameters
    ----------
    F : (m, 3) int64
        Consistently oriented triangles of a manifold surface, possibly with boundary.
    n_vertices : int
        Number of vertices ``n`` (vertices referenced by no face get an empty ring).

    Returns
    -------
    OneRings
        ``ptr (n + 1,) int64``, ``nbr (sum,) int64`` and ``closed (n,) bool``. For an interior vertex
        ``v`` with ring ``r``, every ``(v, r[i], r[(i + 1) % k])`` is a face of ``F`` in its stored
        orientation; for a boundary vertex the same holds for ``i < k - 1`` without wrap-around.

    Raises
    ------
    MeshFormatError
        ``F`` is not an (m, 3) integer array, or a face repeats a vertex.
    FaceIndexError
        A face index is negative or ``>= n_vertices``.
    NonOrientableError
        A directed edge is used by two faces (the faces on both sides of it are oriented
        inconsistently).
    NonManifoldError
        An edge is shared by more than two faces, or a vertex's faces form more than one fan.
    """
    F = np.asarray(F)
    if F.ndim != 2 or (F.size and F.shape[1] != 3) or (F.size and not np.issubdtype(F.dtype, np.integer)):
        raise MeshFormatError(f"faces must be an (m, 3) integer array, got shape {F.shape} dtype {F.dtype}")
    F = F.reshape(-1, 3).astype(np.int64, copy=False)
    n = int(n_vertices)
    if F.size and (F.min() < 0 or F.max() >= n):
        bad = np.flatnonzero(((F < 0) | (F >= n)).any(axis=1))
        raise FaceIndexError(
            f"{bad.size} faces index outside [0, {n}) (first faces {first_indices(bad)}); "
            "remove them or pass the full vertex array"
        )
    degenerate = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    if degenerate.any():
        raise MeshFormatError(
            f"{int(degenerate.sum())} faces repeat a vertex (first faces {first_indices(degenerate)}); "
            "remove degenerate faces before building one-rings"
        )

    # corner k = 3 f + i: centre v = F[f, i], arc from b = F[f, i+1] to c = F[f, i+2]
    cv = F.reshape(-1)
    cb = F[:, [1, 2, 0]].reshape(-1)
    cc = F[:, [2, 0, 1]].reshape(-1)
    n_corners = cv.size

    # half-edge k = corner k's outgoing edge v -> b; its twin b -> v is found by sorting the
    # undirected keys (twins are adjacent in that order)
    lo, hi = np.minimum(cv, cb), np.maximum(cv, cb)
    ukey = lo * n + hi
    key_order = np.argsort(ukey)
    sorted_keys = ukey[key_order]
    same = sorted_keys[1:] == sorted_keys[:-1]
    if same.size and (same[1:] & same[:-1]).any():  # three half-edges on one edge
        _raise_edge_error(F, n, cv * n + cb)
    first, second = key_order[:-1][same], key_order[1:][same]
    if (cv[first] == cv[second]).any():  # both faces use the edge in the same direction
        _raise_edge_error(F, n, cv * n + cb)
    twin = np.full(n_corners, -1, dtype=np.int64)
    twin[first], twin[second] = second, first

    # successor of corner (v, b, c): the corner owning v -> c, the twin of c -> v (owned by c's corner)
    corner_of_c = (np.arange(n_corners, dtype=np.int64) // 3) * 3 + (np.arange(n_corners) % 3 + 2) % 3
    succ = twin[corner_of_c]
    found = succ != -1
    pred = np.full(n_corners, -1, dtype=np.int64)
    pred[succ[found]] = np.flatnonzero(found)

    counts = np.bincount(cv, minlength=n).astype(np.int64)
    heads = pred == -1
    n_heads = np.bincount(cv[heads], minlength=n)
    if (n_heads > 1).any():
        bad = np.flatnonzero(n_heads > 1)
        raise NonManifoldError(
            f"{bad.size} vertices have faces forming several fans (first vertices {first_indices(bad)}); "
            "split non-manifold vertices (pymeshlab meshing_repair_non_manifold_vertices)"
        )
    closed = (counts > 0) & (n_heads == 0)

    # break every closed cycle at its vertex's lowest corner index (deterministic start)
    lowest_corner = np.full(n, n_corners, dtype=np.int64)
    np.minimum.at(lowest_corner, cv, np.arange(n_corners, dtype=np.int64))
    roots = lowest_corner[closed]
    tails_of_roots = pred[roots]
    pred[roots] = -1
    succ = succ.copy()
    succ[tails_of_roots] = -1

    # list ranking by pointer jumping: depth[k] = number of corners before k in its fan
    depth = (pred != -1).astype(np.int64)
    jump = pred.copy()
    max_rounds = int(np.ceil(np.log2(max(int(counts.max(initial=1)), 2)))) + 2
    active = np.flatnonzero(jump != -1)
    for _ in range(max_rounds):
        if active.size == 0:
            break
        j = jump[active]
        depth[active] += depth[j]
        jump[active] = jump[j]
        active = active[jump[active] != -1]
    if active.size:
        bad = np.unique(cv[active])
        raise NonManifoldError(
            f"{bad.size} vertices have faces forming several fans (first vertices {first_indices(bad)}); "
            "split non-manifold vertices (pymeshlab meshing_repair_non_manifold_vertices)"
        )

    sizes = counts + (~closed & (counts > 0))
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(sizes, out=ptr[1:])
    nbr = np.full(int(ptr[-1]), -1, dtype=np.int64)
    slot = ptr[cv] + depth
    nbr[slot] = cb
    open_tail = (succ == -1) & ~closed[cv]
    nbr[slot[open_tail] + 1] = cc[open_tail]
    return OneRings(ptr, nbr, closed)


def _raise_edge_error(F: np.ndarray, n: int, directed_keys: np.ndarray) -> None:
    """Explain a directed edge used twice: non-manifold edge or inconsistent orientation."""
    und = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge_count = np.unique(und[:, 0] * n + und[:, 1], return_counts=True)
    keys, key_count = np.unique(directed_keys, return_counts=True)
    dup_keys = keys[key_count > 1]
    a, b = dup_keys // n, dup_keys % n
    pairs = ", ".join(f"({int(x)}, {int(y)})" for x, y in zip(a[:5], b[:5]))
    if (edge_count > 2).any():
        raise NonManifoldError(
            f"{int((edge_count > 2).sum())} edges are shared by more than two faces (directed edges used "
            f"twice: {pairs}); repair non-manifold edges (pymeshlab meshing_repair_non_manifold_edges)"
        )
    raise NonOrientableError(
        f"{dup_keys.size} directed edges are used by two faces ({pairs}): the faces beside them are "
        "oriented inconsistently; re-orient coherently (igl.bfs_orient or pymeshlab "
        "meshing_re_orient_faces_coherently)"
    )

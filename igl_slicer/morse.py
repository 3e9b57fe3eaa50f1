"""Sublevel sets of a vertex field: the symbolic vertex order, descent basins and their merge tree.

Shared by the stages that reason about a field's minima (:mod:`igl_slicer.critical` pairs them by
persistence; :mod:`igl_slicer.field` lifts the spurious ones), which may not import each other.
Everything is vectorised over vertices; only the merge tree (one node per basin, i.e. per local
minimum) is walked in Python by its callers.

Order. Vertices are compared by their position in :func:`symbolic_rank` (simulation of
simplicity: no two vertices are ever equal), so "u is below w" means ``rank[u] < rank[w]``.

Basins. Every vertex points to its lowest neighbour when that neighbour is below it, else to
itself; following the pointers (pointer jumping, ``log2`` of the longest descent passes) ends at a
vertex with no lower neighbour, a *sink*: an interior local minimum, a boundary minimum or an
isolated vertex. The vertices of one sink form its basin. Every vertex below ``r`` descends
through vertices below ``r``, so a connected component of the sublevel set ``{rank < r}`` is the
part below ``r`` of the basins it joins.

Merge tree. An edge between two basins is a *pass* at the rank of its higher end; two basins lie
in one component of ``{rank < r}`` iff a path of passes below ``r`` joins them, and the minimum
spanning tree of the basin graph (Kruskal) keeps exactly that connectivity for every ``r``: its
edges, in rank order, are the merges of the sublevel components.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

__all__ = ["BasinTree", "basin_tree", "descent_roots", "symbolic_rank"]


def symbolic_rank(
    f: np.ndarray,
    side: np.ndarray | None = None,
    interface: np.ndarray | None = None,
    tiebreak: np.ndarray | None = None,
) -> np.ndarray:
    """Position of each vertex in the ``(interface, f, side, tiebreak)`` order (simulation of simplicity).

    Parameters
    ----------
    f : (n,) float64
    side : (n,) int, optional
        Tie key: -1 on lower boundary loops, +1 on upper ones, 0 elsewhere (see
        :func:`igl_slicer.critical.boundary_sides`). It pushes each loop infinitesimally outward, so
        an interior vertex lying exactly on a loop's level is never an extremum of the perturbed field.
    interface : (n,) int, optional
        Primary key (see :func:`igl_slicer.critical.interface_sides`): -1 vertices come before every
        other vertex, +1 after, i.e. those loops are pushed beyond the field's extremes.
    tiebreak : (n,) int64, optional
        Last key, a permutation of ``0..n-1``; default the vertex index. The pipeline passes
        :attr:`Mesh.vertex_rank` (a geometric order), so exact ties do not depend on the numbering.

    Returns
    -------
    (n,) int64
        A permutation of ``0..n-1``; ``rank[u] < rank[w]`` iff the key of ``u`` is smaller,
        compared lexicographically (so never a tie).
    """
    if side is None and interface is None and tiebreak is None:
        order = np.argsort(f, kind="stable")
    else:
        keys = [np.arange(f.size) if tiebreak is None else np.asarray(tiebreak)]
        if side is not None:
            keys.append(side)
        keys.append(f)
        if interface is not None:
            keys.append(interface)
        order = np.lexsort(keys)
    rank = np.empty(f.size, dtype=np.int64)
    rank[order] = np.arange(f.size, dtype=np.int64)
    return rank


def descent_roots(rings, rank: np.ndarray) -> np.ndarray:
    """(n,) int64: the sink each vertex descends to along its lowest neighbour (itself for a sink).

    Parameters
    ----------
    rings : OneRings
    rank : (n,) int64
        :func:`symbolic_rank` of the field.
    """
    n = rank.size
    order = np.empty(n, dtype=np.int64)
    order[rank] = np.arange(n, dtype=np.int64)
    nonempty = np.flatnonzero(rings.sizes > 0)
    low = rank.copy()
    if nonempty.size:
        low[nonempty] = np.minimum(np.minimum.reduceat(rank[rings.nbr], rings.ptr[nonempty]), rank[nonempty])
    root = order[low]  # lowest neighbour if below, else itself
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    return root


class BasinTree(NamedTuple):
    """The basins of a field and the minimum spanning tree of their passes.

    Attributes
    ----------
    root : (n,) int64
        The sink of each vertex (:func:`descent_roots`).
    minima : (b,) int64
        The sinks, ascending by vertex index; basin ``k`` is the basin of ``minima[k]``.
    basin : (n,) int64
        The basin index of each vertex.
    i, j : (b - c,) int64
        The two basins of each tree edge (``c`` = connected components), in merge order.
    w : (b - c,) int64
        The rank of each tree edge's pass (ascending).
    """

    root: np.ndarray
    minima: np.ndarray
    basin: np.ndarray
    i: np.ndarray
    j: np.ndarray
    w: np.ndarray


def basin_tree(rings, edges: np.ndarray, rank: np.ndarray) -> BasinTree:
    """Basins of ``rank`` and the tree edges that merge them, in the order the sublevel sets grow.

    Parameters
    ----------
    rings : OneRings
    edges : (e, 2) int64
    rank : (n,) int64
        :func:`symbolic_rank` of the field.
    """
    n = rank.size
    root = descent_roots(rings, rank)
    minima = np.flatnonzero(root == np.arange(n))
    basin = np.full(n, -1, dtype=np.int64)
    basin[minima] = np.arange(minima.size)
    basin = basin[root]
    none = np.zeros(0, dtype=np.int64)
    if minima.size < 2 or edges.size == 0:
        return BasinTree(root, minima, basin, none, none, none)
    ba, bb = basin[edges[:, 0]], basin[edges[:, 1]]
    cross = ba != bb
    if not cross.any():
        return BasinTree(root, minima, basin, none, none, none)
    lo, hi = np.minimum(ba, bb)[cross], np.maximum(ba, bb)[cross]
    w = np.maximum(rank[edges[cross, 0]], rank[edges[cross, 1]])
    B = minima.size
    key = lo * B + hi
    srt = np.lexsort((w, key))
    first = np.ones(srt.size, dtype=bool)
    first[1:] = key[srt][1:] != key[srt][:-1]
    keep = srt[first]  # the lowest pass between each pair of basins
    G = sp.coo_matrix((w[keep] + 1.0, (lo[keep], hi[keep])), shape=(B, B)).tocsr()
    T = csgraph.minimum_spanning_tree(G).tocoo()
    t_w = np.rint(T.data - 1.0).astype(np.int64)
    t_order = np.lexsort((T.col, T.row, t_w))
    return BasinTree(root, minima, basin, T.row[t_order].astype(np.int64), T.col[t_order].astype(np.int64),
                     t_w[t_order])

"""Boundary loops as lower and upper interfaces (paper sec. 2.1.2-2.1.3, eq. 11-14).

Every loop's mean position along the build axis (eq. 12) is compared with the range of loop means:
a loop within ``delta`` of the highest mean is an upper interface (eq. 13), within ``delta`` of the
lowest a lower interface (eq. 14). A loop in the middle range is assigned to the side of the
geodesically nearest classified loop (the paper's rule for intermediate openings).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .config import MiddleRule, as_enum
from .errors import BoundaryError
from .mesh import Mesh, axis_vector
from .tolerances import TOL

log = logging.getLogger(__name__)

LOWER, UPPER = "lower", "upper"


@dataclass(frozen=True)
class BoundaryLoop:
    """One boundary loop: ordered vertex indices, its side and its mean height (mesh units)."""

    vertices: np.ndarray
    side: str
    mean_height: float
    middle_range: bool = False  #: in the middle range of eq. 13-14: side set by the middle rule


@dataclass(frozen=True)
class Boundaries:
    """All boundary loops of a mesh, classified. ``axis`` is the unit build axis."""

    loops: tuple[BoundaryLoop, ...]
    axis: np.ndarray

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

    def to_dict(self) -> list[dict]:
        return [
            {"side": loop.side, "mean_height": float(loop.mean_height), "n_vertices": int(loop.vertices.size),
             "middle_range": bool(loop.middle_range)}
            for loop in self.loops
        ]


def classify_boundaries(mesh: Mesh, axis="z", delta: float = 0.05, solver=None,
                        middle: MiddleRule | str = MiddleRule.MATERIAL) -> Boundaries:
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
    middle : MiddleRule or {"material", "geodesic"}
        Rule for loops in the middle range (see the module docstring).

    Returns
    -------
    Boundaries
        Loops in a geometric order (by mean height, then by their lexicographically smallest
        vertex, where each loop starts; direction as libigl gives it), each with side and mean
        height.

    Raises
    ------
    BoundaryError
        Fewer than two loops, or no loop at one end of the build axis.
    """
    a = axis_vector(axis)
    rule = as_enum(MiddleRule, middle, "boundaries.middle")
    # numbering-independent order: each loop starts at its first vertex in the geometric order
    # (Mesh.vertex_rank); loops are sorted by mean height (eq. 12, to 1e-9 of the diagonal), then
    # by that vertex
    rk = mesh.vertex_rank
    loops = [np.roll(loop, -int(np.argmin(rk[loop]))) for loop in mesh.boundary_loops]
    quantum = 1e-9 * max(mesh.bbox_diagonal, 1e-300)
    loops.sort(key=lambda loop: (round(float((mesh.V[loop] @ a).mean()) / quantum), int(rk[loop[0]])))
    if len(loops) < 2:
        raise BoundaryError(
            f"{mesh.name}: {len(loops)} boundary loop(s); the method needs a lower and an upper "
            "interface loop: cut the part open at both ends of the build axis"
        )
    heights = mesh.V @ a
    mu = np.array([heights[loop].mean() for loop in loops])  # eq. 12
    lo, hi = mu.min(), mu.max()
    spread = hi - lo
    if spread <= TOL.flat_spread * max(mesh.bbox_diagonal, TOL.tiny):
        raise BoundaryError(
            f"{mesh.name}: all {len(loops)} boundary loops have the same mean height along the build axis "
            f"{np.round(a, 6).tolist()}; choose the axis along which the part is printed (--axis)"
        )
    upper = mu > hi - delta * spread  # eq. 13
    lower = mu < lo + delta * spread  # eq. 14
    side = np.where(upper, UPPER, np.where(lower, LOWER, ""))
    middle_loops = np.flatnonzero(side == "")
    in_middle = np.zeros(len(loops), dtype=bool)
    if middle_loops.size:
        if rule is MiddleRule.GEODESIC:
            side = _assign_by_distance(mesh, loops, side, middle_loops, solver)
        else:
            side = _assign_by_material(mesh, loops, side, middle_loops, heights)
        in_middle[middle_loops] = True
        log.info("%d middle-range loop(s) assigned by the %s rule", middle_loops.size, rule.value)
    out = tuple(
        BoundaryLoop(np.asarray(loop, dtype=np.int64), str(side[j]), float(mu[j]), bool(in_middle[j]))
        for j, loop in enumerate(loops)
    )
    return Boundaries(out, a)


def _assign_by_material(mesh, loops, side, middle, heights):
    """Upper where the surface leaves the loop downwards along the axis, lower otherwise."""
    side = side.copy()
    E = mesh.edges
    on_boundary = mesh.boundary_vertices
    for j in middle:
        on_loop = np.zeros(mesh.n_vertices, dtype=bool)
        on_loop[loops[j]] = True
        a, b = E[:, 0], E[:, 1]
        out = (on_loop[a] & ~on_boundary[b]) | (on_loop[b] & ~on_boundary[a])
        inner = np.where(on_loop[E[out, 0]], E[out, 1], E[out, 0])
        rim = np.where(on_loop[E[out, 0]], E[out, 0], E[out, 1])
        side[j] = UPPER if np.mean(heights[inner] - heights[rim]) < 0 else LOWER
    return side


def _assign_by_distance(mesh, loops, side, middle, solver):
    """Give each middle loop the side of the geodesically nearest classified loop."""
    side = side.copy()
    dist = {}
    for s in (LOWER, UPPER):
        src = np.concatenate([loops[j] for j in np.flatnonzero(side == s)])
        dist[s] = _distance(mesh, src, solver)
    for j in middle:
        d_lo = dist[LOWER][loops[j]].min()
        d_up = dist[UPPER][loops[j]].min()
        side[j] = LOWER if d_lo <= d_up else UPPER
    return side


def _distance(mesh, sources, solver):
    if solver is not None:
        return solver.distance(sources)
    from scipy.sparse.csgraph import dijkstra

    return dijkstra(mesh.edge_graph, directed=False, indices=np.asarray(sources), min_only=True)

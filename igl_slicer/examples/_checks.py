"""The contract every generated example satisfies, and the checks that enforce it.

:class:`Shape` is what every generator returns; :func:`check_shape` raises ``RuntimeError`` unless
a shape is a clean surface with its declared topology (the generators call it before returning);
:func:`enclosed_volume` measures orientation. The parameter checks raise
:class:`~igl_slicer.errors.ConfigError` naming the argument and its allowed range.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import igl
import numpy as np

from ..errors import ConfigError

#: Tolerance of the final checks (mm): boundary-on-plane distance.
_PLANE_TOL = 1e-9


class Shape(NamedTuple):
    """A generated test surface.

    Attributes
    ----------
    V : (n, 3) float64
        Vertex positions in mm.
    F : (m, 3) int64
        Triangles, consistently oriented, normals pointing out of the material.
    genus : int
        Genus of the surface.
    n_lower : int
        Number of boundary loops on the bottom interface.
    n_upper : int
        Number of boundary loops on the top interface.
    """

    V: np.ndarray
    F: np.ndarray
    genus: int
    n_lower: int
    n_upper: int


# ----------------------------------------------------------------------------------------------
# validation helpers


def _check_range(name: str, value, lo: float, hi: float, how: str = "") -> float:
    """Raise :class:`ConfigError` unless ``lo <= value <= hi`` (and finite)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r} is not a number; pass a value in [{lo}, {hi}]") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ConfigError(f"{name}={value!r} is outside [{lo}, {hi}]{'; ' + how if how else ''}")
    return v


def _check_int(name: str, value, lo: int, hi: int, how: str = "") -> int:
    """Raise :class:`ConfigError` unless ``value`` is an integer in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name}={value!r} must be an integer in [{lo}, {hi}]")
    if not lo <= int(value) <= hi:
        raise ConfigError(f"{name}={value} is outside [{lo}, {hi}]{'; ' + how if how else ''}")
    return int(value)


# ----------------------------------------------------------------------------------------------
# checks


def enclosed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed volume of the surface with every boundary loop capped by a fan to its centroid.

    Positive when the faces are oriented with normals pointing out of the enclosed material.
    """
    caps = []
    for lp in igl.boundary_loop_all(F):
        lp = np.asarray(lp, np.int64)
        a, b = lp[0], lp[1]
        # orient the loop like its faces: find the face holding edge (a, b) and its direction there
        f = np.flatnonzero(((F == a) | (F == b)).sum(1) == 2)[0]
        ca = int(np.flatnonzero(F[f] == a)[0])
        if F[f, (ca + 1) % 3] != b:
            lp = lp[::-1]
        c = V[lp].mean(0)
        nxt = np.roll(lp, -1)
        caps.append(np.stack([np.broadcast_to(c, (len(lp), 3)), V[nxt], V[lp]], 1))
    caps = np.concatenate(caps) if caps else np.zeros((0, 3, 3))
    T = np.concatenate([V[F], caps])
    return float(np.einsum("ij,ij->i", T[:, 0], np.cross(T[:, 1], T[:, 2])).sum() / 6.0)


def check_shape(shape: Shape, planes=None) -> None:
    """Raise ``RuntimeError`` unless ``shape`` is a clean surface with its declared topology.

    Checks: one component, edge- and vertex-manifold, no unreferenced vertex,
    ``V - E + F = 2 - 2 genus - (n_lower + n_upper)``, ``n_lower + n_upper`` boundary loops, positive
    enclosed volume (outward orientation) and, when ``planes`` (list of ``(point, normal)``) is
    given, every boundary loop within 1e-9 mm of one of the planes.
    """
    V, F = shape.V, shape.F
    problems = []
    if not igl.is_edge_manifold(F)[0]:
        problems.append("not edge-manifold")
    vm = igl.is_vertex_manifold(F)
    if len(vm) != len(V) or not np.all(vm):
        problems.append(f"{int(np.sum(~np.asarray(vm, bool)))} non-manifold or unreferenced vertices")
    ncc = igl.connected_components(igl.adjacency_matrix(F))[0]
    if ncc != 1:
        problems.append(f"{ncc} components")
    loops = igl.boundary_loop_all(F)
    nb = shape.n_lower + shape.n_upper
    if len(loops) != nb:
        problems.append(f"{len(loops)} boundary loops instead of {nb}")
    chi = igl.euler_characteristic(F)
    if chi != 2 - 2 * shape.genus - nb:
        problems.append(f"chi={chi}, expected {2 - 2 * shape.genus - nb} (genus {shape.genus})")
    if enclosed_volume(V, F) <= 0:
        problems.append("faces point inward")
    if planes is not None:
        for lp in loops:
            P = V[np.asarray(lp)]
            dev = min(np.abs((P - c) @ n).max() for c, n in planes)
            if dev > _PLANE_TOL:
                problems.append(f"a boundary loop lies {dev:.3g} mm off every cut plane")
    if problems:
        raise RuntimeError("generated shape is invalid: " + "; ".join(problems))

"""Tubes: the analytic open cylinder (:func:`tube`), a Y branch (:func:`branch`) and the bare
vertex grid of a cylinder with known distances (:func:`cylinder`)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from ._checks import Shape, _check_int, _check_range, check_shape
from ._implicit import _check_target, _end_reach, _Implicit, _implicit_shape, _tilt_normal, _vertical_port


# ----------------------------------------------------------------------------------------------
# tube (analytic)


def tube(
    radius: float = 50.0,
    height: float = 300.0,
    n_around: int = 48,
    n_along: int | None = None,
    tilt_lower_deg: float = 0.0,
    tilt_upper_deg: float = 0.0,
    irregular: bool = False,
    seed: int = 0,
) -> Shape:
    """Open cylinder of radius ``radius`` along +z: genus 0, one lower and one upper loop.

    Ring ``i`` of ``n_along + 1`` lies in the plane interpolating the two cut planes
    ``z = tan(tilt_lower) y`` and ``z = height + tan(tilt_upper) y`` (both tilted about the x axis),
    so untilted rings are horizontal, the bottom one at z = 0 and the top one at z = height. Every
    vertex lies exactly on the cylinder ``x^2 + y^2 = radius^2``.

    Parameters
    ----------
    radius, height : float
        Cylinder radius and axial height (mm).
    n_around : int
        Vertices per ring (>= 3).
    n_along : int, optional
        Number of quad rows; default: rows about as tall as the ring spacing
        ``2 pi radius / n_around``.
    tilt_lower_deg, tilt_upper_deg : float
        Tilt of the bottom / top cut plane about the x axis (degrees, |tilt| < 80).
    irregular : bool
        Jitter every vertex along its ring and every interior ring along z (rings stay planar,
        vertices stay on the cylinder) and flip the diagonal of a random half of the quads, giving an
        irregular, non-Delaunay triangulation.
    seed : int
        Seed of the jitter and flips.

    Returns
    -------
    Shape
        ``V`` ((n_along + 1) * n_around, 3), ``F`` (2 * n_along * n_around, 3), genus 0, 1, 1.

    Raises
    ------
    ConfigError
        For a non-positive radius or height, too few vertices, or cut planes that meet inside the
        tube (``radius * (|tan tilt_lower| + |tan tilt_upper|) >= height``).
    """
    radius = _check_range("radius", radius, 1e-6, 1e9)
    height = _check_range("height", height, 1e-6, 1e9)
    n_around = _check_int("n_around", n_around, 3, 10**6)
    tl = _check_range("tilt_lower_deg", tilt_lower_deg, -80.0, 80.0)
    tu = _check_range("tilt_upper_deg", tilt_upper_deg, -80.0, 80.0)
    tan_l, tan_u = math.tan(math.radians(tl)), math.tan(math.radians(tu))
    if radius * (abs(tan_l) + abs(tan_u)) >= 0.9 * height:
        raise ConfigError(
            f"the tilted cuts ({tl} and {tu} deg) meet inside the tube of radius {radius} and "
            f"height {height}; reduce the tilts or increase the height"
        )
    if n_along is None:
        n_along = max(1, round(height / (2.0 * math.pi * radius / n_around)))
    n_along = _check_int("n_along", n_along, 1, 10**6)
    rng = np.random.default_rng(seed)

    theta = 2.0 * math.pi * np.arange(n_around) / n_around
    theta = np.broadcast_to(theta, (n_along + 1, n_around)).copy()
    t = np.broadcast_to(np.linspace(0.0, 1.0, n_along + 1)[:, None], theta.shape).copy()
    if irregular:
        theta += rng.uniform(-0.3, 0.3, theta.shape) * (2.0 * math.pi / n_around)
        t[1:-1] += rng.uniform(-0.3, 0.3, (n_along - 1, 1)) / n_along
    x, y = radius * np.cos(theta), radius * np.sin(theta)
    z = (1.0 - t) * (tan_l * y) + t * (height + tan_u * y)
    V = np.stack([x, y, z], -1).reshape(-1, 3)

    i = np.arange(n_along)[:, None]
    j = np.arange(n_around)[None, :]
    a = i * n_around + j
    b = i * n_around + (j + 1) % n_around
    c = a + n_around
    d = b + n_around
    # counter-clockwise seen from outside: (a, b, d), (a, d, c); flipped diagonal (a, b, c), (b, d, c)
    flip = rng.random(a.shape) < 0.5 if irregular else np.zeros(a.shape, bool)
    T1 = np.where(flip[..., None], np.stack([a, b, c], -1), np.stack([a, b, d], -1))
    T2 = np.where(flip[..., None], np.stack([b, d, c], -1), np.stack([a, d, c], -1))
    F = np.concatenate([T1.reshape(-1, 3), T2.reshape(-1, 3)]).astype(np.int64)
    shape = Shape(np.ascontiguousarray(V, np.float64), F, 0, 1, 1)
    check_shape(shape, [((0.0, 0.0, 0.0), _tilt_normal(tl)), ((0.0, 0.0, height), _tilt_normal(tu))])
    return shape


# ----------------------------------------------------------------------------------------------
# cylinder grid with known distances


class Cylinder(NamedTuple):
    """An open cylinder grid from :func:`cylinder`, with the coordinates it was built from.

    Attributes
    ----------
    V : (n_rings * n_around, 3) float64
        Vertex positions; vertex ``n_around * ring + column``.
    F : (2 * (n_rings - 1) * n_around, 3) int64
        Triangles, normals pointing away from the axis.
    z : (n,) float64
        Height of every vertex; exactly 0 on the bottom ring, so it is the geodesic distance from
        that ring.
    theta : (n,) float64
        Angle of every vertex about the z axis (radians, not wrapped).
    """

    V: np.ndarray
    F: np.ndarray
    z: np.ndarray
    theta: np.ndarray


def cylinder(
    n_around: int = 48,
    n_rings: int = 25,
    radius: float = 1.0,
    height: float | None = None,
    irregular: bool = False,
    seed: int = 0,
) -> Cylinder:
    """Open cylinder about the z axis as a bare grid, for analytic distances (not a :class:`Shape`).

    Ring ``j`` of ``n_rings`` lies at z = ``j * dz`` with ``dz = height / (n_rings - 1)``; by
    default ``dz = radius * 2 pi / n_around``, so the cells are square and the unrolled cylinder
    is a regular grid (the distance between two vertices is ``hypot(radius * dtheta, dz)``).
    Unlike :func:`tube`, no cut planes, no :func:`check_shape` and no unit convention: the caller
    picks the scale.

    Parameters
    ----------
    n_around : int
        Vertices per ring (>= 3).
    n_rings : int
        Number of rings (>= 2).
    radius : float
        Cylinder radius.
    height : float, optional
        Height of the top ring; default ``(n_rings - 1) * radius * 2 pi / n_around``.
    irregular : bool
        Jitter every vertex along the surface by up to 25 % of the spacing (in theta and, off the
        first and last rings, in z; vertices stay on the cylinder and the end rings stay at their
        heights) and flip each quad's diagonal at random.
    seed : int
        Seed of the jitter and flips; the same arguments always give identical arrays.

    Returns
    -------
    Cylinder
        ``(V, F, z, theta)``; quads ``(a, b, d, c)`` of columns ``i, i + 1`` and rings
        ``j, j + 1`` are split into ``(a, b, d), (a, d, c)`` (flipped: ``(a, b, c), (b, d, c)``), all
        first triangles before all second ones.

    Raises
    ------
    ConfigError
        For fewer than 3 vertices per ring, fewer than 2 rings, or a non-positive radius or height.
    """
    n_around = _check_int("n_around", n_around, 3, 10**7)
    n_rings = _check_int("n_rings", n_rings, 2, 10**7)
    radius = _check_range("radius", radius, 1e-9, 1e12)
    dth = 2 * np.pi / n_around
    dz = radius * dth if height is None else _check_range("height", height, 1e-9, 1e12) / (n_rings - 1)
    rng = np.random.default_rng(seed)
    theta = np.tile(np.arange(n_around) * dth, (n_rings, 1))
    z = np.repeat(np.arange(n_rings) * dz, n_around).reshape(n_rings, n_around)
    if irregular:
        theta = theta + rng.uniform(-0.25, 0.25, theta.shape) * dth
        jz = rng.uniform(-0.25, 0.25, z.shape) * dz
        jz[[0, -1]] = 0.0
        z = z + jz
    theta, z = theta.ravel(), z.ravel()
    V = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), z])
    i = np.arange(n_around)
    j = np.arange(n_rings - 1)[:, None]
    a = (j * n_around + i).ravel()
    b = (j * n_around + (i + 1) % n_around).ravel()
    c, d = a + n_around, b + n_around
    flip = rng.random(a.size) < 0.5 if irregular else np.zeros(a.size, bool)
    F1 = np.where(flip[:, None], np.column_stack([a, b, c]), np.column_stack([a, b, d]))
    F2 = np.where(flip[:, None], np.column_stack([b, d, c]), np.column_stack([a, d, c]))
    return Cylinder(V, np.vstack([F1, F2]).astype(np.int64), z, theta)


# ----------------------------------------------------------------------------------------------
# branch (implicit)


def branch(
    radius: float = 40.0,
    height: float = 600.0,
    spread_deg: float = 30.0,
    target_vertices: int = 5000,
    tilt_lower_deg: float = 0.0,
    tilt_upper_deg: float = 0.0,
    seed: int = 0,
) -> Shape:
    """A tube that splits into two (a Y): genus 0, one lower loop, two upper loops.

    A vertical trunk rises from the lower cut (at z = 0, centred on the z axis) to a junction at
    ``0.35 * height``; two arms leave it in the x-z plane at about ``spread_deg`` from the vertical
    (each jittered by up to 4 deg with ``seed``), bend back to vertical near ``0.65 * height`` and
    are cut at z = ``height``. The junction has a smooth fillet, and the height function has exactly
    one interior critical point: the saddle at the crotch between the arms.

    Parameters
    ----------
    radius : float
        Tube radius of trunk and arms (mm).
    height : float
        Distance between the lower and upper cuts, measured on the member axes (mm).
    spread_deg : float
        Angle of each arm from the vertical (15..60 deg).
    target_vertices : int
        Requested vertex count, 2k..1M; the remeshing aims at it (measured counts:
        benchmarks/results/measurements.md).
    tilt_lower_deg, tilt_upper_deg : float
        Tilt of the lower / upper cut planes about the x axis (degrees, |tilt| <= 30).
    seed : int
        Seed of the arm-angle jitter.

    Returns
    -------
    Shape
        genus 0, n_lower 1, n_upper 2.

    Raises
    ------
    ConfigError
        For out-of-range parameters or arms that would touch.
    """
    r = _check_range("radius", radius, 1.0, 1e5)
    height = _check_range("height", height, 1.0, 1e6)
    spread = _check_range("spread_deg", spread_deg, 15.0, 60.0)
    tl = _check_range("tilt_lower_deg", tilt_lower_deg, -30.0, 30.0)
    tu = _check_range("tilt_upper_deg", tilt_upper_deg, -30.0, 30.0)
    target = _check_target(target_vertices)
    rng = np.random.default_rng(seed)
    k = 0.5 * r
    zj, zb = 0.35 * height, 0.65 * height
    angles = np.radians(spread + rng.uniform(-4.0, 4.0, 2))
    xs = np.array([-1.0, 1.0]) * (zb - zj) * np.tan(angles)
    if zj < 1.5 * r + _end_reach(r, tl) or height - zb < 1.5 * r + _end_reach(r, tu):
        raise ConfigError(
            f"branch of height {height} is too short for radius {r} and tilts {tl}/{tu} deg; "
            f"use height >= {math.ceil(5 * r + 3 * r * math.tan(math.radians(max(abs(tl), abs(tu)))))}"
        )
    if float(np.min(np.abs(xs))) < 1.6 * r:
        raise ConfigError(
            f"the arms (spread {spread} deg, radius {r}) end only {2 * np.min(np.abs(xs)):.1f} mm apart; "
            "increase spread_deg or height, or reduce radius"
        )
    ext_lo = _end_reach(r, tl) + 2.0 * r
    ext_hi = _end_reach(r, tu) + 2.0 * r
    J = np.array([0.0, 0.0, zj])
    A = [np.array([0.0, 0.0, -ext_lo])]
    B = [J]
    group = [0]
    for i, (x, a) in enumerate(zip(xs, angles)):
        # polyline: straight from J, a circular bend of radius 2r (8 pieces), straight up to the cut
        sgn = math.copysign(1.0, x)
        u = np.array([sgn * math.sin(a), 0.0, math.cos(a)])
        corner = np.array([x, 0.0, zb])
        cut_back = 2.0 * r * math.tan(a / 2.0)  # tangent length of the bend
        p1 = corner + np.array([0.0, 0.0, cut_back])  # the arc runs from corner - cut_back * u to p1
        centre = p1 + np.array([-sgn * 2.0 * r, 0.0, 0.0])
        phis = np.linspace(-a, 0.0, 9)
        arc = [centre + 2.0 * r * np.array([sgn * math.cos(ph), 0.0, math.sin(ph)]) for ph in phis]
        pts = [J, *arc, np.array([x, 0.0, height + ext_hi])]
        A += pts[:-1]
        B += pts[1:]
        group += [i + 1] * (len(pts) - 1)
    fn = _Implicit(A, B, np.full(len(A), r), fillet=k, group=group)
    ports = [_vertical_port(0.0, 0.0, r, tl, False)] + [_vertical_port(x, height, r, tu, True) for x in xs]
    return _implicit_shape(fn, ports, 0, target, member_radius=r, clearance=r)

"""Parts with a loop in the middle of the build range (issue 12): :func:`t_pipe` (a side outlet),
:func:`flanged_tube` (a flange bracket with a free rim) and :func:`drooping_branch` (an arm turned
downward), built as implicit parts like :func:`~igl_slicer.examples.branch`.

Each has one loop at the bottom (z = 0), one at the top (z = ``height``) and one loop at mid-height
that a print cannot start on: the surface leaves it sideways or downwards, so it is an *upper*
interface (``Shape.n_upper`` counts it). The default sizes give 2-5k vertices.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ._checks import Shape, _check_range
from ._implicit import _check_target, _Implicit, _implicit_shape, _Port, _vertical_port


def _side_port(center, direction, radius: float) -> _Port:
    """Perpendicular cut of a straight member end along unit ``direction`` (out of the part)."""
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    return _Port(center=np.asarray(center, np.float64), axis=d, normal=d, radius=radius, upper=True)


def t_pipe(
    radius: float = 40.0,
    height: float = 400.0,
    outlet_radius: float | None = None,
    outlet_length: float = 200.0,
    outlet_height: float | None = None,
    target_vertices: int = 3000,
) -> Shape:
    """A vertical tube with a horizontal side outlet (a T): genus 0, 1 lower and 2 upper loops.

    The trunk stands on the z axis between the cuts z = 0 and z = ``height``; the outlet leaves it
    along +x at z = ``outlet_height`` (default ``height / 2``) and is cut by the vertical plane
    x = ``outlet_length``. The outlet's rim is a vertical circle: the surface leaves it sideways,
    so a print cannot start there (an upper interface in the middle range).

    Parameters
    ----------
    radius : float
        Trunk radius (mm).
    height : float
        Distance between the bottom and top cuts (mm).
    outlet_radius : float, optional
        Outlet radius; default ``0.75 * radius``, at most ``0.9 * radius``.
    outlet_length : float
        Distance of the outlet's cut from the trunk axis (mm), at least ``2.5 * radius``.
    outlet_height : float, optional
        Height of the outlet axis; it must keep 2.5 trunk radii from both cuts.
    target_vertices : int
        Requested vertex count (2k..1M).

    Returns
    -------
    Shape
        genus 0, n_lower 1, n_upper 2.

    Raises
    ------
    ConfigError
        For out-of-range parameters.
    """
    r = _check_range("radius", radius, 1.0, 1e5)
    height = _check_range("height", height, 1.0, 1e6)
    ro = _check_range("outlet_radius", 0.75 * r if outlet_radius is None else outlet_radius, 0.2 * r, 0.9 * r,
                      "the outlet must be thinner than the trunk")
    length = _check_range("outlet_length", outlet_length, 2.5 * r, 1e6)
    zo = _check_range("outlet_height", 0.5 * height if outlet_height is None else outlet_height,
                      2.5 * r, height - 2.5 * r, "keep the outlet 2.5 radii from both cuts (or make the trunk taller)")
    target = _check_target(target_vertices)
    ext = 2.0 * r
    A = [(0.0, 0.0, -ext), (0.0, 0.0, zo)]
    B = [(0.0, 0.0, height + ext), (length + ext, 0.0, zo)]
    fn = _Implicit(A, B, [r, ro], fillet=0.5 * ro)
    ports = [
        _vertical_port(0.0, 0.0, r, 0.0, False),
        _vertical_port(0.0, height, r, 0.0, True),
        _side_port((length, 0.0, zo), (1.0, 0.0, 0.0), ro),
    ]
    return _implicit_shape(fn, ports, 0, target, member_radius=ro, clearance=ro)


def flanged_tube(
    radius: float = 30.0,
    height: float = 400.0,
    flange_radius: float | None = None,
    flange_reach: float = 320.0,
    target_vertices: int = 4000,
) -> Shape:
    """A vertical tube with a horizontal flange whose rim is free: genus 1, 1 lower and 2 upper loops.

    The flange is a horizontal bracket at mid-height: two spokes leave the trunk at +-37 deg from the
    +x direction, meet at x = ``0.6 * flange_reach`` (enclosing a hole: genus 1) and continue as one
    arm that is cut open by the vertical plane x = ``flange_reach``. Its free rim lies at mid-height
    and the surface leaves it horizontally, like the measured part of issue 12 (genus 1, three
    loops, chi = -3): a print cannot start on it (an upper interface).

    Parameters
    ----------
    radius : float
        Trunk radius (mm).
    height : float
        Distance between the bottom and top cuts (mm), at least ``6 * radius``.
    flange_radius : float, optional
        Radius of the spokes and the arm; default ``0.6 * radius``, in [0.3, 0.9] radius.
    flange_reach : float
        Distance of the rim's cut from the trunk axis (mm), at least ``8 * radius``.
    target_vertices : int
        Requested vertex count (2k..1M).

    Returns
    -------
    Shape
        genus 1, n_lower 1, n_upper 2.

    Raises
    ------
    ConfigError
        For out-of-range parameters.
    """
    r = _check_range("radius", radius, 1.0, 1e5)
    height = _check_range("height", height, 6.0 * r, 1e6, "make the tube at least 6 radii tall")
    rf = _check_range("flange_radius", 0.6 * r if flange_radius is None else flange_radius, 0.3 * r, 0.9 * r)
    reach = _check_range("flange_reach", flange_reach, 8.0 * r, 1e6)
    target = _check_target(target_vertices)
    zm = 0.5 * height
    ext = 2.0 * r
    meet = 0.6 * reach
    half = 0.5 * meet
    w = half * math.tan(math.radians(37.0))
    if w - rf < 1.5 * rf:
        raise ConfigError(f"flange_reach {reach} is too short for the flange radius {rf}; increase it")
    A = [(0.0, 0.0, -ext)]
    B = [(0.0, 0.0, height + ext)]
    group = [0]
    for g, sy in ((1, 1.0), (2, -1.0)):  # the two spokes, each a bent member
        A += [(0.0, 0.0, zm), (half, sy * w, zm)]
        B += [(half, sy * w, zm), (meet, 0.0, zm)]
        group += [g, g]
    A.append((meet, 0.0, zm))
    B.append((reach + ext, 0.0, zm))
    group.append(3)
    R = [r] + [rf] * 5
    fn = _Implicit(A, B, R, fillet=0.5 * rf, group=group)
    ports = [
        _vertical_port(0.0, 0.0, r, 0.0, False),
        _vertical_port(0.0, height, r, 0.0, True),
        _side_port((reach, 0.0, zm), (1.0, 0.0, 0.0), rf),
    ]
    return _implicit_shape(fn, ports, 1, target, member_radius=rf, clearance=w - rf)


def drooping_branch(
    radius: float = 40.0,
    height: float = 600.0,
    droop_deg: float = 30.0,
    arm_length: float = 260.0,
    target_vertices: int = 4000,
) -> Shape:
    """A Y branch with one arm turned downward: genus 0, 1 lower and 2 upper loops.

    The trunk rises on the z axis from the cut z = 0 to a junction at ``0.55 * height``; one arm
    leaves it at 30 deg from the vertical towards +x, bends back to vertical and is cut at
    z = ``height``; the other leaves towards -x, ``droop_deg`` below the horizontal, and is cut
    perpendicular to its axis after ``arm_length``. The surface leaves that rim upwards, but at
    ``90 - droop_deg`` deg from the build axis (60 by default): steeper than a print can start on,
    so the rim is an upper interface; nothing of the part lies below it.

    Parameters
    ----------
    radius : float
        Tube radius (mm).
    height : float
        Distance between the bottom and top cuts (mm), at least ``8 * radius``.
    droop_deg : float
        Angle of the drooping arm below the horizontal (0..40 deg).
    arm_length : float
        Length of the drooping arm from the junction to its cut (mm), at least ``4 * radius``.
    target_vertices : int
        Requested vertex count (2k..1M).

    Returns
    -------
    Shape
        genus 0, n_lower 1, n_upper 2.

    Raises
    ------
    ConfigError
        For out-of-range parameters, or a drooping rim that would reach the bottom cut.
    """
    r = _check_range("radius", radius, 1.0, 1e5)
    height = _check_range("height", height, 8.0 * r, 1e6, "make the branch at least 8 radii tall")
    droop = _check_range("droop_deg", droop_deg, 0.0, 40.0)
    length = _check_range("arm_length", arm_length, 4.0 * r, 1e6)
    target = _check_target(target_vertices)
    zj = 0.55 * height
    d = np.array([-math.cos(math.radians(droop)), 0.0, -math.sin(math.radians(droop))])
    rim = np.array([0.0, 0.0, zj]) + length * d
    if rim[2] < 2.5 * r:
        raise ConfigError(f"the drooping arm (droop {droop} deg, length {length}) reaches the bottom cut; "
                          "shorten it or reduce droop_deg")
    # the rising arm: up and out at 30 deg, a bend back to vertical, straight up past the cut
    a = math.radians(30.0)
    zb = zj + 0.5 * (height - zj)
    xb = (zb - zj) * math.tan(a)
    J = np.array([0.0, 0.0, zj])
    pts = [J, np.array([xb, 0.0, zb]), np.array([xb, 0.0, zb + 1.5 * r]), np.array([xb, 0.0, height + 2.0 * r])]
    A = [(0.0, 0.0, -2.0 * r), *pts[:-1], tuple(J)]
    B = [tuple(J), *pts[1:], tuple(rim + 2.0 * r * d)]
    group = [0, 1, 1, 1, 2]
    fn = _Implicit(A, B, np.full(len(A), r), fillet=0.5 * r, group=group)
    ports = [
        _vertical_port(0.0, 0.0, r, 0.0, False),
        _vertical_port(xb, height, r, 0.0, True),
        _side_port(rim, d, r),
    ]
    return _implicit_shape(fn, ports, 0, target, member_radius=r, clearance=r)

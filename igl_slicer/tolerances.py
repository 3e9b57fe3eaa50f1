"""Numeric tolerances of the kernels, in one place (not user settings: they guard round-off).

Every literal a stage compares against lives here as a named field of :class:`Tolerances`; stages
read the shared instance ``TOL`` (``from .tolerances import TOL``). Relative tolerances multiply a
scale the caller names (bounding-box diagonal, field range, a step count); absolute ones are in the
units stated per field. This module imports nothing from the package.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    #: smallest positive scale used in a guard such as ``max(scale, tiny)``, so that a zero scale
    #: never turns a relative test into ``0 <= 0`` nor a division into 0/0
    tiny: float = 1e-300
    #: boundaries: loops whose mean heights spread by at most this fraction of the bounding-box
    #: diagonal are "all at one height" (the build axis is wrong)
    flat_spread: float = 1e-9
    #: critical: floor of the confidence denominator, relative to the field range
    confidence_floor: float = 1e-10
    #: levels: relative slack in ``floor(1 / step_min)`` (the level cap) against round-off
    floor_slack: float = 1e-9
    #: geodesics (exact, truncated queries): relative slack on the reach radius
    reach_slack: float = 1e-9
    #: curves: endpoint-merge radius of eq. 36-38, relative to the bounding-box diagonal
    round_relative: float = 1e-6
    #: curves: vertex normals shorter than this are degenerate
    normal_length: float = 1e-12
    #: mesh/geodesics: a face narrower than this fraction of its longest edge (doubled area over the
    #: longest edge squared) is a needle or sliver; with three corners collinear to rounding (a
    #: cap) its plane is noise, so it takes no part in the vertex normals
    sliver_width: float = 1e-6
    #: model/metrics: a curve is closed when its end points agree to this, relative to ``1 + |P|_max``
    closed_curve: float = 1e-9
    #: model: a normal whose length is within this of 1 is already unit (kept bit for bit)
    unit_norm: float = 1e-12


#: The tolerances every stage uses.
TOL = Tolerances()

"""Multi-member parts of higher genus: :func:`ladder` (two tubes and inclined rungs) and
:func:`truss_segment` (a cut of a planar truss beam), both built as implicit parts."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ._checks import Shape, _check_int, _check_range
from ._implicit import _check_target, _end_reach, _Implicit, _implicit_shape, _vertical_port


def ladder(
    k_rungs: int = 3,
    radius: float = 30.0,
    height: float | None = None,
    spacing: float = 200.0,
    rung_radius: float | None = None,
    incline_deg: float = 20.0,
    target_vertices: int = 6000,
    tilt_lower_deg: float = 0.0,
    tilt_upper_deg: float = 0.0,
    seed: int = 0,
) -> Shape:
    """Two vertical tubes joined by ``k_rungs`` inclined rungs: genus ``k_rungs - 1``, 2 + 2 loops.

    The tubes stand at x = -spacing/2 and x = +spacing/2 (y = 0) between the cuts at z = 0 and
    z = ``height``. Rung ``i`` rises from the left tube to the right one at ``incline_deg`` above
    horizontal, so the height function has isolated saddles (two per rung) and no horizontal
    critical circles. ``seed`` jitters the rung heights by up to 10% of their pitch.

    Parameters
    ----------
    k_rungs : int
        Number of rungs (1..12).
    radius : float
        Tube radius (mm).
    height : float, optional
        Distance between the cuts (mm); default: 600, or taller when the rungs need it (a rung
        pitch of about four rung diameters).
    spacing : float
        Distance between the tube axes (mm).
    rung_radius : float, optional
        Rung radius; default ``0.75 * radius``; must be below ``0.9 * radius``.
    incline_deg : float
        Rung inclination above horizontal (5..60 deg).
    target_vertices : int
        Requested vertex count, 2k..1M; the remeshing aims at it (measured counts:
        benchmarks/results/measurements.md).
    tilt_lower_deg, tilt_upper_deg : float
        Tilt of the lower / upper cut planes about the x axis (degrees, |tilt| <= 30).
    seed : int
        Seed of the rung-height jitter.

    Returns
    -------
    Shape
        genus ``k_rungs - 1``, n_lower 2, n_upper 2.

    Raises
    ------
    ConfigError
        For out-of-range parameters or rungs that do not fit between the cuts.
    """
    k_rungs = _check_int("k_rungs", k_rungs, 1, 12)
    r = _check_range("radius", radius, 1.0, 1e5)
    spacing = _check_range("spacing", spacing, 1.0, 1e6)
    rr = 0.75 * r if rung_radius is None else _check_range("rung_radius", rung_radius, 0.1 * r, 0.9 * r)
    inc = _check_range("incline_deg", incline_deg, 5.0, 60.0)
    tl = _check_range("tilt_lower_deg", tilt_lower_deg, -30.0, 30.0)
    tu = _check_range("tilt_upper_deg", tilt_upper_deg, -30.0, 30.0)
    target = _check_target(target_vertices)
    if spacing < 2.0 * r + 2.0 * rr:
        raise ConfigError(
            f"spacing={spacing} leaves no gap between tubes of radius {r}; use >= {2 * r + 2 * rr}"
        )
    rng = np.random.default_rng(seed)
    k = rr
    rise = spacing * math.tan(math.radians(inc))
    end_lo = _end_reach(r, tl) + rr / math.cos(math.radians(inc)) + k + 1.5 * r + rise / 2.0
    end_hi = _end_reach(r, tu) + rr / math.cos(math.radians(inc)) + k + 1.5 * r + rise / 2.0
    if height is None:
        pitch_nominal = 8.0 * rr / math.cos(math.radians(inc))
        height = max(600.0, end_lo + end_hi + (k_rungs - 1) * pitch_nominal)
    height = _check_range("height", height, 1.0, 1e6)
    z0, z1 = end_lo, height - end_hi
    pitch = (z1 - z0) / max(k_rungs - 1, 1)
    # clear radius of the smallest cell: half the gap between rungs (pitch down to 0.8 with the
    # jitter) or between tubes, less the fillets' k/4
    gap = pitch * math.cos(math.radians(inc)) * 0.8 - 2.0 * rr if k_rungs > 1 else np.inf
    clear = 0.5 * min(gap, spacing - 2.0 * r) - k / 4.0
    if z1 < z0 or clear < 0.4 * rr:
        raise ConfigError(
            f"{k_rungs} rungs inclined {inc} deg do not fit in height {height} (tube radius {r}, rung "
            f"radius {rr}); use fewer rungs, a smaller incline or a taller ladder"
        )
    zc = np.linspace(z0, z1, k_rungs) if k_rungs > 1 else np.array([(z0 + z1) / 2.0])
    if k_rungs > 1:
        zc[1:-1] += rng.uniform(-0.1, 0.1, k_rungs - 2) * pitch
    xl, xr = -spacing / 2.0, spacing / 2.0
    ext_lo, ext_hi = _end_reach(r, tl) + 2.0 * r, _end_reach(r, tu) + 2.0 * r
    A = [np.array([x, 0.0, -ext_lo]) for x in (xl, xr)]
    B = [np.array([x, 0.0, height + ext_hi]) for x in (xl, xr)]
    R = [r, r]
    inset = max(0.0, k + rr - r) + 0.1 * r  # rung caps stay more than k inside the tubes' far sides
    slope = rise / spacing
    for z in zc:
        A.append(np.array([xl + inset, 0.0, z - rise / 2.0 + inset * slope]))
        B.append(np.array([xr - inset, 0.0, z + rise / 2.0 - inset * slope]))
        R.append(rr)
    fn = _Implicit(A, B, R, fillet=k)
    ports = [_vertical_port(x, 0.0, r, tl, False) for x in (xl, xr)]
    ports += [_vertical_port(x, height, r, tu, True) for x in (xl, xr)]
    return _implicit_shape(fn, ports, k_rungs - 1, target, member_radius=rr, clearance=clear)


def _inradius(a: float, b: float) -> float:
    """Inradius of the right triangle with legs ``a`` and ``b``."""
    return a * b / (a + b + math.hypot(a, b))


def truss_segment(
    genus: int = 5,
    height: float = 1000.0,
    width: float = 400.0,
    member_diameter: float = 80.0,
    target_vertices: int = 20000,
    tilt_lower_deg: float = 0.0,
    tilt_upper_deg: float = 0.0,
    stagger: float = 0.0,
    seed: int = 0,
) -> Shape:
    """A segment of a planar truss of tubes, like a cut of a topology-optimised beam.

    Two vertical chords (diameter ``member_diameter``) stand at x = -width/2 and x = +width/2
    (y = 0); horizontal struts and diagonals (web members, 0.75 of the chord diameter) join them
    into ``genus`` closed cells: ``ceil(genus / 2)`` panels between struts, ``genus // 2`` of them
    split by a diagonal. Junctions are filleted. The interfaces are cuts through the chords: the
    lower ones through (x, 0, 0), the upper one of the left chord through (-width/2, 0, height) and
    of the right chord through (width/2, 0, height - stagger); all tilted about the x axis by
    ``tilt_lower_deg`` / ``tilt_upper_deg``. With ``stagger != 0`` the upper loops are on parallel
    but distinct planes (non-coplanar interfaces). ``seed`` jitters the strut heights (up to 5% of a
    panel), picks the panels that get a diagonal and the diagonals' directions.

    Parameters
    ----------
    genus : int
        Number of cells, 2..10.
    height : float
        Height of the segment between the cuts of the left chord (mm).
    width : float
        Distance between the chord axes (mm).
    member_diameter : float
        Chord diameter (mm); web members are 0.75 of it.
    target_vertices : int
        Requested vertex count, 2k..1M; the remeshing aims at it (measured counts:
        benchmarks/results/measurements.md).
    tilt_lower_deg, tilt_upper_deg : float
        Tilt of the lower / upper cut planes about the x axis (degrees, |tilt| <= 30).
    stagger : float
        Height offset of the right chord's upper cut below the left one's (mm, may be negative).
    seed : int
        Seed of the layout jitter.

    Returns
    -------
    Shape
        genus ``genus``, n_lower 2, n_upper 2.

    Raises
    ------
    ConfigError
        For a genus outside 2..10, out-of-range dimensions, or cells too small to stay open.
    """
    g = _check_int("genus", genus, 2, 10, "a truss segment has 2..10 cells")
    height = _check_range("height", height, 100.0, 1e6)
    width = _check_range("width", width, 10.0, 1e6)
    d = _check_range("member_diameter", member_diameter, 1.0, 1e5)
    tl = _check_range("tilt_lower_deg", tilt_lower_deg, -30.0, 30.0)
    tu = _check_range("tilt_upper_deg", tilt_upper_deg, -30.0, 30.0)
    stagger = _check_range("stagger", stagger, -0.3 * height, 0.3 * height, "keep |stagger| <= 0.3 * height")
    target = _check_target(target_vertices)
    rng = np.random.default_rng(seed)
    rc, rw = d / 2.0, 0.375 * d
    k = 1.0 * rw
    xl, xr = -width / 2.0, width / 2.0
    top_l, top_r = height, height - stagger
    # the chord is a pure cylinder from rw + k beyond the end strut's axis; the cut leaves d/2 more
    z_first = _end_reach(rc, tl) + rw + k + 0.5 * d
    z_last = min(top_l, top_r) - (_end_reach(rc, tu) + rw + k + 0.5 * d)
    m = (g + 1) // 2
    n_diag = g - m
    panel = (z_last - z_first) / m
    jitter = 0.05
    small = panel * (1.0 - 2.0 * jitter)
    # clear radius of the smallest cell (the fillets take at most k/4 more)
    tri = _inradius(width, small) if n_diag else np.inf
    rect = small / 2.0 if n_diag < m else np.inf
    clear = min(tri, rect) - rw - k / 4.0
    if width < 2.0 * rc + 2.0 * rw or panel <= 0 or clear < 0.4 * rw:
        raise ConfigError(
            f"{g} cells do not fit in a {height} x {width} mm truss with {d} mm members (tilts {tl}/{tu} "
            f"deg, stagger {stagger}); lower the genus or member_diameter, or enlarge height/width"
        )
    zs = z_first + panel * np.arange(m + 1)
    zs[1:-1] += rng.uniform(-jitter, jitter, m - 1) * panel
    with_diag = np.sort(rng.choice(m, n_diag, replace=False))
    phase = int(rng.integers(2))
    ext_lo, ext_hi = _end_reach(rc, tl) + 2.0 * rc, _end_reach(rc, tu) + 2.0 * rc
    A = [np.array([xl, 0.0, -ext_lo]), np.array([xr, 0.0, -ext_lo])]
    B = [np.array([xl, 0.0, top_l + ext_hi]), np.array([xr, 0.0, top_r + ext_hi])]
    R = [rc, rc]
    # web members end `inset` inside the chord axis, so their caps stay more than k inside the
    # chord's outer side (no fillet bulge on the outside of a chord)
    inset = max(0.0, k + rw - rc) + 0.1 * rc
    wl, wr = xl + inset, xr - inset
    for z in zs:  # struts
        A.append(np.array([wl, 0.0, z]))
        B.append(np.array([wr, 0.0, z]))
        R.append(rw)
    for i in with_diag:  # diagonals, alternating direction
        lo_x, hi_x = (wl, wr) if (i + phase) % 2 == 0 else (wr, wl)
        A.append(np.array([lo_x, 0.0, zs[i]]))
        B.append(np.array([hi_x, 0.0, zs[i + 1]]))
        R.append(rw)
    fn = _Implicit(A, B, R, fillet=k)
    ports = [_vertical_port(x, 0.0, rc, tl, False) for x in (xl, xr)]
    ports += [_vertical_port(xl, top_l, rc, tu, True), _vertical_port(xr, top_r, rc, tu, True)]
    return _implicit_shape(fn, ports, g, target, member_radius=rw, clearance=clear)

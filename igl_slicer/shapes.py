"""Parametric test geometry with known topology (paper sec. 3.1): tubes, branches, ladders, trusses.

Every generator returns a :class:`Shape` ``(V, F, genus, n_lower, n_upper)``: an open,
consistently oriented, edge- and vertex-manifold triangle surface in millimetres, one connected
component, normals pointing out of the material (away from each member's axis), build axis +z,
whose boundary loops lie exactly on their cut planes. ``n_lower`` / ``n_upper`` count the loops of
the bottom / top interface, and ``V - E + F = 2 - 2 genus - (n_lower + n_upper)``. Every result is
checked against these facts before it is returned (:func:`check_shape`), and the same arguments
(seed included) always give identical arrays.

Construction
------------
:func:`tube` is analytic: rings of vertices on the exact cylinder, split quads, optional jitter
along the surface and random diagonal flips (an irregular, non-Delaunay triangulation).

:func:`branch`, :func:`ladder` and :func:`truss_segment` are built from an implicit function:

1. *Members* are capsules (segment + radius); a bent member (a branch arm) is a chain of
   capsules joined by a hard minimum, so it stays a tube of constant radius. Members are combined
   with a quadratic smooth minimum of size ``k`` (0.5-1 member radius), which fillets every
   junction so the surface, and the height function on it, are smooth (one saddle per crotch, no
   creases). Smaller fillets leave the acute corners of truss cells so sharp that the remeshed
   surface folds there. Web members end a little inside the chord axis so the fillet does not
   bulge out of a chord's far side. The combined function is 1-Lipschitz, which lets the grid be
   evaluated only in a narrow band. Members that reach an interface are straight and vertical
   there and run past the cut, so the surface near every cut is an exact cylinder.
2. *Iso-surface*: marching tetrahedra on the Freudenthal (6 tetrahedra per cube) subdivision of a
   regular grid, written here in vectorised numpy (scikit-image is not a dependency and pymeshlab's
   implicit-surface filter takes only a muParser string). The case table is derived, not typed in:
   triangles are oriented against a reference tetrahedron of each of the 6 kinds, so every output
   face points from inside to outside. One vertex per crossed grid edge keeps the surface welded;
   the surface separating two vertex classes of a simplicial grid is always a closed 2-manifold.
   Grid values are kept at least 0.1 step away from zero, so no triangle is near-degenerate.
3. *Exact cuts*: each interface cut is a plane with a region of influence (the end of one chord
   or tube). Vertices closer to a plane than a third of the grid step are first moved onto it (no
   slivers), then triangles are clipped against the half-space with one shared vertex per crossed
   edge, so the mesh stays welded and every boundary vertex lies on its plane.
4. *Quality*: pymeshlab's isotropic explicit remeshing at the target edge length, with its
   surface-distance check off (it made the filter 4-10x slower; accuracy comes from step 5). The
   filter keeps the border a border, but it leaves short border edges alone and moves border
   vertices up to ~0.1 mm off a tilted plane. So border edges shorter than about half the target
   are collapsed to their midpoints before and after it (link condition checked, midpoints stay on
   the plane).
5. *Projection*: every interior vertex is relaxed tangentially (towards the area-weighted mean of
   its faces' centroids) and pulled back onto the implicit surface by Newton steps along the
   gradient; boundary vertices move only within their plane and are finally projected onto it.
6. *Resolution*: remeshing cost grows quickly, so targets above 30k vertices are remeshed at 1/4,
   1/16, ... of the target (at most 30k) and refined by midpoint subdivision (``igl.upsample``,
   whose new boundary vertices are midpoints of boundary edges and so stay on their planes),
   each level followed by step 5. Each level multiplies the count by about four.
7. *Checks*: the result is verified (:func:`check_shape`: manifold, one component, Euler
   characteristic, loop count, outward orientation, loops on their planes) and no face normal may
   point against the implicit gradient (no folds); a failure raises ``RuntimeError``.

Notes
-----
Units are millimetres throughout. Randomness (``seed``) only perturbs layouts (strut heights,
diagonal directions, branch angles, rung heights) and the tube's jitter; the construction itself
is deterministic.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from typing import NamedTuple

import igl
import numpy as np
import pymeshlab as ml
import scipy.sparse as sp

from .errors import ConfigError

log = logging.getLogger(__name__)

__all__ = ["Shape", "branch", "check_shape", "enclosed_volume", "ladder", "truss_segment", "tube"]

#: Ratio of the vertex count of an isotropic mesh to ``area / edge_length**2`` (ideal: 2/sqrt(3)).
_VERTS_PER_AREA = 1.0 / (math.sqrt(3.0) / 2.0)
#: Largest target that is remeshed directly; above it, remesh coarser and subdivide.
_MAX_DIRECT_REMESH = 30_000
#: Grid step of the iso-surface relative to the coarse target edge (marching tetrahedra make about
#: 2.8 vertices per h^2 of area, an isotropic mesh 1.15 per edge^2: 1.5 gives about the target count).
_GRID_PER_EDGE = 1.5
#: Smallest |f| on a grid point, in grid steps (moves the surface by at most this much locally;
#: the projection onto the implicit surface undoes it).
_MT_CLEARANCE = 0.1
#: Grid steps per smallest member radius, and per smallest cell clearance radius.
_GRID_PER_RADIUS = 2.5
_GRID_PER_CLEARANCE = 1.5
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


def _tilt_normal(tilt_deg: float) -> np.ndarray:
    """Unit normal of a plane tilted about the x axis: ``z = z0 + tan(tilt) * y``."""
    t = math.radians(tilt_deg)
    return np.array([0.0, -math.sin(t), math.cos(t)])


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
# implicit members


@dataclass(frozen=True)
class _Port:
    """One interface cut: the plane through ``center`` with outward unit ``normal``, acting on
    the straight member end along ``axis`` (unit, pointing out of the part) of radius ``radius``."""

    center: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    radius: float
    upper: bool


class _Implicit:
    """Smooth union of members (chains of capsules); ``value(P) < 0`` inside the material.

    Capsules of one member (same ``group``) are combined with a hard minimum: a bent tube stays
    a tube of constant radius. Members are combined with the quadratic smooth minimum, which
    fillets their junctions.

    Parameters
    ----------
    A, B : (k, 3) float64
        Capsule segment end points.
    R : (k,) float64
        Capsule radii.
    fillet : float
        Size of the smooth-minimum blend (mm); it thickens a junction by at most ``fillet / 4``.
    group : (k,) int, optional
        Member of each capsule (default: one member per capsule).
    """

    def __init__(self, A, B, R, fillet: float, group=None):
        self.A = np.asarray(A, np.float64)
        self.B = np.asarray(B, np.float64)
        self.R = np.asarray(R, np.float64)
        self.k = float(fillet)
        self.group = np.arange(len(self.R)) if group is None else np.asarray(group)

    def value(self, P: np.ndarray, chunk: int = 400_000) -> np.ndarray:
        """Function values at ``P`` (n, 3)."""
        out = np.empty(len(P))
        for s in range(0, len(P), chunk):
            out[s : s + chunk] = self._value(P[s : s + chunk])
        return out

    def _value(self, P):
        member = {}
        X, Y, Z = np.ascontiguousarray(P.T)  # coordinate-wise arithmetic is ~10x faster here
        for a, b, r, g in zip(self.A, self.B, self.R, self.group):
            ab = b - a
            u = ab / (ab @ ab)
            x, y, z = X - a[0], Y - a[1], Z - a[2]
            t = np.clip(x * u[0] + y * u[1] + z * u[2], 0.0, 1.0)
            x -= t * ab[0]
            y -= t * ab[1]
            z -= t * ab[2]
            d = np.sqrt(x * x + y * y + z * z) - r
            member[g] = d if g not in member else np.minimum(member[g], d)
        f = None
        k = self.k
        for g in sorted(member):
            d = member[g]
            if f is None:
                f = d
            else:
                h = np.maximum(k - np.abs(f - d), 0.0) / k
                f = np.minimum(f, d) - h * h * k * 0.25
        return f

    def gradient(self, P: np.ndarray, eps: float) -> np.ndarray:
        """Central-difference gradient at ``P`` (n, 3)."""
        G = np.empty_like(P)
        for ax in range(3):
            dP = np.zeros(3)
            dP[ax] = eps
            G[:, ax] = (self.value(P + dP) - self.value(P - dP)) / (2.0 * eps)
        return G

    def bbox(self, pad: float):
        """Axis-aligned box around every capsule, padded by ``pad``."""
        lo = np.minimum(self.A, self.B) - self.R[:, None]
        hi = np.maximum(self.A, self.B) + self.R[:, None]
        return lo.min(0) - pad, hi.max(0) + pad

    def area_estimate(self) -> float:
        """Sum of the capsules' lateral areas (overlaps counted twice)."""
        return float(np.sum(2.0 * math.pi * self.R * np.linalg.norm(self.B - self.A, axis=1)))


# ----------------------------------------------------------------------------------------------
# marching tetrahedra


def _tet_corners() -> np.ndarray:
    """(6, 4, 3) int: unit-cube corners of the Freudenthal tetrahedra (one per axis order)."""
    out = []
    for perm in itertools.permutations(range(3)):
        c = [np.zeros(3, np.int64)]
        for ax in perm:
            nxt = c[-1].copy()
            nxt[ax] = 1
            c.append(nxt)
        out.append(c)
    return np.array(out)


_TET_CORNERS = _tet_corners()
_TET_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])


def _case_table() -> tuple[np.ndarray, np.ndarray]:
    """Triangles (local edge ids) for each tetrahedron kind and inside-corner bit mask.

    Returns ``tab`` (6, 16, 2, 3) int64 (-1 = none) and ``count`` (6, 16) int64. Each triangle is
    ordered so its normal points from the inside corners to the outside ones.
    """
    eid = {tuple(e): i for i, e in enumerate(_TET_EDGES.tolist())}

    def edge(a, b):
        return eid[(min(a, b), max(a, b))]

    tab = -np.ones((6, 16, 2, 3), np.int64)
    count = np.zeros((6, 16), np.int64)
    for kind in range(6):
        P = _TET_CORNERS[kind].astype(np.float64)
        for case in range(1, 15):
            ins = [i for i in range(4) if (case >> i) & 1]
            out = [i for i in range(4) if not (case >> i) & 1]
            if len(ins) == 1 or len(out) == 1:
                apex = ins[0] if len(ins) == 1 else out[0]
                tris = [[edge(apex, o) for o in range(4) if o != apex]]
            else:
                i0, i1 = ins
                o0, o1 = out
                quad = [edge(i0, o0), edge(i0, o1), edge(i1, o1), edge(i1, o0)]  # cyclic order
                tris = [quad[:3], [quad[0], quad[2], quad[3]]]
            direction = P[out].mean(0) - P[ins].mean(0)
            for j, tri in enumerate(tris):
                X = np.array([P[_TET_EDGES[e]].mean(0) for e in tri])
                if np.cross(X[1] - X[0], X[2] - X[0]) @ direction < 0:
                    tri = [tri[0], tri[2], tri[1]]
                tab[kind, case, j] = tri
            count[kind, case] = len(tris)
    return tab, count


_MT_TABLE, _MT_COUNT = _case_table()


def _sample_grid(fn: _Implicit, lo: np.ndarray, h: float, shape: tuple[int, int, int], block: int = 4):
    """Values of ``fn`` on the grid ``lo + h * (i, j, k)``, exact only in a narrow band.

    The grid is cut into blocks of ``block`` steps; since ``fn`` is 1-Lipschitz, a block whose
    centre value exceeds its half-diagonal (plus one step) in magnitude cannot contain the surface,
    and all its points get that centre value (correct sign, no surface).
    """
    nx, ny, nz = shape
    bshape = tuple(-(-n // block) for n in shape)
    bi = [np.arange(b) for b in bshape]
    BC = np.stack(np.meshgrid(*bi, indexing="ij"), -1).reshape(-1, 3)
    centers = lo + h * (BC * block + (block - 1) / 2.0)
    fc = fn.value(centers).reshape(bshape)
    reach = h * (block * math.sqrt(3.0) / 2.0 + 1.5)
    near = np.abs(fc) <= reach
    f = np.repeat(np.repeat(np.repeat(fc, block, 0), block, 1), block, 2)[:nx, :ny, :nz].copy()
    mask = np.repeat(np.repeat(np.repeat(near, block, 0), block, 1), block, 2)[:nx, :ny, :nz]
    idx = np.flatnonzero(mask)
    k = idx % nz
    j = (idx // nz) % ny
    i = idx // (ny * nz)
    P = lo + h * np.stack([i, j, k], 1).astype(np.float64)
    f.ravel()[idx] = fn.value(P)
    return f


def _marching_tets(f: np.ndarray, lo: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed, welded, outward-oriented iso-surface ``f = 0`` of a grid (inside: ``f < 0``).

    Parameters
    ----------
    f : (nx, ny, nz) float64
        Grid values; must be positive on the grid's faces.
    lo : (3,) float64
        Position of grid point (0, 0, 0).
    h : float
        Grid step.

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64
    """
    nx, ny, nz = f.shape
    # keep iso-vertices a little away from grid points: no near-degenerate (fold-prone) triangles
    delta = _MT_CLEARANCE * h
    f = np.where(f < 0, np.minimum(f, -delta), np.maximum(f, delta))
    ins = (f < 0).astype(np.int8)
    total = np.zeros((nx - 1, ny - 1, nz - 1), np.int8)
    for dx, dy, dz in itertools.product((0, 1), repeat=3):
        total += ins[dx : nx - 1 + dx, dy : ny - 1 + dy, dz : nz - 1 + dz]
    ci, cj, ck = np.nonzero((total > 0) & (total < 8))
    base = (ci * ny + cj) * nz + ck
    offs = _TET_CORNERS @ np.array([ny * nz, nz, 1])  # (6, 4)
    ids = base[:, None, None] + offs[None]  # (cubes, 6, 4)
    flat = f.ravel()
    inside = flat < 0
    case = (inside[ids] * (1 << np.arange(4))).sum(-1)
    cube, kind = np.nonzero((case > 0) & (case < 15))
    ids = ids[cube, kind]
    case = case[cube, kind]
    count = _MT_COUNT[kind, case]
    local = _MT_TABLE[kind, case]  # (tets, 2, 3)
    ev = ids[:, _TET_EDGES]  # (tets, 6, 2)
    n = flat.size
    key = ev.min(-1) * n + ev.max(-1)
    t0 = np.take_along_axis(key, local[:, 0], axis=1)
    t1 = np.take_along_axis(key[count == 2], local[count == 2, 1], axis=1)
    ukey, inv = np.unique(np.concatenate([t0, t1]).ravel(), return_inverse=True)
    F = inv.reshape(-1, 3).astype(np.int64)
    a, b = ukey // n, ukey % n
    fa, fb = flat[a], flat[b]
    t = fa / (fa - fb)

    def grid_pos(idx):
        return np.stack([idx // (ny * nz), (idx // nz) % ny, idx % nz], 1).astype(np.float64)

    pa = grid_pos(a)
    V = lo + h * (pa + t[:, None] * (grid_pos(b) - pa))
    return V, F


# ----------------------------------------------------------------------------------------------
# exact cuts


def _port_values(V: np.ndarray, ports: list[_Port], guard: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each vertex to the plane of the port whose end region holds it.

    Returns ``s`` (n,) (> 0 beyond a cut, -inf outside every region) and ``which`` (n,) int
    (port index, -1 outside every region).
    """
    s = np.full(len(V), -np.inf)
    which = np.full(len(V), -1, np.int64)
    for p_i, p in enumerate(ports):
        d = V - p.center
        along = d @ p.axis
        radial = np.linalg.norm(d - along[:, None] * p.axis, axis=1)
        c = float(p.normal @ p.axis)
        reach = p.radius * math.sqrt(max(1.0 - c * c, 0.0)) / c  # half-extent of the cut along the axis
        region = (radial < 1.5 * p.radius + guard) & (along > -(reach + guard))
        s[region] = d[region] @ p.normal
        which[region] = p_i
    return s, which


def _clip(V: np.ndarray, F: np.ndarray, s: np.ndarray):
    """Keep the part ``s <= 0`` of a welded mesh, with one new vertex per crossed edge.

    Vertices with ``s == 0`` are kept as they are. Triangles with no vertex at ``s < 0`` are
    dropped; the others are clipped to a triangle or a quad (split in two), in their orientation.

    Returns ``V2``, ``F2`` (unreferenced vertices removed) and ``src`` (n2,) int64: the old vertex
    index of each kept vertex, or -1 for a vertex created on a crossed edge.
    """
    neg, pos = s < 0, s > 0
    E = np.stack([F, np.roll(F, -1, axis=1)], -1)  # edge c of face f runs F[f, c] -> F[f, c+1]
    cross = (pos[E[..., 0]] & neg[E[..., 1]]) | (neg[E[..., 0]] & pos[E[..., 1]])
    n = len(V)
    key = E.min(-1) * n + E.max(-1)
    ukey, inv = np.unique(key[cross], return_inverse=True)
    a, b = ukey // n, ukey % n
    t = s[a] / (s[a] - s[b])
    Vnew = V[a] + t[:, None] * (V[b] - V[a])
    new_id = np.full(key.shape, -1, np.int64)
    new_id[cross] = n + inv
    slots = np.full((len(F), 6), -1, np.int64)
    slots[:, 0::2] = np.where(s[F] <= 0, F, -1)
    slots[:, 1::2] = new_id
    valid = slots >= 0
    c = valid.sum(1)
    keep = (c >= 3) & neg[F].any(1)
    slots, valid, c = slots[keep], valid[keep], c[keep]
    P = np.take_along_axis(slots, np.argsort(~valid, axis=1, kind="stable"), axis=1)
    F2 = np.concatenate([P[:, :3], P[c == 4][:, [0, 2, 3]]])
    V2 = np.concatenate([V, Vnew])
    used = np.zeros(len(V2), bool)
    used[F2] = True
    remap = np.cumsum(used) - 1
    src = np.concatenate([np.arange(n), np.full(len(Vnew), -1)])[used]
    return V2[used], remap[F2], src


def _snap_to_ports(V: np.ndarray, ports: list[_Port], which: np.ndarray) -> np.ndarray:
    """Project each vertex onto the plane of port ``which[i]`` (rows with ``which == -1`` kept)."""
    V = V.copy()
    for p_i, p in enumerate(ports):
        m = which == p_i
        V[m] -= ((V[m] - p.center) @ p.normal)[:, None] * p.normal
    return V


def _boundary_ports(V: np.ndarray, F: np.ndarray, ports: list[_Port]):
    """Boundary loops and, for each, the index of the port whose plane it lies on (nearest centre)."""
    loops = [np.asarray(lp, np.int64) for lp in igl.boundary_loop_all(F)]
    centers = np.array([p.center for p in ports])
    owner = [int(np.argmin(np.linalg.norm(centers - V[lp].mean(0), axis=1))) for lp in loops]
    return loops, owner


# ----------------------------------------------------------------------------------------------
# quality and resolution


def _collapse_short_boundary_edges(V: np.ndarray, F: np.ndarray, min_len: float, rounds: int = 8):
    """Collapse boundary edges shorter than ``min_len`` to their midpoints.

    Both end points of a boundary edge lie on the same cut plane, so the midpoint does too.
    Each round collapses an independent set of edges (no two share a vertex's one-ring) whose ends
    have exactly one common neighbour (the link condition of a boundary edge, which keeps the
    surface manifold and its topology unchanged), and never shrinks a loop below 6 vertices. The
    loop over candidates is Python, but it only visits the (few) short boundary edges.

    Returns ``V2`` (n2, 3), ``F2`` (m2, 3) with unreferenced vertices removed.
    """
    V = V.copy()
    for _ in range(rounds):
        loops = [np.asarray(lp, np.int64) for lp in igl.boundary_loop_all(F)]
        cand = []
        for lp in loops:
            if len(lp) <= 6:
                continue
            a, b = lp, np.roll(lp, -1)
            ln = np.linalg.norm(V[a] - V[b], axis=1)
            short = np.flatnonzero(ln < min_len)
            cand += [(ln[i], int(a[i]), int(b[i])) for i in short]
        if not cand:
            break
        A = igl.adjacency_matrix(F).tocsr()
        locked = np.zeros(len(V), bool)
        merge = np.arange(len(V))
        done = 0
        for _, i, j in sorted(cand):
            if locked[i] or locked[j]:
                continue
            ni = A.indices[A.indptr[i] : A.indptr[i + 1]]
            nj = A.indices[A.indptr[j] : A.indptr[j + 1]]
            if len(np.intersect1d(ni, nj, assume_unique=True)) != 1:
                continue
            V[i] = 0.5 * (V[i] + V[j])
            merge[j] = i
            locked[ni] = locked[nj] = True
            locked[i] = locked[j] = True
            done += 1
        if not done:
            break
        F = merge[F]
        F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    NV, NF, _, _ = igl.remove_unreferenced(V, F)
    return np.ascontiguousarray(NV), np.ascontiguousarray(NF, np.int64)


def _remesh(V: np.ndarray, F: np.ndarray, edge: float, iterations: int = 4):
    """pymeshlab isotropic explicit remeshing at edge length ``edge`` (mm)."""
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=V, face_matrix=F))
    ms.meshing_isotropic_explicit_remeshing(
        iterations=iterations,
        targetlen=ml.PureValue(edge),
        featuredeg=89.0,
        checksurfdist=False,  # 4-10x slower; fidelity comes from the projection afterwards
    )
    cm = ms.current_mesh()
    V2 = np.ascontiguousarray(cm.vertex_matrix(), np.float64)
    F2 = np.ascontiguousarray(cm.face_matrix(), np.int64)
    NV, NF, _, _ = igl.remove_unreferenced(V2, F2)
    return np.ascontiguousarray(NV), np.ascontiguousarray(NF, np.int64)


def _project(
    V: np.ndarray,
    F: np.ndarray,
    fn: _Implicit,
    ports: list[_Port],
    edge: float,
    steps: int = 3,
    relax: float = 0.5,
):
    """Relax and move interior vertices onto ``fn = 0``; put boundary vertices onto their planes.

    Each step first moves every interior vertex by ``relax`` times the tangential part of its
    offset to the area-weighted mean of its faces' centroids (evens out the triangles that
    subdivision and projection distort), then takes a Newton step towards ``fn = 0`` along the
    gradient, capped at a quarter edge. Boundary vertices are not relaxed; their Newton step has
    its plane-normal part removed, and they are finally projected onto their planes exactly.

    Returns
    -------
    V : (n, 3) float64
        The moved vertices (``F`` is unchanged).
    """
    V = V.copy()
    loops, owner = _boundary_ports(V, F, ports)
    which = np.full(len(V), -1, np.int64)
    for lp, o in zip(loops, owner):
        which[lp] = o
    interior = (which < 0)[:, None]
    normals = np.array([p.normal for p in ports] + [np.zeros(3)])
    nb = normals[which]  # zero rows for interior vertices
    m = len(F)
    VF = sp.csr_matrix((np.ones(3 * m), (F.ravel(), np.repeat(np.arange(m), 3))), shape=(len(V), m))
    for _ in range(steps):
        G = fn.gradient(V, 1e-3 * edge)
        if relax > 0:
            n = G / np.maximum(np.linalg.norm(G, axis=1, keepdims=True), 1e-12)
            area = 0.5 * igl.doublearea(V, F)[:, None]
            d = (VF @ (area * V[F].mean(1))) / np.maximum(VF @ area, 1e-300) - V
            d -= (d * n).sum(1, keepdims=True) * n
            V += relax * d * interior
        f = fn.value(V)
        G -= (G * nb).sum(1, keepdims=True) * nb
        g2 = np.maximum((G * G).sum(1), 1e-12)
        step = (f / g2)[:, None] * G
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, 0.25 * edge / np.maximum(length, 1e-300))[:, None]
        V -= step
    return _snap_to_ports(V, ports, which)


def _implicit_shape(
    fn: _Implicit,
    ports: list[_Port],
    genus: int,
    target_vertices: int,
    member_radius: float,
    clearance: float,
) -> Shape:
    """Iso-surface, cut, remesh and refine an implicit part; see the module docstring.

    Parameters
    ----------
    fn : _Implicit
        The part.
    ports : list of _Port
        Its interface cuts.
    genus : int
        Expected genus (checked).
    target_vertices : int
        Requested vertex count.
    member_radius : float
        Smallest member radius the grid must resolve (mm).
    clearance : float
        Smallest radius of a hole (cell) the grid must keep open (mm).
    """
    n_lower = sum(not p.upper for p in ports)
    n_upper = len(ports) - n_lower
    levels = 0
    while target_vertices / 4**levels > _MAX_DIRECT_REMESH:
        levels += 1
    n_coarse = target_vertices / 4**levels
    edge_est = math.sqrt(_VERTS_PER_AREA * fn.area_estimate() / n_coarse)
    h = min(_GRID_PER_EDGE * edge_est, member_radius / _GRID_PER_RADIUS, clearance / _GRID_PER_CLEARANCE)
    lo, hi = fn.bbox(pad=2.0 * h)
    shape = tuple(int(math.ceil(x)) + 1 for x in (hi - lo) / h)
    f = _sample_grid(fn, lo, h, shape)
    V, F = _marching_tets(f, lo, h)
    log.debug("marching tetrahedra: grid %s, h=%.3g, %d vertices", shape, h, len(V))

    s, which = _port_values(V, ports, guard=2.0 * h)
    if np.any((s[F] > 0).any(1) & np.isinf(s[F]).any(1)):
        raise RuntimeError("a cut plane reaches beyond its member's end region; this is a bug in the layout")
    near = np.abs(s) < h / 3.0
    V = _snap_to_ports(V, ports, np.where(near, which, -1))
    s[near] = 0.0
    V, F, _ = _clip(V, F, s)

    area = 0.5 * igl.doublearea(V, F).sum()
    edge = math.sqrt(_VERTS_PER_AREA * area / n_coarse)
    V, F = _collapse_short_boundary_edges(V, F, 0.5 * edge)
    V, F = _remesh(V, F, edge)
    V, F = _collapse_short_boundary_edges(V, F, 0.4 * edge)
    V = _project(V, F, fn, ports, edge)
    for _ in range(levels):
        V, F = igl.upsample(V, F, 1)
        edge *= 0.5
        V = _project(V, F, fn, ports, edge)
    V = np.ascontiguousarray(V, np.float64)
    shape_ = Shape(V, np.ascontiguousarray(F, np.int64), genus, n_lower, n_upper)
    check_shape(shape_, [(p.center, p.normal) for p in ports])
    _check_folds(shape_.V, shape_.F, fn)
    return shape_


def _check_folds(V: np.ndarray, F: np.ndarray, fn: _Implicit) -> None:
    """Raise ``RuntimeError`` if a face normal points against the implicit gradient (a fold)."""
    C = V[F].mean(1)
    G = fn.gradient(C, 1e-4)
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    bad = np.einsum("ij,ij->i", G, N) <= 0
    if bad.any():
        raise RuntimeError(
            f"generated shape has {int(bad.sum())} folded faces (first {np.flatnonzero(bad)[:5].tolist()}); "
            "try another target_vertices"
        )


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


# ----------------------------------------------------------------------------------------------
# implicit generators


def _vertical_port(x: float, z: float, radius: float, tilt_deg: float, upper: bool) -> _Port:
    """Cut of a vertical member (axis x = ``x``, y = 0) by the plane through (x, 0, z) tilted
    about the x axis by ``tilt_deg``."""
    n = _tilt_normal(tilt_deg)
    up = np.array([0.0, 0.0, 1.0])
    return _Port(
        center=np.array([x, 0.0, z]),
        axis=up if upper else -up,
        normal=n if upper else -n,
        radius=radius,
        upper=upper,
    )


def _end_reach(radius: float, tilt_deg: float) -> float:
    """Half-extent along z of a tilted cut through a vertical member of ``radius``."""
    return radius * abs(math.tan(math.radians(tilt_deg)))


def _check_target(target_vertices) -> int:
    return _check_int(
        "target_vertices", target_vertices, 2_000, 1_000_000, "pick a resolution between 2k and 1M vertices"
    )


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
        Requested vertex count (met to within about 10%).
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
        Requested vertex count (met to within about 10%).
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
        Requested vertex count, 2k..1M (met to within about 10%).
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

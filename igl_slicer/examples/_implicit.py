"""Implicit parts (capsule members with filleted junctions) turned into clean, exactly cut meshes.

:func:`_implicit_shape` takes a part and its interface cuts and returns a :class:`Shape` that
passes :func:`check_shape` and has no fold (no face normal against the implicit gradient), or
raises ``RuntimeError``. The steps:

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
   surface-distance check off (accuracy comes from step 5; see benchmarks/results/measurements.md
   for its cost). The filter keeps the border a border, but it leaves short border edges alone and
   can move border vertices off a tilted plane. So border edges shorter than about half the target
   are collapsed to their midpoints before and after it (link condition checked, midpoints stay on
   the plane).
5. *Projection*: every interior vertex is relaxed tangentially (towards the area-weighted mean of
   its faces' centroids) and pulled back onto the implicit surface by Newton steps along the
   gradient; boundary vertices move only within their plane and are finally projected onto it.
6. *Resolution*: targets above 30k vertices are remeshed at 1/4, 1/16, ... of the target (at most
   30k) and refined by midpoint subdivision (``igl.upsample``, whose new boundary vertices are
   midpoints of boundary edges and so stay on their planes), each level followed by step 5. Each
   level multiplies the count by about four.
7. *Checks*: the result is verified (:func:`check_shape`: manifold, one component, Euler
   characteristic, loop count, outward orientation, loops on their planes) and no face normal may
   point against the implicit gradient (no folds); a failure raises ``RuntimeError``.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass

import igl
import numpy as np
import scipy.sparse as sp

from ..meshlab import load_pymeshlab
from ._checks import Shape, _check_int, check_shape

ml = load_pymeshlab()  # not `import pymeshlab`: its plugins must load on a long-lived thread (see igl_slicer.meshlab)

log = logging.getLogger(__name__)

#: Ratio of the vertex count of an isotropic mesh to ``area / edge_length**2`` (ideal: 2/sqrt(3)).
_VERTS_PER_AREA = 1.0 / (math.sqrt(3.0) / 2.0)
#: Largest target that is remeshed directly; above it, remesh coarser and subdivide.
_MAX_DIRECT_REMESH = 30_000
#: Grid step of the iso-surface relative to the coarse target edge. The remeshing sets the final
#: vertex count; this only sizes its input (marching-tetrahedra density: benchmarks/results/measurements.md).
_GRID_PER_EDGE = 1.5
#: Smallest |f| on a grid point, in grid steps (moves the surface by at most this much locally;
#: the projection onto the implicit surface undoes it).
_MT_CLEARANCE = 0.1
#: Grid steps per smallest member radius, and per smallest cell clearance radius.
_GRID_PER_RADIUS = 2.5
_GRID_PER_CLEARANCE = 1.5


def _tilt_normal(tilt_deg: float) -> np.ndarray:
    """Unit normal of a plane tilted about the x axis: ``z = z0 + tan(tilt) * y``."""
    t = math.radians(tilt_deg)
    return np.array([0.0, -math.sin(t), math.cos(t)])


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
        X, Y, Z = np.ascontiguousarray(P.T)  # coordinate-wise arithmetic (faster than (n, 3) rows)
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
        checksurfdist=False,  # fidelity comes from the projection afterwards (cost: measurements.md)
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
    """Iso-surface, cut, remesh and refine an implicit part (module docstring, steps 2-7).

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
# ports of vertical members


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

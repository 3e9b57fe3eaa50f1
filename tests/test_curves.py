"""Tests of igl_slicer.curves (iso-segments, assembly, filters, smoothing, resampling) and of the
surface projection the curves end with (igl_slicer.surface)."""

from __future__ import annotations

import igl
import numpy as np
import pytest

from igl_slicer.config import CurvesConfig
from scipy.spatial import cKDTree

from igl_slicer.curves import (
    K_THETA,
    Polyline,
    SegmentExtractor,
    assemble,
    assemble_batch,
    assemble_soup,
    curves_at_level,
    extract_segments,
    extract_segments_batch,
    length_weighted_gradient,
    passes_filters,
    resample_polyline,
    smooth_polyline,
)
from igl_slicer.errors import FieldError, MeshFormatError, NonOrientableError
from igl_slicer.mesh import Mesh
from igl_slicer.surface import TIE_TOL, SurfaceProjector


# ============================================================================ test geometry
def cylinder(nu=32, nv=11, r=1.0, h=1.0, wave=0.0):
    """Open cylinder, rows at z = j h / (nv-1) (+ wave * sin(3 theta)), outward normals."""
    th = 2 * np.pi * np.arange(nu) / nu
    z = np.linspace(0.0, h, nv)
    X = np.c_[np.tile(r * np.cos(th), nv), np.tile(r * np.sin(th), nv), np.repeat(z, nu)]
    X[:, 2] += wave * np.tile(np.sin(3 * th), nv)
    i, j = np.arange(nu), np.arange(nv - 1)
    a = (j[:, None] * nu + i[None, :]).ravel()
    b = (j[:, None] * nu + (i[None, :] + 1) % nu).ravel()
    F = np.r_[np.c_[a, b, b + nu], np.c_[a, b + nu, a + nu]]
    return X, F


def grid(nx=21, ny=21, height=None, flip_seed=None):
    """Patch over [0,1]^2 (z = height(x, y)), normals up; optionally random diagonal choices."""
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny), indexing="ij")
    x, y = x.ravel(), y.ravel()
    z = np.zeros_like(x) if height is None else height(x, y)
    V = np.c_[x, y, z]
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    a = (i * ny + j).ravel()
    b, c, d = a + ny, a + ny + 1, a + 1  # (i+1,j), (i+1,j+1), (i,j+1): counter-clockwise
    alt = np.zeros(a.size, bool) if flip_seed is None else np.random.default_rng(flip_seed).random(a.size) < 0.5
    F1 = np.where(alt[:, None], np.c_[a, b, d], np.c_[a, b, c])
    F2 = np.where(alt[:, None], np.c_[b, c, d], np.c_[a, c, d])
    return V, np.r_[F1, F2]


def u_tube(R=2.0, r=0.5, H=3.0, ns=120, nv=16):
    """A tube swept along a U: two vertical legs (x = -R, x = R) joined by a half circle below z=0."""
    total = 2 * H + np.pi * R
    s = np.linspace(0, total, ns)
    C = np.zeros((ns, 3))
    T = np.zeros((ns, 3))
    leg1, arc = s < H, (s >= H) & (s <= H + np.pi * R)
    leg2 = s > H + np.pi * R
    C[leg1] = np.c_[np.full(leg1.sum(), -R), np.zeros(leg1.sum()), H - s[leg1]]
    T[leg1] = [0, 0, -1]
    phi = (s[arc] - H) / R
    C[arc] = np.c_[-R * np.cos(phi), np.zeros(phi.size), -R * np.sin(phi)]
    T[arc] = np.c_[np.sin(phi), np.zeros(phi.size), -np.cos(phi)]
    C[leg2] = np.c_[np.full(leg2.sum(), R), np.zeros(leg2.sum()), s[leg2] - H - np.pi * R]
    T[leg2] = [0, 0, 1]
    B = np.array([0.0, 1.0, 0.0])
    N = np.cross(T, B)
    v = 2 * np.pi * np.arange(nv) / nv
    V = (C[:, None, :] + r * (np.cos(v)[None, :, None] * N[:, None, :] + np.sin(v)[None, :, None] * B)).reshape(-1, 3)
    i, j = np.arange(ns - 1), np.arange(nv)
    a = (i[:, None] * nv + j[None, :]).ravel()
    b = (i[:, None] * nv + (j[None, :] + 1) % nv).ravel()
    F = np.r_[np.c_[a, b, b + nv], np.c_[a, b + nv, a + nv]]
    return V, F


def on_surface_dist(mesh, P):
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(P), mesh.V, mesh.F)
    return np.sqrt(d2.max())


def field_at(mesh, f, points, faces):
    proj = SurfaceProjector(mesh)
    B = proj.barycentric(points, faces)
    return np.einsum("ij,ij->i", B, f[mesh.F[faces]])


def cyclic_key(P, decimals=9):
    """Canonical form of a closed polyline (without its closing repeat) up to start and direction."""
    P = np.round(P[:-1], decimals)
    out = []
    for Q in (P, P[::-1]):
        k = np.lexsort(Q.T[::-1])[0]
        out.append(np.roll(Q, -k, axis=0))
    return min(out, key=lambda A: A.tobytes())


CFG = CurvesConfig()


@pytest.fixture(scope="module")
def cyl():
    V, F = cylinder()
    return Mesh(V, F)


@pytest.fixture(scope="module")
def cyl_projector(cyl):
    return SurfaceProjector(cyl)


# ============================================================================ phase 1
def test_cylinder_z_ring_is_exact_before_smoothing(cyl):
    f = cyl.V[:, 2]
    nu = 32
    seg = extract_segments(cyl, f, 0.37)
    polys = assemble(cyl, seg)
    assert len(polys) == 1 and polys[0].closed
    p = polys[0]
    assert np.array_equal(p.points[0], p.points[-1])
    assert p.n_distinct == 2 * nu  # nu vertical edges + nu diagonals per row
    assert np.abs(p.points[:, 2] - 0.37).max() < 1e-15
    radius = np.linalg.norm(p.points[:, :2], axis=1)
    E = cyl.edges[p.edge_ids]
    vertical = (E[:, 1] - E[:, 0]) == nu
    assert vertical.sum() == nu + 1  # the closing repeat is counted twice
    assert np.abs(radius[vertical] - 1.0).max() < 1e-15
    assert radius.min() >= np.cos(np.pi / nu) - 1e-15 and radius.max() <= 1 + 1e-15
    # each segment lies in its face: both ends are on that face's edges
    FE = cyl.face_edges[seg.faces]
    for col in (0, 1):
        assert np.all(np.any(FE == seg.edges[:, col][:, None], axis=1))
    assert np.allclose(seg.lengths, np.linalg.norm(seg.points_b - seg.points_a, axis=1))


def test_shared_edge_points_are_bitwise_identical(cyl):
    f = cyl.V[:, 2] + 0.3 * cyl.V[:, 0] + 0.05 * np.sin(7 * cyl.V[:, 1])
    seg = extract_segments(cyl, f, 0.41)
    # every crossed interior edge is the head of one segment and the tail of the next one:
    # both faces index the same stored point
    assert np.array_equal(np.sort(seg.ends[:, 0]), np.arange(seg.edge_ids.size))
    assert np.array_equal(np.sort(seg.ends[:, 1]), np.arange(seg.edge_ids.size))
    E = cyl.edges[seg.edge_ids]
    lin = (1 - seg.edge_t)[:, None] * cyl.V[E[:, 0]] + seg.edge_t[:, None] * cyl.V[E[:, 1]]
    assert np.allclose(lin, seg.edge_points, rtol=0, atol=1e-15)
    # the stored point is interpolated from the end that comes first in the geometric vertex order
    swap = cyl.vertex_rank[E[:, 0]] > cyl.vertex_rank[E[:, 1]]
    lo, hi = np.where(swap, E[:, 1], E[:, 0]), np.where(swap, E[:, 0], E[:, 1])
    u = np.clip((0.41 - f[lo]) / (f[hi] - f[lo]), 0, 1)
    assert np.array_equal((1 - u)[:, None] * cyl.V[lo] + u[:, None] * cyl.V[hi], seg.edge_points)
    assert np.all((seg.edge_t >= 0) & (seg.edge_t <= 1))
    # the field interpolated at every crossing equals the level
    ft = (1 - seg.edge_t) * f[E[:, 0]] + seg.edge_t * f[E[:, 1]]
    assert np.abs(ft - 0.41).max() < 1e-14


def test_extractor_matches_one_off_extraction():
    V, F = cylinder(24, 9)
    mesh = Mesh(V, F)
    rng = np.random.default_rng(3)
    f = np.round(V[:, 2] * 8) / 8 + 0.02 * rng.random(len(V)) * (V[:, 2] > 0.3)
    taus = np.r_[f.min(), f.max(), np.unique(f)[::7], rng.random(5), -1.0, 2.0]
    batch = extract_segments_batch(mesh, f, taus)
    ex = SegmentExtractor(mesh, f)
    for tau, b in zip(taus, batch):
        a = extract_segments(mesh, f, tau)
        c = ex.extract(tau)
        for name in ("edge_ids", "edge_t", "edge_points", "faces", "ends", "lengths"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (tau, name)
            assert np.array_equal(getattr(a, name), getattr(c, name)), (tau, name)


def _same_segments(a, b):
    assert a.tau == b.tau
    for name in ("edge_ids", "edge_t", "edge_points", "faces", "ends", "lengths"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


def _same_polylines(A, B):
    assert len(A) == len(B)
    for p, q in zip(A, B):
        assert (p.closed, p.component) == (q.closed, q.component)
        for name in ("points", "edge_ids", "faces"):
            x, y = getattr(p, name), getattr(q, name)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


def _walk(mesh, seg):
    """The components of a level by walking the successor map segment by segment (reference)."""
    tail_of = {int(e): s for s, e in enumerate(seg.ends[:, 0])}
    succ = [tail_of.get(int(e), -1) for e in seg.ends[:, 1]]
    pred = {t: s for s, t in enumerate(succ) if t >= 0}
    seen, comps = set(), []
    for s0 in range(seg.n_segments):
        if s0 in seen:
            continue
        s = s0
        while s in pred and pred[s] != s0:  # back to the chain head, or once round the cycle
            s = pred[s]
        closed = s in pred
        start = s0 if closed else s  # a cycle starts at its smallest segment: s0
        comp = [start]
        while succ[comp[-1]] >= 0 and succ[comp[-1]] != start:
            comp.append(succ[comp[-1]])
        seen.update(comp)
        comps.append((closed, comp))
    return comps


@pytest.mark.parametrize("which", ["cylinder", "quantised", "grid"])
def test_batched_extraction_and_assembly_equal_the_level_by_level_ones(which):
    rng = np.random.default_rng(5)
    if which == "grid":
        V, F = grid(25, 25, height=lambda x, y: 0.3 * (x**2 - y**2), flip_seed=1)
        mesh = Mesh(V, F)
        f = np.round(4 * (np.sin(3 * V[:, 0]) + np.cos(2 * V[:, 1])), 0) / 4  # plateaus, saddles, open curves
    else:
        V, F = cylinder(24, 9, wave=0.05)
        mesh = Mesh(V, F)
        f = V[:, 2] + 0.2 * V[:, 0] if which == "cylinder" else np.round(V[:, 2] * 8) / 8
    # levels through vertices, the terminal levels, levels outside the range, repeats, any order
    taus = np.r_[f[rng.integers(0, len(f), 6)], f.min(), f.max(), rng.uniform(f.min(), f.max(), 5), -5.0, 5.0, f[0]]
    rng.shuffle(taus)
    single = [extract_segments(mesh, f, t) for t in taus]
    for a, b in zip(single, extract_segments_batch(mesh, f, taus)):
        _same_segments(a, b)
    crossed = np.unique(np.concatenate([s.faces for s in single]))
    hint = np.union1d(crossed, rng.choice(mesh.n_faces, 20, replace=False))  # a superset of the crossed faces
    for a, b in zip(single, extract_segments_batch(mesh, f, taus, faces=hint)):
        _same_segments(a, b)
    for dedupe in (True, False):
        for A, B in zip([assemble(mesh, s, dedupe) for s in single], assemble_batch(mesh, single, dedupe)):
            _same_polylines(A, B)
    # the points of each component are those of a plain walk of the successor map
    for seg in single:
        polys = assemble(mesh, seg, dedupe=False)
        comps = _walk(mesh, seg)
        assert len(polys) == len(comps)
        got = sorted((p.closed, np.sort(p.faces).tolist()) for p in polys)
        assert got == sorted((c, np.sort(seg.faces[s]).tolist()) for c, s in comps)
        for p in polys:
            if not p.closed:  # an open curve starts at its chain's tail, in chain order
                ((_, s),) = [(c, s) for c, s in comps if not c and seg.faces[s[0]] == p.faces[0]]
                assert np.array_equal(p.faces, seg.faces[s])


def test_levels_outside_the_range_are_empty(cyl):
    f = cyl.V[:, 2]
    for tau in (-0.5, 1.5):
        lc = curves_at_level(cyl, f, tau, CFG)
        assert lc.segments.n_segments == 0 and lc.curves == ()
        assert np.isnan(length_weighted_gradient(lc.segments, np.ones(cyl.n_faces)))


# ============================================================================ degenerate levels
@pytest.mark.parametrize("row", [1, 4, 9])
def test_level_through_a_vertex_ring(cyl, row):
    nu, nv = 32, 11
    f = cyl.V[:, 2]
    tau = f[row * nu]  # exactly the z of a vertex row
    seg = extract_segments(cyl, f, tau)
    assert (seg.lengths == 0).sum() == nu  # the fan faces below each on-level vertex
    polys = assemble(cyl, seg)
    assert len(polys) == 1 and polys[0].closed
    P = polys[0].points
    steps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert steps.min() > 0.1  # no duplicate or zero-length piece
    ring = cyl.V[row * nu : (row + 1) * nu]
    assert polys[0].n_distinct == nu
    assert np.array_equal(np.unique(P[:-1], axis=0), np.unique(ring, axis=0))
    lc = curves_at_level(cyl, f, tau, CFG)
    assert len(lc.curves) == 1 and lc.curves[0].closed
    c = lc.curves[0]
    assert np.abs(c.points[:, 2] - tau).max() < 1e-12
    assert np.linalg.norm(np.diff(c.points, axis=0), axis=1).min() > 0


def test_quantised_field_with_plateaus_gives_manifold_curves():
    V, F = grid(25, 25, height=lambda x, y: 0.3 * (x**2 - y**2), flip_seed=1)
    mesh = Mesh(V, F)
    x, y = V[:, 0], V[:, 1]
    f = np.round(4 * (np.sin(3 * x) + np.cos(2 * y)), 0) / 4  # many vertices and whole faces on levels
    for tau in np.unique(f):
        seg = extract_segments(mesh, f, tau)
        E = mesh.edges[seg.edge_ids]
        ft = (1 - seg.edge_t) * f[E[:, 0]] + seg.edge_t * f[E[:, 1]]
        assert np.abs(ft - tau).max(initial=0) < 1e-14
        for p in assemble(mesh, seg):
            steps = np.linalg.norm(np.diff(p.points, axis=0), axis=1)
            assert steps.size == 0 or steps.min() > 0
            end_edges = p.edge_ids[[0, -1]]
            on_b = mesh.edge_faces[end_edges, 1] < 0
            if p.closed:
                assert np.array_equal(p.points[0], p.points[-1])
            else:
                assert on_b.all()
        # every segment is used exactly once
        n_used = sum(len(p.edge_ids) - 1 for p in assemble(mesh, seg, dedupe=False))
        assert n_used == seg.n_segments


# ============================================================================ terminal levels
@pytest.mark.parametrize("wave", [0.0, 0.04])
def test_terminal_levels_are_the_boundary_loops(wave):
    nu, nv = 40, 12
    V, F = cylinder(nu, nv, wave=wave)
    mesh = Mesh(V, F)
    f = np.repeat(np.linspace(0.0, 1.0, nv), nu)  # constant on every row, loops included
    for tau, row in ((0.0, 0), (1.0, nv - 1)):
        lc = curves_at_level(mesh, f, tau, CFG)
        assert len(lc.curves) == 1
        c = lc.curves[0]
        assert c.closed and np.array_equal(c.points[0], c.points[-1])
        loop = V[row * nu : (row + 1) * nu]
        # every point on the loop polyline (a boundary edge), not merely near the surface
        closed_loop = np.vstack([loop, loop[:1]])
        A, D = closed_loop[:-1], np.diff(closed_loop, axis=0)
        t = np.clip(np.einsum("qij,ij->qi", c.points[:, None] - A, D) / np.einsum("ij,ij->i", D, D), 0, 1)
        dist = np.linalg.norm(A + t[..., None] * D - c.points[:, None], axis=2).min(axis=1)
        assert dist.max() < 1e-12
        loop_length = np.linalg.norm(D, axis=1).sum()
        assert 0.999 * loop_length < c.length <= loop_length  # the loop, corners cut by resampling
        assert lc.segments.total_length > 0
        raw = assemble(mesh, lc.segments)[0]
        assert np.array_equal(np.unique(raw.points, axis=0), np.unique(loop, axis=0))
        g = length_weighted_gradient(lc.segments, np.full(mesh.n_faces, 2.5))
        assert g == pytest.approx(2.5)


# ============================================================================ smoothing, resampling, projection
def test_cylinder_ring_after_smoothing_stays_on_surface(cyl, cyl_projector):
    f = cyl.V[:, 2]
    lc = curves_at_level(cyl, f, 0.37, CFG, projector=cyl_projector)
    assert len(lc.curves) == 1
    c = lc.curves[0]
    assert c.points.shape == (CFG.samples, 3) and c.normals.shape == (CFG.samples, 3)
    assert c.faces.shape == (CFG.samples,) and c.closed
    assert np.array_equal(c.points[0], c.points[-1])
    assert on_surface_dist(cyl, c.points) < 1e-9 * cyl.bbox_diagonal
    assert np.abs(c.points[:, 2] - 0.37).max() < 1e-12
    radius = np.linalg.norm(c.points[:, :2], axis=1)
    assert radius.min() >= np.cos(np.pi / 32) - 1e-12 and radius.max() <= 1 + 1e-12
    steps = np.linalg.norm(np.diff(c.points, axis=0), axis=1)
    assert steps.max() / steps.min() < 1.05
    assert c.length == pytest.approx(steps.sum())
    # normals: unit, horizontal and outward on the vertical faces they lie on
    assert np.abs(np.linalg.norm(c.normals, axis=1) - 1).max() < 1e-12
    assert np.abs(c.normals[:, 2]).max() < 1e-12
    assert np.einsum("ij,ij->i", c.normals[:, :2], c.points[:, :2] / radius[:, None]).min() > np.cos(np.pi / 32) - 1e-9
    # faces: each point lies on its face
    B = cyl_projector.barycentric(c.points, c.faces)
    rebuilt = np.einsum("ij,ijk->ik", B, cyl.V[cyl.F[c.faces]])
    assert np.abs(rebuilt - c.points).max() < 1e-12


def test_direction_follows_n_cross_grad_f(cyl):
    # f = z: n x grad f on outward normals runs clockwise seen from +z
    for tau in (0.37, 0.5):
        c = curves_at_level(cyl, cyl.V[:, 2], tau, CFG).curves[0]
        tangent = np.diff(c.points, axis=0)
        expect = np.cross(c.normals[:-1], [0.0, 0.0, 1.0])
        assert np.einsum("ij,ij->i", tangent, expect).min() > 0
    # the inverted field reverses the direction
    c = curves_at_level(cyl, -cyl.V[:, 2], -0.37, CFG).curves[0]
    tangent = np.diff(c.points, axis=0)
    assert np.einsum("ij,ij->i", tangent, np.cross(c.normals[:-1], [0.0, 0.0, -1.0])).min() > 0


def test_tilted_field_gives_ellipse_on_the_surface():
    V, F = cylinder(48, 21, h=2.0)
    mesh = Mesh(V, F)
    f = V[:, 2] + 0.4 * V[:, 0]
    for tau in (0.8, 1.0, 1.3):
        raw = assemble(mesh, extract_segments(mesh, f, tau))
        assert len(raw) == 1 and raw[0].closed
        assert np.abs(raw[0].points[:, 2] + 0.4 * raw[0].points[:, 0] - tau).max() < 1e-14
        c = curves_at_level(mesh, f, tau, CFG).curves[0]
        assert on_surface_dist(mesh, c.points) < 1e-9 * mesh.bbox_diagonal
        # smoothing + projection keeps the level to a small fraction of the field step per edge
        dev = np.abs(field_at(mesh, f, c.points, c.faces) - tau)
        assert dev.max() < 0.01
        assert c.length == pytest.approx(raw[0].length, rel=0.01)


def test_open_strip_gives_open_curves_with_endpoints_on_the_boundary():
    V, F = grid(21, 31, height=lambda x, y: 0.3 * (x**2 - y**2), flip_seed=2)
    mesh = Mesh(V, F)
    f = V[:, 0] + 0.15 * np.sin(4 * V[:, 1])
    for tau in (0.3, 0.55, V[5 * 31, 0] + 0.15 * np.sin(4 * V[5 * 31, 1])):
        raw = assemble(mesh, extract_segments(mesh, f, tau))
        assert len(raw) == 1 and not raw[0].closed
        assert np.all(mesh.edge_faces[raw[0].edge_ids[[0, -1]], 1] == -1)
        lc = curves_at_level(mesh, f, tau, CFG)
        assert len(lc.curves) == 1
        c = lc.curves[0]
        assert not c.closed
        assert np.array_equal(c.points[0], raw[0].points[0]) and np.array_equal(c.points[-1], raw[0].points[-1])
        # ends on the boundary y = 0 and y = 1 (the walk runs in the direction n x grad f = +y)
        assert abs(c.points[0, 1]) < 1e-15 and abs(c.points[-1, 1] - 1) < 1e-15
        assert on_surface_dist(mesh, c.points) < 1e-9 * mesh.bbox_diagonal
        assert np.abs(field_at(mesh, f, c.points, c.faces) - tau).max() < 0.01


def test_two_bumps_split_into_two_components():
    V, F = grid(41, 41, flip_seed=4)
    mesh = Mesh(V, F)
    x, y = V[:, 0], V[:, 1]
    f = np.exp(-((x - 0.3) ** 2 + (y - 0.5) ** 2) / 0.02) + np.exp(-((x - 0.7) ** 2 + (y - 0.5) ** 2) / 0.02)
    saddle = 2 * np.exp(-(0.2**2) / 0.02)  # f at the midpoint (0.5, 0.5)
    high = curves_at_level(mesh, f, 0.5 * (saddle + 1.0), CFG)
    assert len(high.curves) == 2 and all(c.closed for c in high.curves)
    centres = sorted(c.points[:, 0].mean() for c in high.curves)
    assert centres[0] == pytest.approx(0.3, abs=0.02) and centres[1] == pytest.approx(0.7, abs=0.02)
    assert [c.component for c in high.curves] == [0, 1]
    low = curves_at_level(mesh, f, 0.5 * saddle, CFG)
    assert len(low.curves) == 1 and low.curves[0].closed


def crossings_2d(P, Q=None):
    """Number of proper crossings between the pieces of polyline P (with itself, or with Q), in xy."""
    A, B = P[:-1, :2], P[1:, :2]
    C, D = (A, B) if Q is None else (Q[:-1, :2], Q[1:, :2])

    def orient(p, q, r):
        return np.sign((q[:, None, 0] - p[:, None, 0]) * (r[None, :, 1] - p[:, None, 1])
                       - (q[:, None, 1] - p[:, None, 1]) * (r[None, :, 0] - p[:, None, 0]))

    hit = (orient(A, B, C) * orient(A, B, D) < 0) & (orient(C, D, A).T * orient(C, D, B).T < 0)
    return int(hit.sum())


@pytest.mark.parametrize("offset", [0.0, 1e-9, -1e-4])
def test_levels_at_a_saddle_stay_simple_after_smoothing(offset):
    # at the saddle value the raw curve passes through the saddle vertex twice (a pinched loop);
    # just above it, two loops meet there. Smoothing must not make the passes cross.
    V, F = grid(41, 41, flip_seed=4)
    mesh = Mesh(V, F)
    x, y = V[:, 0], V[:, 1]
    f = np.exp(-((x - 0.3) ** 2 + (y - 0.5) ** 2) / 0.02) + np.exp(-((x - 0.7) ** 2 + (y - 0.5) ** 2) / 0.02)
    saddle = f[np.argmin((x - 0.5) ** 2 + (y - 0.5) ** 2)]
    lc = curves_at_level(mesh, f, saddle + offset, CFG)
    assert len(lc.curves) == (2 if offset > 0 else 1)
    raw = assemble(mesh, lc.segments)
    if offset == 0:
        touching = np.all(raw[0].points[:-1] == V[np.argmin((x - 0.5) ** 2 + (y - 0.5) ** 2)], axis=1)
        assert touching.sum() == 2  # the raw loop visits the saddle vertex twice
    for c in lc.curves:
        assert crossings_2d(c.points) == 0
    if offset > 0:
        assert crossings_2d(lc.curves[0].points, lc.curves[1].points) == 0
        assert np.linalg.norm(lc.curves[0].points[:, None] - lc.curves[1].points[None], axis=2).min() > 0


def test_u_tube_has_two_rings_in_the_legs_and_one_curve_at_the_bottom():
    V, F = u_tube()
    mesh = Mesh(V, F)
    z = V[:, 2]
    lc = curves_at_level(mesh, z, 1.5, CFG)
    assert len(lc.curves) == 2 and all(c.closed for c in lc.curves)
    xs = sorted(c.points[:, 0].mean() for c in lc.curves)
    assert xs[0] == pytest.approx(-2.0, abs=1e-2) and xs[1] == pytest.approx(2.0, abs=1e-2)
    for c in lc.curves:
        assert np.abs(c.points[:, 2] - 1.5).max() < 1e-9
        assert on_surface_dist(mesh, c.points) < 1e-9 * mesh.bbox_diagonal
    bottom = curves_at_level(mesh, z, z.min() + 0.1, CFG)
    assert len(bottom.curves) == 1 and bottom.curves[0].closed
    # terminal level at the top of both legs: both boundary loops
    top = curves_at_level(mesh, z, z.max(), CFG)
    assert len(top.curves) == 2 and all(c.closed for c in top.curves)


def test_resampled_curves_are_uniform_and_explicitly_closed():
    V, F = cylinder(17, 7, r=2.0)
    mesh = Mesh(V, F)
    rng = np.random.default_rng(0)
    f = V[:, 2] + 0.1 * rng.random(len(V))
    for samples in (4, 50, 333):
        c = curves_at_level(mesh, f, 0.5, CurvesConfig(samples=samples)).curves[0]
        assert c.points.shape == (samples, 3)
        assert np.array_equal(c.points[0], c.points[-1])
        assert np.array_equal(c.normals[0], c.normals[-1]) and c.faces[0] == c.faces[-1]
        steps = np.linalg.norm(np.diff(c.points, axis=0), axis=1)
        if samples > 4:
            assert steps.max() / steps.min() < 1.1
    # resample_polyline itself is exactly uniform on a straight polyline with uneven points
    P = np.c_[np.array([0.0, 0.01, 0.02, 0.5, 3.0]), np.zeros(5), np.zeros(5)]
    Q = resample_polyline(P, 7)
    assert np.allclose(Q[:, 0], np.linspace(0, 3, 7)) and Q[0, 0] == 0 and Q[-1, 0] == 3


def test_smoothing_keeps_lines_pins_ends_and_shrinks_windows():
    rng = np.random.default_rng(1)
    t = np.sort(rng.random(30))
    line = np.c_[t, 2 * t, -t]
    S = smooth_polyline(line, closed=False)
    assert np.array_equal(S[[0, -1]], line[[0, -1]])
    assert np.abs(np.cross(S - line[0], [1, 2, -1])).max() < 1e-12  # still on the line
    noisy = line + 0.01 * rng.standard_normal(line.shape)
    S = smooth_polyline(noisy, closed=False)
    assert np.array_equal(S[[0, -1]], noisy[[0, -1]])
    assert np.abs(np.diff(S, 2, axis=0)).mean() < np.abs(np.diff(noisy, 2, axis=0)).mean()
    # a regular polygon stays a regular polygon (wrap mode): equal radii, same centre
    th = 2 * np.pi * np.arange(12) / 12
    poly = np.c_[np.cos(th), np.sin(th), np.zeros(12)]
    S = smooth_polyline(np.vstack([poly, poly[:1]]), closed=True)
    r = np.linalg.norm(S[:, :2], axis=1)
    assert np.array_equal(S[0], S[-1]) and np.ptp(r) < 1e-12 and np.abs(S[:-1].mean(axis=0)).max() < 1e-12
    # fewer points than the window: largest odd window <= n; 4 points -> w = 3 > p = 2
    short = np.array([[0.0, 0, 0], [1, 0.3, 0], [2, -0.3, 0], [3, 0, 0]])
    S = smooth_polyline(short, closed=False, window=7, order=2)
    assert np.array_equal(S[[0, -1]], short[[0, -1]]) and not np.array_equal(S, short)
    assert np.array_equal(smooth_polyline(short[:2], closed=False), short[:2])


def test_projection_never_jumps_to_another_sheet():
    # a coarse hexagonal tube: smoothing pulls the ring ~0.1 inside the corner at angle 0; a small
    # inner sheet 0.02 from the smoothed point captures a naive closest-point projection
    V, F = cylinder(6, 3)
    tube = Mesh(V, F)
    raw = assemble(tube, extract_segments(tube, V[:, 2], 0.5))[0]
    R = resample_polyline(raw.points, raw.n_distinct + 1)
    S = resample_polyline(smooth_polyline(R, True), CFG.samples)
    corner = S[np.argmax(S[:, 0])]
    assert 1 - corner[0] > 0.05  # the smoothed corner lies well inside the tube
    Vs, Fs = grid(5, 5)
    Vs = np.c_[np.full(len(Vs), corner[0] - 0.02), 0.1 * Vs[:, 0] - 0.05, 0.3 + 0.4 * Vs[:, 1]]
    mesh = Mesh(np.r_[V, Vs], np.r_[F, Fs + len(V)])
    f = np.r_[V[:, 2], np.full(len(Vs), 5.0)]  # the sheet carries no part of the level
    proj = SurfaceProjector(mesh)
    assert (proj.project(S)[1] >= len(F)).any()  # the trap catches a naive projection
    c = curves_at_level(mesh, f, 0.5, CFG, projector=proj).curves[0]
    assert (c.faces < len(F)).all()
    d2, _, _ = igl.point_mesh_squared_distance(c.points, V, F)
    assert np.sqrt(d2.max()) < 1e-12
    assert np.abs(c.points[:, 2] - 0.5).max() < 1e-12


# ============================================================================ filters
def test_quality_filters_and_units():
    V, F = grid(21, 21)
    x, y = V[:, 0], V[:, 1]
    f = -((x - 0.5) ** 2 + (y - 0.5) ** 2)  # peak at the central vertex
    tau = -0.5 * (0.05**2)  # a tiny loop around the peak, inside its one-ring
    mesh = Mesh(V, F)
    raw = assemble(mesh, extract_segments(mesh, f, tau))
    assert len(raw) == 1 and raw[0].closed
    n = raw[0].n_distinct
    assert passes_filters(raw[0], n, 1e-9) and not passes_filters(raw[0], n + 1, 1e-9)
    L = raw[0].length
    assert passes_filters(raw[0], 3, 0.99 * L) and not passes_filters(raw[0], 3, L)
    assert len(curves_at_level(mesh, f, tau, CurvesConfig(min_points=n + 1)).curves) == 0
    # min_length_mm is in mm: the same mesh declared in metres keeps a loop of L m > 1 mm
    mesh_m = Mesh(V, F, units="m")
    assert len(curves_at_level(mesh_m, f, tau, CurvesConfig(min_length_mm=0.9 * L * 1000)).curves) == 1
    assert len(curves_at_level(mesh_m, f, tau, CurvesConfig(min_length_mm=1.1 * L * 1000)).curves) == 0
    assert len(curves_at_level(mesh, f, tau, CurvesConfig(min_length_mm=1.1 * L)).curves) == 0
    # the peak level itself: a single point, filtered
    assert curves_at_level(mesh, f, f.max(), CFG).curves == ()


# ============================================================================ soup fallback
@pytest.mark.parametrize("case", ["cylinder", "bumps", "strip", "vertex_level"])
def test_soup_assembly_reproduces_topological_assembly(case):
    if case in ("cylinder", "vertex_level"):
        V, F = cylinder(30, 9)
        f = V[:, 2] + 0.2 * V[:, 0] if case == "cylinder" else V[:, 2]
        tau = 0.5 if case == "cylinder" else V[4 * 30, 2]
    elif case == "bumps":
        V, F = grid(31, 31, flip_seed=5)
        x, y = V[:, 0], V[:, 1]
        f = np.exp(-((x - 0.3) ** 2 + (y - 0.5) ** 2) / 0.02) + np.exp(-((x - 0.7) ** 2 + (y - 0.5) ** 2) / 0.02)
        tau = 0.7
    else:
        V, F = grid(15, 25, flip_seed=6)
        f = V[:, 0] + 0.1 * np.sin(5 * V[:, 1])
        tau = 0.43
    mesh = Mesh(V, F)
    seg = extract_segments(mesh, f, tau)
    topo = assemble(mesh, seg)
    # eq. 37-38 joins any two crossings closer than k_theta x median length; the two assemblies
    # agree when distinct crossings are farther apart than that (true for the default k_theta on
    # the cylinder and the bumps; the strip has crossings near vertices and needs a smaller one)
    distinct = np.unique(seg.edge_points, axis=0)
    gap = cKDTree(distinct).query(distinct, k=2)[0][:, 1].min()
    k_theta = min(K_THETA, 0.9 * gap / np.median(seg.lengths))
    assert (k_theta == K_THETA) == (case in ("cylinder", "bumps", "vertex_level"))
    rng = np.random.default_rng(7)
    perm = rng.permutation(seg.n_segments)
    flip = rng.random(seg.n_segments) < 0.5
    A, B = seg.points_a[perm], seg.points_b[perm]
    A2, B2 = np.where(flip[:, None], B, A), np.where(flip[:, None], A, B)
    soup = assemble_soup(A2, B2, k_theta=k_theta)
    assert len(soup) == len(topo)
    assert [p.closed for p in soup] == [p.closed for p in topo]
    for s, t in zip(soup, topo):
        assert s.n_distinct == t.n_distinct
        if t.closed:
            assert np.array_equal(cyclic_key(s.points), cyclic_key(t.points))
        else:
            same = np.array_equal(s.points, t.points) or np.array_equal(s.points, t.points[::-1])
            assert same
    # the soup result does not depend on the input order or segment directions
    again = assemble_soup(seg.points_a, seg.points_b, k_theta=k_theta)
    assert all(np.array_equal(a.points, b.points) for a, b in zip(soup, again))
    if case == "strip":  # with the paper's k_theta, close crossings merge: fewer points, same curve
        merged = assemble_soup(A2, B2)
        assert len(merged) == 1 and merged[0].n_distinct < topo[0].n_distinct


def test_soup_joins_small_gaps_but_not_distant_segments():
    th = np.linspace(0, 2 * np.pi, 41)
    P = np.c_[np.cos(th), np.sin(th), np.zeros(41)]
    P[-1] = P[0]
    gap = 0.01 * np.linalg.norm(P[1] - P[0])  # far below 0.1 x median length
    A, B = P[:-1].copy(), P[1:].copy()
    B[::2] += gap  # every other joint is slightly open
    second = np.c_[A[:, 0] + 5.0, A[:, 1], A[:, 2]], np.c_[P[1:, 0] + 5.0, P[1:, 1], P[1:, 2]]
    out = assemble_soup(np.r_[A, second[0]], np.r_[B, second[1]])
    assert len(out) == 2 and all(p.closed and p.n_distinct == 40 for p in out)
    # an open arc stays open
    arc = assemble_soup(A[:10], P[1:11])
    assert len(arc) == 1 and not arc[0].closed and arc[0].n_distinct == 11


# ============================================================================ determinism, invariance
def test_determinism_and_face_permutation_invariance():
    V, F = u_tube(ns=60, nv=12)
    f = V[:, 2] + 0.1 * V[:, 0]
    mesh = Mesh(V, F)
    a = curves_at_level(mesh, f, 1.2, CFG)
    b = curves_at_level(mesh, f, 1.2, CFG)
    assert len(a.curves) == 2
    for ca, cb in zip(a.curves, b.curves):
        for name in ("points", "normals", "faces"):
            assert np.array_equal(getattr(ca, name), getattr(cb, name))
    rng = np.random.default_rng(11)
    for renumber_vertices in (False, True):
        perm = rng.permutation(len(F))
        roll = rng.integers(0, 3, len(F))
        Fp = np.stack([np.roll(row, k) for row, k in zip(F[perm], roll)])  # same orientation
        Vp, fp = V, f
        if renumber_vertices:
            pv = rng.permutation(len(V))  # new vertex i is old vertex pv[i]
            new_of_old = np.empty_like(pv)
            new_of_old[pv] = np.arange(len(V))
            Vp, fp, Fp = V[pv], f[pv], new_of_old[Fp]
        mp = Mesh(Vp, Fp)
        c = curves_at_level(mp, fp, 1.2, CFG)
        assert len(c.curves) == len(a.curves)
        for ca, cc in zip(a.curves, c.curves):
            assert ca.closed == cc.closed and ca.component == cc.component
            assert np.allclose(ca.points, cc.points, atol=1e-12)
            assert np.allclose(ca.normals, cc.normals, atol=1e-9)
            assert np.array_equal(perm[cc.faces], ca.faces)
        ra = assemble(mesh, extract_segments(mesh, f, 1.2))
        rc = assemble(mp, extract_segments(mp, fp, 1.2))
        for pa, pc in zip(ra, rc):
            assert np.array_equal(pa.points, pc.points)  # identical raw polylines, same start
            assert np.array_equal(perm[pc.faces], pa.faces)


def test_closed_curve_starts_at_its_lexicographically_smallest_point():
    V, F = cylinder(24, 9)
    mesh = Mesh(V, F)
    f = V[:, 2] + 0.2 * V[:, 0] * V[:, 1]
    for poly in assemble(mesh, extract_segments(mesh, f, 0.45)):
        assert poly.closed
        P = poly.points[:-1]
        assert np.array_equal(P[0], P[np.lexsort(P.T[::-1])[0]])
    (curve,) = curves_at_level(mesh, f, 0.45, CFG).curves
    assert np.linalg.norm(curve.points[0] - P[0]) < 0.05  # the final curve starts there too


def test_projection_ties_broken_by_geometry():
    # a concave crease: two facets meet at the x = 0 edge, a point on the symmetry plane above it
    # is equally close to both, and a point straight above a shared edge or vertex hits several
    V = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0.5], [1, 1, 0.5], [-1, 0, 0.5], [-1, 1, 0.5]], float)
    F = np.array([[0, 2, 3], [0, 3, 1], [0, 1, 5], [0, 5, 4]])
    P = np.array([[0.0, 0.5, 2.0], [0.0, 0.3, 0.001], [0.5, 0.5, 0.25], [0.0, 0.0, 0.3]])
    ref = None
    rng = np.random.default_rng(5)
    for _ in range(12):
        pf = rng.permutation(len(F))
        Fp = np.stack([np.roll(row, k) for row, k in zip(F[pf], rng.integers(0, 3, len(F)))])
        Q, faces, _ = SurfaceProjector(Mesh(V, Fp)).project(P)
        got = (Q, pf[faces])
        if ref is None:
            ref = got
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
    # the symmetric point lands on the facet whose closest point is lexicographically smaller
    assert ref[0][0, 0] < 0 and ref[1][0] in (2, 3)


def _zigzag(angle_deg: float, n: int = 12, rows: int = 5) -> Mesh:
    """A folded sheet: V-grooves and ridges of opening ``angle_deg`` along y."""
    x = np.arange(n, dtype=float)
    z = np.where(np.arange(n) % 2 == 0, 0.0, 0.5 / np.tan(np.radians(angle_deg / 2)))
    y = np.linspace(0.0, 3.0, rows + 1)
    V = np.array([[xi, yj, zi] for yj in y for xi, zi in zip(x, z)])
    a = (np.arange(rows)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    F = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]]
    return Mesh(V, F)


def _clearance_meshes():
    rng = np.random.default_rng(3)
    V, F = cylinder(24, 9, wave=0.15)
    bumpy = Mesh(V + rng.normal(scale=0.02, size=V.shape), F)
    return [Mesh(*cylinder(24, 9, wave=0.15)), bumpy] + [_zigzag(a) for a in (15.0, 60.0, 120.0)]


@pytest.mark.parametrize("k", range(5))
def test_face_clearance_bounds_the_distance_to_every_neighbour(k):
    """dist(x, g) >= c_f * b(x) for points x of f and every other face g sharing a vertex with f
    (b(x): x's distance to f's boundary), checked by brute force on flat, bumpy and folded surfaces."""
    from igl_slicer.surface import _closest_on_triangles, _distance_to_boundary, face_clearance

    mesh = _clearance_meshes()[k]
    c = face_clearance(mesh)
    assert np.all((c >= 0.0) & (c <= 1.0)) and np.median(c) > 0.0
    rng = np.random.default_rng(k)
    ptr, ring = SurfaceProjector(mesh)._face_rings
    f = np.repeat(np.arange(mesh.n_faces), np.diff(ptr))
    g = ring
    f, g = f[f != g], g[f != g]
    b = rng.dirichlet([1.0, 1.0, 1.0], size=(f.size, 8))  # 8 points in f per pair
    X = np.einsum("pkc,pcd->pkd", b, mesh.V[mesh.F[f]]).reshape(-1, 3)
    ff, gg = np.repeat(f, 8), np.repeat(g, 8)
    A, B, C = (mesh.V[mesh.F[gg, i]] for i in range(3))
    dist_g = np.linalg.norm(_closest_on_triangles(X, A, B, C) - X, axis=1)
    inset = _distance_to_boundary(X, *(mesh.V[mesh.F[ff, i]] for i in range(3)))
    assert np.all(dist_g >= c[ff] * inset - 1e-12)
    assert np.array_equal(face_clearance(mesh, np.arange(0, mesh.n_faces, 3)), c[::3])  # a subset alike


def test_face_clearance_is_zero_where_the_fan_argument_fails():
    from igl_slicer.surface import face_clearance

    # two fans meeting at vertex 0 (a bow tie): not a manifold fan
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    assert np.all(face_clearance(Mesh(V, np.array([[0, 1, 2], [0, 3, 4]]))) == 0.0)
    # a sheet folded flat onto itself along an edge (half-plane angle 0)
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, 1, 1e-9]], float)
    assert np.all(face_clearance(Mesh(V, np.array([[0, 1, 2], [1, 0, 3]]))) < 1e-6)


@pytest.mark.parametrize("theta", [10.0, 45.0, 89.0, 120.0])
def test_edge_clearance_is_the_sine_of_the_fold(theta):
    """Two faces on one edge, their half-planes theta apart: the factor is sin(theta) below 90 deg
    and 1 above, and it is tight: points of f near the edge are sin(theta) b(x) from g."""
    from igl_slicer.surface import _closest_on_triangles, _edge_clearance

    t = np.radians(theta)
    V = np.array([[0, 0, 0], [4, 0, 0], [2, 1, 0], [2, 3 * np.cos(t), 3 * np.sin(t)]], float)
    mesh = Mesh(V, np.array([[0, 1, 2], [1, 0, 3]]))
    shared = int(np.flatnonzero(mesh.edge_faces[:, 1] >= 0)[0])
    c = float(_edge_clearance(mesh, np.array([shared]))[0])
    assert c == pytest.approx(np.sin(t) if theta < 90 else 1.0, rel=1e-12)
    X = np.c_[np.linspace(1.5, 2.5, 50), np.full(50, 0.05), np.zeros(50)]  # in f, nearest to the edge
    A, B, C = (np.repeat(V[[1, 0, 3][i]][None], 50, axis=0) for i in range(3))
    ratio = np.linalg.norm(_closest_on_triangles(X, A, B, C) - X, axis=1) / 0.05
    assert ratio.min() >= c - 1e-12 and ratio.min() <= c * (1 + 1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_face_clearance_holds_on_random_fans(seed):
    """Fans of 4-9 faces around a vertex with random angles and heights (from flat to steep
    cones and saddles): no point of a face comes closer to another fan face than the bound."""
    from igl_slicer.surface import _closest_on_triangles, _distance_to_boundary, face_clearance

    rng = np.random.default_rng(seed)
    for _ in range(25):
        k = int(rng.integers(4, 10))
        az = np.sort(rng.random(k)) * 2 * np.pi
        r = rng.uniform(0.3, 2.0, k)
        ring = np.c_[r * np.cos(az), r * np.sin(az), rng.normal(scale=rng.choice([0.01, 0.5, 2.0]), size=k)]
        V = np.r_[[[0.0, 0.0, 0.0]], ring]
        F = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
        mesh = Mesh(V, F)
        c = face_clearance(mesh)
        for f in range(k):
            X = np.einsum("pc,cd->pd", rng.dirichlet([1.0, 1.0, 1.0], 200), V[F[f]])
            inset = _distance_to_boundary(X, *(np.repeat(V[F[f, i]][None], 200, axis=0) for i in range(3)))
            for g in range(k):
                if g != f:
                    G = [np.repeat(V[F[g, i]][None], 200, axis=0) for i in range(3)]
                    d = np.linalg.norm(_closest_on_triangles(X, *G) - X, axis=1)
                    assert np.all(d >= c[f] * inset - 1e-12), (seed, k, f, g)


def _fan(az, heights, radii=None):
    k = len(az)
    r = np.ones(k) if radii is None else radii
    V = np.r_[[[0.0, 0.0, 0.0]], np.c_[r * np.cos(az), r * np.sin(az), heights]]
    return Mesh(V, np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)]))


def test_fan_clearance_of_a_flat_fan_is_the_sine_of_its_smallest_corner():
    """Flat, the directions into two faces that are not neighbours are at least the smallest corner
    angle apart, and exactly so for the two faces beside the smallest corner."""
    from igl_slicer.surface import _fan_clearance

    corners = np.radians([40.0, 75.0, 55.0, 90.0, 100.0])
    az = np.r_[0.0, np.cumsum(corners)[:-1]]
    c = float(_fan_clearance(_fan(az, np.zeros(5)), np.array([0]))[0])
    assert c == pytest.approx(np.sin(np.radians(40.0)), rel=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_fan_clearance_is_below_the_angle_between_faces_that_are_not_neighbours(seed):
    """On tilted, cone-like and saddle-like fans the factor never exceeds sin(min(angle, 90 deg))
    of the true angle between the directions into two faces that share only the vertex (sampled
    finely along both faces' corner arcs)."""
    from igl_slicer.surface import _fan_clearance

    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(40):
        k = int(rng.integers(4, 9))
        az = np.sort(rng.random(k)) * 2 * np.pi
        h = rng.normal(scale=rng.choice([0.05, 0.4, 1.0]), size=k) + rng.choice([0.0, 0.8]) * np.ones(k)
        mesh = _fan(az, h, rng.uniform(0.5, 1.5, k))
        c = float(_fan_clearance(mesh, np.array([0]))[0])
        if c == 0.0:
            continue
        checked += 1
        t = np.linspace(0.0, 1.0, 400)[:, None]
        arcs = []
        for f in range(k):
            a, b = mesh.V[mesh.F[f, 1]], mesh.V[mesh.F[f, 2]]
            d = (1 - t) * a + t * b
            arcs.append(d / np.linalg.norm(d, axis=1, keepdims=True))
        for f in range(k):
            for g in range(k):
                if (g - f) % k not in (0, 1, k - 1):
                    angle = np.arccos(np.clip((arcs[f] @ arcs[g].T).max(), -1.0, 1.0))
                    assert c <= np.sin(min(angle, np.pi / 2)) + 1e-9, (seed, k, f, g)
    assert checked >= 10


@pytest.mark.parametrize("k", range(5))
def test_projection_shortcut_gives_the_ring_search_answer(k):
    """Points that take their AABB face at once (deep inside it for its clearance) get what the
    search over every face sharing a vertex with it gives, bit for bit, ties included."""
    mesh = _clearance_meshes()[k]
    proj = SurfaceProjector(mesh)
    rng = np.random.default_rng(10 + k)
    fi = rng.integers(0, mesh.n_faces, 4000)
    X = np.einsum("pc,pcd->pd", rng.dirichlet([1.0, 1.0, 1.0], 4000), mesh.V[mesh.F[fi]])
    lo, hi = mesh.V.min(axis=0), mesh.V.max(axis=0)
    P = np.r_[X + rng.normal(scale=0.01 * mesh.mean_edge_length, size=X.shape),
              X + rng.normal(scale=0.5 * mesh.mean_edge_length, size=X.shape),
              lo + rng.random((2000, 3)) * (hi - lo), mesh.V]
    Q, faces, _ = proj.project(P)
    sqrD, I, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, P)
    tol = TIE_TOL * mesh.bbox_diagonal
    Q_ring, faces_ring = proj._nearest_in_rings(P, np.asarray(I, np.int64).reshape(-1), np.asarray(sqrD).reshape(-1), tol)
    assert np.array_equal(Q, Q_ring) and np.array_equal(faces, faces_ring)


# ============================================================================ g_m (eq. 28)
def test_length_weighted_gradient():
    V, F = cylinder(24, 9, h=1.0)
    mesh = Mesh(V, F)
    G = igl.grad(V, F)
    for scale in (1.0, 3.0):
        f = scale * V[:, 2]
        g = np.linalg.norm((G @ f).reshape(3, -1).T, axis=1)
        seg = extract_segments(mesh, f, 0.4 * scale)
        assert length_weighted_gradient(seg, g) == pytest.approx(scale, rel=1e-12)
    # weights are the segment lengths: a per-face value that is 1 on half the faces
    seg = extract_segments(mesh, V[:, 2], 0.4)
    g = (np.arange(mesh.n_faces) % 2).astype(float)
    expect = seg.lengths[seg.faces % 2 == 1].sum() / seg.lengths.sum()
    assert length_weighted_gradient(seg, g) == pytest.approx(expect)
    with pytest.raises(FieldError, match="one value per mesh face"):
        length_weighted_gradient(seg, np.ones(3))


# ============================================================================ bad input
def test_bad_input_raises_named_errors(cyl, cyl_projector):
    with pytest.raises(FieldError, match="expected"):
        extract_segments(cyl, np.zeros(5), 0.1)
    f = cyl.V[:, 2].copy()
    f[[3, 7]] = np.nan
    with pytest.raises(FieldError, match=r"non-finite values \(vertices \[3, 7\]\)"):
        curves_at_level(cyl, f, 0.1, CFG)
    with pytest.raises(FieldError, match="not finite"):
        extract_segments(cyl, cyl.V[:, 2], float("nan"))
    V, F = cylinder(16, 5)
    F = F.copy()
    F[3] = F[3, ::-1]  # one face flipped
    bad = Mesh(V, F)
    with pytest.raises(NonOrientableError, match="consistently oriented"):
        extract_segments(bad, V[:, 2], 0.1 + V[:, 2][F[3]].min())
    other = Mesh(*cylinder(16, 5))
    with pytest.raises(MeshFormatError, match="another mesh"):
        curves_at_level(other, other.V[:, 2], 0.5, CFG, projector=cyl_projector)
    with pytest.raises(FieldError, match="another mesh"):
        curves_at_level(other, other.V[:, 2], 0.5, CFG, extractor=SegmentExtractor(cyl, cyl.V[:, 2]))
    with pytest.raises(FieldError, match="another mesh or field"):
        curves_at_level(cyl, 2 * cyl.V[:, 2], 0.5, CFG, extractor=SegmentExtractor(cyl, cyl.V[:, 2]))
    seg = extract_segments(cyl, cyl.V[:, 2], 0.5)
    with pytest.raises(FieldError, match="not extracted from this mesh"):
        assemble(other, seg)
    with pytest.raises(MeshFormatError, match="endpoint arrays"):
        assemble_soup(np.zeros((3, 3)), np.zeros((4, 3)))
    soup_only = Polyline(np.zeros((3, 3)), False, 0)
    from igl_slicer.curves import finish_polyline

    with pytest.raises(FieldError, match="soup"):
        finish_polyline(cyl, soup_only, CFG, cyl_projector)


@pytest.mark.parametrize("n", [3, 4, 5, 8, 41])
@pytest.mark.parametrize("window,order", [(7, 2), (5, 3), (3, 1), (9, 4)])
def test_smooth_polyline_matches_scipy_savgol(n, window, order):
    """The numpy Savitzky-Golay smoother equals scipy.signal.savgol_filter (wrap / padded interp) to round-off."""
    from scipy.signal import savgol_filter

    from igl_slicer.curves import smooth_polyline

    X = np.random.default_rng(n * 100 + window).normal(size=(n, 3)) * 10.0
    w = min(window, n if n % 2 else n - 1)
    closed = smooth_polyline(np.vstack([X, X[:1]]), True, window, order)
    opened = smooth_polyline(X, False, window, order)
    if w <= order or w < 3:
        np.testing.assert_array_equal(opened, X)
        return
    ref = savgol_filter(X, w, order, axis=0, mode="wrap")
    np.testing.assert_allclose(closed, np.vstack([ref, ref[:1]]), rtol=0, atol=1e-12)
    h = w // 2
    pad = np.vstack([2.0 * X[0] - X[h:0:-1], X, 2.0 * X[-1] - X[-2 : -2 - h : -1]])
    ref = savgol_filter(pad, w, order, axis=0, mode="interp")[h : h + n]
    ref[0], ref[-1] = X[0], X[-1]
    np.testing.assert_allclose(opened, ref, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- corners of the part
def prism(n_sides: int, rings: int, radius: float = 50.0, height: float = 300.0) -> Mesh:
    """A hollow prism column (regular ``n_sides``-gon section), ``rings`` vertex rings from z = 0 to
    ``height``, each wall quad split in two: flat walls meeting at sharp edges, as CAD exports them."""
    t = 2.0 * np.pi * np.arange(n_sides) / n_sides
    z = np.linspace(0.0, height, rings)
    V = np.array([[radius * np.cos(a), radius * np.sin(a), h] for h in z for a in t])
    F = []
    for r in range(rings - 1):
        for i in range(n_sides):
            a, b = r * n_sides + i, r * n_sides + (i + 1) % n_sides
            F += [[a, b, b + n_sides], [a, b + n_sides, a + n_sides]]
    return Mesh(V, np.array(F), name=f"prism{n_sides}")


@pytest.mark.parametrize("n_sides, rings", [(4, 2), (3, 61), (6, 61), (4, 61), (3, 7)])
def test_layers_of_a_prism_keep_its_corners(n_sides, rings):
    """Smoothing rounded the corners of flat-walled columns: the 8-vertex square column's layers were
    5 % short and cut 4.6 mm inside each corner, a triangular one 8 mm (and 33 partial layers filled
    the corners). Corners between flat walls are kept: every full layer is the section, exactly."""
    from igl_slicer.slicer import Slicer

    mesh = prism(n_sides, rings)
    perimeter = 2 * n_sides * 50.0 * np.sin(np.pi / n_sides)
    result = Slicer(mesh).slice(layer_height_mm=5.0, geodesic="dijkstra")
    assert not any(layer.partial for layer in result.layers)
    section = 2 * np.pi * np.arange(n_sides) / n_sides
    corners = 50.0 * np.c_[np.cos(section), np.sin(section)]
    for layer in result.layers:
        (curve,) = layer.curves
        P = curve.points
        assert np.linalg.norm(np.diff(P, axis=0), axis=1).sum() == pytest.approx(perimeter, rel=1e-9)
        mid = 0.5 * (P[1:] + P[:-1])
        assert np.sqrt(igl.point_mesh_squared_distance(mid, mesh.V, mesh.F)[0].max()) < 1e-9 * 300
        # every corner of the section is a point of the curve
        assert cKDTree(P[:, :2]).query(corners)[0].max() < 1e-9 * 300


def test_smooth_parts_have_no_corners(example_mesh=None):
    """The corner test finds none on the shipped truss (a smooth implicit part) nor on a fine
    cylinder: their curves are smoothed as before (the reference slices are byte-identical)."""
    from igl_slicer import slicer as slicer_module
    from igl_slicer.curves import part_corners
    from igl_slicer.examples import load_example

    seen = []
    finish = slicer_module.finish_polylines

    def spy(mesh, polys, config, projector):
        seen.extend(part_corners(mesh, p).size for p in polys)
        return finish(mesh, polys, config, projector)

    try:
        slicer_module.finish_polylines = spy
        slicer_module.Slicer(load_example()).slice()
        V, F = igl.cylinder(48, 40)
        slicer_module.Slicer(Mesh(V * [50.0, 50.0, 300.0], F)).slice(layer_height_mm=10.0, force=True)
    finally:
        slicer_module.finish_polylines = finish
    assert len(seen) > 100 and sum(seen) == 0


def test_resample_between_keeps_the_break_points():
    from igl_slicer.curves import resample_between

    P = np.array([[0.0, 0, 0], [10, 0, 0], [10, 1, 0], [10, 30, 0]])  # pieces of 10, 1 and 29
    Q, at = resample_between(P, [0, 1, 3], 41)
    assert Q.shape == (41, 3) and at.tolist() == [0, 10, 40]
    np.testing.assert_array_equal(Q[at], P[[0, 1, 3]])
    step = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    np.testing.assert_allclose(step[:10], 1.0)  # 10 of the 40 intervals on the first 10 of 40 units
    assert Q[11:40, 0].min() == pytest.approx(10.0)

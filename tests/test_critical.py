"""Critical points (paper sec. 2.1.1): raw detector, Euler balance, refinements."""

import functools
import json

import igl
import igl.triangle
import numpy as np
import pytest
import scipy.sparse.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph

from igl_slicer import examples
from igl_slicer.boundaries import classify_boundaries
from igl_slicer.config import CriticalConfig
from igl_slicer.critical import (
    DENSE_PAIRS_MAX,
    CriticalPoints,
    _with_neighbour,
    adaptive_epsilon,
    find_critical_points,
    symbolic_rank,
)
from igl_slicer.errors import ConfigError, FieldError
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import interface_vertices

# ------------------------------------------------------------------------------------ geometry


def _ccw(V2, F):
    e1, e2 = V2[F[:, 1]] - V2[F[:, 0]], V2[F[:, 2]] - V2[F[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    F = F.copy()
    F[cw] = F[cw][:, [0, 2, 1]]
    return F


def perforated_disk(holes, max_area=0.002, n_outer=64):
    """Unit disk minus circular holes ``[(cx, cy, r), ...]``.

    Returns V2 (n, 2), F (m, 3) counter-clockwise, loop (n,) int: -1 interior, 0 outer circle,
    1 + i on hole i.
    """
    pts, edges = [], []

    def circle(cx, cy, r, k):
        base = sum(len(p) for p in pts)
        t = np.linspace(0, 2 * np.pi, k, endpoint=False)
        pts.append(np.c_[cx + r * np.cos(t), cy + r * np.sin(t)])
        edges.append(np.c_[base + np.arange(k), base + (np.arange(k) + 1) % k])

    circle(0.0, 0.0, 1.0, n_outer)
    for cx, cy, r in holes:
        circle(cx, cy, r, max(12, int(n_outer * r * 1.5)))
    P, E = np.vstack(pts), np.vstack(edges).astype(np.int64)
    H = np.array([[cx, cy] for cx, cy, _ in holes], dtype=float).reshape(-1, 2)
    V2, F, *_ = igl.triangle.triangulate(P, E, H, flags=f"Qq30a{max_area}")
    F = _ccw(V2, F)
    loop = np.full(len(V2), -1)
    for lp in igl.boundary_loop_all(F):
        lp = np.asarray(lp)
        if np.linalg.norm(V2[lp], axis=1).mean() > 0.9:
            loop[lp] = 0
        else:
            c = V2[lp].mean(axis=0)
            loop[lp] = 1 + int(np.argmin([np.hypot(c[0] - hx, c[1] - hy) for hx, hy, _ in holes]))
    return V2, F, loop


def harmonic(V, F, fixed, values):
    """Cotangent-harmonic interpolation of ``values`` on the ``fixed`` vertices."""
    L = igl.cotmatrix(V, F).tocsr()
    free = np.setdiff1d(np.arange(len(V)), fixed)
    u = np.zeros(len(V))
    u[fixed] = values
    u[free] = sla.spsolve(L[free][:, free].tocsc(), -L[free][:, fixed] @ values)
    return u


def pants(holes, max_area=0.002, lift=0.5):
    """A perforated disk lifted by its harmonic height: holes at z = 0 (lower), rim at z = lift (upper).

    The height has no interior extrema, so the surface (genus 0, 1 + #holes loops) has
    #holes - 1 saddles: a Y-branch for two holes.
    """
    V2, F, loop = perforated_disk(holes, max_area)
    fixed = np.flatnonzero(loop >= 0)
    u = harmonic(np.c_[V2, np.zeros(len(V2))], F, fixed, (loop[fixed] == 0).astype(float))
    u[loop > 0], u[loop == 0] = 0.0, 1.0
    return np.c_[V2, lift * u], F, loop


def disk_with_center(max_area=0.002, n_outer=64):
    t = np.linspace(0, 2 * np.pi, n_outer, endpoint=False)
    P = np.r_[np.c_[np.cos(t), np.sin(t)], [[0.0, 0.0]]]
    E = np.c_[np.arange(n_outer), (np.arange(n_outer) + 1) % n_outer].astype(np.int64)
    V2, F, *_ = igl.triangle.triangulate(P, E, flags=f"Qq30a{max_area}")
    F = _ccw(V2, F)
    return np.c_[V2, np.zeros(len(V2))], F, int(np.argmin(np.linalg.norm(V2, axis=1)))


def torus(R=2.0, r=0.7, nu=40, nv=80, tilt=0.0):
    """Closed torus standing up (axis along x), rotated by ``tilt`` radians about y."""
    u, v = np.meshgrid(
        np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij"
    )
    rad = R + r * np.cos(u)
    V = np.c_[(r * np.sin(u)).ravel(), (rad * np.cos(v)).ravel(), (rad * np.sin(v)).ravel()]
    idx = np.arange(nu * nv).reshape(nu, nv)
    b, d = np.roll(idx, -1, 0), np.roll(idx, -1, 1)
    c = np.roll(b, -1, 1)
    F = np.r_[np.c_[idx.ravel(), b.ravel(), c.ravel()], np.c_[idx.ravel(), c.ravel(), d.ravel()]]
    ct, st_ = np.cos(tilt), np.sin(tilt)
    return V @ np.array([[ct, 0, st_], [0, 1, 0], [-st_, 0, ct]]).T, F


def clip_z(V, F, lo=-np.inf, hi=np.inf):
    """The part ``lo <= z <= hi``, triangles cut exactly at the planes (cut vertices exactly on them)."""
    for level, below in ((hi, True), (lo, False)):
        if not np.isfinite(level):
            continue
        s = (V[:, 2] - level) * (1.0 if below else -1.0)
        s[s == 0] = -1e-12
        inside = s < 0
        new, cache = [], {}

        def cut(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                p = V[a] + s[a] / (s[a] - s[b]) * (V[b] - V[a])
                p[2] = level
                cache[key] = len(V) + len(new)
                new.append(p)
            return cache[key]

        out = []
        for f in F.tolist():
            k = int(inside[f].sum())
            if k == 3:
                out.append(f)
            elif k:
                i = [j for j in range(3) if inside[f[j]] != (k == 2)][0]  # the lone vertex
                a, b, c = f[i], f[(i + 1) % 3], f[(i + 2) % 3]
                if k == 1:
                    out.append([a, cut(a, b), cut(a, c)])
                else:
                    pab, pac = cut(a, b), cut(a, c)
                    out += [[pab, b, c], [pab, c, pac]]
        V, F, _, _ = igl.remove_unreferenced(np.vstack([V, *new]) if new else V, np.asarray(out, dtype=np.int64))
    return V, F


def tube(n_around=24, n_along=12, height=3.0, seed=None):
    V, F = igl.cylinder(n_around, n_along)
    V = V.copy()
    V[:, 2] *= height
    if seed is not None:  # jitter inside the surface, keep the end rings level
        rng = np.random.default_rng(seed)
        inner = (V[:, 2] > 0) & (V[:, 2] < height)
        t = rng.uniform(-0.3, 0.3, inner.sum()) * 2 * np.pi / n_around
        ang = np.arctan2(V[inner, 1], V[inner, 0]) + t
        V[inner, 0], V[inner, 1] = np.cos(ang), np.sin(ang)
        V[inner, 2] += rng.uniform(-0.3, 0.3, inner.sum()) * height / (n_along - 1)
    return V, F


def noisy(V, F, amount, seed, keep=None):
    """Gaussian vertex noise of ``amount`` mean edge lengths; ``keep`` vertices keep their z."""
    rng = np.random.default_rng(seed)
    h = Mesh(V, F).mean_edge_length
    W = V + rng.normal(0.0, amount * h, V.shape)
    if keep is not None:
        W[keep, 2] = V[keep, 2]
    return W


def boundary_mask(F, n):
    mask = np.zeros(n, dtype=bool)
    for lp in igl.boundary_loop_all(F):
        mask[lp] = True
    return mask


def loops_transversal(mesh, f):
    """The premise of the exact raw balance: the field enters the surface from every loop.

    Every interior neighbour of a lower-loop vertex lies strictly above it, and of an upper-loop
    vertex strictly below it (horizontal cuts with the default field, before noise moves a
    vertex next to a cut across the cut's level).
    """
    R = mesh.one_rings
    bnd = mesh.boundary_vertices
    mid = 0.5 * (f.min() + f.max())
    for loop in mesh.boundary_loops:
        lower = f[loop].mean() < mid
        for v in loop:
            r = R.ring(v)
            r = r[~bnd[r]]
            # ties are fine: the symbolic perturbation pushes loops outward
            if lower and not np.all(f[r] >= f[v]) or not lower and not np.all(f[r] <= f[v]):
                return False
    return True


def assert_balanced(cp, chi, mesh, transversal=None):
    """The identity always; refined balance == chi; raw balance == chi wherever the premise holds."""
    assert cp.euler_characteristic == chi
    assert cp.raw_balance + cp.boundary_index == chi
    assert cp.euler_balance == chi and cp.refined_boundary_index == 0
    premise = loops_transversal(mesh, cp.field)
    if transversal is not None:
        assert premise == transversal
    if premise:
        assert cp.boundary_index == 0 and cp.raw_balance == chi
    return premise


# ------------------------------------------------------------------------------------ balance identity


MESHES = {
    "tube": lambda: tube(),
    "torus": lambda: torus(nu=12, nv=20),
    "pants3": lambda: pants([(-0.5, 0, 0.15), (0, 0.3, 0.15), (0.5, 0, 0.15)], max_area=0.01)[:2],
    "disk": lambda: disk_with_center(0.01)[:2],
    "cut-torus": lambda: clip_z(*torus(nu=14, nv=24, tilt=0.2), -2.0, 2.2),
}


@pytest.mark.parametrize("name", sorted(MESHES))
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_lower_link_identity_for_any_field(name, data):
    """raw_balance + boundary_index == V - E + F for any field, ties included (Banchoff)."""
    V, F = MESHES[name]()
    m = Mesh(V, F)
    seed = data.draw(st.integers(0, 2**32 - 1))
    levels = data.draw(st.sampled_from([0, 3, 50]))  # 0: continuous values; else many exact ties
    rng = np.random.default_rng(seed)
    f = rng.random(m.n_vertices) if levels == 0 else rng.integers(0, levels, m.n_vertices).astype(float)
    cp = find_critical_points(m, f)
    assert cp.raw_balance + cp.boundary_index == m.euler_characteristic
    # the refined set keeps the raw balance (pairs cancel together, clusters sum multiplicities)
    assert cp.euler_balance == cp.raw_balance
    assert cp.multiplicity.sum() + cp.cancelled.shape[0] == cp.candidates.multiplicity.sum()
    assert cp.maxima.size + cp.minima.size + cp.cancelled.shape[0] == cp.raw_maxima.size + cp.raw_minima.size


def test_isolated_vertex_counts_in_the_identity():
    V, F = tube()
    V = np.r_[V, [[5.0, 5.0, 1.0]]]
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert m.euler_characteristic == 1
    assert cp.raw_balance + cp.boundary_index == 1


# ------------------------------------------------------------------------------------ shapes


@pytest.mark.parametrize("seed", [None, 0, 1, 2])
def test_tube_has_no_interior_critical_points(seed):
    V, F = tube(seed=seed)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert cp.candidates.vertex.size == 0 and cp.raw_maxima.size == 0 and cp.raw_minima.size == 0
    assert cp.saddles.size == 0
    assert_balanced(cp, 0, m, transversal=True)


def test_tube_axis_option_and_sign():
    V, F = tube(seed=0)
    Vx = V[:, [2, 1, 0]] * np.array([1.0, 1.0, -1.0])  # the tube along x
    for axis in ("x", "-x", (1.0, 0.0, 0.0)):
        m = Mesh(Vx, F)
        cp = find_critical_points(m, axis=axis)
        assert cp.saddles.size == 0
        assert_balanced(cp, 0, m, transversal=True)
        assert cp.field.min() == 0.0
    np.testing.assert_allclose(find_critical_points(Mesh(Vx, F), axis="x").field, Vx[:, 0] - Vx[:, 0].min())


@pytest.mark.parametrize("max_area", [0.004, 0.001])
def test_y_branch_one_saddle_at_the_crotch(max_area):
    V, F, loop = pants([(-0.45, 0.0, 0.2), (0.45, 0.0, 0.2)], max_area)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert_balanced(cp, -1, m, transversal=True)
    assert cp.saddles.size == 1 and cp.multiplicity.tolist() == [1]
    assert cp.maxima.size == 0 and cp.minima.size == 0
    x, y = V[cp.saddles[0], :2]  # by symmetry the crotch is at the origin
    assert np.hypot(x, y) < 3 * np.sqrt(max_area)
    assert cp.cluster_id.tolist() == [0] * cp.candidates.vertex.size


HOLES = [
    [(-0.45, 0.0, 0.2), (0.45, 0.0, 0.2)],
    [(-0.5, 0.0, 0.15), (0.0, 0.3, 0.15), (0.5, 0.0, 0.15)],
    [(-0.5, -0.3, 0.12), (0.1, 0.5, 0.15), (0.5, -0.2, 0.1), (0.0, -0.5, 0.1)],
]


@pytest.mark.parametrize("holes", HOLES, ids=["2-holes", "3-holes", "4-holes"])
@pytest.mark.parametrize("amount", [0.0, 0.01, 0.03, 0.05])
@pytest.mark.parametrize("seed", [0, 1])
def test_pants_with_noise(holes, amount, seed):
    """#holes - 1 saddles, raw and refined balance == chi, with and without vertex noise."""
    V, F, loop = pants(holes, 0.001)
    if amount:
        V = noisy(V, F, amount, seed, keep=loop >= 0)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    chi = 1 - len(holes)
    assert_balanced(cp, chi, m, transversal=True)
    assert cp.saddles.size == len(holes) - 1
    assert cp.multiplicity.sum() == len(holes) - 1
    assert cp.maxima.size == 0 and cp.minima.size == 0


def test_paper_classification_can_break_the_balance_raw_never_does():
    """The eps-filtered eq. 4 may lose sign changes; the raw detector stays exact (seen on noise)."""
    holes = HOLES[2]
    V0, F, loop = pants(holes, 0.001)
    broken = 0
    for seed in range(4):
        V = noisy(V0, F, 0.05, seed, keep=loop >= 0)
        cp = find_critical_points(Mesh(V, F), config=CriticalConfig(eps_global=1e-3))
        assert cp.raw_balance == cp.euler_balance == -3
        broken += cp.paper.balance != -3
    assert broken > 0


@pytest.mark.parametrize("tilt", [0.0, 0.15])
def test_closed_torus_height(tilt):
    V, F = torus(tilt=tilt)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert_balanced(cp, 0, m, transversal=True)
    assert cp.maxima.size == 1 and cp.minima.size == 1 and cp.saddles.size == 2
    z = V[:, 2]
    assert z[cp.maxima[0]] == z.max() and z[cp.minima[0]] == z.min()
    # saddles on the inner equator: top and bottom of the hole, at z = +-(R - r) cos(tilt)
    np.testing.assert_allclose(np.sort(z[cp.saddles]), np.array([-1.3, 1.3]) * np.cos(tilt), atol=0.05)


@pytest.mark.parametrize("tilt", [0.0, 0.1, 0.25])
@pytest.mark.parametrize("amount", [0.0, 0.02, 0.05])
def test_torus_with_horizontal_cuts(tilt, amount):
    """Torus minus a top and a bottom cap (cuts above the hole): chi = -2, two saddles."""
    V, F = clip_z(*torus(tilt=tilt), -2.0, 2.2)
    bnd = boundary_mask(F, len(V))
    if amount:
        V = noisy(V, F, amount, 7, keep=bnd)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    # noise can move a vertex next to a cut across its level (the cuts leave slivers): then the
    # raw field has a real dip below a loop, and only the identity and the refined set are exact
    assert_balanced(cp, -2, m, transversal=True if amount == 0 else None)
    assert cp.saddles.size == 2 and cp.multiplicity.tolist() == [1, 1]
    assert cp.maxima.size == 0 and cp.minima.size == 0
    np.testing.assert_allclose(V[cp.saddles, 2], np.array([-1.3, 1.3]) * np.cos(tilt), atol=0.1)


def test_interior_vertex_on_the_cut_level_is_not_an_extremum():
    """An interior vertex exactly at a loop's level: the outward push of the loops keeps it regular."""
    V, F = clip_z(*torus(tilt=0.0), -2.0, 2.2)
    z = V[:, 2]
    bnd = boundary_mask(F, len(V))
    on_level = ~bnd & (np.abs(z - z.min()) < 1e-9)
    assert on_level.any()  # this grid has a vertex exactly at z = -2
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert cp.raw_minima.size == 0
    assert_balanced(cp, -2, m, transversal=True)


def test_lower_loops_at_different_levels():
    """Loops need not share a level: each must only be left upward (lower) or downward (upper)."""
    V2, F, loop = perforated_disk(HOLES[1], 0.002)
    fixed = np.flatnonzero(loop >= 0)
    values = np.choose(loop[fixed], [1.0, 0.0, 0.05, 0.1])  # rim 1; holes at 0, 0.05, 0.1
    V = np.c_[V2, 0.5 * harmonic(np.c_[V2, np.zeros(len(V2))], F, fixed, values)]
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert_balanced(cp, -2, m, transversal=True)
    assert cp.saddles.size == 2 and cp.maxima.size == cp.minima.size == 0
    # a hole at 0.25 is no longer left upward all around (the field dips below it towards the
    # hole at 0): part of it acts as an upper boundary, and the interior count drops by one
    values = np.choose(loop[fixed], [1.0, 0.0, 0.1, 0.25])
    V = np.c_[V2, 0.5 * harmonic(np.c_[V2, np.zeros(len(V2))], F, fixed, values)]
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert not loops_transversal(m, cp.field)
    assert cp.raw_balance + cp.boundary_index == cp.euler_balance + cp.refined_boundary_index == -2
    assert cp.boundary_index == -1 and cp.saddles.size == 1


def test_dip_below_a_lower_loop_is_absorbed_by_the_loop():
    """Noise pushes an interior vertex below its lower loop: a raw minimum (and a boundary saddle)
    that the refined detector, with the interface loop pushed below everything, does not see."""
    V, F, loop = pants(HOLES[0], 0.002)
    m0 = Mesh(V, F)
    R = m0.one_rings
    hole = np.flatnonzero(loop == 1)
    v = next(int(u) for u in R.ring(hole[0]) if loop[u] < 0)
    V = V.copy()
    V[v, 2] = -1e-3  # below the hole's level z = 0, 0.2 % of the range
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert v in cp.raw_minima and cp.boundary_index == -1
    assert cp.raw_balance + cp.boundary_index == -1
    assert v not in cp.minima and cp.minima.size == 0 and cp.saddles.size == 1
    assert cp.euler_balance == -1 and cp.refined_boundary_index == 0
    # with persistence 0 the loops are interfaces only if exactly at the extremes: the dip stays
    strict = find_critical_points(m, config=CriticalConfig(persistence=0.0))
    assert v in strict.minima and strict.euler_balance == strict.raw_balance == 0


# ------------------------------------------------------------------------------------ custom fields


@pytest.mark.parametrize("max_area", [0.002, 0.0005])
def test_saddle_x2_minus_y2(max_area):
    V, F, center = disk_with_center(max_area)
    m = Mesh(V, F)
    cp = find_critical_points(m, V[:, 0] ** 2 - V[:, 1] ** 2)
    assert cp.saddles.tolist() == [center] and cp.multiplicity.tolist() == [1]
    assert cp.maxima.size == 0 and cp.minima.size == 0
    # the rim is not a level set: its two lowest points (y = +-1) are boundary minima (index +1)
    assert cp.boundary_index == 2
    assert cp.raw_balance + cp.boundary_index == m.euler_characteristic == 1


@pytest.mark.parametrize("max_area", [0.002, 0.0005])
def test_monkey_saddle_multiplicity_two(max_area):
    V, F, center = disk_with_center(max_area)
    m = Mesh(V, F)
    cp = find_critical_points(m, V[:, 0] ** 3 - 3 * V[:, 0] * V[:, 1] ** 2)
    assert cp.saddles.size == 1 and cp.multiplicity.tolist() == [2]
    assert np.linalg.norm(V[cp.saddles[0]]) < 2 * m.mean_edge_length
    assert cp.raw_balance + cp.boundary_index == 1


def test_monkey_split_into_two_saddles_is_clustered():
    """On the fine disk the monkey saddle splits into two simple saddles one edge apart."""
    V, F, center = disk_with_center(0.0005)
    m = Mesh(V, F)
    f = V[:, 0] ** 3 - 3 * V[:, 0] * V[:, 1] ** 2
    cp = find_critical_points(m, f)
    assert cp.candidates.multiplicity.tolist() == [1, 1]
    assert cp.cluster_id.tolist() == [0, 0]
    # representative: the highest confidence
    assert cp.saddles[0] == cp.candidates.vertex[np.argmax(cp.candidates.confidence)]
    unclustered = find_critical_points(m, f, config=CriticalConfig(cluster_radius_edges=0.0))
    assert unclustered.saddles.size == 2 and unclustered.multiplicity.tolist() == [1, 1]
    assert unclustered.euler_balance == cp.euler_balance


def bump_field(V, amp, width=0.05, at=(0.0, 0.6)):
    """Harmonic pants height (range 0.5) plus a Gaussian bump (amp > 0) or pit (amp < 0)."""
    return V[:, 2] + amp * np.exp(-((V[:, 0] - at[0]) ** 2 + (V[:, 1] - at[1]) ** 2) / width**2)


@pytest.mark.parametrize("amp", [0.1, -0.1], ids=["bump", "pit"])
def test_persistence_cancels_extremum_and_saddle_together(amp):
    """A bump adds a maximum and a saddle (a pit a minimum and a saddle): both go, or neither."""
    V, F, loop = pants(HOLES[0], 0.001)
    m = Mesh(V, F)
    f = bump_field(V, amp)
    keep = find_critical_points(m, f, config=CriticalConfig(persistence=0.05))
    extrema = keep.raw_maxima if amp > 0 else keep.raw_minima
    assert extrema.size == 1 and keep.raw_maxima.size + keep.raw_minima.size == 1
    assert keep.candidates.vertex.size == 2 and keep.saddles.size == 2
    assert keep.cancelled.size == 0 and keep.euler_balance == -1
    gone = find_critical_points(m, f, config=CriticalConfig(persistence=0.1))
    assert gone.maxima.size == gone.minima.size == 0 and gone.saddles.size == 1
    assert gone.euler_balance == gone.raw_balance == -1
    (e, s), p = gone.cancelled[0], gone.persistence[0]
    assert gone.cancelled.shape == (1, 2) and e == extrema[0]
    assert p == pytest.approx(abs(f[e] - f[s])) and 0.05 < p / np.ptp(f) < 0.1
    # the crotch saddle survives; the bump's own saddle (next to it) is cancelled
    crotch = find_critical_points(m).saddles
    assert gone.saddles.tolist() == crotch.tolist() and s != crotch[0]
    assert np.linalg.norm(V[s, :2] - V[e, :2]) < 0.15
    assert sorted(gone.cluster_id.tolist()) == [-1, 0]


# ------------------------------------------------------------------------------------ refinements


def slow_eps(m, f, floor):
    R = m.one_rings
    out = np.full(m.n_vertices, floor)
    for v in range(m.n_vertices):
        vals = f[R.ring(v)]
        if vals.size < 2:
            continue
        diffs = [abs(vals[i] - vals[j]) for i in range(vals.size) for j in range(i + 1, vals.size)]
        out[v] = max(floor, min(0.1 * np.percentile(diffs, 10), 0.01 * (vals.max() - vals.min())))
    return out


def test_adaptive_epsilon_matches_eq5():
    V, F, _ = pants(HOLES[1], 0.01)
    m = Mesh(V, F)
    f = np.random.default_rng(3).random(m.n_vertices)
    for floor in (0.0, 1e-3):
        np.testing.assert_allclose(adaptive_epsilon(m.one_rings, f, floor), slow_eps(m, f, floor), rtol=1e-12)
    cp = find_critical_points(m, f, config=CriticalConfig(eps_global=1e-3))
    np.testing.assert_allclose(cp.eps, slow_eps(m, f, 1e-3 * np.ptp(f)), rtol=1e-12)


def test_paper_classification_on_a_clean_saddle():
    V, F, center = disk_with_center(0.002)
    cp = find_critical_points(Mesh(V, F), V[:, 0] ** 2 - V[:, 1] ** 2)
    assert cp.paper.saddles.tolist() == [center] and cp.paper.multiplicity.tolist() == [1]


def test_confidence_is_unit_free_and_bounded():
    V, F, loop = pants(HOLES[2], 0.001)
    V = noisy(V, F, 0.03, 0, keep=loop >= 0)
    base = find_critical_points(Mesh(V, F))
    scaled = find_critical_points(Mesh(V * 1000.0, F, units="um"))
    f_scaled = find_critical_points(Mesh(V, F), base.field * 25.4 + 7.0)
    assert base.candidates.vertex.size >= 3
    for other in (scaled, f_scaled):
        np.testing.assert_array_equal(other.candidates.vertex, base.candidates.vertex)
        np.testing.assert_allclose(other.candidates.confidence, base.candidates.confidence, rtol=1e-6)
        np.testing.assert_array_equal(other.saddles, base.saddles)
    c = base.candidates.confidence
    assert np.all((c >= 0) & (c <= 1)) and np.all(c > 0)


class DijkstraSolver:
    """A stand-in for a GeodesicSolver: exact graph distances."""

    def __init__(self, mesh):
        self.mesh, self.calls = mesh, 0

    def distances(self, source_sets, max_distance=None):
        self.calls += 1
        src = np.array([s[0] for s in source_sets])
        return csgraph.dijkstra(self.mesh.edge_graph, directed=False, indices=src)


def test_clustering_with_a_solver_matches_dijkstra():
    V, F, center = disk_with_center(0.002)
    m = Mesh(V, F)
    f = np.random.default_rng(0).random(m.n_vertices)
    solver = DijkstraSolver(m)
    a = find_critical_points(m, f, config=CriticalConfig(cluster_radius_edges=2.5))
    b = find_critical_points(m, f, config=CriticalConfig(cluster_radius_edges=2.5), solver=solver)
    assert solver.calls > 0
    np.testing.assert_array_equal(a.saddles, b.saddles)
    np.testing.assert_array_equal(a.cluster_id, b.cluster_id)
    # single linkage: candidates in one cluster are chained by distances < tau
    tau = 2.5 * m.mean_edge_length
    live = a.cluster_id >= 0
    D = csgraph.dijkstra(m.edge_graph, directed=False, indices=a.candidates.vertex[live])[:, a.candidates.vertex[live]]
    _, lab = csgraph.connected_components(D < tau, directed=False)
    ids = a.cluster_id[live]
    assert len(set(zip(lab.tolist(), ids.tolist()))) == len(set(lab.tolist())) == len(set(ids.tolist()))
    # the representative has the highest confidence of its cluster
    conf, vert = a.candidates.confidence[live], a.candidates.vertex[live]
    for k, s in enumerate(a.saddles):
        assert a.confidence[k] == conf[ids == k].max()
        assert s in vert[ids == k]


@pytest.mark.parametrize("backend", ["dijkstra", "heat"])
def test_clustering_with_the_project_solvers(backend):
    from igl_slicer.geodesics import make_solver

    V, F, center = disk_with_center(0.0005)  # the monkey splits into two saddles here
    m = Mesh(V, F)
    f = V[:, 0] ** 3 - 3 * V[:, 0] * V[:, 1] ** 2
    cp = find_critical_points(m, f, solver=make_solver(m, backend))
    assert cp.candidates.vertex.size == 2 and cp.saddles.size == 1 and cp.multiplicity.tolist() == [2]
    V, F, loop = pants(HOLES[2], 0.001)
    V = noisy(V, F, 0.05, 0, keep=loop >= 0)
    m = Mesh(V, F)
    ref = find_critical_points(m)
    cp = find_critical_points(m, solver=make_solver(m, backend))
    np.testing.assert_array_equal(cp.saddles, ref.saddles)
    assert cp.saddles.size == 3 and cp.euler_balance == -3


def test_symbolic_rank_breaks_ties_by_index():
    f = np.array([1.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(symbolic_rank(f), [2, 0, 3, 1])
    np.testing.assert_array_equal(symbolic_rank(f, np.array([0, 1, -1, 0])), [3, 1, 2, 0])


def test_deterministic_and_permutation_invariant_counts():
    V, F, loop = pants(HOLES[1], 0.002)
    V = noisy(V, F, 0.05, 4, keep=loop >= 0)
    a, b = find_critical_points(Mesh(V, F)), find_critical_points(Mesh(V, F))
    np.testing.assert_array_equal(a.saddles, b.saddles)
    np.testing.assert_array_equal(a.confidence, b.confidence)
    perm = np.random.default_rng(0).permutation(len(V))
    inv = np.argsort(perm)
    c = find_critical_points(Mesh(V[inv], perm[F]))  # old vertex i is new vertex perm[i]
    assert c.saddles.size == a.saddles.size == 2
    assert c.raw_balance == a.raw_balance == c.euler_balance


# ------------------------------------------------------------------------------------ output and errors


def test_result_types_and_to_dict():
    V, F, loop = pants(HOLES[1], 0.004)
    m = Mesh(V, F)
    cp = find_critical_points(m)
    assert isinstance(cp, CriticalPoints)
    for arr in (cp.saddles, cp.multiplicity, cp.maxima, cp.minima, cp.cluster_id, cp.candidates.vertex):
        assert arr.dtype == np.int64
    assert cp.eps.shape == cp.field.shape == (m.n_vertices,)
    assert cp.cluster_id.shape == cp.candidates.vertex.shape
    with pytest.raises(ValueError):
        cp.saddles[0] = 1  # read-only
    d = cp.to_dict(m)
    json.dumps(d)
    assert set(d) == {"saddles", "maxima", "minima", "euler_balance", "boundary_balance", "balance",
                      "euler_characteristic"}
    assert d["euler_balance"] == d["balance"] == d["euler_characteristic"] == -2 and len(d["saddles"]) == 2
    assert d["boundary_balance"] == 0
    s0 = d["saddles"][0]
    assert set(s0) == {"vertex", "position", "multiplicity", "confidence"}
    assert s0["position"] == V[s0["vertex"]].tolist() and type(s0["vertex"]) is int


def test_field_errors():
    V, F = tube()
    m = Mesh(V, F)
    with pytest.raises(FieldError, match="one value per vertex"):
        find_critical_points(m, np.zeros(m.n_vertices - 1))
    with pytest.raises(FieldError, match="one value per vertex"):
        find_critical_points(m, np.zeros((m.n_vertices, 2)))
    bad = np.zeros(m.n_vertices)
    bad[[3, 9]] = [np.nan, np.inf]
    with pytest.raises(FieldError, match=r"2 non-finite values \(first vertices \[3, 9\]\)"):
        find_critical_points(m, bad)
    with pytest.raises(FieldError, match="numeric"):
        find_critical_points(m, np.array(["a"] * m.n_vertices))


def test_config_errors():
    V, F = tube()
    with pytest.raises(ConfigError):
        find_critical_points(Mesh(V, F), config={"persistence": 0.1})
    with pytest.raises(ConfigError):
        find_critical_points(Mesh(V, F), config=CriticalConfig(persistence=1.5))


# ------------------------------------------------------------------------------------ project shapes

@functools.lru_cache(maxsize=None)
def _shape(kind, items):
    return getattr(examples, kind)(**dict(items))


def shape(kind, **kw):
    """A cached :mod:`igl_slicer.examples` surface (each is built once per test session)."""
    return _shape(kind, tuple(sorted(kw.items())))


def shape_noise(V, F, amount, seed, mode):
    """Gaussian vertex noise of ``amount`` mean edge lengths, along the normals or in the tangent planes."""
    m = Mesh(V, F)
    rng = np.random.default_rng(seed)
    N = m.vertex_normals
    if mode == "normal":
        step = rng.normal(0.0, amount * m.mean_edge_length, len(V))[:, None] * N
    else:
        step = rng.normal(0.0, amount * m.mean_edge_length, V.shape)
        step -= np.sum(step * N, axis=1, keepdims=True) * N
    return V + step


#: (generator, arguments, expected saddles); no interior extrema are expected on any of them
SHAPES = [
    ("tube", {"irregular": True, "seed": 0}, 0),
    ("tube", {"irregular": True, "seed": 1, "tilt_lower_deg": 20.0}, 0),
    ("branch", {"target_vertices": 2500, "seed": 0}, 1),
    ("branch", {"target_vertices": 2500, "seed": 1, "tilt_lower_deg": 15.0, "tilt_upper_deg": -10.0}, 1),
    ("ladder", {"k_rungs": 1, "target_vertices": 2500}, 2),
    ("ladder", {"k_rungs": 2, "target_vertices": 3500, "seed": 1}, 4),
    ("ladder", {"k_rungs": 4, "height": 1000.0, "target_vertices": 6000, "seed": 2}, 8),
    ("truss_segment", {"genus": 2, "target_vertices": 4000, "seed": 0}, 6),
    ("truss_segment", {"genus": 3, "target_vertices": 4000, "seed": 1}, 8),
    ("truss_segment", {"genus": 3, "target_vertices": 12000, "seed": 1}, 8),
    ("truss_segment", {"genus": 6, "target_vertices": 8000, "seed": 3, "stagger": 40.0}, 14),
    ("truss_segment", {"genus": 10, "target_vertices": 12000, "seed": 2, "tilt_upper_deg": 10.0}, 22),
]


def _id(case):
    kind, kw, _ = case
    return kind + "-" + "-".join(f"{k}={v}" for k, v in kw.items())


@pytest.mark.parametrize("case", SHAPES, ids=[_id(c) for c in SHAPES])
def test_shapes_balance_and_counts_with_noise(case):
    """Raw and refined balance == chi on every shape, clean and with 1-5 % normal or tangential noise;
    the refined saddle count is the noise-free one (-chi: no extrema, simple saddles)."""
    kind, kw, expected = case
    sh = shape(kind, **kw)
    m0 = Mesh(sh.V, sh.F)
    chi = 2 - 2 * sh.genus - sh.n_lower - sh.n_upper
    assert m0.euler_characteristic == chi and expected == -chi
    clean = find_critical_points(m0)
    assert_balanced(clean, chi, m0, transversal=True)
    assert clean.saddles.size == expected and set(clean.multiplicity.tolist()) <= {1}
    assert clean.maxima.size == clean.minima.size == 0
    for amount, mode, seed in [(0.01, "normal", 0), (0.03, "tangential", 1), (0.05, "normal", 2), (0.05, "tangential", 3)]:
        m = Mesh(shape_noise(sh.V, sh.F, amount, seed, mode), sh.F)
        cp = find_critical_points(m)
        assert_balanced(cp, chi, m, transversal=True)
        assert cp.saddles.size == expected, (amount, mode)
        assert cp.maxima.size == cp.minima.size == 0


def test_branch_saddle_is_at_the_crotch():
    sh = shape("branch", target_vertices=2500, seed=0)
    cp = find_critical_points(Mesh(sh.V, sh.F))
    (s,) = cp.saddles
    x, y, z = sh.V[s]
    height, radius = 600.0, 40.0  # the generator's defaults
    # between the arms, in their plane (x-z, up to the 4 deg jitter), above the trunk's junction
    assert abs(x) < 0.5 * radius and abs(y) < 0.5 * radius
    assert 0.35 * height < z < 0.65 * height
    # the highest vertex of the lower part: the crotch is where the sublevel sets split
    above = sh.V[:, 2] > z
    _, labels = csgraph.connected_components(Mesh(sh.V, sh.F).edge_graph[above][:, above], directed=False)
    assert labels.max() + 1 == 2


def test_ladder_saddles_lie_on_the_rungs():
    k = 3
    sh = shape("ladder", k_rungs=k, target_vertices=4000, seed=0)
    cp = find_critical_points(Mesh(sh.V, sh.F))
    assert cp.saddles.size == 2 * k
    P = sh.V[cp.saddles][np.argsort(sh.V[cp.saddles, 2])]
    spacing, radius = 200.0, 30.0  # the generator's defaults
    # in the ladder's plane, between the posts (on the rungs' junction fillets, not on the posts)
    assert np.all(np.abs(P[:, 1]) < 0.5 * radius)
    assert np.all(np.abs(P[:, 0]) < spacing / 2 - 0.5 * radius)
    # one saddle at each end of every rung: consecutive pairs by height sit at opposite posts
    assert np.all(np.sign(P[0::2, 0]) == -np.sign(P[1::2, 0]))


# ------------------------------------------------------------------------ loops at mid-height (issue 12)


@functools.lru_cache(maxsize=None)
def _part(name):
    return {
        "t_pipe": examples.t_pipe,
        "flanged_tube": examples.flanged_tube,
        "drooping_branch": examples.drooping_branch,
        "branch": lambda: examples.branch(target_vertices=3000),
        "ladder": lambda: examples.ladder(k_rungs=2, target_vertices=2500),
        "truss_tilted_staggered": lambda: examples.truss_segment(
            genus=3, target_vertices=6000, tilt_lower_deg=10.0, tilt_upper_deg=-8.0, stagger=80.0),
        "truss_staggered_300": lambda: examples.truss_segment(genus=2, target_vertices=5000, stagger=300.0),
        "tube_tilted": lambda: examples.tube(n_around=32, height=200.0, tilt_lower_deg=25.0, tilt_upper_deg=-20.0),
    }[name]()


PARTS = ["t_pipe", "flanged_tube", "drooping_branch", "branch", "ladder", "truss_tilted_staggered",
         "truss_staggered_300", "tube_tilted"]


@pytest.mark.parametrize("name", PARTS)
def test_balance_equals_chi_with_the_classified_interfaces(name):
    s = _part(name)
    m = Mesh(s.V, s.F)
    b = classify_boundaries(m)
    cp = find_critical_points(m, interfaces=interface_vertices(m, b))
    chi = m.euler_characteristic
    assert cp.euler_balance == cp.balance == chi and cp.refined_boundary_index == 0 and cp.balanced
    assert all(cp.loop_term(loop.vertices) == 0 for loop in b.loops)
    # without them the boundary critical points are counted, so the total still balances
    plain = find_critical_points(m)
    assert plain.balance == chi
    assert plain.euler_balance + sum(plain.loop_term(lp) for lp in m.boundary_loops) == chi


def test_t_pipe_outlet_rim_carries_the_missing_saddle():
    # the saddle under a horizontal outlet slides along its flat bottom line onto the rim: a boundary
    # saddle, so the interior count alone misses the topology (the "balance breaks silently")
    s = _part("t_pipe")
    m = Mesh(s.V, s.F)
    b = classify_boundaries(m)
    plain = find_critical_points(m)
    assert plain.euler_balance == 0 != m.euler_characteristic == -1 and not plain.balanced
    assert plain.loop_term(b.loop(1).vertices) == -1  # the outlet rim
    assert plain.loop_term(b.loop(0).vertices) == plain.loop_term(b.loop(2).vertices) == 0
    # oriented like the slicing field (the outlet rim is an upper loop) one interior saddle remains,
    # where the two sides of the outlet meet above it
    cp = find_critical_points(m, interfaces=interface_vertices(m, b))
    assert cp.saddles.size == 1 and cp.multiplicity.tolist() == [1]
    x, _, z = m.V[cp.saddles[0]]
    assert z > 200.0 and x > 30.0  # above the outlet axis (z = 200), out on the outlet


def test_flanged_tube_genus_one_three_loops():
    s = _part("flanged_tube")
    m = Mesh(s.V, s.F)
    assert m.euler_characteristic == -3 and m.genus == 1
    cp = find_critical_points(m, interfaces=interface_vertices(m, classify_boundaries(m)))
    assert cp.euler_balance == -3 and int(cp.multiplicity.sum()) - cp.maxima.size - cp.minima.size == 3


def test_interfaces_argument_is_checked():
    s = _part("t_pipe")
    m = Mesh(s.V, s.F)
    with pytest.raises(FieldError, match="one entry per vertex"):
        find_critical_points(m, interfaces=np.zeros(3))


def test_describe_mesh_reports_balance_and_loop_terms():
    from igl_slicer.slicer import describe_mesh

    s = _part("t_pipe")
    m = Mesh(s.V, s.F)
    info = describe_mesh(m)
    cp = info["critical_points"]
    assert cp["euler_balance"] == cp["balance"] == cp["euler_characteristic"] == -1 and cp["boundary_balance"] == 0
    assert [loop["boundary_term"] for loop in info["loops"]] == [0, 0, 0] and info["warnings"] == []
    # given critical points computed without the interfaces, both numbers are reported
    plain = describe_mesh(m, classify_boundaries(m), find_critical_points(m))
    assert [loop["boundary_term"] for loop in plain["loops"]] == [0, -1, 0]
    assert plain["critical_points"]["euler_balance"] == 0 and plain["critical_points"]["boundary_balance"] == -1
    assert plain["warnings"] == []  # interior + boundary always give chi: a fact, not a warning


@pytest.mark.parametrize("s", [2, 3, 50, 700, DENSE_PAIRS_MAX + 300])
def test_points_with_a_neighbour_match_the_kd_tree(s):
    """The all-pairs test (few saddles) and the kd-tree (many) find the same points, ties at r included."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(s)
    # quarter-integer coordinates: every squared distance is exact, so pairs at exactly r are ties
    X = rng.integers(-4 * s ** (1 / 3), 4 * s ** (1 / 3), size=(s, 3)) / 4.0
    X[1] = X[0]  # coincident points are neighbours
    r = 1.0
    expected = np.unique(cKDTree(X).query_pairs(r, output_type="ndarray"))
    assert 0 < expected.size < s or s == 2
    np.testing.assert_array_equal(_with_neighbour(X, r), expected)
    assert _with_neighbour(X[:1], r).size == 0

"""Tests of the parametric test geometry (igl_slicer.examples): topology, exact cuts, orientation."""

from __future__ import annotations

import math

import igl
import numpy as np
import pytest

from igl_slicer import examples
from igl_slicer.errors import ConfigError, SlicerInputError
from igl_slicer.examples import branch, ladder, truss_segment, tube

# ------------------------------------------------------------------------------------------------
# independent checks (not examples.check_shape, which the generators already run)


def boundary_loops(F):
    return [np.asarray(lp, np.int64) for lp in igl.boundary_loop_all(F)]


def assert_clean(s: examples.Shape):
    """Manifold, one component, consistent orientation, declared topology, outward normals."""
    V, F = s.V, s.F
    assert V.dtype == np.float64 and V.ndim == 2 and V.shape[1] == 3
    assert F.dtype == np.int64 and F.ndim == 2 and F.shape[1] == 3
    assert np.all(np.isfinite(V))
    assert F.min() == 0 and F.max() == len(V) - 1
    assert np.unique(F).size == len(V), "unreferenced vertices"
    assert np.all((F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2]))
    assert igl.is_edge_manifold(F)[0]
    assert np.all(igl.is_vertex_manifold(F))
    assert igl.connected_components(igl.adjacency_matrix(F))[0] == 1
    # consistent orientation: every directed half-edge occurs once
    H = np.stack([F, np.roll(F, -1, axis=1)], -1).reshape(-1, 2)
    assert len(np.unique(H, axis=0)) == len(H)
    loops = boundary_loops(F)
    assert len(loops) == s.n_lower + s.n_upper
    n_edges = len(igl.edges(F))
    chi = len(V) - n_edges + len(F)
    assert chi == igl.euler_characteristic(F)
    assert chi == 2 - 2 * s.genus - (s.n_lower + s.n_upper)
    assert examples.enclosed_volume(V, F) > 0
    # no degenerate triangles
    assert igl.doublearea(V, F).min() > 0


def plane_distance(P, point, normal):
    return np.abs((P - np.asarray(point)) @ np.asarray(normal))


def tilt_normal(deg):
    t = math.radians(deg)
    return np.array([0.0, -math.sin(t), math.cos(t)])


def assert_loops_on_planes(s, lower_planes, upper_planes):
    """Each loop lies exactly (1e-9 mm) on the plane of the port nearest its centre."""
    loops = boundary_loops(s.F)
    planes = [(p, n, False) for p, n in lower_planes] + [(p, n, True) for p, n in upper_planes]
    used = []
    for lp in loops:
        P = s.V[lp]
        k = int(np.argmin([np.linalg.norm(P.mean(0) - p) for p, _, _ in planes]))
        used.append(k)
        assert plane_distance(P, planes[k][0], planes[k][1]).max() < 1e-9
    assert sorted(used) == list(range(len(planes))), "every cut has exactly one loop"
    n_low = sum(not planes[k][2] for k in used)
    assert n_low == s.n_lower


def critical_points(V, F):
    """Interior critical vertices of the height z (ties broken by index).

    Returns the interior extrema (no sign change around the one-ring) and the total saddle
    multiplicity (sign changes / 2 - 1, summed).
    """
    n = len(V)
    rank = np.empty(n, np.int64)
    rank[np.lexsort((np.arange(n), V[:, 2]))] = np.arange(n)
    changes = np.zeros(n, np.int64)
    for c in range(3):
        v, a, b = F[:, c], F[:, (c + 1) % 3], F[:, (c + 2) % 3]
        flip = (rank[a] > rank[v]) != (rank[b] > rank[v])
        changes += np.bincount(v, flip, minlength=n).astype(np.int64)
    interior = np.ones(n, bool)
    interior[np.concatenate(boundary_loops(F))] = False
    extrema = np.flatnonzero(interior & (changes == 0))
    saddles = np.flatnonzero(interior & (changes >= 4))
    return extrema, saddles, int((changes[saddles] // 2 - 1).sum())


def outward_near(V, F, mask_fn, axis_point_fn):
    """Fraction of faces selected by ``mask_fn(centroid)`` whose normal points away from the axis."""
    C = V[F].mean(1)
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    m = mask_fn(C)
    assert m.sum() > 10
    radial = C[m] - axis_point_fn(C[m])
    return float(np.mean(np.einsum("ij,ij->i", N[m], radial) > 0))


# ------------------------------------------------------------------------------------------------
# tube


def test_tube_analytic_facts():
    s = tube(radius=50.0, height=300.0, n_around=32, n_along=12)
    assert_clean(s)
    assert (s.genus, s.n_lower, s.n_upper) == (0, 1, 1)
    assert s.V.shape == (13 * 32, 3) and s.F.shape == (2 * 12 * 32, 3)
    np.testing.assert_allclose(np.hypot(s.V[:, 0], s.V[:, 1]), 50.0, rtol=0, atol=1e-12)
    loops = boundary_loops(s.F)
    z = sorted(s.V[lp, 2].max() for lp in loops)
    for lp in loops:
        assert np.ptp(s.V[lp, 2]) == 0.0 and len(lp) == 32
    assert z == [0.0, 300.0]
    assert s.V[:, 2].min() == 0.0 and s.V[:, 2].max() == 300.0
    # outward: every face normal points away from the z axis
    C = s.V[s.F].mean(1)
    C[:, 2] = 0.0
    assert outward_near(s.V, s.F, lambda c: np.ones(len(c), bool), lambda c: c * [0, 0, 1]) == 1.0


def test_enclosed_volume_and_check_shape_detect_flips():
    s = tube(radius=30.0, height=100.0, n_around=20, n_along=5)
    prism = 0.5 * 20 * 30.0**2 * math.sin(2 * math.pi / 20) * 100.0  # capped 20-gon prism
    assert examples.enclosed_volume(s.V, s.F) == pytest.approx(prism, rel=1e-12)
    flipped = s._replace(F=s.F[:, ::-1].copy())
    assert examples.enclosed_volume(flipped.V, flipped.F) == pytest.approx(-prism, rel=1e-12)
    with pytest.raises(RuntimeError, match="inward"):
        examples.check_shape(flipped)
    with pytest.raises(RuntimeError, match="chi"):
        examples.check_shape(s._replace(genus=1))
    with pytest.raises(RuntimeError, match="off every cut plane"):
        examples.check_shape(s, [((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))])


def test_tube_default_rows_are_square():
    s = tube(radius=50.0, height=300.0, n_around=48)
    n_along = len(s.V) // 48 - 1
    assert n_along == round(300.0 / (2 * math.pi * 50.0 / 48))


@pytest.mark.parametrize("tl,tu", [(20.0, 0.0), (0.0, -25.0), (15.0, 30.0)])
@pytest.mark.parametrize("irregular", [False, True])
def test_tube_tilted_cuts_exact(tl, tu, irregular):
    s = tube(radius=40.0, height=250.0, n_around=40, tilt_lower_deg=tl, tilt_upper_deg=tu, irregular=irregular, seed=3)
    assert_clean(s)
    np.testing.assert_allclose(np.hypot(s.V[:, 0], s.V[:, 1]), 40.0, rtol=0, atol=1e-12)
    assert_loops_on_planes(s, [((0, 0, 0), tilt_normal(tl))], [((0, 0, 250.0), tilt_normal(tu))])
    # tilted loops are really tilted: their z spread is 2 r tan(tilt) (up to the ring sampling)
    for lp in boundary_loops(s.F):
        top = s.V[lp, 2].mean() > 125
        tilt = tu if top else tl
        assert np.ptp(s.V[lp, 2]) == pytest.approx(2 * 40.0 * abs(math.tan(math.radians(tilt))), rel=0.02, abs=1e-9)


def test_tube_irregular_is_irregular_but_planar():
    reg = tube(n_around=24, n_along=10)
    irr = tube(n_around=24, n_along=10, irregular=True, seed=1)
    assert_clean(irr)
    np.testing.assert_allclose(np.hypot(irr.V[:, 0], irr.V[:, 1]), 50.0, rtol=0, atol=1e-12)
    rings = irr.V[:, 2].reshape(11, 24)
    assert np.all(np.ptp(rings, axis=1) == 0.0), "rings stay planar (horizontal without tilt)"
    assert np.unique(rings[:, 0]).size == 11 and not np.allclose(np.diff(rings[:, 0]), 30.0)
    # diagonals flipped: some triangles differ from the regular pattern
    assert not np.array_equal(np.sort(irr.F, axis=1), np.sort(reg.F, axis=1))
    # non-Delaunay edges exist: some cotangent weights are negative
    L = igl.cotmatrix(irr.V, irr.F).tocoo()
    off = L.row != L.col
    assert np.sum(L.data[off] < -1e-12) > 0
    Lr = igl.cotmatrix(reg.V, reg.F).tocoo()
    assert np.sum(Lr.data[Lr.row != Lr.col] < -1e-9) == 0


def test_tube_deterministic():
    a = tube(irregular=True, seed=7)
    b = tube(irregular=True, seed=7)
    c = tube(irregular=True, seed=8)
    assert np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F)
    assert not np.array_equal(a.V, c.V)


@pytest.mark.parametrize(
    "kw",
    [
        dict(radius=0.0),
        dict(height=-1.0),
        dict(n_around=2),
        dict(n_along=0),
        dict(n_around=12.5),
        dict(tilt_lower_deg=85.0),
        dict(radius=100.0, height=50.0, tilt_lower_deg=30.0),
    ],
)
def test_tube_bad_parameters(kw):
    with pytest.raises(ConfigError):
        tube(**kw)


# ------------------------------------------------------------------------------------------------
# cylinder grid


def cylinder_facts(c, n_around, n_rings, radius):
    """Counts, vertex layout, surface, boundary and orientation of a cylinder grid."""
    V, F, z, theta = c
    assert V.shape == (n_rings * n_around, 3) and V.dtype == np.float64
    assert F.shape == (2 * (n_rings - 1) * n_around, 3) and F.dtype == np.int64
    np.testing.assert_allclose(np.hypot(V[:, 0], V[:, 1]), radius, rtol=1e-12)
    np.testing.assert_array_equal(V[:, 2], z)
    np.testing.assert_allclose(V[:, 0], radius * np.cos(theta), rtol=0, atol=1e-12 * radius)
    np.testing.assert_allclose(V[:, 1], radius * np.sin(theta), rtol=0, atol=1e-12 * radius)
    ring = np.arange(len(V)) // n_around
    assert np.all(z[ring == 0] == 0.0)
    assert np.ptp(z[ring == n_rings - 1]) == 0.0
    assert igl.is_edge_manifold(F)[0] and igl.euler_characteristic(F) == 0
    loops = boundary_loops(F)
    assert sorted(int(ring[lp[0]]) for lp in loops) == [0, n_rings - 1]
    assert all(np.ptp(ring[lp]) == 0 and len(lp) == n_around for lp in loops)
    assert examples.enclosed_volume(V, F) > 0
    assert igl.doublearea(V, F).min() > 0


def test_cylinder_regular_grid():
    c = examples.cylinder(n_around=12, n_rings=5, radius=2.0)
    cylinder_facts(c, 12, 5, 2.0)
    dth = 2 * math.pi / 12
    j, i = np.divmod(np.arange(60), 12)
    np.testing.assert_allclose(c.theta, i * dth, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c.z, j * 2.0 * dth, rtol=1e-15)  # square cells: dz = radius * dtheta
    # default diagonal: (a, b, d), (a, d, c) for every quad
    a = (j[:48] * 12 + i[:48])
    b = j[:48] * 12 + (i[:48] + 1) % 12
    np.testing.assert_array_equal(c.F[:48], np.column_stack([a, b, b + 12]))
    np.testing.assert_array_equal(c.F[48:], np.column_stack([a, b + 12, a + 12]))


def test_cylinder_height():
    c = examples.cylinder(8, 4, height=1.0)
    cylinder_facts(c, 8, 4, 1.0)
    np.testing.assert_allclose(np.unique(c.z), [0.0, 1 / 3, 2 / 3, 1.0], rtol=1e-15)


def test_cylinder_irregular():
    c = examples.cylinder(40, 21, irregular=True, seed=7)
    cylinder_facts(c, 40, 21, 1.0)
    reg = examples.cylinder(40, 21)
    dth = 2 * math.pi / 40
    assert 0 < np.abs(c.theta - reg.theta).max() <= 0.25 * dth
    inner = (np.arange(len(c.z)) // 40 > 0) & (np.arange(len(c.z)) // 40 < 20)
    assert 0 < np.abs(c.z - reg.z)[inner].max() <= 0.25 * dth
    np.testing.assert_array_equal(c.z[~inner], reg.z[~inner])  # end rings stay at their heights
    flipped = (np.sort(c.F, axis=1) != np.sort(reg.F, axis=1)).any(axis=1).mean()
    assert 0.3 < flipped < 0.7
    again = examples.cylinder(40, 21, irregular=True, seed=7)
    other = examples.cylinder(40, 21, irregular=True, seed=8)
    assert all(np.array_equal(x, y) for x, y in zip(c, again))
    assert not np.array_equal(c.V, other.V)


@pytest.mark.parametrize(
    "kw", [dict(n_around=2), dict(n_rings=1), dict(radius=0.0), dict(height=-1.0), dict(n_around=8.0)]
)
def test_cylinder_bad_parameters(kw):
    with pytest.raises(ConfigError):
        examples.cylinder(**kw)


# ------------------------------------------------------------------------------------------------
# truss segment

TRUSS_N = 3000


def truss_planes(height=1000.0, width=400.0, tl=0.0, tu=0.0, stagger=0.0):
    lo = [((x, 0.0, 0.0), tilt_normal(tl)) for x in (-width / 2, width / 2)]
    up = [((-width / 2, 0.0, height), tilt_normal(tu)), ((width / 2, 0.0, height - stagger), tilt_normal(tu))]
    return lo, up


@pytest.mark.parametrize("genus", range(2, 11))
def test_truss_topology_every_genus(genus):
    s = truss_segment(genus=genus, target_vertices=TRUSS_N, stagger=40.0, seed=genus)
    assert (s.genus, s.n_lower, s.n_upper) == (genus, 2, 2)
    assert_clean(s)
    assert_loops_on_planes(s, *truss_planes(stagger=40.0))
    # Morse: interior extrema minus saddles (with multiplicity) of z is chi (cuts are level sets)
    extrema, _, saddles = critical_points(s.V, s.F)
    assert len(extrema) - saddles == 2 - 2 * genus - 4


@pytest.mark.parametrize(
    "genus,tl,tu,stagger,seed",
    [(3, 20.0, -15.0, 100.0, 1), (6, 10.0, 12.0, 60.0, 2), (8, -15.0, 10.0, -50.0, 1), (10, 10.0, -10.0, 40.0, 2)],
)
def test_truss_tilted_and_staggered(genus, tl, tu, stagger, seed):
    s = truss_segment(
        genus=genus, target_vertices=TRUSS_N, tilt_lower_deg=tl, tilt_upper_deg=tu, stagger=stagger, seed=seed
    )
    assert (s.genus, s.n_lower, s.n_upper) == (genus, 2, 2)
    assert_clean(s)
    lo, up = truss_planes(tl=tl, tu=tu, stagger=stagger)
    assert_loops_on_planes(s, lo, up)
    # the two upper loops are on distinct, parallel planes: non-coplanar interfaces
    loops = [lp for lp in boundary_loops(s.F) if s.V[lp, 2].mean() > 500]
    d = [(s.V[lp] - up[0][0]) @ up[0][1] for lp in loops]
    assert sorted(abs(x.mean()) for x in d)[1] > 0.5 * abs(stagger) * math.cos(math.radians(tu))


def test_truss_outward_and_geometry():
    s = truss_segment(genus=4, target_vertices=TRUSS_N)
    # faces on the clean chord ends (below the first strut) point away from the chord axis
    for x in (-200.0, 200.0):
        frac = outward_near(
            s.V,
            s.F,
            lambda c, x=x: (np.abs(c[:, 0] - x) < 60) & (c[:, 2] < 40),
            lambda c, x=x: np.stack([np.full(len(c), x), np.zeros(len(c)), c[:, 2]], 1),
        )
        assert frac == 1.0
    # chords 80 mm across, about 1 m tall, 400 mm between chord axes
    lo, hi = s.V.min(0), s.V.max(0)
    assert lo[2] == pytest.approx(0.0, abs=1e-9) and hi[2] == pytest.approx(1000.0, abs=1e-9)
    assert hi[0] - lo[0] == pytest.approx(480.0, abs=0.5), "no fillet bulge on the chords' outer sides"
    assert 80.0 <= hi[1] - lo[1] <= 96.0, "junction fillets thicken the 80 mm truss a little"

    ends = s.V[s.V[:, 2] < 30]
    r = np.hypot(np.abs(ends[:, 0]) - 200.0, ends[:, 1])
    np.testing.assert_allclose(r, 40.0, atol=0.05)


@pytest.mark.parametrize("target", [2500, 12000])
def test_truss_resolution(target):
    s = truss_segment(genus=5, target_vertices=target, seed=1)
    assert 0.75 * target <= len(s.V) <= 1.25 * target


def min_angles(V, F):
    """Smallest interior angle of each triangle (degrees)."""
    L = igl.edge_lengths(V, F)
    a, b, c = L[:, 0], L[:, 1], L[:, 2]
    A = np.degrees(np.arccos(np.clip((b * b + c * c - a * a) / (2 * b * c), -1, 1)))
    B = np.degrees(np.arccos(np.clip((a * a + c * c - b * b) / (2 * a * c), -1, 1)))
    return np.minimum(np.minimum(A, B), 180.0 - A - B)


@pytest.mark.parametrize("target", [3000, 40000])  # 40k: remeshed at 10k, then one subdivision
def test_truss_quality_and_subdivided_resolution(target):
    s = truss_segment(genus=6, target_vertices=target, tilt_lower_deg=8.0, tilt_upper_deg=-12.0, stagger=60.0)
    assert_clean(s)
    assert_loops_on_planes(s, *truss_planes(tl=8.0, tu=-12.0, stagger=60.0))
    assert 0.75 * target <= len(s.V) <= 1.25 * target
    ang = min_angles(s.V, s.F)
    assert ang.min() > 5.0 and np.percentile(ang, 1) > 25.0 and ang.mean() > 45.0
    # near-uniform edges: the longest edge is within a small factor of the mean
    L = igl.edge_lengths(s.V, s.F)
    assert L.max() < 3.0 * L.mean()


def test_truss_deterministic_and_seeded():
    a = truss_segment(genus=5, target_vertices=2500, stagger=30.0, seed=4)
    b = truss_segment(genus=5, target_vertices=2500, stagger=30.0, seed=4)
    c = truss_segment(genus=5, target_vertices=2500, stagger=30.0, seed=5)
    assert np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F)
    assert a.V.shape != c.V.shape or not np.array_equal(a.V, c.V)


@pytest.mark.parametrize(
    "kw",
    [
        dict(genus=1),
        dict(genus=11),
        dict(genus=5.0),
        dict(target_vertices=500),
        dict(target_vertices=5_000_000),
        dict(tilt_upper_deg=45.0),
        dict(stagger=400.0),
        dict(member_diameter=-5.0),
        dict(genus=10, height=500.0),  # cells do not fit
        dict(width=100.0),  # chords overlap
    ],
)
def test_truss_bad_parameters(kw):
    with pytest.raises(ConfigError) as err:
        truss_segment(**kw)
    assert isinstance(err.value, SlicerInputError) and isinstance(err.value, ValueError)


# ------------------------------------------------------------------------------------------------
# branch and ladder


@pytest.mark.parametrize("seed", [0, 1])
def test_branch_one_saddle_at_crotch(seed):
    s = branch(target_vertices=3000, seed=seed)
    assert (s.genus, s.n_lower, s.n_upper) == (0, 1, 2)
    assert_clean(s)
    loops = boundary_loops(s.F)
    for lp in loops:
        z = s.V[lp, 2]
        assert np.all(z == 0.0) or np.all(z == 600.0)
    extrema, saddles, mult = critical_points(s.V, s.F)
    assert len(extrema) == 0 and mult == 1
    p = s.V[saddles[0]]
    assert abs(p[0]) < 15 and abs(p[1]) < 15 and 210 < p[2] < 390, "saddle at the crotch"
    frac = outward_near(s.V, s.F, lambda c: c[:, 2] < 100, lambda c: c * [0, 0, 1])
    assert frac == 1.0


def test_branch_tilted():
    s = branch(target_vertices=3000, tilt_lower_deg=20.0, tilt_upper_deg=-10.0)
    assert_clean(s)
    lo = s.V[boundary_loops(s.F)[0]]
    planes_up = [((x, 0.0, 600.0), tilt_normal(-10.0)) for x in (-1.0, 1.0)]
    assert_loops_on_planes(s, [((0, 0, 0), tilt_normal(20.0))], planes_up)
    assert lo.shape[0] > 10


@pytest.mark.parametrize("k", [1, 2, 4])
def test_ladder_topology_and_saddles(k):
    s = ladder(k_rungs=k, target_vertices=3000, seed=k)
    assert (s.genus, s.n_lower, s.n_upper) == (k - 1, 2, 2)
    assert_clean(s)
    extrema, _, mult = critical_points(s.V, s.F)
    assert len(extrema) == 0 and mult == 2 * k, "two isolated saddles per inclined rung"
    top = s.V[:, 2].max()
    for lp in boundary_loops(s.F):
        z = s.V[lp, 2]
        assert np.all(z == 0.0) or np.all(z == top)


def test_ladder_tilted_and_deterministic():
    kw = dict(k_rungs=3, height=700.0, target_vertices=2500, tilt_lower_deg=-15.0, tilt_upper_deg=25.0, seed=2)
    a, b = ladder(**kw), ladder(**kw)
    assert np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F)
    assert_clean(a)
    h = 700.0
    lo = [((x, 0, 0), tilt_normal(-15.0)) for x in (-100.0, 100.0)]
    up = [((x, 0, h), tilt_normal(25.0)) for x in (-100.0, 100.0)]
    assert_loops_on_planes(a, lo, up)


@pytest.mark.parametrize(
    "fn,kw",
    [
        (branch, dict(spread_deg=5.0)),
        (branch, dict(spread_deg=15.0)),  # arms would touch at this height
        (branch, dict(height=100.0)),
        (ladder, dict(k_rungs=0)),
        (ladder, dict(incline_deg=0.0)),  # horizontal rungs: degenerate critical circles
        (ladder, dict(k_rungs=8, height=600.0)),
        (ladder, dict(rung_radius=40.0)),
        (ladder, dict(spacing=50.0)),
    ],
)
def test_branch_ladder_bad_parameters(fn, kw):
    with pytest.raises(ConfigError):
        fn(**kw)


# ------------------------------------------------------------------------------------------------
# shipped example


def test_shipped_example_truss():
    from pathlib import Path

    path = Path(examples.__file__).parent / "data" / "example_truss.npz"
    assert examples.example_path() == path
    assert path.stat().st_size < 1.5e6
    d = np.load(path)
    V, F = d["V"], d["F"]
    assert V.dtype == np.float64 and F.dtype == np.int32 and str(d["units"]) == "mm"
    assert 10_000 <= len(V) <= 30_000
    genus = int(d["genus"])
    assert genus >= 5
    s = examples.Shape(V, F.astype(np.int64), genus, int(d["n_lower"]), int(d["n_upper"]))
    assert (s.n_lower, s.n_upper) == (2, 2)
    assert_clean(s)
    # non-coplanar interfaces: every loop is planar, no two upper loops share a plane, and
    # the lower interface is tilted
    loops = boundary_loops(s.F)
    fits = []
    for lp in loops:
        P = V[lp] - V[lp].mean(0)
        n = np.linalg.svd(P)[2][2]
        n = n * np.sign(n[2])
        assert np.abs(P @ n).max() < 1e-9
        fits.append((V[lp].mean(0), n))
    upper = [f for f in fits if f[0][2] > 500]
    lower = [f for f in fits if f[0][2] < 500]
    (c0, n0), (c1, _) = upper
    assert abs((c1 - c0) @ n0) > 10.0
    assert all(abs(n[2]) < math.cos(math.radians(3.0)) for _, n in lower)


def test_load_example_is_the_shipped_truss():
    mesh = examples.load_example()
    with np.load(examples.example_path()) as d:
        np.testing.assert_array_equal(mesh.V, d["V"])
        np.testing.assert_array_equal(mesh.F, d["F"])
        genus, loops = int(d["genus"]), int(d["n_lower"]) + int(d["n_upper"])
    assert mesh.units == "mm" and mesh.F.dtype == np.int64 and genus == 6
    assert igl.euler_characteristic(mesh.F) == 2 - 2 * genus - loops


# ------------------------------------------------------------------------------------------------
# parts with a loop at mid-height (issue 12)

NEW_SHAPES = {
    "t_pipe": (examples.t_pipe, 0),
    "flanged_tube": (examples.flanged_tube, 1),
    "drooping_branch": (examples.drooping_branch, 0),
}


@pytest.mark.parametrize("name", sorted(NEW_SHAPES))
def test_mid_height_shapes_topology_and_size(name):
    fn, genus = NEW_SHAPES[name]
    s = fn()
    assert_clean(s)
    examples.check_shape(s)
    assert (s.genus, s.n_lower, s.n_upper) == (genus, 1, 2)
    assert 2000 <= len(s.V) <= 5000
    loops = boundary_loops(s.F)
    z = sorted(float(s.V[lp, 2].mean()) for lp in loops)
    assert z[0] == pytest.approx(0.0, abs=1e-9)
    assert 0.2 * z[2] < z[1] < 0.8 * z[2]  # one loop in the middle of the build range
    assert np.all(s.V[np.concatenate(loops), 2] >= -1e-9)
    np.testing.assert_array_equal(fn().V, s.V)  # deterministic


def test_mid_height_shapes_cut_planes():
    s = examples.t_pipe(height=400.0, outlet_length=200.0)
    rim = [lp for lp in boundary_loops(s.F) if np.ptp(s.V[lp, 2]) > 1.0]
    assert len(rim) == 1 and np.abs(s.V[rim[0], 0] - 200.0).max() < 1e-9  # the vertical cut x = 200
    d = examples.drooping_branch(droop_deg=30.0, arm_length=260.0)
    n = np.array([-math.cos(math.radians(30.0)), 0.0, -math.sin(math.radians(30.0))])
    c = np.array([0.0, 0.0, 0.55 * 600.0]) + 260.0 * n
    dist = [plane_distance(d.V[lp], c, n).max() for lp in boundary_loops(d.F)]
    assert min(dist) < 1e-9  # the drooping rim lies on its perpendicular cut


@pytest.mark.parametrize(
    "fn, kw",
    [
        (examples.t_pipe, dict(outlet_radius=50.0)),
        (examples.t_pipe, dict(outlet_length=50.0)),
        (examples.t_pipe, dict(outlet_height=20.0)),
        (examples.flanged_tube, dict(height=100.0)),
        (examples.flanged_tube, dict(flange_reach=100.0)),
        (examples.drooping_branch, dict(droop_deg=60.0)),
        (examples.drooping_branch, dict(droop_deg=40.0, arm_length=900.0)),
        (examples.drooping_branch, dict(target_vertices=100)),
    ],
)
def test_mid_height_shapes_bad_parameters(fn, kw):
    with pytest.raises(ConfigError):
        fn(**kw)

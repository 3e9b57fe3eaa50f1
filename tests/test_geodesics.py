"""Geodesic backends against analytic distances on cylinders and spheres, plus the solver contract."""

import igl
import numpy as np
import pytest

from igl_slicer.config import GeodesicBackend
from igl_slicer.errors import ConfigError, GeodesicSourceError, MeshFormatError
from igl_slicer.examples import cylinder
from igl_slicer.geodesics import GeodesicSolver, make_solver
from igl_slicer.mesh import Mesh

BACKENDS = ["dijkstra", "heat", "exact"]

# Honest per-backend tolerances: mean relative error against the smooth-surface truth.
MEAN_TOL = {"dijkstra": 0.08, "heat": 0.02, "exact": 0.002}
# Symmetry |d(a,b) - d(b,a)| relative to d(a,b).
SYM_TOL = {"dijkstra": 1e-12, "heat": 0.03, "exact": 1e-6}


# --------------------------------------------------------------------------- analytic meshes
def icosphere(levels=3):
    """Unit icosphere (2 + 10 * 4^levels vertices)."""
    V, F = igl.icosahedron()
    for _ in range(levels):
        V, F = igl.upsample(V, F, 1)
        V = V / np.linalg.norm(V, axis=1, keepdims=True)
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int64)


def rel_err(d, ref, exclude):
    mask = np.ones(d.size, bool)
    mask[exclude] = False
    return np.abs(d[mask] - ref[mask]) / ref[mask]


@pytest.fixture(scope="module")
def regular(regular_cylinder):
    V, F, z, theta = regular_cylinder
    return Mesh(V, F), z, theta


@pytest.fixture(scope="module")
def irregular(irregular_cylinder):
    V, F, z, theta = irregular_cylinder
    return Mesh(V, F), z, theta


@pytest.fixture(scope="module")
def solvers(regular, irregular):
    return {
        (which, name): make_solver(mesh, name)
        for which, (mesh, _, _) in (("regular", regular), ("irregular", irregular))
        for name in BACKENDS
    }


# --------------------------------------------------------------------------- analytic accuracy
@pytest.mark.parametrize("which", ["regular", "irregular"])
@pytest.mark.parametrize("name", BACKENDS)
def test_distance_from_bottom_ring_is_height(request, solvers, which, name):
    mesh, z, _ = request.getfixturevalue(which)
    ring = np.flatnonzero(z == 0)
    d = solvers[which, name].distance(ring)
    assert d.shape == (mesh.n_vertices,) and d.dtype == np.float64
    err = rel_err(d, z, ring)
    assert err.mean() < MEAN_TOL[name]
    if which == "regular" and name != "dijkstra":
        # the regular prism is developable and every vertex sits above a ring vertex: d = z exactly
        assert err.max() < 1e-3
    if which == "regular" and name == "dijkstra":
        assert err.max() < 1e-12  # the shortest edge path is the vertical column


@pytest.mark.parametrize("name", BACKENDS)
def test_single_source_on_cylinder(solvers, regular, irregular, name):
    for which, (mesh, z, theta) in (("regular", regular), ("irregular", irregular)):
        src = int(np.argmin(np.abs(z - z.max() / 2) + np.abs(theta - 1.0)))
        dtheta = np.angle(np.exp(1j * (theta - theta[src])))
        ref = np.hypot(dtheta, z - z[src])  # r = 1: unrolled cylinder
        err = rel_err(solvers[which, name].distance(src), ref, [src])
        if which == "regular" and name == "dijkstra":
            # one diagonal direction only: paths along the other diagonal are staircases, up to
            # sqrt(2) = +41 % too long; graph distance is anisotropic on structured meshes
            assert 0.08 < err.mean() < 0.25 and err.max() < np.sqrt(2) - 1 + 1e-3
            continue
        assert err.mean() < MEAN_TOL[name], (which, err.mean())
        if which == "regular" and name == "exact":
            # polyhedral truth on the prism uses the chord 2 sin(pi/n) instead of the arc: < 1e-3
            assert err.max() < 1e-3


@pytest.mark.parametrize("name", BACKENDS)
def test_great_circle_distance_on_sphere(name):
    V, F = icosphere(4)
    mesh = Mesh(V, F)
    src = 7
    ref = np.arccos(np.clip(V @ V[src], -1.0, 1.0))
    err = rel_err(make_solver(mesh, name).distance([src]), ref, [src])
    # the subdivided icosahedron is a near-hexagonal lattice: edge paths are 8.5 % too long on average
    tol = 0.10 if name == "dijkstra" else MEAN_TOL[name]
    assert err.mean() < tol
    if name == "exact":
        assert err.max() < 2e-3  # the inscribed polyhedron is slightly shorter than the sphere


def test_backends_rank_as_documented(solvers, irregular):
    mesh, z, _ = irregular
    ring = np.flatnonzero(z == 0)
    mean = {name: rel_err(solvers["irregular", name].distance(ring), z, ring).mean() for name in BACKENDS}
    assert mean["exact"] < mean["heat"] < mean["dijkstra"]


# --------------------------------------------------------------------------- contract
@pytest.mark.parametrize("name", BACKENDS)
def test_zero_on_sources_and_positive_elsewhere(solvers, name):
    s = solvers["irregular", name]
    for src in ([0], [5, 400, 1000], np.arange(80)):
        d = s.distance(src)
        assert np.all(d[src] == 0.0)
        others = np.setdiff1d(np.arange(s.mesh.n_vertices), src)
        assert np.all(d[others] > 0) and np.all(np.isfinite(d))


@pytest.mark.parametrize("library", ["scipy", "igl", "potpourri3d"])
def test_heat_undershoot_next_to_the_sources_gets_the_straight_line_bound(irregular, library, monkeypatch):
    # the heat method undershoots next to a source set (on open lattices, at 0 or below at a few
    # vertices; clamped to 0 they tied with the sources and read as a spurious minimum at the loop).
    # Forced here on every library: the raw output is lowered by 1.5 mean edges
    from scipy.spatial import cKDTree

    from igl_slicer import geodesics

    mesh, z, _ = irregular
    ring = np.flatnonzero(z == 0)
    solver = make_solver(mesh, "heat", library=library)
    honest = solver.distance(ring)
    lower = 1.5 * mesh.mean_edge_length
    if library == "scipy":
        query = geodesics._ScipyHeat.query
        monkeypatch.setattr(geodesics._ScipyHeat, "query", lambda self, src: query(self, src) - lower)
    elif library == "igl":
        solve = geodesics.igl.heat_geodesics_solve
        monkeypatch.setattr(geodesics.igl, "heat_geodesics_solve", lambda data, src: np.asarray(solve(data, src)) - lower)
    else:
        import potpourri3d as pp3d

        multi = pp3d.MeshHeatMethodDistanceSolver.compute_distance_multisource
        monkeypatch.setattr(pp3d.MeshHeatMethodDistanceSolver, "compute_distance_multisource",
                            lambda self, src: np.asarray(multi(self, src)) - lower)
    d = solver.distance(ring)
    others = np.setdiff1d(np.arange(mesh.n_vertices), ring)
    assert np.all(d[ring] == 0.0) and np.all(d[others] > 0.0)
    hit = honest - lower <= 0.0
    hit[ring] = False
    assert hit.sum() >= 80  # the first ring above the sources, at least
    straight = cKDTree(mesh.V[ring]).query(mesh.V[hit])[0]
    assert np.array_equal(d[hit], straight)  # a lower bound of the distance to the sources ...
    assert np.all(straight <= make_solver(mesh, "dijkstra").distance(ring)[hit])  # (edge paths bound it above)
    keep = ~hit
    keep[ring] = False
    assert np.array_equal(d[keep], honest[keep] - lower)  # ... and every other vertex as the method gave it


@pytest.mark.parametrize("name", BACKENDS)
def test_multi_source_is_min_of_singles(solvers, name):
    s = solvers["irregular", name]
    src = [3, 777, 1500]
    multi = s.distance(src)
    singles = s.distances(src).min(axis=0)
    if name == "heat":
        # the heat method blends the fronts where they meet (smoothed minimum): close on average
        assert np.abs(multi - singles).mean() < 0.03 * singles.mean()
    else:
        np.testing.assert_allclose(multi, singles, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", BACKENDS)
def test_symmetry(solvers, name):
    s = solvers["irregular", name]
    pts = np.array([10, 600, 1234, 1600])
    D = s.distances(pts)[:, pts]
    off = ~np.eye(len(pts), dtype=bool)
    asym = np.abs(D - D.T)[off] / D[off]
    assert asym.max() < SYM_TOL[name]


@pytest.mark.parametrize("name", BACKENDS)
def test_batched_equals_looped(solvers, name):
    s = solvers["regular", name]
    sets = [[0], np.array([17]), [40, 900], 500, np.arange(48)]
    D = s.distances(sets)
    assert D.shape == (len(sets), s.mesh.n_vertices)
    for row, src in zip(D, sets):
        np.testing.assert_array_equal(row, s.distance(src))


def test_exact_pool_equals_serial(regular):
    mesh = regular[0]
    pooled = make_solver(mesh, "exact", workers=2, min_parallel_work=0)
    serial = make_solver(mesh, "exact", workers=1)
    sets = [[0], [300], [600, 601], [1100]]
    np.testing.assert_array_equal(pooled.distances(sets), serial.distances(sets))
    np.testing.assert_array_equal(pooled.distances(sets, max_distance=0.7), serial.distances(sets, max_distance=0.7))


@pytest.mark.parametrize("name", BACKENDS)
def test_truncation_contract(solvers, name):
    s = solvers["irregular", name]
    r = 0.6
    for src in ([700], [0, 30]):
        full = s.distance(src)
        cut = s.distance(src, max_distance=r)
        inside = full <= r
        assert 0 < inside.sum() < full.size  # the radius actually cuts the mesh
        np.testing.assert_allclose(cut[inside], full[inside], rtol=1e-12, atol=1e-12)
        assert np.all(np.isinf(cut[~inside]))
    rows = s.distances([[700], [0, 30]], max_distance=r)
    np.testing.assert_array_equal(rows[0], s.distance([700], max_distance=r))
    only_src = s.distance([700], max_distance=0.0)
    assert only_src[700] == 0 and np.isinf(np.delete(only_src, 700)).all()
    np.testing.assert_array_equal(s.distance([700], max_distance=np.inf), s.distance([700]))


def test_exact_truncation_uses_a_submesh_and_matches_full(irregular):
    mesh, z, _ = irregular
    s = make_solver(mesh, "exact")
    part = s._parts[0]
    src = np.array([800])
    sub = s._truncated(part, src, 0.5)
    assert sub is not None  # a small radius takes the sub-mesh path
    full = s.distance(src)
    inside = full <= 0.5
    np.testing.assert_allclose(sub[inside], full[inside], rtol=1e-12)
    assert np.all(sub[~inside] > 0.5)


# --------------------------------------------------------------------------- components
@pytest.mark.parametrize("name", BACKENDS)
def test_other_components_and_unused_vertices_are_unreachable(name):
    V1, F1, z1, _ = cylinder(16, 8)
    V2, F2, _, _ = cylinder(16, 8)
    V = np.vstack([V1, V2 + [5.0, 0, 0], [[9.0, 9.0, 9.0]]])  # last vertex in no face
    F = np.vstack([F1, F2 + len(V1)])
    s = make_solver(Mesh(V, F), name)
    n1 = len(V1)
    ring = np.flatnonzero(z1 == 0)
    d = s.distance(ring)
    assert np.all(np.isfinite(d[:n1])) and np.all(np.isinf(d[n1:]))
    np.testing.assert_allclose(d[:n1], make_solver(Mesh(V1, F1), name).distance(ring), rtol=1e-9, atol=1e-12)
    both = s.distance(np.concatenate([ring, ring + n1]))
    np.testing.assert_allclose(both[n1:-1], d[:n1], rtol=1e-9, atol=1e-12)  # same shape, same field
    lone = s.distance([len(V) - 1])
    assert lone[-1] == 0 and np.isinf(lone[:-1]).all()


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize(
    "bad, match",
    [
        ([], "no source"),
        ([0, 10**6], "outside"),
        ([-1], "outside"),
        ([0.5], "integers"),
        (np.array([1.0, 2.0]), "integers"),
        (np.array([True, False]), "boolean"),
        (np.array([[0, 1]]), "1-D"),
    ],
)
def test_bad_sources_raise_named_error(solvers, name, bad, match):
    s = solvers["regular", name]
    with pytest.raises(GeodesicSourceError, match=match):
        s.distance(bad)
    with pytest.raises(GeodesicSourceError, match="source set 1"):
        s.distances([[0], bad])


def test_bad_options_raise(regular):
    mesh = regular[0]
    with pytest.raises(ConfigError, match="not one of"):
        make_solver(mesh, "fast-marching")
    with pytest.raises(ConfigError, match="unknown option"):
        make_solver(mesh, "dijkstra", t_coef=2.0)
    with pytest.raises(ConfigError, match="t_coef"):
        make_solver(mesh, "heat", t_coef=-1.0)
    with pytest.raises(ConfigError, match="max_distance"):
        make_solver(mesh, "dijkstra").distance([0], max_distance=-1.0)
    with pytest.raises(MeshFormatError, match="Mesh"):
        make_solver((mesh.V, mesh.F), "heat")


def test_factory_accepts_enum_and_options(regular):
    mesh, z, _ = regular
    for backend in GeodesicBackend:
        s = make_solver(mesh, backend)
        assert isinstance(s, GeodesicSolver) and s.name == backend.value and s.mesh is mesh
    ring = np.flatnonzero(z == 0)
    pp = make_solver(mesh, "heat", library="potpourri3d")
    err = rel_err(pp.distance(ring), z, ring)
    assert err.mean() < MEAN_TOL["heat"]


def test_distances_scale_with_the_mesh(irregular):
    mesh = irregular[0]
    scaled = Mesh(mesh.V * 10.0, mesh.F, units="cm")
    for name in BACKENDS:
        a = make_solver(mesh, name).distance([100])
        b = make_solver(scaled, name).distance([100])
        np.testing.assert_allclose(b, 10.0 * a, rtol=1e-6, atol=1e-9)


def test_empty_batch(solvers):
    out = solvers["regular", "heat"].distances([])
    assert out.shape == (0, solvers["regular", "heat"].mesh.n_vertices)


# --------------------------------------------------------------------------- per-set radii
@pytest.mark.parametrize("name", BACKENDS)
def test_per_set_max_distance_matches_single_queries(solvers, name):
    s = solvers["irregular", name]
    sets = [[700], [0, 30], [1500], [700]]
    radii = [0.3, 0.6, None, np.inf]
    D = s.distances(sets, max_distance=radii)
    for row, src, r in zip(D, sets, radii):
        one = s.distance(src, max_distance=r)
        # exact computes [700] once, untruncated, and masks it: equal to round-off to the sub-mesh run
        np.testing.assert_array_equal(np.isinf(row), np.isinf(one))
        np.testing.assert_allclose(row, one, rtol=1e-12, atol=0)
    assert np.isinf(D[0]).sum() > np.isinf(D[1]).sum() > 0  # each row cut at its own radius
    assert np.isfinite(D[2]).all() and np.isfinite(D[3]).all()
    np.testing.assert_array_equal(s.distances(sets, max_distance=np.full(4, 0.6)), s.distances(sets, max_distance=0.6))


def test_per_set_max_distance_is_validated(solvers):
    s = solvers["regular", "dijkstra"]
    with pytest.raises(ConfigError, match="one number per source set"):
        s.distances([[0], [1]], max_distance=[0.5, 0.5, 0.5])
    with pytest.raises(ConfigError, match=r"max_distance\[1\]"):
        s.distances([[0], [1]], max_distance=[0.5, -1.0])
    with pytest.raises(ConfigError, match=r"max_distance\[0\]"):
        s.distances([[0], [1]], max_distance=[np.nan, 1.0])
    with pytest.raises(ConfigError, match="one number per source set"):
        s.distances([[0], [1]], max_distance=np.ones((2, 1)))


def test_exact_batch_computes_a_repeated_set_once_to_its_largest_radius(irregular, monkeypatch):
    mesh = irregular[0]
    s = make_solver(mesh, "exact", workers=1)
    ran = []
    real = s._query
    monkeypatch.setattr(s, "_query", lambda src, limit: ran.append((src.tolist(), limit)) or real(src, limit))
    D = s.distances([[700], [5], [700], [700]], max_distance=[0.3, 0.5, 0.6, 0.2])
    assert sorted(ran) == [([5], 0.5), ([700], 0.6)]
    full = make_solver(mesh, "exact", workers=1).distance([700])
    for row, r in zip(D[[0, 2, 3]], (0.3, 0.6, 0.2)):
        inside = full <= r
        np.testing.assert_allclose(row[inside], full[inside], rtol=1e-12)
        assert np.isinf(row[~inside]).all()
    ran.clear()
    s.distances([[9], [9]], max_distance=[0.4, None])
    assert ran == [([9], None)]  # no radius beats every radius


def test_exact_pool_with_per_set_radii_equals_serial(regular):
    mesh = regular[0]
    pooled = make_solver(mesh, "exact", workers=2, min_parallel_work=0)
    serial = make_solver(mesh, "exact", workers=1)
    sets = [[0], [300], [600, 601], [1100], [300]]
    radii = [0.4, None, 0.9, 0.2, 0.7]
    np.testing.assert_array_equal(pooled.distances(sets, max_distance=radii), serial.distances(sets, max_distance=radii))


# --------------------------------------------------------------------------- unreached vertices
def test_fill_unreached_gives_an_edge_path_bound(irregular):
    from igl_slicer.geodesics import fill_unreached

    mesh = irregular[0]
    true = make_solver(mesh, "exact").distance([700])
    holes = np.array([100, 1234, 2000, 2001])  # 2000-2001 are neighbours
    d = true.copy()
    d[holes] = np.inf
    out = fill_unreached(mesh.V, mesh.F, d)
    assert out is d and np.isfinite(d).all()
    np.testing.assert_array_equal(np.delete(d, holes), np.delete(true, holes))
    L = mesh.edge_lengths.max()
    assert np.all(d[holes] >= true[holes] - 1e-12)
    assert np.all(d[holes[:2]] <= true[holes[:2]] + L) and np.all(d[holes[2:]] <= true[holes[2:]] + 2 * L)
    lone = np.full(mesh.n_vertices, np.inf)
    assert np.isinf(fill_unreached(mesh.V, mesh.F, lone)).all()  # nothing to start from


def test_exact_solver_fills_vertices_the_propagation_missed(irregular, monkeypatch, caplog):
    import igl_slicer.geodesics as geo

    mesh = irregular[0]
    true = make_solver(mesh, "exact").distance([700])
    real = geo._exact_algorithm

    class Leaky:  # pygeodesic leaving vertex 1234 uncovered, as it did once on an 80k mesh
        def __init__(self, V, F):
            self.inner = real(V, F)

        def geodesicDistances(self, src, targets):
            d, best = self.inner.geodesicDistances(src, targets)
            d = d.copy()
            d[1234 % len(d)] = np.inf
            return d, best

    monkeypatch.setattr(geo, "_exact_algorithm", Leaky)
    s = make_solver(mesh, "exact")
    with caplog.at_level("WARNING", logger="igl_slicer.geodesics"):
        d = s.distance([700])
    assert np.isfinite(d).all() and "1 of" in caplog.text
    assert true[1234] <= d[1234] <= true[1234] + mesh.edge_lengths.max()
    cut = s.distance([700], max_distance=0.5)  # the sub-mesh path fills too
    assert not np.isnan(cut).any() and cut[700] == 0


# --------------------------------------------------------------------------- heat: our scipy implementation
HEAT_SCIPY = [dict(library="scipy", linear_solver="direct"), dict(library="scipy", linear_solver="amg", tol=1e-7)]


@pytest.mark.parametrize("options", HEAT_SCIPY, ids=["direct", "amg"])
def test_scipy_heat_cylinder_ring_is_height(regular, irregular, options):
    for which, (mesh, z, _) in (("regular", regular), ("irregular", irregular)):
        ring = np.flatnonzero(z == 0)
        d = make_solver(mesh, "heat", **options).distance(ring)
        assert np.all(d[ring] == 0.0)
        err = rel_err(d, z, ring)
        assert err.mean() < 0.01  # the benchmark's accuracy target
        if which == "regular":  # the prism: d = z to round-off (Neumann heat step on a developable strip)
            assert err.max() < 1e-6


@pytest.mark.parametrize("options", HEAT_SCIPY, ids=["direct", "amg"])
def test_scipy_heat_agrees_with_libigl(irregular, options):
    # the same discretisation (intrinsic Delaunay cotangent Laplacian, t = h^2). From the ring (a
    # boundary loop) both give the same field; from interior vertices libigl averages its Neumann
    # heat step with a Dirichlet one and ours is Neumann only: close, and ours no less accurate
    mesh, z, theta = irregular
    ref = make_solver(mesh, "heat", library="igl")
    ours = make_solver(mesh, "heat", **options)
    ring = np.flatnonzero(z == 0)
    a, b = ref.distance(ring), ours.distance(ring)
    assert np.abs(a - b).max() < (1e-6 if options["linear_solver"] == "direct" else 1e-4) * a.max()
    for height in (0.3, z.max() / 2):
        src = int(np.argmin(np.abs(z - height) + np.abs(theta - 1.0)))
        a, b = ref.distance([src]), ours.distance([src])
        assert np.abs(a - b).mean() < 0.02 * a.max()
        truth = np.hypot(np.angle(np.exp(1j * (theta - theta[src]))), z - z[src])
        assert rel_err(b, truth, [src]).mean() <= rel_err(a, truth, [src]).mean() + 1e-3


def test_scipy_heat_sphere_and_batches():
    V, F = icosphere(4)
    mesh = Mesh(V, F)
    solver = make_solver(mesh, "heat", library="scipy")
    ref = np.arccos(np.clip(V @ V[7], -1.0, 1.0))
    err = rel_err(solver.distance([7]), ref, [7]).mean()
    assert err < MEAN_TOL["heat"]
    assert err <= rel_err(make_solver(mesh, "heat", library="igl").distance([7]), ref, [7]).mean() + 1e-6
    D = solver.distances([[7], [7, 100]], max_distance=[None, 0.5])
    np.testing.assert_array_equal(D[0], solver.distance([7]))
    assert D[1][7] == 0.0 and D[1][100] == 0.0 and np.isinf(D[1]).any()
    assert np.all(D[1][np.isfinite(D[1])] <= 0.5)


def test_scipy_heat_unreachable_is_inf_and_auto_switches(regular):
    mesh, z, _ = regular
    shifted = mesh.V + np.array([5.0, 0.0, 0.0])
    two = Mesh(np.vstack([mesh.V, shifted, [[0.0, 0.0, 50.0]]]),
               np.vstack([mesh.F, mesh.F + mesh.n_vertices]))  # two cylinders and an unreferenced vertex
    solver = make_solver(two, "heat", library="auto", auto_vertices=mesh.n_vertices)  # both parts on scipy
    assert all(solver.part_library(p) == "scipy" for p in solver._parts)
    d = solver.distance(np.flatnonzero(z == 0))
    n = mesh.n_vertices
    assert np.isfinite(d[:n]).all() and np.isinf(d[n:]).all()
    small = make_solver(mesh, "heat", auto_vertices=mesh.n_vertices + 1)
    assert small.part_library(small._parts[0]) == "igl"


def test_scipy_heat_options_and_progress(regular):
    mesh = regular[0]
    seen = []
    make_solver(mesh, "heat", library="scipy", progress=lambda stage, fraction: seen.append((stage, fraction)))
    assert [s for s, _ in seen] == ["operators", "heat factorisation", "poisson factorisation"]
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    with pytest.raises(ConfigError, match="linear_solver"):
        make_solver(mesh, "heat", linear_solver="cg")
    with pytest.raises(ConfigError, match="library"):
        make_solver(mesh, "heat", library="cholmod")
    with pytest.raises(ConfigError, match="tol"):
        make_solver(mesh, "heat", library="scipy", linear_solver="amg", tol=0.0)
    with pytest.raises(ConfigError, match="progress"):
        make_solver(mesh, "heat", progress="yes")


def test_nested_dissection_is_a_permutation(irregular):
    from igl_slicer.geodesics import nested_dissection

    mesh = irregular[0]
    perm = nested_dissection(mesh.edge_graph, mesh.V, leaf=16)
    np.testing.assert_array_equal(np.sort(perm), np.arange(mesh.n_vertices))


# ------------------------------------------------------------------ setup failures (hostile meshes)
def flat_annulus(n=16):
    """Two coplanar rings (radii 50, 100): every vertex on the boundary; libigl's heat setup fails."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = np.vstack([np.c_[50 * np.cos(th), 50 * np.sin(th), np.zeros(n)], np.c_[100 * np.cos(th), 100 * np.sin(th), np.zeros(n)]])
    F = np.array([f for j in range(n) for f in ([j, (j + 1) % n, n + (j + 1) % n], [j, n + (j + 1) % n, n + j])])
    return Mesh(V, F, name="annulus.obj")


def squashed_tube(factor=1e-12):
    """The 16 x 16 example tube squashed along z to ``factor`` of its height: every face a needle.
    Built as a Mesh directly (intake refuses it as collapsed)."""
    from igl_slicer.examples import tube

    s = tube(n_around=16)
    V = np.asarray(s.V, dtype=float).copy()
    V[:, 2] *= factor
    return Mesh(V, np.asarray(s.F), name="squashed.obj")


def test_flat_annulus_heat_auto_falls_back_to_scipy(caplog):
    """libigl cannot set up this valid flat part; 'auto' then uses the scipy implementation, which
    gives what library='scipy' gives (and agrees with libigl where both work)."""
    import logging

    mesh = flat_annulus()
    with caplog.at_level(logging.INFO, logger="igl_slicer.geodesics"):
        auto = make_solver(mesh, "heat")
    assert "libigl failed (heat_geodesics: Precomputation failed.); using the scipy implementation" in caplog.text
    assert auto.part_library(auto._parts[0]) == "scipy"
    d = auto.distance([0])
    np.testing.assert_array_equal(d, make_solver(mesh, "heat", library="scipy").distance([0]))
    exact = make_solver(mesh, "exact").distance([0])
    assert np.isfinite(d).all() and np.abs(d - exact).max() < 0.3 * exact.max()
    # on a finer flat annulus libigl works, and scipy's distances are libigl's
    fine = flat_annulus(64)
    np.testing.assert_allclose(make_solver(fine, "heat", library="scipy").distance([3]),
                               make_solver(fine, "heat", library="igl").distance([3]), rtol=0, atol=1e-3 * 200)


def test_failed_heat_setup_is_a_named_error():
    from igl_slicer.errors import DegenerateMeshError, GeodesicSetupError, SlicerInputError

    with pytest.raises(GeodesicSetupError) as err:
        make_solver(flat_annulus(), "heat", library="igl")
    msg = str(err.value)
    assert isinstance(err.value, DegenerateMeshError) and isinstance(err.value, SlicerInputError)
    assert msg.startswith("annulus.obj: the heat (library igl) geodesic solver could not be set up on the part "
                          "(32 vertices, 32 faces): RuntimeError: heat_geodesics: Precomputation failed. Likely cause: ")
    assert "every one of its 32 vertices lies on the boundary" in msg and "it is flat" in msg
    assert "slice --geodesic dijkstra" in msg and "clean the mesh" in msg
    # a tube squashed to 3e-10, every face a needle: libigl cannot set it up and the message points
    # at the scipy library, which mollifies the edge lengths and factors it (as "auto" does)
    with pytest.raises(GeodesicSetupError, match=r"squashed.obj: the heat \(library igl\) geodesic solver") as err:
        make_solver(squashed_tube(), "heat", library="igl")
    assert "480 of 480 faces are needles or slivers" in str(err.value)
    assert 'the heat method\'s scipy library, which mollifies such faces ([geodesic.heat] library = "scipy")' in str(err.value)
    for library in ("scipy", "auto"):
        solver = make_solver(squashed_tube(), "heat", library=library)
        assert solver.part_library(solver._parts[0]) == "scipy"
        assert np.isfinite(solver.distance([0])).all()


def capped_tube():
    """The example tube with one interior vertex moved onto the midpoint of the opposite edge of one
    of its faces: that face's corners are collinear (doubled area ~1e-14, not 0, so MeshLab's
    null-face filter keeps it), as in CAD exports and cut lattices. Returns the mesh, the face and
    the clean tube."""
    from igl_slicer.examples import tube

    s = tube()
    clean = Mesh(s.V, s.F, name="tube.obj")
    V = np.asarray(s.V, dtype=float).copy()
    z = V[:, 2]
    inner = np.setdiff1d(np.flatnonzero(np.abs(z - np.median(z)) < 0.1 * np.ptp(z)), np.concatenate(clean.boundary_loops))
    v = int(inner[0])
    f = int(np.flatnonzero((s.F == v).any(axis=1))[0])
    p, q = (int(x) for x in s.F[f] if x != v)
    V[v] = 0.5 * (V[p] + V[q])
    return Mesh(V, s.F, name="capped.obj"), f, clean


def test_heat_mollifies_a_face_with_collinear_corners():
    """One face with collinear corners made libigl's and our intrinsic Delaunay setup fail
    (std::bad_alloc, a traceback from the default slice). The scipy implementation lengthens every
    edge by the shortfall (intrinsic mollification) and gives the clean tube's distances."""
    from igl_slicer.errors import GeodesicSetupError
    from igl_slicer.geodesics import MOLLIFY, mollified_lengths

    mesh, f, clean = capped_tube()
    l0 = igl.edge_lengths(clean.V, clean.F)
    lengths, eps = mollified_lengths(clean.V, clean.F)
    assert eps == 0.0 and np.array_equal(lengths, l0)  # a sound mesh is left as it is
    lengths, eps = mollified_lengths(mesh.V, mesh.F)
    raw = igl.edge_lengths(mesh.V, mesh.F)
    assert raw[f].sum() - 2 * raw[f].max() < 1e-12 * raw[f].max()  # the cap: l_j + l_k = l_i to rounding
    assert eps == pytest.approx(MOLLIFY * raw.mean(), rel=1e-6) and np.array_equal(lengths, raw + eps)
    margins = lengths.sum(axis=1)[:, None] - 2 * lengths
    assert margins.min() >= MOLLIFY * raw.mean() * (1 - 1e-6)

    auto = make_solver(mesh, "heat")  # 2,256 vertices: libigl's size, but libigl cannot take the cap
    assert auto.part_library(auto._parts[0]) == "scipy"
    bottom = min(mesh.boundary_loops, key=lambda loop: mesh.V[loop, 2].mean())
    d = auto.distance(bottom)
    assert np.isfinite(d).all() and np.all(d[bottom] == 0.0)
    z = mesh.V[:, 2] - mesh.V[bottom, 2].mean()  # the distance from the bottom ring of a tube is the height
    up = z > 0
    assert np.abs(d - z).max() < 0.002 * np.ptp(z)  # 0.44 mm of 300 at the cap's neighbours
    assert np.mean(np.abs(d - z)[up] / z[up]) < 1e-4
    with pytest.raises(GeodesicSetupError, match=rf"capped.obj: .*needles or slivers.*\(first faces \[{f}\]\)"):
        make_solver(mesh, "heat", library="igl")


def test_failed_setup_of_other_libraries_and_parts(monkeypatch):
    """potpourri3d and pygeodesic failures are named too; with several parts the message says which."""
    import potpourri3d as pp3d

    from igl_slicer import geodesics
    from igl_slicer.errors import GeodesicSetupError

    def refuse(*args, **kwargs):
        raise RuntimeError("vertex 3 has a degenerate corner")

    good = squashed_tube(1.0)
    monkeypatch.setattr(pp3d, "MeshHeatMethodDistanceSolver", refuse)
    with pytest.raises(GeodesicSetupError, match=r"squashed.obj: the heat \(library potpourri3d\) geodesic solver .*"
                       r"RuntimeError: vertex 3 has a degenerate corner"):
        make_solver(good, "heat", library="potpourri3d")
    monkeypatch.setattr(geodesics, "_exact_algorithm", refuse)
    with pytest.raises(GeodesicSetupError, match=r"the exact \(pygeodesic\) geodesic solver could not be set up"):
        make_solver(good, "exact")
    monkeypatch.undo()
    # two parts: a sound tube and the squashed one beside it; the second part is named
    bad = squashed_tube()
    V = np.vstack([good.V + [500.0, 0, 0], bad.V])
    F = np.vstack([good.F, bad.F + len(good.V)])
    with pytest.raises(GeodesicSetupError, match=r"could not be set up on part 1 of 2 \(256 vertices, 480 faces\)"):
        make_solver(Mesh(V, F, name="two.obj"), "heat", library="igl")
    # a ConfigError from a solver's setup is not re-labelled
    monkeypatch.setattr(geodesics, "_AMGPoisson", lambda *a: (_ for _ in ()).throw(ConfigError("needs pyamg")))
    with pytest.raises(ConfigError, match="needs pyamg"):
        make_solver(good, "heat", library="scipy", linear_solver="amg")


def test_describe_raises_named_errors_on_flat_and_squashed_parts():
    """Slicer.describe (igl-slicer info) on these parts: named errors, never libigl's RuntimeError."""
    from igl_slicer.config import SliceConfig
    from igl_slicer.errors import BoundaryError, GeodesicSetupError
    from igl_slicer.slicer import Slicer

    with pytest.raises(GeodesicSetupError, match="squashed.obj"):
        Slicer(squashed_tube(), SliceConfig.from_dict({"geodesic": {"heat": {"library": "igl"}}})).describe()
    # the mollified scipy setup gets the squashed tube past the geodesics: its loops, 3e-10 apart, are
    # at one height, on the side the part lies on; the two-sided fields refuse it by name
    from igl_slicer.errors import FieldError

    for mesh in (squashed_tube(), flat_annulus()):
        facts = Slicer(mesh).describe()
        assert [loop["side"] for loop in facts["loops"]] == ["lower", "lower"]
        with pytest.raises(BoundaryError, match=rf"{mesh.name}: the part has 2 boundary loops, all lower interfaces"):
            Slicer(mesh).slice(force=True)
    # every vertex of the flat annulus is on a loop: no field to slice, said so
    with pytest.raises(FieldError, match="annulus.obj: every vertex lies on a lower loop"):
        Slicer(flat_annulus()).slice(method="lower", force=True)

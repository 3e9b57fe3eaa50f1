"""Scalar fields (paper 2.2, 3.2): analytic tube, interface exactness, invariance, saddle influence."""

import numpy as np
import pytest

from igl_slicer.boundaries import classify_boundaries
from igl_slicer.config import FieldConfig
from igl_slicer.critical import find_critical_points
from igl_slicer.examples import branch, truss_segment, tube
from igl_slicer.field import build_field, log_csch, paper_weights, softmax_rows
from igl_slicer.geodesics import make_solver
from igl_slicer.mesh import Mesh

METHODS = ["conformal", "paper", "both", "upper", "lower", "planar"]


def field_of(mesh, method, backend="heat", axis="z", **kw):
    solver = make_solver(mesh, backend)
    b = classify_boundaries(mesh, axis)
    saddles = find_critical_points(mesh, axis=axis).saddles
    return build_field(mesh, b, saddles, solver, FieldConfig(method=method, **kw)), b, saddles


@pytest.fixture(scope="module")
def staggered():
    s = truss_segment(genus=4, target_vertices=7000, tilt_lower_deg=12.0, tilt_upper_deg=-6.0, stagger=90.0, seed=2)
    return Mesh(s.V, s.F)


def test_log_csch_is_stable():
    y = np.array([0.0, 1e-8, 1.0, 50.0, 800.0])
    out = log_csch(y)
    assert out[0] == np.inf
    np.testing.assert_allclose(out[1:4], np.log(1.0 / np.sinh(y[1:4])), rtol=1e-12)
    assert out[4] == pytest.approx(np.log(2.0) - 800.0)  # csch(800) underflows; its log does not


def test_paper_weights_never_vanish_at_mm_scale():
    # the authors' code: weights ~1e-23..1e-56 divided by (sum + 1e-12) -> numerically zero
    D = np.array([[10.0, 300.0], [900.0, 5.0], [400.0, 400.0]])
    W = paper_weights(D, np.array([60.0, 60.0]), 2.0)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, rtol=1e-14)
    assert W[0, 0] > 0.5 and W[1, 1] > 0.5 and W[2, 0] == pytest.approx(0.5)
    # with unequal radii R^n dominates: the saddle nearest a boundary wins everywhere (a trait of eq. 20)
    W = paper_weights(D, np.array([60.0, 130.0]), 2.0)
    assert np.all(W[:, 0] > 0.99)
    assert softmax_rows(np.array([[np.inf, 0.0, np.inf]])).tolist() == [[0.5, 0.0, 0.5]]


@pytest.mark.parametrize("method", METHODS)
def test_tube_reduces_to_height_fraction(method):
    m = Mesh(*tube(radius=40.0, height=240.0, n_around=40, n_along=30)[:2])
    f, _, saddles = field_of(m, method, backend="exact")
    assert saddles.size == 0
    np.testing.assert_allclose(f.values, m.V[:, 2] / 240.0, atol=1e-3)


@pytest.mark.parametrize("backend", ["heat", "dijkstra"])
def test_conformal_is_exact_on_staggered_tilted_interfaces(staggered, backend):
    f, b, saddles = field_of(staggered, "conformal", backend)
    assert saddles.size >= 4  # genus 4, four loops: chi = -10 -> at least ten saddle multiplicities
    assert np.max(np.abs(f.values[b.lower])) < 1e-12
    assert np.max(np.abs(1.0 - f.values[b.upper])) < 1e-12
    interior = ~staggered.boundary_vertices
    assert np.all((f.values[interior] > 0) & (f.values[interior] < 1))
    fb, *_ = field_of(staggered, "both", backend)
    assert np.max(np.abs(fb.values[b.lower])) < 1e-12 and np.max(np.abs(1 - fb.values[b.upper])) < 1e-12


def test_paper_variant_moves_the_loops(staggered):
    f, b, _ = field_of(staggered, "paper", "dijkstra")
    spread_lower = np.ptp(f.values[b.lower])
    assert np.max(f.values[b.lower]) > 1e-3 and np.max(1.0 - f.values[b.upper]) > 1e-3
    assert spread_lower > 1e-3  # a loop no longer lies on one level: its layer opens


@pytest.mark.parametrize("method", ["conformal", "paper", "both", "planar"])
def test_units_rigid_motion_and_permutation(staggered, method):
    base, _, _ = field_of(staggered, method, "heat")
    # metres instead of millimetres
    metres = Mesh(staggered.V * 1e-3, staggered.F, units="m")
    f_m, _, _ = field_of(metres, method, "heat")
    np.testing.assert_allclose(f_m.values, base.values, atol=1e-9)
    # a rigid motion, the build axis moved along
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    moved = Mesh(staggered.V @ Q.T + [250.0, -40.0, 1e3], staggered.F)
    f_r, _, _ = field_of(moved, method, "heat", axis=tuple(Q @ [0.0, 0.0, 1.0]))
    np.testing.assert_allclose(f_r.values, base.values, atol=1e-9)
    # a random vertex and face permutation
    pv, pf = rng.permutation(staggered.n_vertices), rng.permutation(staggered.n_faces)
    inv = np.argsort(pv)
    permuted = Mesh(staggered.V[pv], inv[staggered.F[pf]])
    f_p, _, _ = field_of(permuted, method, "heat")
    np.testing.assert_allclose(f_p.values[inv], base.values, atol=1e-9)


def test_saddle_flattens_the_field_around_it():
    m = Mesh(*branch(target_vertices=4000, spread_deg=35.0)[:2])
    fc, b, saddles = field_of(m, "conformal", "dijkstra")
    fb, _, _ = field_of(m, "both", "dijkstra")
    assert saddles.size == 1
    s = saddles[0]
    # documented: the saddle keeps its `both` value ...
    assert fc.values[s] == pytest.approx(fb.values[s], abs=1e-12)
    # ... and the field around it is drawn towards it: smaller gradient, wider level spacing
    from igl_slicer.levels import face_gradient_norm

    d = make_solver(m, "dijkstra").distance([s])
    gc = face_gradient_norm(m.V, m.F, fc.values)
    gb = face_gradient_norm(m.V, m.F, fb.values)
    ratios = []
    for frac in (0.1, 0.25, 0.5):
        faces = (d < frac * fc.radii[0])[m.F].all(axis=1)
        ratios.append(gc[faces].mean() / gb[faces].mean())
    # the flattening is strongest at the saddle and fades with distance
    assert ratios[0] < 0.75 and ratios[1] < 0.9 and ratios[0] < ratios[1] < ratios[2] < 1.0


# --------------------------------------------------------------------------- spurious minima
def interior_field_minima(mesh, f):
    from igl_slicer.field import interior_minima
    from igl_slicer.morse import symbolic_rank

    return interior_minima(mesh.one_rings, symbolic_rank(f, tiebreak=mesh.vertex_rank))


def test_both_has_spurious_minima_and_the_lift_removes_only_them(staggered):
    from igl_slicer.field import height_minimum_zone

    raw, b, _ = field_of(staggered, "both", lift_minima=False)
    lifted, _, _ = field_of(staggered, "both")
    zone = height_minimum_zone(staggered, b.axis)
    before = interior_field_minima(staggered, raw.values)
    assert before.size >= 1 and not zone[before].any()  # the distance ratio dips where no height does
    assert raw.minima.passes == 0 and raw.minima.remaining.tolist() == sorted(before, key=lambda v: raw.values[v])
    after = interior_field_minima(staggered, lifted.values)
    assert zone[after].all()
    assert lifted.minima.lifted == before.size and lifted.minima.spurious.size == 0
    changed = lifted.values != raw.values
    assert lifted.minima.vertices == changed.sum() and 0 < changed.sum() < 0.05 * staggered.n_vertices
    assert staggered.one_rings.closed[changed].all()  # no boundary vertex moves: loops stay exactly 0 / 1
    assert np.all(lifted.values[b.lower] == 0.0) and np.all(lifted.values[b.upper] == 1.0)
    assert np.all(lifted.values >= raw.values)  # lifting only raises


def ramp_with_dip(depth=0.3, width=3.0):
    m = Mesh(*tube(radius=40.0, height=240.0, n_around=40, n_along=30)[:2])
    f = m.V[:, 2] / 240.0
    centre = np.argmin(np.linalg.norm(m.V - [40.0, 0.0, 130.0], axis=1))
    d = np.linalg.norm(m.V - m.V[centre], axis=1) / (width * m.mean_edge_length)
    return m, f - depth * np.exp(-d * d), centre


def reference_region(mesh, f, anchors):
    """The component of {rank < r} around the lowest vertex, r the first rank at which it meets an anchor."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    from igl_slicer.morse import symbolic_rank

    rank = symbolic_rank(f, tiebreak=mesh.vertex_rank)
    E = mesh.edges

    def labels(below):
        keep = below[E[:, 0]] & below[E[:, 1]]
        G = sp.coo_matrix((np.ones(keep.sum()), (E[keep, 0], E[keep, 1])), shape=(f.size, f.size))
        return csgraph.connected_components(G, directed=False)[1]

    start = interior_field_minima(mesh, f)[0]
    for r in range(rank[start] + 1, f.size):  # r: the rank of the pass vertex
        lab = labels(rank <= r)
        if (lab[anchors] == lab[start]).any():
            lab = labels(rank < r)
            return (lab == lab[start]) & (rank < r) & mesh.one_rings.closed


def test_an_injected_dip_is_filled_harmonically_and_nothing_else_moves():
    from igl_slicer.field import lift_minima

    m, f, _ = ramp_with_dip()
    dip = interior_field_minima(m, f).tolist()
    assert len(dip) == 1  # the ramp (a tube's height) has none of its own
    one, lift1 = lift_minima(m, f, [0.0, 0.0, 1.0], max_passes=1)
    region = reference_region(m, f, np.flatnonzero(m.V[:, 2] < 1e-9))
    assert lift1.passes == 1 and region.sum() > 20
    changed = one != f
    assert (changed & region).sum() == region.sum()  # the basin below its pass is lifted ...
    grown = changed & ~region  # ... with the rings of its rim that the fill left below their ring
    rings = m.one_rings
    near = region.copy()
    for _ in range(8):  # RIM_STEPS rings at most
        near[rings.nbr[near[rings.owner]]] = True
    assert not (grown & ~near).any() and grown.sum() < region.sum()
    assert interior_field_minima(m, one).size == 0  # one pass, no minimum left on the rim
    np.testing.assert_array_equal(one[~changed], f[~changed])  # bit for bit elsewhere
    region = changed
    # the fill is harmonic: every changed vertex is a positive-weight mean of its neighbours
    from igl_slicer.field import mean_value_weights

    W = mean_value_weights(m)
    R = np.flatnonzero(region)
    part = mean_value_weights(m, only=region)  # what the fill uses: the region's rows, as in the whole
    assert (W[R] != part[R]).nnz == 0 and part.getnnz(axis=1)[~region].sum() == 0
    mean = (W[R] @ one) / np.asarray(W[R].sum(axis=1)).ravel()
    np.testing.assert_allclose(one[R], mean, atol=1e-12)
    full, lift = lift_minima(m, f, [0.0, 0.0, 1.0])
    assert interior_field_minima(m, full).size == 0 and lift.remaining.size == 0 and lift.lifted == 1
    off, none = lift_minima(m, f, [0.0, 0.0, 1.0], enabled=False)
    np.testing.assert_array_equal(off, f)
    assert none.passes == 0 and none.remaining.tolist() == dip and none.spurious.tolist() == dip


def test_lift_does_not_depend_on_the_vertex_numbering():
    from igl_slicer.field import lift_minima

    m, f, _ = ramp_with_dip()
    f = f - 0.08 * np.exp(-np.sum(((m.V - [-40.0, 0.0, 80.0]) / 12.0) ** 2, axis=1))  # a second basin
    base, lift = lift_minima(m, f, [0.0, 0.0, 1.0])
    assert lift.lifted == 2
    rng = np.random.default_rng(3)
    pv, pf = rng.permutation(m.n_vertices), rng.permutation(m.n_faces)
    inv = np.argsort(pv)
    permuted = Mesh(m.V[pv], inv[m.F[pf]])
    got, lift_p = lift_minima(permuted, f[pv], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(got[inv], base, atol=1e-12, rtol=0)
    assert (lift_p.lifted, lift_p.vertices, lift_p.passes) == (lift.lifted, lift.vertices, lift.passes)


def test_a_fill_that_changes_nothing_ends_the_lifting(monkeypatch):
    # a minimum no fill can raise (a plateau at its interface's value: the ring's largest value is
    # its own) took every pass, LIFT_PASSES re-ranks of the field (0.3 s on a 24k gyroid), and the
    # slice warned that lifting, which was on, would remove it
    from types import SimpleNamespace

    from igl_slicer import field
    from igl_slicer.slicer import minima_notes

    m, f, _ = ramp_with_dip()
    monkeypatch.setattr(field, "_fill_growing", lambda mesh, f, *args, **kw: f.copy())
    out, lift = field.lift_minima(m, f, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(out, f)
    assert lift.passes == 1 and lift.lifted == 0 and lift.enabled and lift.spurious.size == 1
    note = minima_notes(m, SimpleNamespace(minima=lift))[0]
    assert "1 are no height minima that lifting the field (field.lift_minima) could not remove" in note
    _, off = field.lift_minima(m, f, [0.0, 0.0, 1.0], enabled=False)
    assert not off.enabled and "field.lift_minima = true removes them" in minima_notes(m, SimpleNamespace(minima=off))[0]


def gyroid_column(half=20.0, height=30.0, cell=40.0, step=1.5, edge=2.0):
    """An open gyroid lattice column (mm): the solid's wall inside a box, cut at z = 0 and ``height``;
    ~1.9k vertices, two loops at the bottom and one at the top."""
    from igl_slicer.examples._implicit import _clip, _marching_tets, _remesh, _sample_grid

    class Gyroid:
        def value(self, P, chunk=None):
            x, y, z = (P * (2 * np.pi / cell)).T
            g = (np.sin(x) * np.cos(y) + np.sin(y) * np.cos(z) + np.sin(z) * np.cos(x)) * cell / (2 * np.pi)
            return np.maximum(g, np.max(np.abs(P[:, :2]) - half, axis=1))

    lo = np.array([-half, -half, -2.0]) - 1.63 * step  # off the grid's symmetry planes
    shape = tuple(int(np.ceil(x)) + 1 for x in (np.array([half, half, height + 2.0]) + 2 * step - lo) / step)
    f = _sample_grid(Gyroid(), lo, step, shape)
    f = np.where(np.abs(f) < 0.1 * step, np.copysign(0.1 * step, f), f)  # no grid vertex on the surface
    V, F = _marching_tets(f, lo, step)
    V, F, _ = _clip(V, F, -V[:, 2])
    V, F, _ = _clip(V, F, V[:, 2] - height)
    return _remesh(V, F, edge)


@pytest.fixture(scope="module")
def gyroid(tmp_path_factory):
    from igl_slicer import load_mesh

    V, F = gyroid_column()
    path = tmp_path_factory.mktemp("gyroid") / "gyroid.npz"
    np.savez(path, V=V, F=F)
    return load_mesh(path)


@pytest.mark.parametrize("method", ["conformal", "both"])
def test_interior_vertices_lie_strictly_between_the_interfaces_on_a_lattice(gyroid, method):
    # the heat method undershoots to 0 or below next to the loops of a lattice's cut ends; clamped,
    # those vertices tied with their loop (values exactly 0 or 1): plateaus that the lift cannot
    # raise and that the slice counted as layers starting in mid-air
    from igl_slicer import Slicer

    mesh = gyroid
    b = Slicer(mesh).features()[0]
    assert len(b.loops) >= 3 and b.loops_on("lower") and b.loops_on("upper")
    result = Slicer(mesh).slice(layer_height_mm=2.0, method=method)
    f = result.field.values
    interior = mesh.one_rings.closed
    assert 0.0 < f[interior].min() and f[interior].max() < 1.0
    assert result.field.minima.spurious.size == 0


@pytest.mark.parametrize("samples", [200, 40])
def test_the_first_and_last_layers_are_the_interface_loops_of_a_lattice(gyroid, samples):
    # the loops of a lattice cut by the bed plane turn by 30-130 degrees between the walls, with no
    # crease of the surface there; resampled across those turns the first layer missed its
    # interface by 0.35 mm (0.18 h). Every loop vertex is a sample: the layer is the loop, with more
    # points than asked where the loop has more vertices (the 159- and 162-vertex loops at 40)
    from igl_slicer import Slicer
    from igl_slicer.model import PolylineIndex

    slicer = Slicer(gyroid)
    result = slicer.slice(slicer.config.replace(**{"curves.samples": samples}), layer_height_mm=2.0)
    first, last = result.layers[0], [layer for layer in result.layers if not layer.partial][-1]
    for layer, side in ((first, "lower"), (last, "upper")):
        loops = result.boundaries.loops_on(side)
        assert len(layer.curves) == len(loops)
        index = PolylineIndex([c.points for c in layer.curves])
        for loop in loops:
            d = index.distance(gyroid.V[loop.vertices])
            assert d.max() < 1e-9 * gyroid.bbox_diagonal, (side, loop.id, d.max())
        n = sorted(len(c.points) for c in layer.curves)
        assert n == sorted(max(samples, loop.vertices.size + 1) for loop in loops)


def stepped_tube_with_dent(n_around=40):
    """A tube that steps outward over a gently rising cone; a dent in the cone is a real height minimum."""
    prof = ([(30.0, z) for z in np.linspace(0.0, 40.0, 6)] + [(30.0 + 4 * k, 40.0 + 0.8 * k) for k in range(1, 6)]
            + [(50.0, z) for z in np.linspace(44.0, 90.0, 7)[1:]])
    t = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    V = np.array([[r * np.cos(a), r * np.sin(a), z] for r, z in prof for a in t])
    rows, k = len(prof), n_around
    F = []
    for i in range(rows - 1):
        for j in range(k):
            a, b_, c, d = i * k + j, i * k + (j + 1) % k, (i + 1) * k + j, (i + 1) * k + (j + 1) % k
            F += [(a, b_, d), (a, d, c)]
    dent = 8 * k  # on the cone, at angle 0
    V[:, 2] -= 4.0 * np.exp(-np.sum((V - V[dent]) ** 2, axis=1) / 6.0**2)
    return Mesh(V, np.array(F)), dent


def test_a_real_height_minimum_stays_and_the_slicer_warns():
    from igl_slicer import Slicer
    from igl_slicer.field import height_minimum_zone, lift_minima

    m, dent = stepped_tube_with_dent()
    zone = height_minimum_zone(m, [0.0, 0.0, 1.0])
    assert zone[dent]
    h = m.V[:, 2] / m.V[:, 2].max()
    kept, lift = lift_minima(m, h, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(kept, h)  # the height's own minimum is real: nothing to lift
    assert lift.passes == 0 and lift.remaining.size == 1 and lift.at_height_minimum.all()
    assert zone[lift.remaining[0]]
    result = Slicer(m).slice(layer_height_mm=5.0, method="planar")
    notes = [w for w in result.warnings if "mid-air" in w]
    v = int(result.field.minima.remaining[0])
    assert len(notes) == 1 and "1 layer curve(s) start in mid-air" in notes[0] and f"vertex {v} " in notes[0]
    assert "(1 at minima of the part's height)" in notes[0] and "lift_minima" not in notes[0]


@pytest.mark.parametrize("method", ["conformal", "paper"])
def test_a_saddle_on_an_interface_loop_biases_nothing(caplog, method):
    """eq. 20's bias has the radius R = the saddle's distance to the nearer side: a saddle on a
    loop (R = 0, as at a crack loop through it) biases nothing, with a warning naming it; the
    other saddles bias the field as before."""
    m = Mesh(*branch(target_vertices=4000, spread_deg=35.0)[:2])
    solver = make_solver(m, "dijkstra")
    b = classify_boundaries(m, "z")
    real = find_critical_points(m, axis="z").saddles
    on_loop = b.lower[:1]
    cfg = FieldConfig(method=method)
    with caplog.at_level("WARNING", logger="igl_slicer.field"):
        f = build_field(m, b, np.r_[real, on_loop], solver, cfg)
    assert f"1 saddle(s) lie on an interface loop (distance 0), first at vertices [{on_loop[0]}]" in caplog.text
    ref = build_field(m, b, real, solver, cfg)
    np.testing.assert_array_equal(f.values, ref.values)
    np.testing.assert_array_equal(f.saddles, real)
    # only saddles on loops: the unbiased field of both boundaries
    both = build_field(m, b, on_loop, solver, cfg)
    np.testing.assert_array_equal(both.values, build_field(m, b, on_loop[:0], solver, FieldConfig(method="both")).values)


@pytest.mark.parametrize("method", ["upper", "lower"])
def test_single_distance_baselines_reach_the_far_interface_wherever_the_part_is(method):
    """The upper-only (lower-only) field's far interface is where one distance is largest: on a
    level loop that is the whole loop, up to round-off. Snapped to the extreme, its terminal layer
    is the loop itself, as with the part moved 1e6 mm, in metres or along x."""
    from igl_slicer.slicer import slice_mesh

    s = tube(n_around=32)
    cases = [((s.V, s.F), "mm", "z"), ((s.V + 1e6, s.F), "mm", "z"), ((s.V / 1000.0, s.F), "m", "z"),
             ((s.V[:, [2, 0, 1]], s.F), "mm", "x")]
    far = 0 if method == "upper" else -1
    lengths = []
    for src, units, axis in cases:
        r = slice_mesh(src, layer_height_mm=10.0, units=units, method=method, axis=axis)
        layer = r.layers[far]
        assert [len(L.curves) for L in r.layers] == [1] * len(r.layers) and not any(L.partial for L in r.layers)
        assert len(layer.curves) == 1 and layer.curves[0].closed
        h = layer.curves[0].points @ np.asarray({"z": [0, 0, 1], "x": [1, 0, 0]}[axis], float)
        assert np.ptp(h) <= 1e-9 * np.abs(h).max() + 1e-12  # the level loop itself
        lengths.append(r.summary()["path_length"] * (1000.0 if units == "m" else 1.0))
    assert np.ptp(lengths) < 1e-6 * lengths[0]

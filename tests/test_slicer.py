"""End-to-end slicing (paper sec. 2): layers on analytic and topological test shapes."""

import numpy as np
import pytest

from igl_slicer.config import SliceConfig
from igl_slicer.surface import SurfaceProjector
from igl_slicer.examples import branch, ladder, truss_segment, tube
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import Slicer, slice_mesh


def run(shape, **changes):
    mesh = Mesh(shape.V, shape.F)
    cfg = SliceConfig().replace(**changes) if changes else SliceConfig()
    return mesh, slice_mesh(mesh, config=cfg)


def loop_distance_to_layer(mesh, loop_vertices, layer):
    P = np.vstack([c.points for c in layer.curves])
    d = np.linalg.norm(mesh.V[loop_vertices][:, None, :] - P[None], axis=2)
    return d.min(axis=1).max()


def test_tube_gives_flat_rings_at_the_layer_height():
    mesh, r = run(tube(radius=40.0, height=300.0, n_around=48), geodesic="exact")
    assert len(r.layers) == 21  # 300 mm / 15 mm
    for layer in r.layers:
        assert len(layer.curves) == 1 and layer.curves[0].closed
        z = layer.curves[0].points[:, 2]
        assert np.ptp(z) < 0.3  # flat to 2% of a layer
    z_mean = np.array([layer.curves[0].points[:, 2].mean() for layer in r.layers])
    np.testing.assert_allclose(np.diff(z_mean), 15.0, rtol=0.03)
    assert z_mean[0] == pytest.approx(0.0, abs=1e-9) and z_mean[-1] == pytest.approx(300.0, abs=1e-9)


def test_tilted_tube_every_layer_closed_and_on_the_interfaces():
    mesh, r = run(tube(radius=40.0, height=300.0, n_around=48, tilt_lower_deg=20.0, tilt_upper_deg=-15.0))
    assert all(layer.closed for layer in r.layers)
    h = 15.0
    assert loop_distance_to_layer(mesh, r.boundaries.lower, r.layers[0]) < 0.05 * h
    assert loop_distance_to_layer(mesh, r.boundaries.upper, r.layers[-1]) < 0.05 * h


def test_branch_one_curve_below_the_saddle_two_above():
    mesh, r = run(branch(target_vertices=4000), **{"levels.layer_height_mm": 20.0})
    saddle = r.critical.saddles
    assert saddle.size == 1
    f_s = r.field.values[saddle[0]]
    for layer in r.layers:
        expected = 1 if layer.level < f_s else 2
        assert len(layer.curves) == expected, (layer.index, layer.level, f_s)
        assert layer.closed


@pytest.mark.parametrize("method", ["conformal", "both"])
@pytest.mark.parametrize(
    "shape",
    [
        lambda: ladder(k_rungs=3, target_vertices=5000, tilt_lower_deg=10.0),
        lambda: truss_segment(genus=5, target_vertices=9000, tilt_lower_deg=10.0, tilt_upper_deg=-8.0, stagger=70.0, seed=4),
    ],
    ids=["ladder", "truss"],
)
def test_every_curve_closed_on_tilted_staggered_parts(shape, method):
    s = shape()
    mesh, r = run(s, **{"field.method": method})
    curves = [c for layer in r.slices.full_layers for c in layer]  # partial layers may be open pieces
    assert curves and all(c.closed for c in curves)
    # points stay on the surface after smoothing
    P = np.vstack([c.points for c in curves])
    Q, _, _ = SurfaceProjector(mesh).project(P)
    assert np.linalg.norm(P - Q, axis=1).max() < 1e-6 * mesh.bbox_diagonal
    # first and last layers on the interface loops
    assert loop_distance_to_layer(mesh, r.boundaries.lower, r.layers[0]) < 0.05 * 15.0
    assert loop_distance_to_layer(mesh, r.boundaries.upper, r.layers[-1]) < 0.05 * 15.0


def test_planar_on_a_tilted_truss_reports_open_curves():
    s = truss_segment(genus=3, target_vertices=6000, tilt_lower_deg=15.0, tilt_upper_deg=15.0)
    mesh, r = run(s, **{"field.method": "planar"})
    open_curves = [c for layer in r.slices.full_layers for c in layer if not c.closed]
    assert open_curves  # planes cut the tilted interfaces: the curves end on the boundary
    boundary = mesh.boundary_vertices
    for c in open_curves:  # and they really end there, on boundary edges
        for end in (c.points[0], c.points[-1]):
            d = np.linalg.norm(mesh.V[boundary] - end, axis=1).min()
            assert d < 2.0 * mesh.mean_edge_length
    assert r.summary()["open_curves"] == len(open_curves)


def test_alpha_zero_uniform_and_alpha_one_adaptive():
    s = tube(radius=40.0, height=200.0, n_around=32, tilt_upper_deg=25.0)
    _, r0 = run(s, **{"levels.alpha": 0.0})
    N = r0.plan.n_intervals
    np.testing.assert_allclose(r0.plan.tau, np.linspace(0.0, 1.0, N + 1), atol=1e-12)
    _, r1 = run(s, **{"levels.alpha": 1.0})
    h = 15.0
    steps = np.diff(r1.plan.tau)
    np.testing.assert_allclose(steps[:-1], np.clip(h * r1.plan.g[:-2], 1e-4, 0.2), rtol=1e-12)


def test_deterministic_bytes(tmp_path):
    s = ladder(k_rungs=2, target_vertices=3000)
    paths = []
    for k in range(2):
        mesh = Mesh(s.V, s.F)
        paths.append(slice_mesh(mesh).save(tmp_path / f"{k}.json"))
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_units_give_the_same_layers_scaled():
    s = branch(target_vertices=3000)
    r_mm = slice_mesh(Mesh(s.V, s.F, units="mm"))
    r_m = slice_mesh(Mesh(s.V * 1e-3, s.F, units="m"))
    assert len(r_mm.layers) == len(r_m.layers)
    for a, b in zip(r_mm.curves, r_m.curves):
        np.testing.assert_allclose(b.points * 1e3, a.points, atol=1e-6)


def test_front_door_paths_arrays_and_mesh_agree(tmp_path):
    import igl_slicer as isl

    s = tube(radius=30.0, height=60.0, n_around=24)
    path = tmp_path / "t.npz"
    np.savez(path, V=s.V, F=s.F)
    a = isl.slice_mesh(path, layer_height_mm=10)
    b = isl.slice_mesh((s.V, s.F), layer_height_mm=10)
    c = isl.slice_mesh(isl.load_mesh(path), layer_height_mm=10, method="both", geodesic="dijkstra")
    assert len(a.layers) == len(b.layers) == 7  # 60 mm / 10 mm
    for x, y in zip(a.curves, b.curves):
        np.testing.assert_array_equal(x.points, y.points)
    assert c.field.method == "both" and c.config.levels.layer_height_mm == 10.0
    back = isl.read_slices(a.save(tmp_path / "t.json"))
    assert isinstance(back, isl.Slices) and len(back.layers) == 7
    # the file holds points to 1e-9 of the part's size (1e-7 mm here): the metrics agree to that
    got, want = isl.evaluate(back, a.mesh).summary(), a.evaluate().summary()
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, float) and not isinstance(value, bool):
            assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-6, nan_ok=True), key
        else:
            assert got[key] == value, key


def test_slicer_reuses_its_solver_across_overrides():
    s = branch(target_vertices=3000)
    slicer = Slicer(Mesh(s.V, s.F))
    r10 = slicer.slice(layer_height_mm=10.0)
    r20 = slicer.slice(layer_height_mm=20.0)
    assert slicer.solver() is slicer.solver(r20.config)  # one solver for both heights
    assert len(r10.layers) > len(r20.layers) > 1
    assert r10.boundaries is r20.boundaries  # features computed once
    fresh = slice_mesh(Mesh(s.V, s.F), layer_height_mm=20.0)
    for x, y in zip(r20.curves, fresh.curves):
        np.testing.assert_array_equal(x.points, y.points)


def test_result_exports_its_toolpath(tmp_path):
    import json

    s = tube(radius=30.0, height=60.0, n_around=24)
    r = slice_mesh(Mesh(s.V, s.F), layer_height_mm=10)
    tp = r.toolpath()
    assert tp.n_paths == len(r.curves) and np.all(tp.layer_height > 0)
    written = r.export(printpoints=tmp_path / "p.json", gcode=tmp_path / "p.gcode")
    assert [p.name for p in written] == ["p.json", "p.gcode"]
    assert len(json.loads((tmp_path / "p.json").read_text())) == tp.n_points


def test_slice_mesh_loads_with_keep_largest_and_weld_tolerance():
    """The load options the intake errors suggest (keep_largest=True, weld_tolerance=T) work on slice_mesh."""
    from igl_slicer.errors import ComponentsError, ConfigError

    t, small = tube(n_around=16), tube(n_around=8)
    V = np.vstack([t.V, np.asarray(small.V) + [1000.0, 0.0, 0.0]])
    F = np.vstack([t.F, np.asarray(small.F) + len(t.V)])
    with pytest.raises(ComponentsError, match="keep_largest=True"):
        slice_mesh((V, F), layer_height_mm=30)
    r = slice_mesh((V, F), layer_height_mm=30, keep_largest=True)
    assert r.mesh.n_vertices == len(t.V) and r.slices.mesh["intake"] == {"keep_largest": True}
    r = slice_mesh((t.V, t.F), layer_height_mm=30, weld_tolerance=1e-9)
    assert r.slices.mesh["intake"] == {"weld_tolerance": 1e-9}
    assert "intake" not in slice_mesh((t.V, t.F), layer_height_mm=30).slices.mesh
    with pytest.raises(ConfigError, match="loaded already"):
        slice_mesh(r.mesh, keep_largest=True)


def test_reprs_are_summaries_and_results_compare_by_identity():
    """What Jupyter echoes for a result is a line, not every coordinate (a 200-point curve's repr
    was 25 kB, a small tube's slices 1.5 MB); the objects holding arrays compare by identity."""
    _, r = run(tube(n_around=24, height=60.0))
    objects = [r, r.slices, r.layers[0], r.layers[0].curves[0], r.toolpath(), r.boundaries,
               r.boundaries.loops[0], r.plan, r.evaluate(), r.mesh, r.field]
    for obj in objects:
        text = repr(obj)
        assert text.startswith(type(obj).__name__ + "(") and len(text) < 400, text[:500]
    assert "full" in repr(r.slices) and "closed" in repr(r.layers[0].curves[0])
    for obj in (r.boundaries, r.boundaries.loops[0], r.plan, r.field):
        assert obj == obj and obj != type(obj)(**vars(obj)) and isinstance(hash(obj), int)


# --------------------------------------------------------------------------- arrays in, copies out
def _small_tube():
    s = tube(radius=30.0, height=60.0, n_around=16)
    return np.array(s.V, dtype=np.float64), np.array(s.F, dtype=np.int64)


def test_bad_arrays_are_refused_by_name_on_every_way_in():
    """Mesh(...), slice_mesh(Mesh(...)), slice_mesh((V, F)) and load_mesh((V, F)) refuse each bad
    array with its named error before any stage runs (a NaN once made the heat setup allocate 13 GB)."""
    from igl_slicer import errors as E
    from igl_slicer.intake import load_mesh

    V, F = _small_tube()
    W = V.copy()
    W[5] = np.nan
    G, H = F.astype(np.uint64), F.copy()
    G[0, 0] = np.uint64(2**64 - 1)
    H[H == len(V) - 1] = -1
    cases = [(W, F, E.NonFiniteVertexError), (V * 1e20, F, E.CoordinateRangeError), (V, G, E.FaceIndexError),
             (V, H, E.FaceIndexError), (V, F + 1, E.FaceIndexError), (V.astype(complex), F, E.MeshFormatError),
             (V, F.astype(bool), E.MeshFormatError)]
    for V_, F_, error in cases:
        for way in (lambda: slice_mesh(Mesh(V_, F_), layer_height_mm=20.0), lambda: slice_mesh((V_, F_), layer_height_mm=20.0),
                    lambda: load_mesh((V_, F_)), lambda: Slicer(Mesh(V_, F_))):
            with pytest.raises(error):
                way()
    with pytest.raises(E.MeshFormatError, match="Slicer needs an igl_slicer.Mesh, got tuple"):
        Slicer((V, F))


def test_the_callers_arrays_stay_writable_and_unchanged():
    from igl_slicer.intake import load_mesh

    V, F = _small_tube()
    V0, F0 = V.copy(), F.copy()
    for make in (lambda: Mesh(V, F), lambda: load_mesh((V, F)),
                 lambda: slice_mesh((V, F), layer_height_mm=20.0, geodesic="dijkstra").mesh):
        mesh = make()
        assert V.flags.writeable and F.flags.writeable
        assert not np.shares_memory(mesh.V, V) and not np.shares_memory(mesh.F, F)
        assert not mesh.V.flags.writeable and not mesh.F.flags.writeable
        np.testing.assert_array_equal(V, V0)
        np.testing.assert_array_equal(F, F0)
        V[0, 0] += 1.0  # the caller may edit its arrays: the mesh does not change
        assert mesh.V[0, 0] == V0[0, 0]
        V[0, 0] = V0[0, 0]


# --------------------------------------------------------------------------- pickle and deepcopy
def _same_layers(a, b):
    assert len(a.layers) == len(b.layers)
    for x, y in zip(a.layers, b.layers):
        assert (x.index, x.level, x.partial, len(x.curves)) == (y.index, y.level, y.partial, len(y.curves))
        for c, d in zip(x.curves, y.curves):
            np.testing.assert_array_equal(c.points, d.points)
            np.testing.assert_array_equal(c.normals, d.normals)


@pytest.mark.parametrize("geodesic", ["heat", "exact"])
def test_slicer_and_result_pickle_and_deep_copy_after_slicing(geodesic):
    """After slicing (the mesh's libigl AABB built, the solver factored), Mesh, SliceResult and
    Slicer pickle and deep-copy: equal layers, read-only arrays, the same fingerprint; the copied
    Slicer sets its solver up again when asked for new distances and slices the same layers."""
    import copy
    import pickle

    V, F = _small_tube()
    slicer = Slicer(Mesh(V, F), SliceConfig().replace(geodesic=geodesic))
    r = slicer.slice(layer_height_mm=10.0)
    for dup in (lambda o: pickle.loads(pickle.dumps(o)), copy.deepcopy):
        m = dup(r.mesh)
        assert m.fingerprint == r.mesh.fingerprint and not m.V.flags.writeable and not m.F.flags.writeable
        c = dup(r)
        _same_layers(c, r)
        assert c.mesh.fingerprint == r.mesh.fingerprint and not c.mesh.V.flags.writeable
        np.testing.assert_array_equal(c.field.values, r.field.values)
        assert c.slices.summary() == r.slices.summary()
        s2 = dup(slicer)
        assert s2.mesh.fingerprint == slicer.mesh.fingerprint and not s2.mesh.V.flags.writeable
        memo = s2.solver()
        assert all(part.solver is None for part in memo._solver._parts)  # native factorisations left out
        memo._memo.clear()  # every distance asked again: the parts are set up again
        _same_layers(s2.slice(layer_height_mm=10.0), r)
        assert all(part.solver is not None for part in memo._solver._parts)


def test_the_first_layer_follows_its_loop_round_an_ear():
    """A face whose three corners lie on the lower loop (an ear of a jagged cut): the level set at 0
    crosses the ear's inner edge and skipped its tip (6 mm from the first layer); the first layer is the loop."""
    from igl_slicer.examples import cylinder
    from igl_slicer.model import closest_on_polylines

    c = cylinder(n_around=24, n_rings=11, radius=30.0, height=100.0)
    V, F = np.array(c.V, dtype=np.float64), np.array(c.F)
    face = next(row for row in F.tolist() if {0, 1} <= set(row))
    k = face.index(0)
    n = len(V)
    V = np.vstack([V, (V[0] + V[1]) / 2 + [0.0, 0.0, -6.0]])  # the ear's tip, 6 mm below the ring
    F = np.vstack([F, [1, 0, n] if face[(k + 1) % 3] == 1 else [0, 1, n]])
    r = slice_mesh(Mesh(V, F), layer_height_mm=10)
    first = r.slices.full_layers[0]
    assert closest_on_polylines(V[n:], [cv.points for cv in first.curves])[0][0] < 0.5  # a sample spacing
    assert r.evaluate().summary()["conformance"] == 1.0


def test_a_file_sliced_with_loop_overrides_is_evaluated_with_them(tmp_path):
    """Both rings of a tube lie at the same mean x, so along x the loops need --lower/--upper; the
    slices file records them and evaluate (and the report) classify the loops the same way."""
    from igl_slicer.metrics import evaluate
    from igl_slicer.slices import read_slices

    s = tube(radius=20.0, height=80.0, n_around=24)
    mesh = Mesh(s.V, s.F)
    cfg = SliceConfig().replace(**{"axis": "x", "boundaries.lower_ids": [0], "boundaries.upper_ids": [1],
                                   "partial.enabled": False})
    r = slice_mesh(mesh, config=cfg, layer_height_mm=10)
    back = read_slices(r.save(tmp_path / "x.json"))
    ev, mem = evaluate(back, mesh).summary(), r.evaluate().summary()
    assert ev["conformance"] == 1.0
    for key in ("lower_adherence_max_mm", "upper_adherence_max_mm", "h_eff_rel_median"):
        assert ev[key] == pytest.approx(mem[key], rel=1e-6, abs=1e-6), key


def test_result_warnings_hold_the_boundary_stage_and_middle_range_notes():
    """A notebook user reads SliceResult.warnings: it holds what the command line prints about the
    loops, the boundary stage's warnings and the middle-range notes, not only the controller's."""
    from igl_slicer.examples import cylinder, t_pipe

    s = t_pipe(target_vertices=3000)
    r = slice_mesh(Mesh(s.V, s.F), layer_height_mm=40.0, geodesic="dijkstra")
    (note,) = [w for w in r.warnings if "middle of the build range" in w]
    assert note.startswith("loop 1 lies in the middle of the build range; the printable rule made it upper")
    V, F, z, _ = cylinder(24, 13, height=6.0)
    v = np.flatnonzero(z == 3.0)[5]
    f = int(np.flatnonzero((F == v).any(axis=1))[0])
    W, G = np.vstack([V, V[v] * (1 + 1e-7)]), F.copy()
    G[f][G[f] == v] = len(V)  # a crack: one face takes a copy of a vertex 1e-7 away
    r = slice_mesh(Mesh(W, G), layer_height_mm=0.5, geodesic="dijkstra")
    assert any("is a crack" in w for w in r.warnings) and not any("middle of the build range" in w for w in r.warnings)


def test_the_cap_warning_counts_the_controllers_levels_not_the_partial_layers():
    from igl_slicer.levels import level_cap, tagas_levels
    from igl_slicer.model import Curve, Layer
    from igl_slicer.slicer import _check_result

    s = tube(n_around=16)
    mesh = Mesh(s.V, s.F)
    cfg = SliceConfig().replace(**{"levels.step_min": 0.05, "levels.step_max": 0.2})
    plan = tagas_levels(lambda tau: 1.0, 0.1, 1.0, cfg.levels)  # steps of 0.1: 11 levels, under the cap of 21
    assert level_cap(cfg.levels) == 21 and len(plan.tau) == 11 and not plan.truncated
    c = Curve.from_points(np.c_[np.cos(np.arange(8)), np.sin(np.arange(8)), np.zeros(8)], np.tile([1.0, 0, 0], (8, 1)), closed=True)
    layers = [Layer(k, k / 30, (c,), partial=bool(k % 3)) for k in range(30)]  # 30 layers with the partial ones
    assert plan.clamped_steps == 0 and not [n for n in _check_result(mesh, cfg, plan, layers) if "clamped" in n]
    capped = tagas_levels(lambda tau: 1.0, 1e-3, 1.0, cfg.levels)  # steps clamped to step_min: at the cap
    (note,) = [n for n in _check_result(mesh, cfg, capped, layers) if "clamped" in n]
    assert f"clamped {capped.clamped_steps} of {len(capped.tau) - 1} steps to levels.step_min = 0.05 (it places at most 21" in note


def test_api_arguments_of_the_wrong_kind_are_named_errors(tmp_path):
    """What a notebook user may pass: a dict for a config or toolpath options is read as its
    table; anything else is a named error, not an AttributeError deep inside."""
    from igl_slicer.errors import ConfigError, OutputPathError

    s = tube(n_around=16)
    m = Mesh(s.V, s.F)
    r = slice_mesh(m, config={"levels": {"layer_height_mm": 30.0}}, geodesic="dijkstra")
    assert r.config.levels.layer_height_mm == 30.0
    for bad in (5, "x", [1]):
        with pytest.raises(ConfigError, match="config must be a SliceConfig"):
            Slicer(m, config=bad)
    with pytest.raises(ConfigError, match="units must be a word"):
        Mesh(s.V, s.F, units=["mm"])
    with pytest.raises(ConfigError, match="on_level must be a function"):
        Slicer(m).slice(on_level=5)
    assert r.toolpath({"spacing_mm": 2.0}).options.spacing_mm == 2.0
    with pytest.raises(ConfigError, match="unknown toolpath option.*spacing"):
        r.toolpath({"spacing": 2.0})
    with pytest.raises(ConfigError, match="toolpath options must be ToolpathOptions"):
        r.toolpath(2.0)
    with pytest.raises(OutputPathError, match="the output path must be a file name"):
        r.save(None)
    with pytest.raises(ConfigError, match="force must be True or False"):
        Slicer(m).slice(force="no")
    from igl_slicer.errors import MeshFormatError
    from igl_slicer.intake import load_mesh

    with pytest.raises(MeshFormatError, match="got a Mesh .*loaded already: pass it to Slicer or slice_mesh"):
        load_mesh(m)
    with pytest.raises(MeshFormatError, match=r"load_mesh\(\(shape.V, shape.F\)\)"):
        load_mesh(s)


def test_too_few_samples_for_a_long_curve_are_warned_about():
    """4 samples of a closed ring of radius 50 mm (the last repeats the first: a triangle): the
    chords' midpoints lie 25 mm inside the wall, more than half the 10 mm layer height; the points
    themselves are on the surface, so only this says so."""
    s = tube(n_around=48)
    m = Mesh(s.V, s.F)
    cfg = SliceConfig().replace(**{"curves.samples": 4})
    r = slice_mesh(m, layer_height_mm=10.0, config=cfg, geodesic="dijkstra")
    (note,) = [w for w in r.warnings if "stray" in w]
    assert "from the surface (more than half the layer height, 10 mm): curves.samples = 4" in note
    off = float(note.split("stray up to ")[1].split(" mm")[0])
    assert 50 * (1 - np.cos(np.pi / 3)) * 0.95 < off < 50 * (1 - np.cos(np.pi / 3)) * 1.05
    assert not [w for w in slice_mesh(m, layer_height_mm=10.0, geodesic="dijkstra").warnings if "stray" in w]


# ------------------------------------------------------------------- parts with one opening
def sphere_cap(keep, radius=50.0, levels=4):
    """An icosphere of ``radius`` mm with only the faces whose corners all pass ``keep(z)``: one loop."""
    import igl

    V, F = igl.icosahedron()
    for _ in range(levels):
        V, F = igl.upsample(V, F, 1)
        V = V / np.linalg.norm(V, axis=1, keepdims=True)
    V = radius * V
    F = F[keep(V[F][:, :, 2]).all(axis=1)]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(used.size)
    return Mesh(np.ascontiguousarray(V[used]), remap[F])


@pytest.mark.parametrize("part, side, method", [("dome", "lower", "lower"), ("bowl", "upper", "upper"),
                                                ("dome", "lower", "planar"), ("bowl", "upper", "planar")])
def test_a_part_with_one_opening_slices_with_the_single_distance_and_planar_fields(part, side, method):
    # a dome, cup or vase with a base has one interface: the paper's fields need two and say
    # which field slices it; the distance from the loop (and the height) slice it, from the loop
    # to the apex (dome) or from the lowest point to the rim (bowl), with no empty layer at the point end
    from igl_slicer.errors import BoundaryError
    from igl_slicer.model import PolylineIndex

    mesh = sphere_cap((lambda z: z > -20.0) if part == "dome" else (lambda z: z < 20.0))
    slicer = Slicer(mesh)
    b = slicer.features()[0]
    assert [(loop.side, loop.rule) for loop in b.loops] == [(side, "bottom" if side == "lower" else "top")]
    for paper in ("conformal", "paper", "both"):
        with pytest.raises(BoundaryError, match=rf"1 boundary loop, {side} interface; the {paper} field needs a "
                                                rf"lower and an upper interface\. Slice it with --method {side} "):
            slicer.slice(layer_height_mm=5.0, method=paper)
    wrong = "upper" if side == "lower" else "lower"
    with pytest.raises(BoundaryError, match=rf"the {wrong} field needs an? {wrong} interface"):
        slicer.slice(layer_height_mm=5.0, method=wrong)
    result = slicer.slice(layer_height_mm=5.0, method=method)
    full = [layer for layer in result.layers if not layer.partial]
    assert all(layer.curves for layer in result.layers)
    assert [layer.index for layer in result.layers] == list(range(len(result.layers)))
    loop_layer = full[0] if side == "lower" else full[-1]
    if method != "planar":  # the loop is the layer (planar's end level is the loop's lowest or highest point)
        d = PolylineIndex([c.points for c in loop_layer.curves]).distance(mesh.V[b.loops[0].vertices])
        assert len(loop_layer.curves) == 1 and d.max() < 1e-9 * mesh.bbox_diagonal
    f = result.field  # the field's extent: the height (planar) or the distance from the loop to the point end
    extent = float(np.ptp(mesh.V[:, 2])) if method == "planar" else float((f.d_lower if side == "lower" else f.d_upper).max())
    assert abs(len(full) - extent / 5.0) <= 2
    s = result.evaluate().summary()
    assert s["conformance"] == 1.0
    if (part, method) == ("bowl", "planar"):  # the baseline's own faults: its first ring is 5 mm above
        assert s["coverage_max_mm"] < 30.0  # the bowl's flat bottom point (22 mm away along it)
        return
    assert 0.95 < s["h_eff_rel_median"] < 1.05
    # the point end is printed up to about a layer from the point: the controller does not merge its
    # remainder into a last level that is only a point (planar left a 25 mm cap on the dome)
    assert s["coverage_max_mm"] < 6.5


def arch(R=60.0, r=10.0, n_u=48, n_v=16):
    """Half a torus standing on its two feet (two loops in the plane z = 0): an arch, mm."""
    u = np.linspace(0.0, np.pi, n_u + 1)
    v = np.linspace(0.0, 2 * np.pi, n_v, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = np.stack([(R + r * np.cos(W)) * np.cos(U), r * np.sin(W), (R + r * np.cos(W)) * np.sin(U)], axis=-1).reshape(-1, 3)
    V[:, 2] = np.where(np.abs(V[:, 2]) < 1e-9, 0.0, V[:, 2])
    F = []
    for i in range(n_u):
        for j in range(n_v):
            a, b, c, d = i * n_v + j, i * n_v + (j + 1) % n_v, (i + 1) * n_v + j, (i + 1) * n_v + (j + 1) % n_v
            F += [(a, c, d), (a, d, b)]
    return Mesh(V, np.array(F))


@pytest.mark.parametrize("tilt_deg", [0.0, 1e-6, 1.0])
def test_an_arch_on_its_two_feet_slices_from_both_with_the_lower_field(tilt_deg):
    # the part rises from both loops: both lower, at one height or not (tilted 1 degree, one foot
    # stands 2 mm higher, which eq. 13-14 made the upper interface: 37 layers from foot to foot); the
    # two-sided fields refuse it and say how to give it an upper side; the distance from the feet
    # slices it, the legs' rings merging over the top and closing at a point
    from igl_slicer.errors import BoundaryError

    mesh = arch()
    t = np.radians(tilt_deg)
    R = np.array([[np.cos(t), 0.0, -np.sin(t)], [0.0, 1.0, 0.0], [np.sin(t), 0.0, np.cos(t)]])
    mesh = Mesh(mesh.V @ R.T, mesh.F)
    slicer = Slicer(mesh)
    b = slicer.features()[0]
    assert [(loop.side, loop.rule) for loop in b.loops] == [("lower", "bottom")] * 2
    with pytest.raises(BoundaryError, match=r"2 boundary loops, all lower interfaces; the both field needs a lower "
                                            r"and an upper interface.*name one loop upper \(--upper ID"):
        slicer.slice(layer_height_mm=5.0)
    result = slicer.slice(layer_height_mm=5.0, method="lower")
    counts = [len(layer.curves) for layer in result.layers if not layer.partial]
    assert counts[0] == 2 and counts[-1] == 1 and all(counts)  # two feet, one ring at the top
    s = result.evaluate().summary()
    assert s["conformance"] == 1.0 and s["coverage_max_mm"] < 1.5 * 5.0


def test_the_one_loop_of_a_sphere_open_at_its_equator_is_no_place_to_start_a_print():
    # one-sided, the window just below the equator is lower by where the part lies, but the surface
    # leaves it sideways halfway up the part: the classification says a print cannot start there
    mesh = sphere_cap(lambda z: z > -51.0)  # the whole sphere ...
    V, F = mesh.V, mesh.F
    Z = V[F][:, :, 2]
    keep = ~((Z.min(axis=1) > -8.0) & (Z.max(axis=1) < 0.0) & (V[F][:, :, 0].min(axis=1) > 40.0))  # ... a window at x = 50
    F = F[keep]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(used.size)
    b = Slicer(Mesh(V[used], remap[F])).features()[0]
    (loop,) = b.loops
    assert loop.side == "lower" and not loop.printable
    assert len(b.warnings) == 1 and "loop 0 is a lower interface" in b.warnings[0] and "cannot start" in b.warnings[0]
    dome = Slicer(sphere_cap(lambda z: z > -20.0)).features()[0]
    assert dome.loops[0].printable and dome.warnings == ()


def flat_based_cup(radius=40.0, height=60.0):
    """A tube closed at z = 0 by a fan of faces round a centre vertex: a cup (a vase with a base)."""
    s = tube(radius=radius, height=height, n_around=32, n_along=12)
    m = Mesh(s.V, s.F)
    bottom = next(loop for loop in m.boundary_loops if m.V[loop, 2].max() < 1e-9)
    c = len(m.V)
    fan = np.c_[np.roll(bottom, -1), bottom, np.full(bottom.size, c)]  # the rim's opposite way round
    return Mesh(np.vstack([m.V, [[0.0, 0.0, 0.0]]]), np.vstack([m.F, fan]))


def test_a_cup_starts_on_its_base_on_the_bed_not_in_mid_air(caplog):
    # the upper field of a cup is lowest at its base's centre: a layer starts there, on the bed; the
    # slice used to warn it started in mid-air, at no height minimum, "check the interface loops"
    import logging

    mesh = flat_based_cup()
    b = Slicer(mesh).features()[0]
    assert [(loop.side, loop.rule) for loop in b.loops] == [("upper", "top")]
    result = Slicer(mesh).slice(layer_height_mm=5.0, method="upper")
    lift = result.field.minima
    assert lift.remaining.size >= 1 and lift.on_bed.all()
    assert not [w for w in result.warnings if "mid-air" in w]
    # a bowl on its side: its override's warning is logged once (the loop was classified twice)
    with caplog.at_level(logging.WARNING, logger="igl_slicer"):
        Slicer(sphere_cap(lambda z: z < 20.0)).slice(layer_height_mm=5.0, method="lower",
                                                      config=SliceConfig().replace(**{"boundaries.lower_ids": [0]}))
    assert sum("cannot start" in r.getMessage() for r in caplog.records) == 1


@pytest.mark.parametrize("method", ["lower", "upper"])
def test_the_single_distance_baselines_leave_no_empty_layer_at_their_far_end(method):
    # the far end of a distance from one side is the point farthest from it, on the other side's
    # loops or not: where it is not, the level there is a point, and no layer
    s = branch(target_vertices=3000)
    result = Slicer(Mesh(s.V, s.F)).slice(layer_height_mm=10.0, method=method)
    assert all(layer.curves for layer in result.layers)

"""Partial layers (igl_slicer.partial, issue 12): gaps filled, full layers untouched, print order, JSON."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import igl
import numpy as np
import pytest

from igl_slicer import examples
from igl_slicer.cli import _common
from igl_slicer.config import PartialConfig, SliceConfig
from igl_slicer.curves import extract_segments
from igl_slicer.errors import ConfigError
from igl_slicer.mesh import Mesh
from igl_slicer.metrics import effective_layer_height
from igl_slicer.model import Curve, Layer, closest_on_polylines
from igl_slicer.partial import (
    LayerDistances, clip_curve, depth_of, field_at, gap_interpolant, halvings, interleave, plan_gaps, resolve_placement,
    threshold,
)
from igl_slicer.slicer import Slicer, slice_mesh
from igl_slicer.slices import read_slices
from igl_slicer.surface import SurfaceProjector

H = 15.0


@pytest.fixture(scope="module")
def ladder_runs():
    """The default ladder (inclined rungs, flat field on them), sliced with and without partial layers."""
    s = examples.ladder()
    slicer = Slicer(Mesh(s.V, s.F, units="mm"))
    cfg = SliceConfig().replace(**{"field.method": "both"})
    on = slicer.slice(cfg, layer_height_mm=H)
    off = slicer.slice(cfg.replace(**{"partial.enabled": False}), layer_height_mm=H)
    return on, off, on.evaluate().summary(), off.evaluate().summary()


def test_partial_layers_close_the_gaps_that_full_layers_leave(ladder_runs):
    on, off, s_on, s_off = ladder_runs
    assert s_off["partial_layers"] == 0
    assert s_off["coverage_max_rel"] > 1.0  # the gap is there without them
    assert s_on["partial_layers"] > 0
    assert s_on["coverage_max_rel"] <= 0.75
    assert s_on["h_eff_rel_in_band"] >= 0.99
    assert s_on["h_eff_rel_in_band"] > s_off["h_eff_rel_in_band"]
    # closure and interface adherence are judged on the full layers and unchanged
    assert s_on["conformance"] == 1.0 and s_on["layers"] == s_off["layers"]
    assert s_on["lower_adherence_max_mm"] == s_off["lower_adherence_max_mm"]
    assert s_on["upper_adherence_max_mm"] == s_off["upper_adherence_max_mm"]


def test_full_layers_are_unchanged_by_partial_layers(ladder_runs):
    on, off, _, _ = ladder_runs
    full = [layer for layer in on.layers if not layer.partial]
    assert len(full) == len(off.layers)
    for a, b in zip(full, off.layers):
        assert a.level == b.level and len(a.curves) == len(b.curves)
        for ca, cb in zip(a.curves, b.curves):
            assert np.array_equal(ca.points, cb.points) and ca.closed == cb.closed


def test_partial_layers_sit_between_their_neighbours_in_print_order_and_field_value(ladder_runs):
    on, _, _, _ = ladder_runs
    layers = on.layers
    assert [layer.index for layer in layers] == list(range(len(layers)))
    assert not layers[0].partial and not layers[-1].partial
    f, F = on.field.values, on.mesh.F
    full_pos = [i for i, layer in enumerate(layers) if not layer.partial]
    for a, b in zip(full_pos[:-1], full_pos[1:]):
        lo, up = layers[a].level, layers[b].level
        levels = [layers[i].level for i in range(a + 1, b)]
        assert all(lo < t < up for t in levels)
        assert levels == sorted(levels)  # bottom-up within a gap
        for i in range(a + 1, b):
            for c in layers[i].curves:
                # the field at the curve's points (faces' mean value: within an edge of the point)
                fv = f[F[c.faces]]
                assert fv.max(axis=1).min() >= lo - 1e-9 and fv.min(axis=1).max() <= up + 1e-9


def test_partial_flag_survives_the_json_round_trip(ladder_runs, tmp_path):
    on, _, _, _ = ladder_runs
    back = read_slices(on.save(tmp_path / "ladder.json"))
    assert [layer.partial for layer in back.layers] == [layer.partial for layer in on.layers]
    assert len(back.partial_layers) == on.slices.summary()["partial_layers"] > 0
    assert [len(layer.curves) for layer in back.layers] == [len(layer.curves) for layer in on.layers]


def test_no_partial_layer_on_a_uniform_tube():
    s = examples.tube(radius=40.0, height=200.0)
    r = Slicer(Mesh(s.V, s.F, units="mm")).slice(layer_height_mm=10.0)
    assert not any(layer.partial for layer in r.layers)
    assert r.evaluate().summary()["coverage_max_rel"] <= 0.75


def test_halvings_and_thresholds():
    h = 10.0
    np.testing.assert_array_equal(halvings([5.0, 15.0, 15.1, 25.0, 25.1, 50.0, 50.1, np.inf], h, 1.5, 1.25),
                                  [0, 0, 1, 1, 2, 2, 3, 0])
    assert threshold(1, h, 1.5, 1.25) == 15.0 and threshold(2, h, 1.5, 1.25) == 25.0
    assert [depth_of(Fraction(1, 2)), depth_of(Fraction(3, 4)), depth_of(Fraction(5, 8))] == [1, 2, 3]


def _line(n=101, closed=False):
    x = np.linspace(0.0, 100.0, n)
    P = np.c_[x, np.zeros(n), np.zeros(n)]
    if closed:
        t = np.linspace(0.0, 2 * np.pi, n)
        P = np.c_[50 * np.cos(t), 50 * np.sin(t), np.zeros(n)]
        P[-1] = P[0]
    return Curve(P, np.tile([0.0, 1.0, 0.0], (n, 1)), closed)


def test_clip_keeps_the_wide_run_and_tapers_to_end_spacing():
    h, cfg = 1.0, PartialConfig()
    c = _line()
    x = c.points[:, 0]
    s = np.interp(x, [0, 30, 50, 70, 100], [0.5, 0.5, 2.0, 0.5, 0.5])  # a bump of the gap to 2 h
    pieces = clip_curve(c, s, 1, h, cfg, min_length=1.0)
    assert len(pieces) == 1 and not pieces[0].closed
    ends = pieces[0].points[[0, -1], 0]
    # s >= end_spacing (1.2) on x in [30 + 0.7/1.5 * 20, 70 - ...]: the ends sit there exactly
    np.testing.assert_allclose(ends, [30 + 20 * 0.7 / 1.5, 70 - 20 * 0.7 / 1.5], atol=1e-9)
    assert clip_curve(c, s, 2, h, cfg, min_length=1.0) == []  # 2 h < threshold of depth 2 (2.5 h)
    assert clip_curve(c, s, 1, h, cfg, min_length=200.0) == []  # shorter than min_length
    assert clip_curve(c, np.full(len(x), 1.4), 1, h, cfg, min_length=1.0) == []  # never above h_max


def test_clip_of_a_closed_curve_wide_all_round_stays_closed_and_wraps_otherwise():
    h, cfg = 1.0, PartialConfig()
    c = _line(closed=True)
    whole = clip_curve(c, np.full(c.n_points, 3.0), 1, h, cfg, min_length=1.0)
    assert len(whole) == 1 and whole[0].closed and whole[0] is c
    s = np.full(c.n_points, 0.5)
    s[:10] = s[-10:] = 2.0  # wide across the seam: one open piece through it
    pieces = clip_curve(c, s, 1, h, cfg, min_length=1.0)
    assert len(pieces) == 1 and not pieces[0].closed
    assert np.isclose(np.linalg.norm(pieces[0].points - c.points[0], axis=1), 0).any()


def test_h_eff_support_is_the_nearest_layer_printed_since_the_last_full_one():
    # a flat wall y = 0 (normals +y), horizontal lines: full z = 0, partial z = 0.5 h over x < 50, full z = h
    def line(z, x0=0.0, x1=100.0, n=51):
        x = np.linspace(x0, x1, n)
        return Curve(np.c_[x, np.zeros(n), np.full(n, z)], np.tile([0.0, 1.0, 0.0], (n, 1)), False)

    h = 10.0
    layers = [Layer(0, 0.0, (line(0.0),)), Layer(1, 0.5, (line(5.0, 0.0, 50.0),), partial=True),
              Layer(2, 1.0, (line(10.0),))]
    he = effective_layer_height(layers, h)
    x = layers[2].curves[0].points[:, 0]
    top = he[2][0]
    np.testing.assert_allclose(top[x < 49], 5.0)
    np.testing.assert_allclose(top[x > 51], 10.0)
    np.testing.assert_allclose(he[1][0], 5.0)
    # without the flag the partial layer would be the only support of layer 2
    plain = effective_layer_height(layers, h, partial=[False, False, False])
    assert np.isnan(plain[2][0][x > 51]).all()


def test_interleave_numbers_layers_by_print_position():
    c = _line()
    full = [Layer(0, 0.0, (c,)), Layer(1, 1.0, (c,))]
    out = interleave(full, {0: (Layer(-1, 0.25, (c,), True), Layer(-1, 0.5, (c,), True))})
    assert [(layer.index, layer.level, layer.partial) for layer in out] == [
        (0, 0.0, False), (1, 0.25, True), (2, 0.5, True), (3, 1.0, False)]
    assert out[3].curves[0] is c


def test_config_section_validation_toml_and_cli(tmp_path):
    assert SliceConfig().partial.enabled and SliceConfig().partial.h_max == 1.5
    for bad in ({"h_max": 0.5}, {"end_spacing": 2.0}, {"min_length": -1}, {"max_depth": 0},
                {"placement": "nowhere"}, {"enabled": "yes"}, {"h_split": 2.0}):
        with pytest.raises(ConfigError, match="partial"):
            SliceConfig.from_dict({"partial": bad})
    p = tmp_path / "c.toml"
    p.write_text("[partial]\nenabled = false\nh_max = 2.0\n")
    cfg = SliceConfig.from_toml(p)
    assert not cfg.partial.enabled and cfg.partial.h_max == 2.0
    import argparse

    q = argparse.ArgumentParser()
    _common.add_mesh_arguments(q, None)
    _common.add_slice_arguments(q)
    assert not _common.config_from(q.parse_args(["--no-partial-layers"])).partial.enabled
    assert _common.config_from(q.parse_args([])).partial.enabled


def test_layer_distances_answer_as_closest_on_polylines_however_they_are_asked(ladder_runs):
    _, off, _, _ = ladder_runs
    mesh, layers = off.mesh, off.layers
    dist = LayerDistances(mesh)
    rng = np.random.default_rng(0)
    for k in (0, len(layers) // 2, len(layers) // 2, len(layers) - 1):  # one layer twice: cached answers
        idx = rng.choice(mesh.n_vertices, 400, replace=False)
        want = closest_on_polylines(mesh.V[idx], [c.points for c in layers[k]])[0]
        assert np.array_equal(dist.at_vertices(layers[k], idx), want)
        assert np.array_equal(dist.at_vertices(layers[k], idx[::-1]), want[::-1])
        more = rng.choice(mesh.n_vertices, 50)  # with repeats, partly asked before
        both = np.r_[idx[:20], more, more]
        assert np.array_equal(dist.at_vertices(layers[k], both),
                              closest_on_polylines(mesh.V[both], [c.points for c in layers[k]])[0])
        assert np.array_equal(dist.at(layers[k], mesh.V[idx]), want)
        assert dist.index(layers[k]) is dist.index(layers[k])  # built once
    empty = Layer(0, 0.0, ())
    assert np.isinf(dist.at_vertices(empty, np.arange(3))).all() and np.isinf(dist.at(empty, mesh.V[:3])).all()


def test_shared_layer_distances_change_no_plan_or_interpolant(ladder_runs):
    _, off, _, _ = ladder_runs
    mesh, layers, f = off.mesh, off.layers, off.field.values
    cfg, h = PartialConfig(), mesh.to_units(H)
    dist = LayerDistances(mesh)
    plans = plan_gaps(mesh, f, layers, h, cfg, dist)
    assert plans and plans == plan_gaps(mesh, f, layers, h, cfg)
    for g in plans:
        lower, upper = layers[g.gap], layers[g.gap + 1]
        assert np.array_equal(gap_interpolant(mesh, f, lower, upper, dist), gap_interpolant(mesh, f, lower, upper))


def test_interpolant_levels_cross_only_faces_where_the_field_meets_the_gap(ladder_runs):
    _, off, _, _ = ladder_runs
    mesh, layers, f = off.mesh, off.layers, off.field.values
    fF = f[mesh.F]
    for k in range(len(layers) - 1):
        lower, upper = layers[k], layers[k + 1]
        u = gap_interpolant(mesh, f, lower, upper)
        meets = (fF.min(axis=1) <= upper.level) & (fF.max(axis=1) >= lower.level)
        for phi in (1e-9, 0.125, 0.5, 0.875, 1 - 1e-9):
            assert meets[extract_segments(mesh, u, phi).faces].all()


def test_clipped_pieces_end_on_the_surface_of_a_coarse_curved_part():
    """F4: a piece's new ends are projected (the chord between two samples cuts through a curved,
    coarse strut), with the face that holds them and the surface normal there."""
    s = examples.truss_segment(genus=2, target_vertices=2000)  # mean edge 1.4 h at h = 15
    mesh = Mesh(s.V, s.F, units="mm")
    r = Slicer(mesh).slice(layer_height_mm=H)
    curves = [c for layer in r.layers if layer.partial for c in layer.curves]
    assert len(curves) > 10 and any(not c.closed for c in curves)
    P = np.concatenate([c.points for c in curves])
    faces = np.concatenate([c.faces for c in curves])
    N = np.concatenate([c.normals for c in curves])
    tol = 1e-9 * mesh.bbox_diagonal
    assert np.sqrt(igl.point_mesh_squared_distance(P, mesh.V, mesh.F)[0]).max() <= tol
    proj = SurfaceProjector(mesh)
    bary = proj.barycentric(P, faces)  # clipped to the face: reproduces P only if the face holds it
    held = np.einsum("ij,ijk->ik", bary, mesh.V[mesh.F[faces]])
    assert np.linalg.norm(held - P, axis=1).max() <= tol
    np.testing.assert_allclose(N, proj.normals(faces, bary), atol=1e-9)


def _fan_tube(side=60.0, height=120.0, step=5.0):
    """A square tube on a ``step`` grid whose wall y = -side/2 is two fans of slivers (from the
    bottom of one side column and the top of the other): faces up to 17 h long at h = 10."""
    n, rows = int(round(side / step)), int(round(height / step))
    z = np.linspace(0.0, height, rows + 1)
    t = np.linspace(0.0, 1.0, n + 1)[:-1]
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * side / 2
    cols = [corners[k] + u * (corners[(k + 1) % 4] - corners[k]) for k in range(4) for u in t]
    keep = [j for j in range(4 * n) if not 0 < j < n]  # the fan wall has no inner columns
    at = {j: i for i, j in enumerate(keep)}
    V = np.array([[*cols[j], zz] for j in keep for zz in z])

    def v(j, i):
        return at[j % (4 * n)] * (rows + 1) + i

    F = [q for j in range(n, 4 * n) for i in range(rows)
         for q in ((v(j, i), v(j + 1, i), v(j + 1, i + 1)), (v(j, i), v(j + 1, i + 1), v(j, i + 1)))]
    F += [q for i in range(rows) for q in ((v(0, 0), v(n, i), v(n, i + 1)), (v(n, rows), v(0, i + 1), v(0, i)))]
    return Mesh(V, np.array(F, dtype=np.int64), units="mm")


@pytest.mark.parametrize("placement", ["auto", "distance"])
def test_partial_layers_stay_in_their_band_on_a_wall_of_huge_slivers(placement):
    """F2: on faces much larger than h the interpolant's iso-curves ran across full layers (and
    were printed before them); every partial point now keeps its field value inside its gap's band."""
    mesh = _fan_tube()
    h = 10.0
    r = Slicer(mesh).slice(SliceConfig().replace(**{"partial.placement": placement}), layer_height_mm=h)
    f, proj = r.field.values, SurfaceProjector(mesh)
    full = [layer for layer in r.layers if not layer.partial]
    lower = {}
    for layer in r.layers:  # the full layer printed last before each partial one
        if not layer.partial:
            k = full.index(layer)
        else:
            lower[layer.index] = k
    tracks = LayerDistances(mesh)
    touching = 0
    for layer in r.layers:
        if not layer.partial:
            continue
        k = lower[layer.index]
        lo, up = full[k].level, full[k + 1].level
        for c in layer.curves:
            fv = field_at(proj, f, c.points, c.faces)
            assert fv.min() >= lo - 1e-6 * (up - lo) and fv.max() <= up + 1e-6 * (up - lo)
            touching += any(tracks.at(fl, c.points).min() < 0.05 * h for fl in full)
    assert touching == 0  # no partial curve touches (or crosses) a full layer


def test_auto_placement_reads_field_where_a_share_of_the_area_lies_on_faces_far_larger_than_h():
    fan = _fan_tube()  # a quarter of the area on slivers up to 134 mm long
    assert fan.mean_edge_length < 10.0  # the mean alone would say distance at h = 10
    assert resolve_placement(fan, 10.0, PartialConfig()) == "field"
    assert resolve_placement(fan, 70.0, PartialConfig()) == "distance"  # no face longer than 2 h
    assert resolve_placement(fan, 10.0, PartialConfig(placement="distance")) == "distance"  # as asked
    s = examples.tube(radius=40.0, height=200.0)
    tube = Mesh(s.V, s.F, units="mm")
    e = tube.mean_edge_length
    assert resolve_placement(tube, 1.5 * e, PartialConfig()) == "distance"
    assert resolve_placement(tube, 0.9 * e, PartialConfig()) == "field"  # mean edge > h


def _banded_tube(jitter: float, seed: int = 0):
    """A tube, r 30 mm, 150 mm tall, with rows 0.5 mm apart in z 50-100 mm (2 mm elsewhere), the rows
    of that band jittered radially by ``jitter`` mm (a scan-like crumpled band)."""
    z = np.r_[np.arange(0.0, 50.0, 2.0), np.arange(50.0, 100.0, 0.5), np.arange(100.0, 150.01, 2.0)]
    n = 96
    th = 2 * np.pi * np.arange(n) / n
    band = ((z > 52) & (z < 98))[:, None]
    r = 30.0 + jitter * np.random.default_rng(seed).standard_normal((z.size, n)) * band
    V = np.c_[(r * np.cos(th)).ravel(), (r * np.sin(th)).ravel(), np.repeat(z, n)]
    i, j = np.arange(n), np.arange(z.size - 1)
    a = (j[:, None] * n + i[None, :]).ravel()
    b = (j[:, None] * n + (i[None, :] + 1) % n).ravel()
    return V, np.r_[np.c_[a, b, b + n], np.c_[a, b + n, a + n]]


def test_layers_squashed_on_a_crumpled_band_are_warned_about():
    """Distances along a crumpled band exceed the height it climbs, so the full layers come out closer
    than the layer height there (0.44 h on the sweep's scanned vase): the slicer says so; a smooth tube
    with the same rows gets no such warning."""
    rough = slice_mesh(Mesh(*_banded_tube(0.8)), layer_height_mm=10)
    close = [w for w in rough.warnings if "surface is rough" in w]
    assert len(close) == 1 and "smooth or remesh it" in close[0]
    smooth = slice_mesh(Mesh(*_banded_tube(0.0)), layer_height_mm=10)
    assert not [w for w in smooth.warnings if "surface is rough" in w]


def test_a_gap_wider_than_max_depth_halvings_fill_is_named():
    # 8 layer heights apart at depth 3 is filled (gaps of 1 h are left); 40 apart needs 5 halvings:
    # depth 3 leaves 5 h, and the slice says where and what to raise
    from igl_slicer.partial import GapPlan, capped_note

    s = examples.tube()
    mesh = Mesh(s.V, s.F, name="tube.npz")
    h = 5.0
    config = PartialConfig()
    filled = GapPlan(0, 8 * h, 3, (), (), needed=3, widest_at=-1)
    assert capped_note(mesh, [filled], h, config) is None
    wide = GapPlan(1, 40 * h, 3, (), (), needed=5, widest_at=7)
    note = capped_note(mesh, [filled, wide], h, config)
    at = [round(float(x), 1) for x in mesh.V[7]]
    assert note == (f"tube.npz: in 1 gap(s) the full layers lie up to 40.0 h apart, more than partial.max_depth = 3 "
                    f"halvings fill: gaps up to 5.0 h are left, first near {at} mm; raise partial.max_depth (a config's "
                    "[partial] max_depth, up to 8; 5 here), or check the interface loops: a loop in the middle of the "
                    "build range made upper packs the layers below it and spreads those above")


@pytest.mark.skipif(not (Path(__file__).resolve().parents[2] / "shared" / "data" / "facade_infill.obj").exists(),
                    reason="../shared/data is not present")
def test_the_facade_infill_says_its_widest_gap_is_beyond_max_depth():
    from igl_slicer.intake import load_mesh

    mesh = load_mesh(Path(__file__).resolve().parents[2] / "shared" / "data" / "facade_infill.obj", keep_largest=True)
    result = Slicer(mesh).slice(layer_height_mm=4.0)
    (note,) = [w for w in result.warnings if "halvings fill" in w]
    assert "partial.max_depth = 3" in note and "5 here" in note
    deeper = Slicer(mesh).slice(Slicer(mesh).config.replace(**{"partial.max_depth": 5}), layer_height_mm=4.0)
    assert not [w for w in deeper.warnings if "halvings fill" in w]
    assert deeper.evaluate().summary()["coverage_max_rel"] < result.evaluate().summary()["coverage_max_rel"]

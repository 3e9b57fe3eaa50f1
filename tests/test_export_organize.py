"""The organisation rules checked exactly on hand-made rings: direction, seams, spacing, travels, lifts."""

import re

import numpy as np
import pytest

from igl_slicer.errors import ConfigError
from igl_slicer.toolpath.organize import ToolpathOptions, organize, plane_basis
from igl_slicer.model import Curve, Layer, Slices, closest_on_polylines

R, H, N_AROUND = 20.0, 2.0, 64


def ring(z, phase=0.0, cw=False, centre=(0.0, 0.0), radius=R, n=N_AROUND):
    t = phase + 2 * np.pi * np.arange(n) / n
    if cw:
        t = t[::-1]
    P = np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.full(n, z)], axis=1)
    Nrm = np.stack([np.cos(t), np.sin(t), np.zeros(n)], axis=1)
    return Curve.from_points(P, Nrm, closed=True)


def slices_of(layers):
    return Slices(tuple(Layer(k, k / 3, cs) for k, cs in enumerate(layers)), units="mm", layer_height_mm=H)


@pytest.fixture(scope="module")
def four_input():
    return [ring(0.0).replace(), ring(H, cw=True, phase=2.0), ring(2 * H, phase=np.pi / N_AROUND, cw=True),
            ring(3 * H, phase=-1.0)]


@pytest.fixture(scope="module")
def four():
    # mixed directions and seams; layer 2 half a sample out of phase
    layers = [[ring(0.0)], [ring(H, cw=True, phase=2.0)], [ring(2 * H, phase=np.pi / N_AROUND, cw=True)],
              [ring(3 * H, phase=-1.0)]]
    opt = ToolpathOptions(spacing_mm=1.5, clearance_radius_mm=4.0, lift_mm=1.0, speed_mm_s=20.0)
    return organize(slices_of(layers), options=opt)


def test_four_ring_tube_direction_seam_spacing(four, four_input):
    tp = four
    assert tp.n_paths == 4 and tp.path_layer.tolist() == [0, 1, 2, 3]
    for j, sl in enumerate(tp.paths()):
        P = tp.points[sl]
        assert np.sum(P[:-1, 0] * P[1:, 1] - P[1:, 0] * P[:-1, 1]) > 0  # counter-clockwise from +z
        assert np.allclose(P[:, 2], j * H)
        # seam: first layer at its extreme point towards -x (seam angle 180); then at the point of the
        # ring nearest (across the axis) to the seam below
        if j == 0:
            np.testing.assert_allclose(P[0], [-R, 0.0, 0.0], atol=1e-12)
        else:
            below = tp.points[tp.path_start[j - 1]]
            ring_pts = four_input[j].points
            q = closest_on_polylines(below[None] + [0, 0, j * H - below[2]], [ring_pts])[2]
            np.testing.assert_allclose(P[0], q[0], atol=1e-9)
            assert np.linalg.norm(P[0, :2] - below[:2]) < 0.05  # stacked within a fraction of a sample
        ds = np.linalg.norm(np.diff(P, axis=0), axis=1)
        n = int(np.ceil(ds.sum() / 1.5 - 1e-9))
        assert len(ds) == n and np.allclose(ds, ds.sum() / n, rtol=1e-3)  # uniform in arc length
    # vertical wall: up = tool axis = +z, x = direction of travel, h = H everywhere (first layer: bed H below)
    np.testing.assert_allclose(tp.zaxis, np.tile([0.0, 0.0, 1.0], (tp.n_points, 1)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", tp.xaxis, tp.tangents), 1.0, atol=1e-2)
    np.testing.assert_allclose(tp.layer_height, H, rtol=2e-4)  # rings out of phase: chords differ by 1e-4
    np.testing.assert_allclose(tp.speed, 20.0, rtol=2e-4)  # h = h_ref: the reference speed
    assert tp.bed_height == pytest.approx(-H)
    first = tp.path_slice(0)
    np.testing.assert_allclose(tp.support[first][:, 2], -H)
    assert tp.extrude.sum() == tp.n_points - 4 and not tp.extrude[tp.path_start[1:] - 1].any()


def test_four_ring_tube_travels_and_lift(four):
    tp = four
    assert len(tp.travels) == 4
    np.testing.assert_allclose(tp.travels[0], [tp.points[0] + [0, 0, 1.0], tp.points[0]])
    for j in range(1, 4):
        e, s = tp.points[tp.path_start[j] - 1], tp.points[tp.path_start[j]]
        top = j * H + 1.0  # the next ring's start is the highest thing near the move, then the lift
        assert tp.travel_height[j] == pytest.approx(top)
        np.testing.assert_allclose(tp.travels[j], [e, [e[0], e[1], top], [s[0], s[1], top], s], atol=1e-12)
    assert np.median(tp.travel_straight) < 2 * H  # seams stacked: each travel is one layer step


def test_direction_cw_and_seam_angle():
    layers = [[ring(0.0)], [ring(H)]]
    tp = organize(slices_of(layers), options=ToolpathOptions(direction="cw", seam_angle_deg=90.0, spacing_mm=2.0))
    for sl in tp.paths():
        P = tp.points[sl]
        assert np.sum(P[:-1, 0] * P[1:, 1] - P[1:, 0] * P[:-1, 1]) < 0
        assert P[0, 1] == pytest.approx(R) and P[0, 0] == pytest.approx(0.0, abs=1e-9)  # +y side
    e1, e2 = plane_basis(np.array([0.0, 0.0, 1.0]))
    assert np.allclose(e1, [1, 0, 0]) and np.allclose(e2, [0, 1, 0])


def test_branch_order_respects_clearance_and_lifts_over_the_taller_tube():
    far = (100.0, 0.0)
    layers = [[ring(k * H), ring(k * H, centre=far)] for k in range(4)]
    opt = ToolpathOptions(order="branches", clearance_height_mm=2.5 * H, spacing_mm=2.0, clearance_radius_mm=5.0,
                          lift_mm=1.0)
    tp = organize(slices_of(layers), options=opt)
    # tube A (curve 0) three layers (its top stays within 2.5 H of B's bottom), then B to the top, then A
    assert list(zip(tp.path_layer.tolist(), tp.path_curve.tolist())) == [
        (0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 0)]
    assert len(set(tp.path_branch.tolist())) == 2
    # from the top of B (3 H) back to A's layer 3: over A's printed rings (2 H) and B's (3 H)
    assert tp.travel_height[7] == pytest.approx(3 * H + 1.0)
    assert tp.travel_height[3] == pytest.approx(2 * H + 1.0)  # A's layer 2 is the highest near the move A -> B
    with pytest.raises(ConfigError, match="toolpath.order"):
        ToolpathOptions(order="zigzag")


def test_open_curves_and_partial_layers_keep_their_place():
    arc = Curve.from_points(ring(1.0).points[:20], ring(1.0).normals[:20], closed=False)
    layers = (Layer(0, 0.0, (ring(0.0),)), Layer(1, 0.2, (arc,), partial=True), Layer(2, 0.4, (ring(H),)))
    tp = organize(Slices(layers, layer_height_mm=H), options=ToolpathOptions(spacing_mm=1.0))
    assert tp.path_layer.tolist() == [0, 1, 2] and tp.path_partial.tolist() == [False, True, False]
    assert tp.path_closed.tolist() == [True, False, True]
    sl = tp.path_slice(1)
    P = tp.points[sl]
    assert np.sum(P[:-1, 0] * P[1:, 1] - P[1:, 0] * P[:-1, 1]) > 0  # the open arc runs ccw too
    np.testing.assert_allclose(tp.support_distance[sl], 1.0, atol=1e-3)  # rests on ring 0, 1 mm below (chords)


def cone_layers(tilt_deg=40.0, n_layers=4):
    """Rings of a cone leaning inwards by ``tilt_deg`` (an overhang), outward normals."""
    t = np.radians(tilt_deg)
    out = []
    for k in range(n_layers):
        c = ring(k * H, radius=R - k * H * np.tan(t), n=256)
        nrm = c.normals * np.cos(t) + [0.0, 0.0, 1.0] * np.array([[np.sin(t)]])  # tilted up
        out.append([Curve.from_points(c.points, nrm, closed=True)])
    return out


def test_tool_axis_tilt_limit_and_speed_modes_on_an_overhang():
    t = np.radians(40.0)
    sl = slices_of(cone_layers())
    free = organize(sl, options=ToolpathOptions(spacing_mm=1.0, max_tilt_deg=90.0))
    np.testing.assert_allclose(free.overhang_deg, 40.0, atol=0.05)  # the in-surface up vector leans 40 deg
    np.testing.assert_allclose(np.einsum("ij,ij->i", free.zaxis, free.up), 1.0, atol=1e-12)
    limited = organize(sl, options=ToolpathOptions(spacing_mm=1.0, max_tilt_deg=20.0))
    np.testing.assert_allclose(np.degrees(np.arccos(limited.zaxis[:, 2])), 20.0, atol=1e-6)
    R3 = np.stack([limited.xaxis, limited.yaxis, limited.zaxis], axis=2)
    assert np.abs(np.einsum("nji,njk->nik", R3, R3) - np.eye(3)).max() < 1e-12
    axis = organize(sl, options=ToolpathOptions(spacing_mm=1.0, tool_blend=1.0))
    np.testing.assert_allclose(axis.zaxis[:, 2], 1.0, atol=1e-12)
    # layers H apart along the axis are H / cos(40) apart along the wall: slower for the same section
    rest = axis.layer > 0
    np.testing.assert_allclose(axis.layer_height[rest], H / np.cos(t), rtol=2e-3)
    np.testing.assert_allclose(axis.speed[rest], 30.0 * np.cos(t), rtol=2e-3)
    np.testing.assert_allclose(axis.flow[rest], 1.0, rtol=1e-9)
    flow = organize(sl, options=ToolpathOptions(spacing_mm=1.0, speed_mode="flow"))
    np.testing.assert_allclose(flow.speed, 30.0)
    np.testing.assert_allclose(flow.flow[rest], 1 / np.cos(t), rtol=2e-3)


def test_shipped_example_exports_to_every_format(tmp_path):
    from igl_slicer.examples import load_example
    from igl_slicer.toolpath import export
    from igl_slicer.slicer import slice_mesh

    mesh = load_example()
    slices = slice_mesh(mesh).slices
    tp, written = export(slices, mesh, printpoints=tmp_path / "p.json", gcode=tmp_path / "p.gcode",
                         robot=tmp_path / "p.csv")
    assert [p.name for p in written] == ["p.json", "p.gcode", "p.csv"]
    assert tp.n_paths == len(slices.curves) and all(p.stat().st_size > 0 for p in written)
    assert (tmp_path / "p.gcode").read_text().count("\nG1 ") > tp.n_points


# ------------------------------------------------------------------- layer height: absent, overridden, absurd
def test_layers_without_a_layer_height_need_layer_height_mm(tmp_path):
    from igl_slicer.errors import SlicesFileError
    from igl_slicer.toolpath import export

    layers = [[ring(H * k)] for k in range(4)]
    none = Slices(tuple(Layer(k, k / 3, cs) for k, cs in enumerate(layers)), units="mm", layer_height_mm=float("nan"))
    with pytest.raises(SlicesFileError, match=r"the slices file gives no layer height.*pass layer_height_mm "
                                              r"\(CLI: --layer-height\)"):
        organize(none)
    with pytest.raises(SlicesFileError, match="gives no layer height"):
        export(none, gcode=tmp_path / "x.gcode")
    assert not (tmp_path / "x.gcode").exists()
    given = organize(none, layer_height_mm=H)
    same = organize(slices_of(layers))
    assert given.layer_height_target == same.layer_height_target == H
    np.testing.assert_array_equal(given.points, same.points)
    np.testing.assert_array_equal(given.speed, same.speed)
    tp, written = export(none, gcode=tmp_path / "x.gcode", layer_height_mm=H)
    assert written == [tmp_path / "x.gcode"] and tp.n_points == same.n_points
    # the override wins over the file's value
    assert organize(slices_of(layers), layer_height_mm=1.0).layer_height_target == 1.0
    for bad in (0.0, -1.0, float("inf"), float("nan"), 2e4, "2"):
        with pytest.raises(ConfigError, match="layer_height_mm"):
            organize(none, layer_height_mm=bad)


def test_a_layer_height_beyond_the_parts_extent_is_refused():
    from igl_slicer.errors import SlicesFileError

    layers = [[ring(H * k)] for k in range(4)]  # 40 x 40 x 6 mm: diagonal 56.9 mm
    huge = Slices(tuple(Layer(k, k / 3, cs) for k, cs in enumerate(layers)), units="mm", layer_height_mm=1000.0)
    with pytest.raises(SlicesFileError, match=r"layer height 1000 mm exceeds the extent of the layers themselves "
                                              r"\(56\.88\d* mm"):
        organize(huge)
    with pytest.raises(ConfigError, match=r"layer_height_mm 60 mm exceeds the extent"):
        organize(huge, layer_height_mm=60.0)
    assert organize(huge, layer_height_mm=H).n_paths == 4


def test_points_under_printed_material_are_flagged(caplog):
    """A ring printed below a ring printed before it (the same column, 4 h higher) cannot be
    reached by a vertical nozzle: every point of it is flagged, with a warning; a stacked tube
    printed bottom up, and a low ring printed first, have none."""
    from igl_slicer.toolpath.organize import under_printed

    opt = ToolpathOptions(spacing_mm=1.5, clearance_radius_mm=4.0, lift_mm=1.0)
    tube = organize(slices_of([[ring(k * H)] for k in range(4)]), options=opt)
    assert not tube.under_printed.any() and tube.summary()["points_under_printed"] == 0
    with caplog.at_level("WARNING", logger="igl_slicer"):
        tp = organize(slices_of([[ring(4 * H)], [ring(0.0)]]), options=opt)
    second = tp.path_slice(1)
    assert tp.under_printed[second].all() and not tp.under_printed[tp.path_slice(0)].any()
    assert tp.summary()["points_under_printed"] == second.stop - second.start
    assert any("lie under material printed before them" in r.getMessage() for r in caplog.records)
    # the cone: material beside a point counts only when it rises more than the distance across
    a, start = np.array([0.0, 0.0, 1.0]), np.array([0, 1, 2, 3])
    P = np.array([[0.0, 0.0, 10.0], [3.0, 0.0, 12.0], [0.0, 0.0, 0.0]])  # q, a point beside and above it, p under q
    assert under_printed(P, a, start, 4.0, 1.0).tolist() == [False, False, True]
    P2 = np.array([[3.5, 0.0, 2.0], [0.0, 0.0, 0.0], [9.0, 9.0, 9.0]])  # 3.5 across, 2 higher: outside the cone
    assert under_printed(P2, a, start, 4.0, 1.0).tolist() == [False, False, False]
    P3 = np.array([[2.0, 0.0, 3.0], [0.0, 0.0, 0.0], [9.0, 9.0, 9.0]])  # 2 across, 3 higher: inside
    assert under_printed(P3, a, start, 4.0, 1.0).tolist() == [False, True, False]
    P4 = np.array([[5.0, 0.0, 30.0], [0.0, 0.0, 0.0], [9.0, 9.0, 9.0]])  # beyond the radius
    assert under_printed(P4, a, start, 4.0, 1.0).tolist() == [False, False, False]
    # a slimmer nozzle (30 degrees: 2 across needs 2 / tan 30 = 3.46 higher) clears P3, not a point 4 higher
    assert under_printed(P3, a, start, 4.0, 1.0, cone_deg=30.0).tolist() == [False, False, False]
    P5 = np.array([[2.0, 0.0, 4.0], [0.0, 0.0, 0.0], [9.0, 9.0, 9.0]])
    assert under_printed(P5, a, start, 4.0, 1.0, cone_deg=30.0).tolist() == [False, True, False]
    # the grid bounds settle what the exact check would: the same flags on a random cloud
    rng = np.random.default_rng(3)
    Q = rng.uniform(0.0, 10.0, (400, 3))
    cuts = np.arange(0, 401, 20)
    brute = np.zeros(400, dtype=bool)
    for i in range(400):
        first = cuts[np.searchsorted(cuts, i, side="right") - 1]
        d = np.linalg.norm(Q[:first, :2] - Q[i, :2], axis=1)
        brute[i] = bool(np.any((d <= 2.0) & (Q[:first, 2] - Q[i, 2] > np.maximum(0.5, d / np.tan(np.radians(40.0))))))
    assert brute.any() and (under_printed(Q, a, cuts, 2.0, 0.5, cone_deg=40.0) == brute).all()
    with pytest.raises(ConfigError, match="nozzle_cone_deg"):
        ToolpathOptions(nozzle_cone_deg=90.0)


def test_options_take_any_real_number_and_name_what_is_not_one():
    o = ToolpathOptions(spacing_mm=np.float32(2.5), lift_mm=np.int64(3), max_tilt_deg=30)
    assert (o.spacing_mm, o.lift_mm, o.max_tilt_deg) == (2.5, 3.0, 30.0) and type(o.lift_mm) is float
    for bad, key in (({"tool_blend": None}, "tool_blend"), ({"seam_angle_deg": "90"}, "seam_angle_deg"),
                     ({"spacing_mm": True}, "spacing_mm")):
        with pytest.raises(ConfigError, match=f"toolpath.{key} = .* must be a number"):
            ToolpathOptions(**bad)


def test_a_spacing_that_would_fill_memory_is_refused_before_resampling():
    """Four rings of 2 pi 20 mm: 502.6 mm of path. A spacing of 1e-5 mm would take 5e7 points
    (gigabytes); it is refused naming the count, while 1e-4 mm (5e6 points' worth) is allowed."""
    from igl_slicer.toolpath.organize import MAX_PRINT_POINTS, _check_point_count

    layers = [[ring(k * H)] for k in range(4)]
    length = sum(float(np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum()) for layer in layers for c in layer)
    expected = f"about {length / 1e-5:.3g} print points ({length:.6g} mm of path at a spacing of 1e-05 mm), more than 1e+07"
    with pytest.raises(ConfigError, match=re.escape(expected) + ": raise the spacing"):
        organize(slices_of(layers), options=ToolpathOptions(spacing_mm=1e-5))
    _check_point_count(layers, length / MAX_PRINT_POINTS, 1.0)  # exactly at the cap: allowed
    # the default spacing is the layer height: a layer height in the wrong units is caught too
    with pytest.raises(ConfigError, match="print points"):
        organize(slices_of(layers), layer_height_mm=1e-6)

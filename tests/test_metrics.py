"""Evaluation metrics (paper sec. 3.4, eq. 43-47, plus coverage, adherence, on-surface error).

Layer sets are built here analytically: rings on a cylinder of radius R, flat or cut by tilted
planes, and rings through the vertices of :func:`igl_slicer.examples.tube`, whose quads are planar
so points on its ring polygons lie exactly on the mesh.
"""

from __future__ import annotations

import json
import math

import igl
import numpy as np
import pytest

from igl_slicer.errors import BoundaryError, ConfigError, SlicesFileError
from igl_slicer.examples import tube
from igl_slicer.mesh import Mesh
from igl_slicer.metrics import (
    effective_layer_height,
    evaluate,
    format_table,
    interface_conformance,
    layer_height_gradient,
    polyline_distance,
)
from igl_slicer.model import Curve
from igl_slicer.slices import read_slices, slices_from_dict

R, H = 50.0, 5.0


def circle(z0, tan=0.0, n=720, phase=0.0, reverse=False, radius=R, closed=True):
    """Ring on the cylinder cut by the plane ``z = z0 + tan * y``; outward normals."""
    phi = 2 * np.pi * np.arange(n) / n + phase
    if reverse:
        phi = phi[::-1]
    P = np.c_[radius * np.cos(phi), radius * np.sin(phi), z0 + radius * tan * np.sin(phi)]
    N = np.c_[np.cos(phi), np.sin(phi), np.zeros(n)]
    if closed:
        P, N = np.vstack([P, P[:1]]), np.vstack([N, N[:1]])
    return Curve(P, N, closed)


def tilted_exact(phi, tan, h=H, radius=R):
    """Exact h_eff between the cuts z = tan*y and z = -h + tan*y at azimuth phi.

    The plane through p with normal t (t is orthogonal to the radial normal here) meets the lower
    ring q(psi) where (q - p).t = 0, i.e.
    ``R sin(psi - phi) + R tan^2 cos(phi) (sin psi - sin phi) = h tan cos(phi)``; Newton from psi = phi.
    """
    c = np.cos(phi)
    psi = phi.copy()
    for _ in range(30):
        g = radius * np.sin(psi - phi) + radius * tan**2 * c * (np.sin(psi) - np.sin(phi)) - h * tan * c
        dg = radius * np.cos(psi - phi) + radius * tan**2 * c * np.cos(psi)
        psi = psi - g / dg
    p = np.c_[radius * np.cos(phi), radius * np.sin(phi), radius * tan * np.sin(phi)]
    q = np.c_[radius * np.cos(psi), radius * np.sin(psi), -h + radius * tan * np.sin(psi)]
    return np.linalg.norm(q - p, axis=1)


# ------------------------------------------------------------------------------ h_eff, eq. 43-45
def test_flat_rings_have_h_eff_h_and_zero_gradient():
    # alternate orientation and sample phase: b flips with t, chords do not line up
    layers = [[circle(k * H, n=400, phase=0.37 * k, reverse=k % 2 == 1)] for k in range(5)]
    h = effective_layer_height(layers, H)
    assert np.all(np.isnan(h[0][0]))
    for k in range(1, 5):
        np.testing.assert_allclose(h[k][0], H, rtol=1e-6)
    grad, norm, means = layer_height_gradient(layers, h)
    assert np.all(np.isnan(grad[0][0]))
    np.testing.assert_allclose(means[1:], H, rtol=1e-6)
    for k in range(1, 5):
        assert grad[k][0].shape == (400,)
        assert np.nanmax(grad[k][0]) < 1e-5
        assert np.nanmax(norm[k][0]) < 1e-5 / H


@pytest.mark.parametrize("theta_deg", [20.0, 35.0])
def test_tilted_rings_match_geometry(theta_deg):
    tan = math.tan(math.radians(theta_deg))
    n = 720
    layers = [[circle(k * H, tan, n=n, reverse=k == 2)] for k in range(3)]
    h = effective_layer_height(layers, H)
    phi = 2 * np.pi * np.arange(n) / n
    exact = tilted_exact(phi, tan)
    np.testing.assert_allclose(h[1][0][:-1], exact, rtol=1e-4)
    np.testing.assert_allclose(h[2][0][:-1], exact[::-1], rtol=1e-4)  # reversed ring, same geometry
    # to first order the wall is a plane with line slope tan*cos(phi): h / sqrt(1 + (tan cos phi)^2)
    first_order = H / np.sqrt(1 + (tan * np.cos(phi)) ** 2)
    np.testing.assert_allclose(h[1][0][:-1], first_order, rtol=0.02)
    assert h[1][0][0] == pytest.approx(H * math.cos(math.radians(theta_deg)), rel=1e-3)  # phi = 0
    assert h[1][0][n // 4] == pytest.approx(H, rel=1e-6)  # phi = 90 deg: the cut is horizontal there
    grad, norm, means = layer_height_gradient(layers, h)
    P = layers[1][0].points
    g_exact = np.abs(np.diff(np.append(exact, exact[0]))) / np.linalg.norm(np.diff(P, axis=0), axis=1)
    np.testing.assert_allclose(grad[1][0], g_exact, atol=3e-4)
    assert g_exact.max() > 0.005  # the gradient is real, not noise
    np.testing.assert_allclose(norm[1][0], grad[1][0] / np.mean(h[1][0][:-1]), rtol=1e-12)


def test_side_is_one_per_curve():
    # the previous layer: a full ring h below and a quarter arc h/2 above the current ring
    quarter = circle(1.5 * H, n=720, closed=False)
    arc = Curve(quarter.points[:181], quarter.normals[:181], False)
    layers = [[circle(0.0), arc], [circle(H, phase=0.001)]]
    h = effective_layer_height(layers, H)
    np.testing.assert_allclose(h[1][0], H, rtol=1e-6)


def test_crossings_off_the_binormal_are_rejected():
    # an inner wall (ring of radius R - 2, 1 mm above p): the plane through p with normal t meets
    # it 63.4 deg off b (chord 2 mm inward, 1 mm up), nearer than the ring h below
    inner = circle(H + 1.0, radius=R - 2.0)
    layers = [[circle(0.0), inner], [circle(H)]]
    h = effective_layer_height(layers, H)  # max_angle_deg = 60
    np.testing.assert_allclose(h[1][0], H, rtol=1e-9)
    h70 = effective_layer_height(layers, H, max_angle_deg=70.0)
    np.testing.assert_allclose(h70[1][0], math.sqrt(5.0), rtol=1e-9)


def test_points_beyond_the_search_radius_get_nan():
    layers = [[circle(0.0)], [circle(4 * H)]]
    assert np.all(np.isnan(effective_layer_height(layers, H)[1][0]))
    assert np.allclose(effective_layer_height(layers, H, search_radius=5.0)[1][0], 4 * H)


def test_open_curve_tangents_at_its_ends():
    full = circle(H, closed=False)
    part = Curve(full.points[:100], full.normals[:100], False)
    h = effective_layer_height([[circle(0.0)], [part]], H)
    np.testing.assert_allclose(h[1][0], H, rtol=1e-9)


# ------------------------------------------------------------------------------ conformance, eq. 46-47
def test_conformance_lists_the_open_curve():
    layers = [[circle(k * H), circle(k * H, radius=20.0)] for k in range(3)]
    c = layers[1][0]
    layers[1][0] = Curve(c.points[:-5], c.normals[:-5], False)
    score, open_ids = interface_conformance(layers)
    assert score == pytest.approx(1 - 1 / 6)
    assert open_ids == ((1, 0),)
    assert interface_conformance([[circle(0.0)]]) == (1.0, ())


# ------------------------------------------------------------------------------ on a tube mesh
def tube_mesh(units="mm", scale=1.0):
    s = tube(radius=R, height=60.0, n_around=48, n_along=24)  # rows every 2.5 mm
    return Mesh(s.V / scale, s.F, units=units), s


def polygon_ring(z, sub=4, scale=1.0):
    """Ring through the tube's 48 vertex columns at height z, ``sub`` points per edge; on the mesh."""
    a = 2 * np.pi * np.arange(48) / 48
    corners = np.c_[R * np.cos(a), R * np.sin(a), np.full(48, z)]
    t = np.arange(sub) / sub
    nxt = np.roll(corners, -1, axis=0)
    P = (corners[:, None] + t[None, :, None] * (nxt - corners)[:, None]).reshape(-1, 3)
    N = P * np.array([1.0, 1.0, 0.0])
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return Curve(np.vstack([P, P[:1]]) / scale, np.vstack([N, N[:1]]), True)


def tube_layers(z_first=0.0, extra=(), scale=1.0):
    zs = [z_first] + [H * k for k in range(1, 13)] + list(extra)
    return [[polygon_ring(z, scale=scale)] for z in zs]


LOWER = np.arange(48)
UPPER = np.arange(24 * 48, 25 * 48)


def test_evaluate_on_a_covered_tube():
    mesh, _ = tube_mesh()
    ev = evaluate(tube_layers(), mesh, H, lower=LOWER, upper=UPPER)
    s = ev.summary()
    assert s["layers"] == 13 and s["curves"] == 13 and s["open_curves"] == 0
    assert s["conformance"] == 1.0 and s["open_curve_ids"] == []
    assert s["h_eff_rel_median"] == pytest.approx(1.0, abs=1e-9)
    assert s["h_eff_rel_iqr"] == pytest.approx(0.0, abs=1e-9)
    assert s["h_eff_rel_in_band"] == 1.0 and s["h_eff_missing"] == 0
    assert s["h_eff_points"] == 12 * 192
    assert s["gradient_p95"] == pytest.approx(0.0, abs=1e-9)
    # vertex rows lie midway between rings: max distance h/2, every vertex within h
    assert s["coverage_max_mm"] == pytest.approx(H / 2, abs=1e-9)
    assert s["coverage_max_rel"] == pytest.approx(0.5, abs=1e-9)
    assert s["coverage_within_h"] == 1.0
    assert s["lower_adherence_max_mm"] == pytest.approx(0.0, abs=1e-9)
    assert s["upper_adherence_max_mm"] == pytest.approx(0.0, abs=1e-9)
    assert s["surface_error_max_mm"] < 1e-9
    perimeter = 48 * 2 * R * math.sin(math.pi / 48)
    assert s["path_length_mm"] == pytest.approx(13 * perimeter, rel=1e-12)
    assert ev.h_eff[0][0].shape == (193,) and np.all(np.isnan(ev.h_eff[0][0]))
    for k in [k for k in s if k.endswith("_rel") and k != "path_length_rel"]:
        assert s[k] == pytest.approx(s[k[: -len("_rel")] + "_mm"] / H, abs=1e-12), k
    assert not [k for k in s if "per_rel" in k]
    json.dumps(s, allow_nan=False)  # JSON-ready
    assert "conformance" in format_table(s) and "2.5 mm (0.5 h)" in format_table(s)


def test_loops_default_to_the_classified_boundaries():
    mesh, _ = tube_mesh()
    layers = tube_layers(z_first=1.0)
    a = evaluate(layers, mesh, H).summary()
    b = evaluate(layers, mesh, H, lower=LOWER, upper=UPPER).summary()
    assert a == b
    skip = evaluate(layers, mesh, H, lower=[], upper=[]).summary()
    assert skip["lower_adherence_max_mm"] is None


def test_adherence_and_surface_error_measure_offsets():
    mesh, _ = tube_mesh()
    s = evaluate(tube_layers(z_first=1.0, extra=[61.0]), mesh, H, lower=LOWER, upper=UPPER).summary()
    assert s["lower_adherence_max_mm"] == pytest.approx(1.0, abs=1e-9)
    assert s["lower_adherence_mean_mm"] == pytest.approx(1.0, abs=1e-9)
    assert s["lower_adherence_max_rel"] == pytest.approx(0.2, abs=1e-9)
    assert s["upper_adherence_max_mm"] == pytest.approx(1.0, abs=1e-9)  # last ring 1 mm above the top loop
    assert s["surface_error_max_mm"] == pytest.approx(1.0, abs=1e-9)
    # an empty last level (a planar cut past the top) does not hide the last ring
    s = evaluate(tube_layers() + [[]], mesh, H, lower=LOWER, upper=UPPER).summary()
    assert s["layers"] == 14 and s["upper_adherence_max_mm"] == pytest.approx(0.0, abs=1e-9)


def test_results_do_not_depend_on_mesh_units():
    mm, _ = tube_mesh()
    cm, _ = tube_mesh("cm", scale=10.0)
    a = evaluate(tube_layers(z_first=1.0), mm, H, lower=LOWER, upper=UPPER).summary()
    b = evaluate(tube_layers(z_first=1.0, scale=10.0), cm, H, lower=LOWER, upper=UPPER).summary()
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], float):
            assert b[k] == pytest.approx(a[k], rel=1e-9, abs=1e-12), k
        else:
            assert a[k] == b[k], k


def test_polyline_distance_is_exact_between_samples():
    ring = circle(0.0, n=8)
    X = np.array([[0.0, 0.0, 0.0], [R * 2, 0.0, 3.0]])
    d = polyline_distance(X, [ring])
    apothem = R * math.cos(math.pi / 8)
    np.testing.assert_allclose(d, [apothem, math.hypot(R, 3.0)], rtol=1e-12)


# ------------------------------------------------------------------------------ input paths
def slices_dict(layers, units="mm"):
    return {
        "format": "igl_slicer.slices/1",
        "units": units,
        "layer_height": H,
        "layers": [
            {"index": k, "level": k / 12, "curves": [
                {"closed": c.closed, "component": 0, "points": c.points.tolist(), "normals": c.normals.tolist()}
                for c in curves]}
            for k, curves in enumerate(layers)
        ],
    }


def test_slices_dict_input_matches_arrays(tmp_path):
    mesh, _ = tube_mesh()
    layers = tube_layers(z_first=1.0)
    ref = evaluate(layers, mesh, H, lower=LOWER, upper=UPPER).summary()
    d = slices_dict(layers)
    assert evaluate(slices_from_dict(d), mesh, lower=LOWER, upper=UPPER).summary() == ref  # h from the dict
    path = tmp_path / "s.json"
    path.write_text(json.dumps(d))
    assert evaluate(read_slices(path), mesh, H, lower=LOWER, upper=UPPER).summary() == ref
    with pytest.raises(ConfigError, match="units"):
        evaluate(slices_from_dict(slices_dict(layers, units="cm")), mesh, H)


def test_reader_closes_and_validates():
    ring = circle(0.0, n=10)
    open_form = {"points": ring.points[:-1].tolist(), "normals": (2 * ring.normals[:-1]).tolist(), "closed": True}
    (c,), = slices_from_dict({"layers": [{"curves": [open_form]}]}).layers
    assert c.points.shape == (11, 3) and np.array_equal(c.points[0], c.points[-1])
    np.testing.assert_allclose(np.linalg.norm(c.normals, axis=1), 1.0)
    bare = slices_from_dict({"layers": [[ring.points.tolist()]]})  # no normals, closed from the ends
    assert bare.layers[0][0].closed and not np.any(bare.layers[0][0].normals)
    with pytest.raises(SlicesFileError, match="layer 0, curve 0 has 11 normals for 12 points"):
        slices_from_dict({"layers": [{"curves": [{"points": ring.points.tolist() + [[0, 0, 0]],
                                                  "normals": ring.normals.tolist()}]}]})
    with pytest.raises(SlicesFileError, match=r"layer 1, curve 0: 'points' must be a list of \[x, y, z\]"):
        slices_from_dict({"layers": [[ring.points.tolist()], [np.zeros((4, 2)).tolist()]]})
    bad = ring.points.copy()
    bad[3, 1] = np.nan
    with pytest.raises(SlicesFileError, match=r"non-finite point\(s\) or normal\(s\), first at \[3\]"):
        Curve(bad, ring.normals, True)


def test_bad_arguments_raise_named_errors():
    mesh, _ = tube_mesh()
    layers = tube_layers()
    with pytest.raises(ConfigError, match="positive"):
        evaluate(layers, mesh, -1.0, lower=LOWER, upper=UPPER)
    with pytest.raises(ConfigError, match="not a number"):
        evaluate(layers, mesh, lower=LOWER, upper=UPPER)
    with pytest.raises(BoundaryError, match="outside"):
        evaluate(layers, mesh, H, lower=[0, 5000], upper=UPPER)
    with pytest.raises(SlicesFileError, match="no layers"):
        evaluate([], mesh, H, lower=LOWER, upper=UPPER)


# ------------------------------------------------------------------------------ command line
def test_cli_evaluate(tmp_path, capsys):
    pytest.importorskip("igl_slicer.intake")
    from igl_slicer.cli import main

    mesh, shape = tube_mesh()
    mesh_path = tmp_path / "tube.obj"
    igl.write_triangle_mesh(str(mesh_path), shape.V, shape.F)
    layers = tube_layers(z_first=1.0)
    slices = tmp_path / "tube_slices.json"
    slices.write_text(json.dumps(slices_dict(layers)))
    out = tmp_path / "eval.json"
    assert main(["evaluate", str(slices), str(mesh_path), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "conformance" in printed and "wrote" in printed
    got = json.loads(out.read_text())
    assert got["lower_adherence_max_mm"] == pytest.approx(1.0, abs=1e-6)
    assert got["conformance"] == 1.0 and got["layers"] == 13
    assert main(["evaluate", str(slices), str(mesh_path), "--units", "cm"]) == 2
    assert "--units" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["evaluate", str(bad), str(mesh_path)]) == 2


def test_evaluation_prints_as_a_table_and_a_short_repr():
    mesh, _ = tube_mesh()
    ev = evaluate(tube_layers(z_first=1.0), mesh, H, lower=LOWER, upper=UPPER)
    assert str(ev) == format_table(ev.summary())
    assert repr(ev).startswith("Evaluation(layers=13,") and "conformance=1" in repr(ev) and len(repr(ev)) < 300


def _crossings_brute_force(U, B, M, A, C, r, cos_max):
    """Every point against every segment, one pair at a time (the definition, no candidate search)."""
    o = U.mean(axis=0)
    U, A, C = U - o, A - o, C - o
    d_plus, d_minus = np.full(len(U), np.inf), np.full(len(U), np.inf)
    for i in range(len(U)):
        if not (np.isfinite(B[i]).all() and np.isfinite(M[i]).all()):
            continue
        da, dc = A @ M[i] - U[i] @ M[i], C @ M[i] - U[i] @ M[i]
        for j in np.flatnonzero((da * dc <= 0) & (da != dc)):
            q = A[j] + da[j] / (da[j] - dc[j]) * (C[j] - A[j])
            d = math.sqrt(((q - U[i]) ** 2).sum())
            wb = (q - U[i]) @ B[i]
            if d <= r and abs(wb) >= cos_max * d:
                if wb >= 0:
                    d_plus[i] = min(d_plus[i], d)
                if wb <= 0:
                    d_minus[i] = min(d_minus[i], d)
    return d_plus, d_minus


@pytest.mark.parametrize("samples", [40, 400])
def test_crossings_candidate_search_equals_brute_force(samples):
    """The pruned candidate search of _crossings finds exactly the crossings of an all-pairs search."""
    from igl_slicer.metrics import _crossings, _segments, _unit

    rng = np.random.default_rng(samples)
    lower = [circle(0.0, tan=0.2, n=samples), circle(-1.0, n=samples // 2, radius=0.6 * R, reverse=True),
             circle(0.5, n=samples, radius=1.5 * R, closed=False)]
    upper = [circle(H, tan=0.3, n=samples, phase=0.01), circle(H + 1.0, n=samples, radius=0.6 * R)]
    wobble = [c.replace(points=c.points + rng.normal(scale=0.05, size=c.points.shape)) for c in upper]
    U = np.concatenate([c.unique_points for c in wobble])
    N = np.concatenate([c.unique_normals for c in wobble])
    T = np.concatenate([c.tangents[: len(c.unique_points)] for c in wobble])
    B = _unit(np.cross(N, T))
    M = _unit(T - np.einsum("ij,ij->i", T, N)[:, None] * N)
    A, C = _segments(lower)
    r, cos_max = 3.0 * H, math.cos(math.radians(60.0))
    got = _crossings(U, B, M, A, C, r, cos_max, 97)
    want = _crossings_brute_force(U, B, M, A, C, r, cos_max)
    for g, w in zip(got, want):  # the same crossings; distances to round-off (other summation order)
        np.testing.assert_array_equal(np.isfinite(g), np.isfinite(w))
        np.testing.assert_allclose(g[np.isfinite(g)], w[np.isfinite(w)], rtol=1e-13, atol=0)
    assert np.isfinite(got[1]).sum() > len(U) // 2  # the case has crossings to find


def test_segment_midpoints_off_the_surface_measure_the_chords_of_coarse_curves():
    # every point of a square through four of the tube's vertex columns lies on the surface; its
    # chords cut through the tube, their midpoints at R cos(45 deg) from the axis: the on-surface
    # error of the points is 0, the midpoints' is (R - R cos 45 deg) cos 3.75 deg (to the nearest facet)
    mesh, _ = tube_mesh()
    a = 2 * np.pi * np.arange(5) / 4
    square = np.c_[R * np.cos(a), R * np.sin(a), np.full(5, 30.0)]
    N = square * np.array([1.0, 1.0, 0.0]) / R
    layers = tube_layers()
    layers[6] = [Curve(square, N, True)]
    s = evaluate(layers, mesh, H, lower=LOWER, upper=UPPER).summary()
    assert s["surface_error_max_mm"] < 1e-9
    expected = (R - R * math.cos(math.pi / 4)) * math.cos(math.pi / 48)
    assert s["chord_error_max_mm"] == pytest.approx(expected, rel=1e-9)
    assert s["chord_error_max_rel"] == pytest.approx(expected / H, rel=1e-9)
    fine = evaluate(tube_layers(), mesh, H, lower=LOWER, upper=UPPER).summary()
    assert fine["chord_error_max_mm"] < 1e-9  # the polygon rings' chords lie on the facets
    assert "segment midpoints off the surface" in format_table(s)


def test_points_printed_over_nothing_are_counted_in_print_order():
    # rings every 5 mm up to 15 mm, then one at 40 mm: 25 mm (5 h) over nothing; coverage counts
    # every vertex's nearest ring, printed before or after, but support follows the print order
    mesh, _ = tube_mesh()
    zs = [0.0, 5.0, 10.0, 15.0, 40.0, 20.0, 25.0]
    layers = [[polygon_ring(z)] for z in zs]
    ev = evaluate(layers, mesh, H, lower=LOWER, upper=UPPER)
    s = ev.summary()
    assert ev.support[0].size == 0
    assert all(np.allclose(ev.support[k], H, atol=1e-9) for k in (1, 2, 3, 6))  # each ring on the one below
    assert np.allclose(ev.support[4], 25.0, atol=1e-9)  # the ring at 40 mm over the one at 15
    assert np.allclose(ev.support[5], 5.0, atol=1e-9)  # 20 mm: on the one at 15 (printed before it)
    assert s["unsupported_layers"] == [4] and s["unsupported_points"] == 192
    assert s["support_max_mm"] == pytest.approx(25.0, abs=1e-9) and s["support_max_rel"] == pytest.approx(5.0)
    assert "points over nothing" in format_table(s) and "192 in layers 4 /" in format_table(s)
    fine = evaluate(tube_layers(), mesh, H, lower=LOWER, upper=UPPER).summary()
    assert fine["unsupported_points"] == 0 and fine["unsupported_layers"] == []

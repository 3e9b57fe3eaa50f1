"""Toolpaths: aligned seams, travel order, print-point CSV."""

import csv

import numpy as np
import pytest

from igl_slicer.cli import main
from igl_slicer.config import SliceConfig
from igl_slicer.examples import branch, tube
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import slice_mesh
from igl_slicer.export.toolpath import plan_toolpath, printpoints_csv, write_printpoints_csv


@pytest.fixture(scope="module")
def tube_result():
    s = tube(radius=40.0, height=150.0, n_around=40, tilt_upper_deg=15.0)
    # full layers only: the tilted top leaves a wide last gap that would get an (open) partial layer
    return slice_mesh(Mesh(s.V, s.F), config=SliceConfig().replace(**{"curves.samples": 120, "partial.enabled": False}))


def test_seams_stack_on_a_tube(tube_result):
    path = plan_toolpath(tube_result.layers)
    starts = np.array([layer[0].points[0] for layer in path])
    azimuth = np.arctan2(starts[:, 1], starts[:, 0])
    spacing = 2 * np.pi / 119  # one sample along the ring
    assert np.ptp(np.unwrap(azimuth)) < 3 * spacing  # one seam line, not a scatter
    first = path[0][0].points
    assert first[0, 0] == pytest.approx(first[:-1, 0].min())  # first seam at the lowest x
    for layer in path:  # rotation keeps every curve closed and on its points
        for c in layer:
            np.testing.assert_array_equal(c.points[0], c.points[-1])
            assert np.allclose(np.linalg.norm(c.tangents, axis=1), 1.0)
            assert np.allclose(np.einsum("ij,ij->i", c.tangents[:-1], c.normals[:-1]), 0.0, atol=0.2)


def test_rotation_preserves_the_point_set(tube_result):
    path = plan_toolpath(tube_result.layers)
    for orig, planned in zip(tube_result.layers, path):
        a = np.round(orig.curves[0].points[:-1], 9)
        b = np.round(planned[0].points[:-1], 9)
        assert sorted(map(tuple, a)) == sorted(map(tuple, b))


def test_travel_order_starts_near_the_nozzle():
    s = branch(target_vertices=3000)
    r = slice_mesh(Mesh(s.V, s.F))
    path = plan_toolpath(r.layers)
    for prev, layer in zip(path, path[1:]):
        if len(layer) < 2:
            continue
        nozzle = prev[-1].points[-1]
        d = [np.linalg.norm(c.points[0] - nozzle) for c in layer]
        assert d[0] == min(d)


def test_csv_rows_columns_and_heights(tube_result, tmp_path):
    out = write_printpoints_csv(tube_result.slices, tmp_path / "pp.csv")
    rows = list(csv.DictReader(out.open()))
    n_points = sum(c.points.shape[0] for c in tube_result.curves)
    assert len(rows) == n_points
    assert {"x_mm", "y_mm", "z_mm", "nx", "tx", "h_mm", "travel"} <= set(rows[0])
    travel = [r for r in rows if r["travel"] == "1"]
    assert len(travel) == len(tube_result.curves)
    h = np.array([float(r["h_mm"]) for r in rows if r["layer"] == "5"])
    assert np.all((h > 13.0) & (h < 19.0))  # rings ~16 mm apart, tilting towards the top
    assert all(r["h_mm"] == "" for r in rows if r["layer"] == "0")  # nothing below the first layer
    again = printpoints_csv(plan_toolpath(tube_result.layers), "mm", 15.0)
    assert again == out.read_text()  # deterministic


def test_cli_writes_printpoints(tmp_path):
    s = tube(radius=30.0, height=60.0, n_around=24)
    mesh = tmp_path / "t.npz"
    np.savez(mesh, V=s.V, F=s.F)
    pp = tmp_path / "pp.csv"
    assert main(["slice", str(mesh), "-q", "--out", str(tmp_path / "s.json"), "--printpoints", str(pp)]) == 0
    assert pp.read_text().startswith("layer,curve,point,travel,closed,x_mm")

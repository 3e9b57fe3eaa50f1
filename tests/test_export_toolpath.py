"""Toolpaths on sliced parts: aligned seams, travel order, frames, robot CSV and the CLI."""

import csv
import io

import numpy as np
import pytest

from igl_slicer.cli import main
from igl_slicer.config import SliceConfig
from igl_slicer.examples import branch, tube
from igl_slicer.toolpath import organize, robot_csv, write_robot_csv
from igl_slicer.toolpath.organize import ToolpathOptions
from igl_slicer.toolpath.robot import COLUMNS
from igl_slicer.mesh import Mesh
from igl_slicer.model import closest_on_polylines
from igl_slicer.slicer import slice_mesh


@pytest.fixture(scope="module")
def tube_result():
    s = tube(radius=40.0, height=150.0, n_around=40, tilt_upper_deg=15.0)
    # full layers only: the tilted top leaves a wide last gap that would get an (open) partial layer
    return slice_mesh(Mesh(s.V, s.F), config=SliceConfig().replace(**{"curves.samples": 120, "partial.enabled": False}))


@pytest.fixture(scope="module")
def tube_path(tube_result):
    return organize(tube_result.slices, options=ToolpathOptions(spacing_mm=5.0))


def test_seams_stack_on_a_tube(tube_path):
    tp = tube_path
    starts = tp.points[tp.seams]
    azimuth = np.arctan2(starts[:, 1], starts[:, 0])
    spacing = 2 * np.pi / 119  # one sample along the ring
    assert np.ptp(np.unwrap(azimuth)) < 3 * spacing  # one seam line, not a scatter
    first = tp.points[tp.path_slice(0)]
    assert first[0, 0] == pytest.approx(first[:-1, 0].min())  # first seam at the lowest x
    for sl in tp.paths():  # every path closed, tangents unit, frames orthonormal
        np.testing.assert_array_equal(tp.points[sl][0], tp.points[sl][-1])
        assert np.allclose(np.linalg.norm(tp.tangents[sl], axis=1), 1.0)
    R = np.stack([tp.xaxis, tp.yaxis, tp.zaxis], axis=2)
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-9
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.abs(np.einsum("ij,ij->i", tp.up, tp.tangents)).max() < 1e-9  # up across the bead


def test_resampled_points_lie_on_the_curves(tube_result, tube_path):
    tp = tube_path
    for j, sl in enumerate(tp.paths()):
        curve = tube_result.slices.layers[tp.path_layer[j]].curves[tp.path_curve[j]]
        d = closest_on_polylines(tp.points[sl], [curve.points])[0]
        assert d.max() < 1e-9
        ds = np.linalg.norm(np.diff(tp.points[sl], axis=0), axis=1)
        assert ds.max() <= 5.0 + 1e-9 and ds.max() / ds.min() < 1.5  # arc-length spacing, not a count


def test_travel_order_starts_near_the_nozzle():
    s = branch(target_vertices=3000)
    r = slice_mesh(Mesh(s.V, s.F))
    tp = organize(r.slices)
    for j in range(1, tp.n_paths):
        if tp.path_layer[j] == tp.path_layer[j - 1]:
            continue  # first path of a layer: the nearest start among the layer's paths
        layer_paths = np.flatnonzero(tp.path_layer == tp.path_layer[j])
        nozzle = tp.points[tp.path_start[j] - 1]
        d = [np.linalg.norm(tp.points[tp.path_start[i]] - nozzle) for i in layer_paths]
        assert d[0] == min(d)
    # one direction round: counter-clockwise seen from +z on every curve, both arms included
    for sl in tp.paths():
        P = tp.points[sl]
        assert np.sum(P[:-1, 0] * P[1:, 1] - P[1:, 0] * P[:-1, 1]) > 0


def test_robot_csv_rows_columns_and_heights(tube_result, tube_path, tmp_path):
    out = write_robot_csv(tube_path, tmp_path / "pp.csv")
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert header[0] == "# format: igl_slicer.robot-csv/1" and any("units: mm" in h for h in header)
    rows = list(csv.DictReader(io.StringIO("\n".join(line for line in text.splitlines() if not line.startswith("#")))))
    assert tuple(rows[0]) == COLUMNS
    prints = [r for r in rows if r["travel"] == "0"]
    assert len(prints) == tube_path.n_points
    assert sum(r["travel"] == "0" and r["point"] == "0" for r in rows) == tube_path.n_paths
    h = np.array([float(r["layer_height"]) for r in prints if r["layer"] == "5"])
    assert np.all((h > 13.0) & (h < 19.0))  # rings ~16 mm apart, tilting towards the top
    h0 = np.array([float(r["layer_height"]) for r in prints if r["layer"] == "0"])
    assert np.allclose(h0, 15.0, atol=1e-4)  # flat first ring on the bed, one target height above it
    q = np.array([[float(r[k]) for k in ("q1", "q2", "q3", "q4")] for r in rows])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert robot_csv(organize(tube_result.slices, options=ToolpathOptions(spacing_mm=5.0))) == text  # deterministic


def test_cli_writes_every_format(tmp_path):
    s = tube(radius=30.0, height=60.0, n_around=24)
    mesh = tmp_path / "t.npz"
    np.savez(mesh, V=s.V, F=s.F)
    pp, g, rc = tmp_path / "pp.json", tmp_path / "p.gcode", tmp_path / "p.csv"
    assert main(["slice", str(mesh), "-q", "--out", str(tmp_path / "s.json"), "--printpoints", str(pp),
                 "--gcode", str(g), "--robot-csv", str(rc), "--spacing", "4"]) == 0
    assert pp.read_text().startswith('{"0":{"point":')
    assert g.read_text().startswith(";FLAVOR:Marlin") and rc.read_text().startswith("# format: igl_slicer.robot-csv/1")
    again = tmp_path / "again.json"
    assert main(["export", str(tmp_path / "s.json"), str(mesh), "--printpoints", str(again), "--spacing", "4"]) == 0
    assert again.read_text() == pp.read_text()  # export from the slices file = export while slicing
    assert main(["export", str(tmp_path / "s.json")]) == 2  # nothing asked for
    assert main(["export", str(tmp_path / "s.json"), "--robot-csv", str(rc), "--order", "branches",
                 "--out-units", "m"]) == 0
    assert "units: m " in rc.read_text()

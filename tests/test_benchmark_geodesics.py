"""A tiny run of benchmarks/geodesics.py: files, rows, errors within the backends' tolerances."""

import importlib.util
import json
from pathlib import Path

import igl
import numpy as np
import pytest

from igl_slicer.model import Curve

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_geodesics", ROOT / "benchmarks" / "geodesics.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)

SIZES = [1000, 2500]
BACKENDS = ["heat", "exact"]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("geodesics")
    argv = ["--sizes", *map(str, SIZES), "--backends", *BACKENDS, "--trusses", "g4-flat:2000",
            "--share-size", "0", "--repeats", "1", "--out", str(out)]
    assert bench.main(argv) == 0
    return out, json.loads((out / "geodesics.json").read_text())


def test_files_are_written(run):
    out, data = run
    for name in ("geodesics.json", "geodesics.md", "error_vs_size.png", "time_vs_size.png"):
        assert (out / name).stat().st_size > 0
    for png in ("error_vs_size.png", "time_vs_size.png"):
        assert (out / png).read_bytes()[:8] == PNG
    assert data["meta"]["figures"] == ["error_vs_size.png", "time_vs_size.png"]
    md = (out / "geodesics.md").read_text()
    assert md.count("| sphere-irregular |") == len(SIZES) * len(BACKENDS)
    assert "## Effect on slicing" in md and "## Exact backend's share" not in md  # share part was off


def test_one_row_per_size_backend_and_mesh(run):
    _, data = run
    rows = data["accuracy"]
    assert len(rows) == len(SIZES) * len(BACKENDS) * len(bench.KINDS)
    for size in SIZES:
        for backend in BACKENDS:
            got = [r for r in rows if r["size_target"] == size and r["backend"] == backend]
            assert sorted(r["kind"] for r in got) == sorted(bench.KINDS)
            for r in got:
                assert "skipped" not in r and r["finite"]
                assert abs(r["vertices"] - size) < 0.15 * size
                assert r["peak_mb"] >= r["rss_before_setup_mb"] > 0
                assert ("batch_sets" in r) == r["kind"].startswith("sphere")


def test_errors_within_backend_tolerances(run):
    _, data = run
    rows = data["accuracy"]
    for r in rows:
        assert 0 <= r["mean_rel_error"] < bench.MEAN_TOLERANCE[r["backend"]], r
        assert r["max_rel_error"] >= r["mean_rel_error"]
    exact = {(r["kind"], r["size_target"]): r for r in rows if r["backend"] == "exact"}
    heat = {(r["kind"], r["size_target"]): r for r in rows if r["backend"] == "heat"}
    for size in SIZES:
        # the regular prism is developable and every vertex sits above a ring vertex: d = z
        assert exact["cylinder-regular", size]["max_rel_error"] < 1e-9
        # the inscribed polyhedron is a little shorter than the sphere: small, but not zero
        assert 0 < exact["sphere-regular", size]["max_rel_error"] < 2e-3
        for kind in ("cylinder-irregular", "sphere-regular", "sphere-irregular"):
            assert exact[kind, size]["mean_rel_error"] < heat[kind, size]["mean_rel_error"]
    # refinement helps the exact backend on the sphere (error ~ h^2)
    assert exact["sphere-regular", SIZES[1]]["mean_rel_error"] < exact["sphere-regular", SIZES[0]]["mean_rel_error"]


def test_slicing_rows_compare_with_exact(run):
    _, data = run
    rows = {r["backend"]: r for r in data["slicing"]}
    assert set(rows) == set(BACKENDS)
    ex, ht = rows["exact"], rows["heat"]
    assert ex["same_tau_max"] == 0 and ex["same_tau_curve_count_differs"] == 0  # exact against itself
    assert ex["layers"] == ex["exact_layers"] == ht["exact_layers"] > 10
    assert 0 < ht["same_tau_mean"] < 1.0  # heat moves the layers, by less than a layer height on average
    assert ht["same_tau_p95"] <= ht["same_tau_max"]
    if ht["layers"] == ex["layers"]:
        assert ht["same_index_mean"] > 0
    else:
        assert ht["same_index_mean"] is None
    for r in rows.values():
        assert 0 <= r["conformance"] <= 1 and r["ng_median_per_mm"] > 0
        assert r["solver_cpu_s"] > 0


def test_predicted_slow_queries_are_skipped(tmp_path):
    rows = bench.accuracy_and_cost([1000, 400_000], ["exact"], ["sphere-regular"], 1, 0, 0.5, lambda m: None)
    assert len(rows) == 2 and "skipped" not in rows[0]
    assert rows[1]["size_target"] == 400_000 and rows[1]["skipped"].startswith("predicted")


def test_a_query_past_the_limit_stops_the_backend(tmp_path):
    # the exact ring query on the irregular 5k cylinder takes ~0.4 s; the limit is 0.05 s
    rows = bench.accuracy_and_cost([5000, 6000], ["exact"], ["cylinder-irregular"], 1, 0, 0.05, lambda m: None)
    assert [r["size_target"] for r in rows] == [5000, 6000]
    assert "passed 0.05 s" in rows[0]["skipped"]
    assert rows[1]["skipped"] == rows[0]["skipped"]  # marked, and not run at the larger size


# --------------------------------------------------------------------------- helpers
@pytest.mark.parametrize("irregular", [False, True])
def test_sphere_meshes(irregular):
    V, F = bench.sphere(4000, irregular)
    nu = 20
    assert len(V) == 10 * nu**2 + 2 and len(F) == 20 * nu**2
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0, rtol=1e-12)
    assert igl.is_edge_manifold(F)[0] and igl.euler_characteristic(F) == 2
    outward = np.einsum("ij,ij->i", np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), V[F].sum(axis=1))
    assert np.all(outward > 0)
    V0, F0 = bench.sphere(4000, False)
    changed = (np.sort(F0, axis=1) != np.sort(F, axis=1)).any(axis=1).mean()
    assert (changed > 0.3) if irregular else (changed == 0)


def test_cylinder_mesh_and_truth():
    V, F, src, truth = bench.make_case("cylinder-irregular", 3000)
    k = int(round(np.sqrt(3000)))
    assert len(V) == k * k and len(src) == k
    assert len(igl.boundary_loop_all(F)) == 2 and igl.is_edge_manifold(F)[0]
    np.testing.assert_array_equal(truth, V[:, 2])
    np.testing.assert_allclose(np.hypot(V[:, 0], V[:, 1]), 1.0, rtol=1e-12)


def test_layer_displacement_of_a_shifted_circle_is_the_shift():
    t = np.linspace(0, 2 * np.pi, 401)
    P = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    N = np.tile([0.0, 0.0, 1.0], (len(t), 1))
    a = [[Curve(P, N, True)]]
    b = [[Curve(P + [0, 0, 0.3], N, True)]]
    d = bench.layer_displacement(a, b)
    np.testing.assert_allclose(d, 0.3, rtol=1e-9)
    assert bench.layer_displacement(a, a).max() == 0
    assert np.isinf(bench.layer_displacement(a, [[]])).all()


def test_makespan_longest_first():
    times = [1.0, 1.0, 2.0]
    assert bench._makespan(times, 2) == 3.0
    assert bench._makespan(sorted(times, reverse=True), 2) == 2.0
    assert bench._makespan(times, 1) == 4.0

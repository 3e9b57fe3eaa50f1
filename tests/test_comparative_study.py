"""The comparative study script on a tiny configuration: its files, tables, figures and numbers."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("comparative_study", ROOT / "benchmarks" / "comparative_study.py")
cs = importlib.util.module_from_spec(_spec)
sys.modules.setdefault(_spec.name, cs)  # dataclasses look their module up there
_spec.loader.exec_module(cs)

#: two small segments: one with a 25 deg tilted upper cut (planar slicing must leave open curves
#: there: the cut spans 60 tan 25 = 28 mm > h), one with staggered horizontal cuts
SEGMENTS = (
    cs.BeamSegment("t1", 1, "outer", 2, seed=1, member_diameter=60.0, width=400.0, tilt_upper_deg=25.0, height=600.0),
    cs.BeamSegment("t2", 1, "central", 3, seed=2, member_diameter=60.0, width=400.0, stagger=50.0, height=600.0),
)
METHODS = ("conformal", "both", "planar")
FILES = (
    "conformance.csv", "conformance.md", "gradient_heff_pooled.csv", "gradient_heff_per_part.csv",
    "gradient_heff_pooled.md", "coverage_pooled.csv", "coverage_per_part.csv", "coverage_pooled.md",
    "tables.md", "study.json", "gradient_box_kde.png", "layers_t2.png", "backend_check.csv", "backend_check.md",
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("comparative")
    result = cs.run_study(
        out, segments=SEGMENTS, target_vertices=3000, data_dir=out / "absent", methods=METHODS, samples=80,
        backend="dijkstra", check_backend="heat", stream=None,
    )
    return out, result


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_every_output_file_is_written(study):
    out, _ = study
    for name in FILES:
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*.tmp")) and not list(out.glob(".*.png")), "temporary files left behind"


def test_json_holds_the_returned_study_and_only_the_beam_segments(study):
    out, result = study
    data = json.loads((out / "study.json").read_text())
    assert data == json.loads(json.dumps(result))
    assert list(data["parts"]) == ["t1", "t2"]  # the absent data folder is skipped
    assert all(p["kind"] == "beam" for p in data["parts"].values())
    assert [data["parts"][s.name]["genus"] for s in SEGMENTS] == [2, 3]
    assert data["config"]["methods"] == list(METHODS)
    assert data["config"]["samples"] == 80


def test_conformance_table_one_row_per_segment_interface_exact_methods_score_one(study):
    out, result = study
    rows = _rows(out / "conformance.csv")
    assert [r["part"] for r in rows] == ["t1", "t2"]
    assert list(rows[0]) == ["part", *METHODS]
    for r in rows:
        assert float(r["conformal"]) == 1.0
        assert float(r["both"]) == 1.0
        for m in METHODS:
            assert float(r[m]) == result["runs"][r["part"]][m]["metrics"]["conformance"]
    md = (out / "conformance.md").read_text().splitlines()
    assert sum(line.startswith("| t") for line in md) == 2


def test_planar_leaves_open_curves_on_the_tilted_segment(study):
    _, result = study
    m = result["runs"]["t1"]["planar"]["metrics"]
    assert m["conformance"] < 1.0
    assert m["open_curves"] > 0
    assert m["conformance"] == pytest.approx(1.0 - m["open_curves"] / m["curves"])


def test_pooled_numbers_are_the_sums_over_segments(study):
    _, result = study
    for m in METHODS:
        p = result["pooled_beam_segments"][m]
        runs = [result["runs"][s.name][m]["metrics"] for s in SEGMENTS]
        assert p["layers"] == sum(r["layers"] for r in runs)
        assert p["curves"] == sum(r["curves"] for r in runs)
        assert p["conformance"] == pytest.approx(1.0 - sum(r["open_curves"] for r in runs) / p["curves"])
        assert p["coverage_max_mm"] == max(r["coverage_max_mm"] for r in runs)
        assert p["gradient"]["n"] == sum(result["runs"][s.name][m]["gradient"]["n"] for s in SEGMENTS)


def test_gradient_and_h_eff_tables(study):
    out, result = study
    pooled = _rows(out / "gradient_heff_pooled.csv")
    assert [r["method"] for r in pooled] == list(METHODS)
    per_part = _rows(out / "gradient_heff_per_part.csv")
    assert [(r["part"], r["method"]) for r in per_part] == [(s.name, m) for s in SEGMENTS for m in METHODS]
    assert len(_rows(out / "coverage_per_part.csv")) == len(SEGMENTS) * len(METHODS)
    for r in pooled:
        g = result["pooled_beam_segments"][r["method"]]["gradient"]
        he = result["pooled_beam_segments"][r["method"]]["h_eff_rel"]
        assert float(r["grad median (1/mm)"]) == g["median"]
        assert 0.0 <= g["median"] <= g["p95"] <= g["max"]
        assert he["p5"] <= he["median"] <= he["p95"]
        assert 0.0 < he["in_band"] <= 1.0
    # a planar field has |grad F| = 1 / height, so the controller steps exactly h in z: on the
    # vertical chords h_eff is h
    assert result["pooled_beam_segments"]["planar"]["h_eff_rel"]["median"] == pytest.approx(1.0, abs=0.05)


def test_backend_check_has_both_backends_and_planar_does_not_depend_on_them(study):
    out, result = study
    check = result["backend_check"]
    assert list(check) == ["dijkstra", "heat"]
    assert check["dijkstra"]["pooled"] == result["pooled_beam_segments"]
    rows = _rows(out / "backend_check.csv")
    assert [(r["backend"], r["method"]) for r in rows] == [(b, m) for b in ("dijkstra", "heat") for m in METHODS]
    # the planar field is the height: no geodesic enters it, so both backends give the same layers
    a, b = check["dijkstra"]["pooled"]["planar"], check["heat"]["pooled"]["planar"]
    assert a["layers"] == b["layers"] and a["gradient"] == b["gradient"] and a["h_eff_rel"] == b["h_eff_rel"]
    # the geodesic fields do depend on it, and stay interface-exact with either
    assert check["heat"]["pooled"]["both"]["gradient"] != a["gradient"]
    assert check["heat"]["pooled"]["conformal"]["conformance"] == 1.0


def test_figures_are_readable_images(study):
    import matplotlib.image as mpimg

    out, _ = study
    for name in ("gradient_box_kde.png", "layers_t2.png"):
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400, (name, img.shape)
        assert float(img[..., :3].std()) > 0.01, f"{name} is blank"
        assert (out / name).stat().st_size > 10_000


def test_layer_figure_draws_open_curves_red_only_when_there_are_open_curves(tmp_path):
    import matplotlib.image as mpimg

    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], dtype=float)
    def rec(closed: bool):
        return cs.RunRecord(
            "x", "both", {"layers": 1, "curves": 1, "open_curves": int(not closed), "conformance": float(closed)},
            {}, 0.0, 0.0, 0.0, np.zeros(0), np.zeros(0), 0,
            curves=[(square + [0, 0, z], closed) for z in (0.0, 1.0)],
        )

    info = {"genus": 0, "vertices": 4, "interfaces": "-"}

    def reddish(path):
        img = mpimg.imread(path)[..., :3]
        return int(((img[..., 0] > 0.6) & (img[..., 1] < 0.35) & (img[..., 2] < 0.35)).sum())

    cs._plot_layers(tmp_path / "closed.png", [rec(True)], info)
    cs._plot_layers(tmp_path / "open.png", [rec(False)], info)
    assert reddish(tmp_path / "closed.png") == 0
    assert reddish(tmp_path / "open.png") > 20


def test_statistics_helpers():
    g = cs.gradient_stats(np.array([0.0, 1.0, 2.0, 3.0, 4.0, np.nan, np.inf]))
    assert g["n"] == 5 and g["median"] == 2.0 and g["iqr"] == 2.0 and g["max"] == 4.0 and g["mean"] == 2.0
    he = cs.h_eff_stats(np.array([0.4, 1.0, 1.5, 2.0, np.nan]), n_missing=1)
    assert he["n"] == 4
    assert he["in_band"] == 0.5  # 1.0 and 1.5 are in [0.5, 1.5]
    assert he["missing_fraction"] == 0.2
    empty = cs.h_eff_stats(np.zeros(0))
    assert empty["median"] is None and empty["missing_fraction"] is None


def test_robust_bandwidth_ignores_outliers():
    x = np.random.default_rng(0).normal(0.0, 1.0, 5000)
    bw = cs.robust_bandwidth(x)
    assert bw == pytest.approx(0.9 * 5000**-0.2, rel=0.05)  # sigma = 1
    y = np.concatenate([x, [1e6]])
    assert y.std() > 10_000
    assert cs.robust_bandwidth(y) == pytest.approx(bw, rel=0.05)  # the std grew 14000-fold
    assert cs.robust_bandwidth(np.array([1.0])) == 0.0

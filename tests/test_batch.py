"""igl_slicer.batch and ``igl-slicer batch``: many parts on a local cluster of worker processes.

One LocalCluster (2 worker processes, 1 thread each, bound to 127.0.0.1) serves the whole module
and is always shut down. Parts are small example tubes and a Y branch written to .npz/.obj, plus a
garbage file; ``curves.samples`` is small to keep the slicing fast.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
import cloudpickle  # noqa: E402  (a dependency of distributed)
import dask  # noqa: E402

import igl_slicer  # noqa: E402
from igl_slicer import batch  # noqa: E402
from igl_slicer.cli import build_parser, main  # noqa: E402
from igl_slicer.config import SliceConfig  # noqa: E402
from igl_slicer.errors import ConfigError, OutputPathError  # noqa: E402
from igl_slicer.examples import branch, tube  # noqa: E402
from igl_slicer.slices import read_slices  # noqa: E402

CFG = SliceConfig().replace(**{"curves.samples": 40})
GOOD = ("tube", "branch", "tilted")

# the workers cannot import this module: its functions travel by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _write_obj(path: Path, V, F) -> None:
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def client():
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # a dead worker fails its task at once
        cluster = distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                                           dashboard_address=None, silence_logs=40,
                                           scheduler_kwargs=batch._NO_DASHBOARD)
    try:
        c = distributed.Client(cluster, set_as_default=False)
        try:
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("parts")
    t = tube(radius=40.0, height=200.0, n_around=32)
    np.savez(d / "tube.npz", V=t.V, F=t.F)
    b = branch(target_vertices=2000)
    np.savez(d / "branch.npz", V=b.V, F=b.F)
    s = tube(radius=30.0, height=150.0, n_around=28, tilt_lower_deg=10.0)
    _write_obj(d / "tilted.obj", s.V, s.F)
    (d / "garbage.obj").write_bytes(b"this is not a mesh\n\x00\x01")
    return {p.stem: p for p in d.iterdir()}


@pytest.fixture(scope="module")
def first(client, inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "out"
    seen = []
    parts = [inputs["tube"], (inputs["branch"], "mm"), str(inputs["tilted"]), inputs["garbage"]]
    summary = batch.slice_many(parts, out, config=CFG, scheduler=client,
                               progress=lambda done, total, rec: seen.append((done, total, rec["part"])))
    return summary, out, seen


def _outputs(out: Path, name: str) -> list[Path]:
    folder = out / name
    return [folder / f"{name}.json", folder / f"{name}.printpoints.json", folder / f"{name}.stamp.json"]


def test_workers_import_this_checkout(client):
    files = client.run(eval, "__import__('igl_slicer').__file__")
    assert set(files.values()) == {igl_slicer.__file__}
    assert all(a.startswith("tcp://127.0.0.1:") for a in [client.scheduler.address, *files])  # localhost only


def test_summary_rows_statuses_and_errors(first):
    summary, out, seen = first
    rows = {r["part"]: r for r in summary.rows}
    assert [r["part"] for r in summary.rows] == ["tube", "branch", "tilted", "garbage"]  # input order
    assert all(rows[p]["status"] == "ok" and rows[p]["error"] == "" for p in GOOD)
    bad = rows["garbage"]
    assert bad["status"] == "failed" and bad["error_type"] == "MeshFileError"
    assert "garbage.obj" in bad["error"] and "\n" not in bad["error"]
    assert summary.failed == 1 and summary.exit_code == 1 and summary.reused == 0
    assert rows["branch"]["genus"] == 0 and rows["branch"]["upper_loops"] == 2 and rows["branch"]["saddles"] >= 1
    assert rows["tube"]["loops"] == 2 and rows["tube"]["layers"] > 5
    for p in GOOD:
        assert 0 < rows[p]["h_eff_rel_in_band"] <= 1 and rows[p]["conformance"] == 1.0
        assert rows[p]["coverage_max_mm"] > 0 and rows[p]["coverage_max_rel"] == pytest.approx(
            rows[p]["coverage_max_mm"] / 15.0)
    assert sorted(d for d, _, _ in seen) == [1, 2, 3, 4] and {t for _, t, _ in seen} == {4}
    # the tables on disk
    doc = json.loads((out / "summary.json").read_text())
    assert doc["failed"] == 1 and doc["ok"] == 3 and [r["part"] for r in doc["rows"]] == [r["part"] for r in summary.rows]
    assert "interfaces" not in doc["rows"][0]
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].split(",") == list(batch.SUMMARY_COLUMNS) and len(lines) == 5
    assert ",garbage,failed,MeshFileError," in lines[4]


def test_good_parts_complete_despite_bad_part(first):
    summary, out, _ = first
    for p in GOOD:
        json_path, points_path, stamp = _outputs(out, p)
        slices = read_slices(json_path)
        assert len(slices.layers) == next(r["layers"] for r in summary.rows if r["part"] == p)
        assert len(json.loads(points_path.read_text())) > 100  # complete: one record per print point
        assert json.loads(stamp.read_text())["record"]["status"] == "ok"
    assert not (out / "garbage").exists() or not any((out / "garbage").iterdir())
    leftovers = [f for f in out.rglob(".*") if f.is_file()]
    assert leftovers == []  # no temporary files or journals


def test_batch_output_equals_slice_command(first, inputs, tmp_path):
    _, out, _ = first
    single, points = tmp_path / "tube.json", tmp_path / "tube.printpoints.json"
    assert main(["slice", str(inputs["tube"]), "--samples", "40", "--out", str(single),
                 "--printpoints", str(points), "-q"]) == 0
    assert (out / "tube" / "tube.json").read_bytes() == single.read_bytes()
    assert (out / "tube" / "tube.printpoints.json").read_bytes() == points.read_bytes()


def test_rerun_skips_finished_parts(client, first, inputs):
    summary, out, _ = first
    before = {p: [f.stat().st_mtime_ns for f in _outputs(out, p)] for p in GOOD}
    again = batch.slice_many([inputs["tube"], inputs["branch"], inputs["tilted"], inputs["garbage"]], out,
                             config=CFG, scheduler=client)
    rows = {r["part"]: r for r in again.rows}
    assert all(rows[p]["reused"] for p in GOOD) and again.reused == 3
    assert not rows["garbage"]["reused"] and rows["garbage"]["status"] == "failed"  # failures are retried
    assert {p: [f.stat().st_mtime_ns for f in _outputs(out, p)] for p in GOOD} == before
    old = {r["part"]: r for r in summary.rows}
    assert all(rows[p]["layers"] == old[p]["layers"] and rows[p]["time_s"] == old[p]["time_s"] for p in GOOD)


def test_config_or_input_change_reruns(client, first, inputs, tmp_path):
    _, out, _ = first
    out2 = tmp_path / "out"
    shutil.copytree(out, out2)
    parts = [inputs["tube"], inputs["tilted"]]
    st = inputs["tilted"].stat()
    os.utime(inputs["tilted"], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    try:
        s = batch.slice_many(parts, out2, config=CFG, scheduler=client)
    finally:
        os.utime(inputs["tilted"], ns=(st.st_atime_ns, st.st_mtime_ns))
    assert {r["part"]: r["reused"] for r in s.rows} == {"tube": True, "tilted": False}
    s = batch.slice_many(parts[:1], out2, config=CFG.replace(**{"curves.samples": 48}), scheduler=client)
    assert not s.rows[0]["reused"] and s.rows[0]["status"] == "ok"
    assert read_slices(out2 / "tube" / "tube.json").config["curves"]["samples"] == 48


def test_manifest_sweep_overrides_and_joints(client, tmp_path):
    t = tube(radius=30.0, height=100.0, n_around=24)
    np.savez(tmp_path / "s1.npz", V=t.V, F=t.F)
    np.savez(tmp_path / "s2.npz", V=t.V + [0.0, 0.0, 100.0], F=t.F)  # stacked: the joint coincides
    np.savez(tmp_path / "s3.npz", V=(t.V + [5.0, 0.0, 200.0]) / 10.0, F=t.F)  # in cm, moved 5 mm in x
    (tmp_path / "beam.toml").write_text("""
name = "beam"
joint_tolerance_mm = 0.5
[sweep]
"levels.layer_height_mm" = [10, 20]
[[segment]]
path = "s1.npz"
config = { curves = { samples = 24 }, levels = { layer_height_mm = 99 } }
[[segment]]
path = "s2.npz"
name = "middle"
[[segment]]
path = "s3.npz"
units = "cm"
""")
    m = batch.read_manifest(tmp_path / "beam.toml")
    assert [p.name for p in m.parts] == ["s1", "middle", "s3"] and m.parts[2].units == "cm"
    s = batch.slice_many(m, tmp_path / "out", config=CFG, scheduler=client)
    assert s.variants == ["h10", "h20"] and s.failed == 0
    for v, h in (("h10", 10.0), ("h20", 20.0)):
        for name in ("s1", "middle", "s3"):
            sl = read_slices(tmp_path / "out" / v / name / f"{name}.json")
            assert sl.layer_height_mm == h  # the sweep wins over the segment's override
        assert read_slices(tmp_path / "out" / v / "s1" / "s1.json").config["curves"]["samples"] == 24
    joints = {(j["variant"], j["lower"], j["upper"]): j for j in s.joints}
    assert len(joints) == 4
    for v in ("h10", "h20"):
        assert joints[(v, "s1", "middle")]["status"] == "ok"
        assert joints[(v, "s1", "middle")]["max_distance_mm"] < 1e-6
        bad = joints[(v, "middle", "s3")]
        assert bad["status"] == "mismatch" and bad["max_distance_mm"] == pytest.approx(5.0, rel=1e-6)
        assert "5 mm apart" in bad["message"]
    assert s.bad_joints == 2 and s.exit_code == 2
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["joints"] == s.joints


def test_cli_batch_on_a_scheduler(client, inputs, tmp_path, capsys):
    address = client.scheduler.address
    rc = main(["batch", str(inputs["tube"]), str(inputs["garbage"]), "--out", str(tmp_path / "o"), "--samples", "40",
               "--layer-height", "15,20", "--scheduler", address, "-q"])
    assert rc == 2  # the garbage part failed under both layer heights
    err = capsys.readouterr().err
    assert "h15/garbage failed" in err and "h20/garbage failed" in err
    assert (tmp_path / "o" / "h20" / "tube" / "tube.json").is_file()
    rows = json.loads((tmp_path / "o" / "summary.json").read_text())["rows"]
    assert [(r["variant"], r["part"], r["status"]) for r in rows] == [
        ("h15", "tube", "ok"), ("h15", "garbage", "failed"), ("h20", "tube", "ok"), ("h20", "garbage", "failed")]


def test_weld_tolerance_reaches_each_part(client, inputs, tmp_path, capsys):
    """An unwelded seam fails without --weld-tolerance and slices with it (flag and manifest key)."""
    t = tube(radius=40.0, height=200.0, n_around=32)
    V, F = np.asarray(t.V, np.float64), np.asarray(t.F, np.int64)
    col = np.flatnonzero((np.abs(np.arctan2(V[:, 1], V[:, 0])) < 1e-9) & (V[:, 0] > 0))
    remap = dict(zip(col.tolist(), range(len(V), len(V) + col.size)))
    F2 = F.copy()
    for j in np.flatnonzero(V[F].mean(axis=1)[:, 1] > 0):  # one side of the seam uses the copies, 1e-6 away
        F2[j] = [remap.get(int(v), int(v)) for v in F[j]]
    seam = tmp_path / "seam.obj"
    _write_obj(seam, np.vstack([V, V[col] + [0.0, 1e-6, 0.0]]), F2)
    address = client.scheduler.address
    common = ["--samples", "40", "--scheduler", address, "-q", "--export", "none"]
    assert main(["batch", str(seam), "--out", str(tmp_path / "a"), *common]) == 1
    assert "seam failed" in capsys.readouterr().err
    assert main(["batch", str(seam), "--out", str(tmp_path / "b"), "--weld-tolerance", "1e-3", *common]) == 0
    assert read_slices(tmp_path / "b" / "seam" / "seam.json").mesh["intake"] == {"weld_tolerance": 1e-3}
    (tmp_path / "m.toml").write_text('[[segment]]\npath = "seam.obj"\nweld_tolerance = 1e-3\n')
    assert main(["batch", "--manifest", str(tmp_path / "m.toml"), "--out", str(tmp_path / "c"), *common]) == 0
    for bad, message in (("weld_tolerance = -1", "weld_tolerance must be"), ('keep_largest = "no"', "true or false")):
        (tmp_path / "m.toml").write_text(f'[[segment]]\npath = "seam.obj"\n{bad}\n')
        with pytest.raises(ConfigError, match=f"segment 1: .*{message}"):
            batch.read_manifest(tmp_path / "m.toml")


def test_cli_options_take_lists(capsys):
    args = build_parser().parse_args(["batch", "a.obj", "--out", "d", "--layer-height", "10,15", "--method", "both,conformal"])
    assert args.layer_height == [10.0, 15.0] and args.method == ["both", "conformal"]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["batch", "a.obj", "--out", "d", "--method", "both,magic"])
    assert "'magic' is not one of" in capsys.readouterr().err


def test_cli_without_dask_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.delitem(sys.modules, "igl_slicer.batch")
    monkeypatch.delattr(igl_slicer, "batch", raising=False)
    assert main(["batch", "a.obj", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "igl_slicer[batch]" in err[0] and "distributed" in err[0]


def test_other_exceptions_are_recorded_with_their_type(tmp_path):
    t = tube(radius=20.0, height=60.0, n_around=16)
    np.savez(tmp_path / "t.npz", V=t.V, F=t.F)

    def boom(slices, mesh):
        raise RuntimeError("writer broke\nsecond line")

    task = batch._Task(batch.Part(tmp_path / "t.npz"), "", CFG, tmp_path / "out" / "t",
                       batch._resolve_exports([("boom.txt", boom)]))
    rec = batch.run_part(task)
    assert rec["status"] == "failed" and rec["error_type"] == "RuntimeError"
    assert rec["error"] == "RuntimeError: writer broke second line"
    assert not (tmp_path / "out" / "t").exists() or not any((tmp_path / "out" / "t").iterdir())


def _die_on_tilted(slices, mesh):
    if "tilted" in mesh.name:
        os._exit(3)  # the worker process dies mid-part
    return b"fine\n"


def test_lost_worker_fails_only_its_part(client, inputs, tmp_path):
    s = batch.slice_many([inputs["tilted"], inputs["tube"]], tmp_path / "out", config=CFG, scheduler=client,
                         exports=["printpoints", ("check.txt", _die_on_tilted)])
    rows = {r["part"]: r for r in s.rows}
    assert rows["tube"]["status"] == "ok" and (tmp_path / "out" / "tube" / "tube.check.txt").read_bytes() == b"fine\n"
    assert rows["tilted"]["status"] == "failed" and rows["tilted"]["error_type"] == "KilledWorker"
    assert not (tmp_path / "out" / "tilted").exists() or not any((tmp_path / "out" / "tilted").iterdir())
    assert s.exit_code == 1


def test_parts_and_manifest_errors(tmp_path):
    with pytest.raises(ConfigError, match="two parts are named"):
        batch.as_parts(["a/x.obj", "b/x.obj"])
    with pytest.raises(ConfigError, match="cannot name an output folder"):
        batch.as_parts([batch.Part("a.obj", name="../up")])
    (tmp_path / "m.toml").write_text('name = "b"\ncolour = 1\n')
    with pytest.raises(ConfigError, match="unknown key"):
        batch.read_manifest(tmp_path / "m.toml")
    (tmp_path / "m.toml").write_text('name = "b"\n')
    with pytest.raises(ConfigError, match="no segments"):
        batch.read_manifest(tmp_path / "m.toml")
    with pytest.raises(ConfigError, match="does not exist"):
        batch.read_manifest(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="unknown export"):
        batch._resolve_exports(["gcode-x"])
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="jobs must be a whole number"):
            batch.slice_many(["a.obj"], tmp_path / "out", jobs=jobs)
    assert not (tmp_path / "out").exists()


def test_variant_labels():
    assert batch.variant_label({"levels.layer_height_mm": 10.0, "field.method": "both"}) == "h10_both"
    assert batch.variant_label({"levels.alpha": 0.25, "curves.samples": 400}) == "alpha0.25_samples400"
    assert batch.variant_label({}) == ""


def test_check_joints_pairs_loops():
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1) * 50
    left, right = (ring + [-100, 0, 0]).tolist(), (ring + [100, 0, 0]).tolist()
    lo = {"part": "a", "status": "ok", "interfaces": {"lower": [], "upper": [left, right]}}
    hi = {"part": "b", "status": "ok", "interfaces": {"lower": [right, (np.array(left) + [0, 0, 0.2]).tolist()],
                                                       "upper": []}}
    (j,) = batch.check_joints([lo, hi], 0.5)
    assert j["status"] == "ok" and j["max_distance_mm"] == pytest.approx(0.2)
    (j,) = batch.check_joints([lo, hi], 0.1)
    assert j["status"] == "mismatch" and "0.2 mm apart" in j["message"]
    (j,) = batch.check_joints([lo, dict(hi, status="failed")], 0.5)
    assert j["status"] == "unchecked"


def test_a_relative_manifest_names_files_next_to_it_whatever_the_cwd_later(tmp_path, monkeypatch):
    (tmp_path / "beam").mkdir()
    (tmp_path / "beam" / "study.toml").write_text("[levels]\nlayer_height_mm = 6\n")
    (tmp_path / "beam" / "beam.toml").write_text('config = "study.toml"\n[[segment]]\npath = "s1.npz"\n')
    monkeypatch.chdir(tmp_path)
    m = batch.read_manifest(Path("beam") / "beam.toml")
    assert m.config_path.is_absolute() and m.config_path == tmp_path / "beam" / "study.toml"
    assert Path(m.parts[0].path) == tmp_path / "beam" / "s1.npz"


# ============================================================================ sweep F fixes
def _small_tube(path: Path) -> Path:
    t = tube(radius=20.0, height=60.0, n_around=16)
    np.savez(path, V=t.V, F=t.F)
    return path


def test_distinct_swept_values_get_distinct_folders(client, tmp_path):
    h = batch.variant_label
    assert h({"levels.layer_height_mm": 10.0}) == "h10" and h({"levels.layer_height_mm": 15.0}) == "h15"
    assert h({"levels.alpha": 0.5}) == "alpha0.5" and h({"levels.alpha": 0.25}) == "alpha0.25"  # unchanged
    assert h({"levels.alpha": 0.3333333}) != h({"levels.alpha": 0.3333334})
    assert h({"levels.layer_height_mm": 10.000001}) == "h10.000001"
    part = _small_tube(tmp_path / "t.npz")
    s = batch.slice_many([part], tmp_path / "out", config=CFG, scheduler=client, exports=[],
                         sweep={"levels.layer_height_mm": [10.0, 10.000001]})
    assert s.variants == ["h10", "h10.000001"] and s.failed == 0
    for label, value in (("h10", 10.0), ("h10.000001", 10.000001)):
        stamp = json.loads((tmp_path / "out" / label / "t" / "t.stamp.json").read_text())
        assert stamp["record"]["layer_height_mm"] == value  # each folder holds its own value's result
    rows = [line.split(",") for line in (tmp_path / "out" / "summary.csv").read_text().splitlines()[1:]]
    col = batch.SUMMARY_COLUMNS.index("layer_height_mm")
    assert [(r[0], r[col]) for r in rows] == [("h10", "10"), ("h10.000001", "10.000001")]


def test_colliding_variant_labels_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"levels.layer_height_mm = 10 and levels.layer_height_mm = '10'.*'h10'"):
        batch.slice_many(["t.npz"], tmp_path / "out", sweep={"levels.layer_height_mm": [10, "10"]})
    assert not (tmp_path / "out").exists()


def _set_names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_rerun_removes_the_outputs_the_new_set_lacks(tmp_path):
    part = _small_tube(tmp_path / "t.npz")
    folder = tmp_path / "out" / "t"
    first = batch._Task(batch.Part(part), "", CFG.replace(**{"levels.layer_height_mm": 10.0}), folder,
                        batch._resolve_exports(["printpoints", ("check.txt", lambda s, m: b"x\n")]))
    assert batch.run_part(first)["status"] == "ok"
    (folder / "notes.txt").write_text("mine\n")  # a user's file: never touched
    (folder / "t.notes.txt").write_text("mine too\n")
    assert _set_names(folder) == ["notes.txt", "t.check.txt", "t.json", "t.notes.txt", "t.printpoints.json",
                                  "t.stamp.json"]
    second = batch._Task(batch.Part(part), "", CFG.replace(**{"levels.layer_height_mm": 5.0}), folder,
                         batch._resolve_exports(["gcode"]))
    assert batch.run_part(second)["status"] == "ok"
    assert _set_names(folder) == ["notes.txt", "t.gcode", "t.json", "t.notes.txt", "t.stamp.json"]
    assert read_slices(folder / "t.json").layer_height_mm == 5.0
    assert sorted(json.loads((folder / "t.stamp.json").read_text())["record"]["outputs"]) == ["t.gcode", "t.json"]
    # killed between the commit and the removal: the stale file is not in the stamp, and the next
    # run (which reuses the part) removes it
    (folder / "t.robot.csv").write_text("stale\n")
    assert batch._reusable(second)["reused"]
    assert _set_names(folder) == ["notes.txt", "t.gcode", "t.json", "t.notes.txt", "t.stamp.json"]
    # the same part fails on a rerun (the input changed): a failure removes nothing, the previous
    # set stays complete with its stamp, which no longer matches (so it is not reused)
    before = {n: (folder / n).read_bytes() for n in _set_names(folder)}
    part.write_bytes(b"not a mesh any more\n")
    rec = batch.run_part(second)
    assert rec["status"] == "failed" and rec["error_type"] == "MeshFileError"
    assert {n: (folder / n).read_bytes() for n in _set_names(folder)} == before
    assert batch._reusable(second) is None


def test_lost_worker_keeps_the_previous_set_of_its_part(client, inputs, tmp_path):
    out = tmp_path / "out"
    assert batch.slice_many([inputs["tilted"]], out, config=CFG, scheduler=client).failed == 0
    names = ["tilted.json", "tilted.printpoints.json", "tilted.stamp.json"]
    assert _set_names(out / "tilted") == names
    before = {n: (out / "tilted" / n).read_bytes() for n in names}
    s = batch.slice_many([inputs["tilted"]], out, config=CFG, scheduler=client,
                         exports=["printpoints", ("check.txt", _die_on_tilted)])
    assert s.rows[0]["error_type"] == "KilledWorker"
    # a dead worker changes nothing: the previous complete set and its stamp stay as they were
    assert {n: (out / "tilted" / n).read_bytes() for n in _set_names(out / "tilted")} == before


def test_manifest_path_and_name_must_be_strings(tmp_path, capsys):
    for body, key in (("path = 3", "path"), ('path = ["t.npz"]', "path"), ('path = "t.npz"\nname = 5', "name")):
        (tmp_path / "m.toml").write_text(f"[[segment]]\npath = \"t.npz\"\n[[segment]]\n{body}\n")
        with pytest.raises(ConfigError, match=rf"m.toml', segment 2: {key} must be a string"):
            batch.read_manifest(tmp_path / "m.toml")
        assert main(["batch", "--manifest", str(tmp_path / "m.toml"), "--out", str(tmp_path / "o"), "-q"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"segment 2: {key} must be a string" in err[0]
    with pytest.raises(ConfigError, match="name must be a string"):
        batch.Part("a.obj", name=5)


def test_manifest_must_be_a_small_regular_file(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # read, it blocks until a writer comes: one comes, so that a regression fails, not hangs

    def writer():
        try:
            with open(fifo, "w") as fh:
                fh.write('[[segment]]\npath = "t.npz"\n')
        except BrokenPipeError:
            pass

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        with pytest.raises(ConfigError, match=r"pipe.toml: is a named pipe \(FIFO\), not a regular manifest file"):
            batch.read_manifest(fifo)
    finally:
        fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # a reader: the writer's open returns
        thread.join(5)
        os.close(fd)
    with pytest.raises(ConfigError, match="/dev/null: is a character device, not a regular manifest file"):
        batch.read_manifest("/dev/null")  # as /dev/zero, which never ends
    with pytest.raises(ConfigError, match="is a directory, not a regular manifest file"):
        batch.read_manifest(tmp_path)
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(batch.MAX_MANIFEST_BYTES + 1)  # sparse: nothing is written
    with pytest.raises(ConfigError, match=f"holds {batch.MAX_MANIFEST_BYTES + 1} bytes"):
        batch.read_manifest(big)


def test_joint_tolerance_must_be_positive_and_finite(tmp_path, capsys):
    for tol in ("nan", "-1", "0", "inf"):
        assert main(["batch", "t.npz", "--out", str(tmp_path / "o"), "--check-joints", tol, "-q"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--check-joints must be a positive finite number" in err[0]
        with pytest.raises(ConfigError, match="joint_tolerance_mm .*must be a positive finite number"):
            batch.slice_many(["t.npz"], tmp_path / "o", joint_tolerance_mm=float(tol))
    (tmp_path / "m.toml").write_text('joint_tolerance_mm = inf\n[[segment]]\npath = "t.npz"\n')
    with pytest.raises(ConfigError, match="joint_tolerance_mm must be a positive finite number"):
        batch.read_manifest(tmp_path / "m.toml")
    assert not (tmp_path / "o").exists()


def test_unwritable_output_folder_fails_before_any_part_runs(tmp_path, monkeypatch):
    def no_cluster(*args):
        raise AssertionError("a part was scheduled")

    monkeypatch.setattr(batch, "_connect", no_cluster)
    part = _small_tube(tmp_path / "t.npz")
    # an existing folder that takes no new files, even for root (who ignores permission bits)
    with pytest.raises(OutputPathError, match="the output folder /proc/self is not writable"):
        batch.slice_many([part], "/proc/self", config=CFG)
    with pytest.raises(OutputPathError, match=r"the output folder /proc/self/study is not writable \(the folder "
                                              r"/proc/self, where"):
        batch.slice_many([part], "/proc/self/study", config=CFG)


def test_output_folder_must_be_a_folder(tmp_path, monkeypatch, capsys):
    (tmp_path / "afile").write_text("x\n")
    with pytest.raises(OutputPathError, match="afile is a file, not a folder"):
        batch.slice_many(["t.npz"], tmp_path / "afile")
    with pytest.raises(OutputPathError, match="/dev/null is a character device, not a folder"):
        batch.slice_many(["t.npz"], "/dev/null")
    with pytest.raises(OutputPathError, match="output folder is empty"):
        batch.slice_many(["t.npz"], "")
    monkeypatch.chdir(tmp_path)
    assert main(["batch", "t.npz", "--out", "", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "output folder is empty" in err[0]
    assert _set_names(tmp_path) == ["afile"]  # nothing written into the current folder


def test_a_file_name_that_cannot_name_a_folder_says_how_to_fix_it():
    with pytest.raises(ConfigError, match=r"'my part'.*rename the file \(e.g. to my_part.npz\).*"
                                          r"name = \"my_part\" in its \[\[segment\]\]"):
        batch.as_parts(["good.npz", "my part.npz"])


def test_bad_segment_config_or_sweep_names_the_manifest_and_segment(tmp_path):
    (tmp_path / "m.toml").write_text('[[segment]]\npath = "t.npz"\n[[segment]]\npath = "t.npz"\nname = "t2"\n'
                                     'config = { levels = { layer_height_mm = -1 } }\n')
    with pytest.raises(ConfigError, match=r"^manifest '.*m.toml', segment 2 \('t2'\), config: "
                                          r"levels.layer_height_mm must lie in"):
        batch.slice_many(batch.read_manifest(tmp_path / "m.toml"), tmp_path / "out")
    (tmp_path / "m.toml").write_text('[sweep]\n"levels.layer_height_mm" = [10, -1]\n[[segment]]\npath = "t.npz"\n')
    with pytest.raises(ConfigError, match=r"^manifest '.*m.toml', \[sweep\] \(variant 'h-1'\): "
                                          r"levels.layer_height_mm must lie in"):
        batch.slice_many(batch.read_manifest(tmp_path / "m.toml"), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_docs_name_the_variant_folders_the_cli_writes():
    """``--layer-height 10,15 --method both,conformal``: the folders follow the options' order."""
    from igl_slicer.config import cli_options

    given = {"levels.layer_height_mm": 10.0, "field.method": "both"}
    label = batch.variant_label({o.key: given[o.key] for o in cli_options() if o.key in given})
    assert label == "both_h10"
    root = Path(__file__).resolve().parents[1]
    for doc in (root / "README.md", root / "docs" / "batch.md"):
        text = " ".join(doc.read_text().split())
        assert "h10_both" not in text and f"study/{label}/" in text, doc


@pytest.mark.skipif(not hasattr(os, "killpg"), reason="no process groups here")
def test_ctrl_c_stops_a_batch_with_one_line(tmp_path):
    """A terminal's Ctrl-C signals the whole foreground process group, the dask workers too: they
    start with SIGINT ignored, so the batch stops as every command does (one line, exit 130), with
    no worker tracebacks and no shutdown warnings."""
    import signal
    import subprocess
    import time

    from igl_slicer.mesh import Mesh

    paths = []
    for k in range(3):  # about 10 s of slicing per part here: the signal comes while both workers work
        s = tube(n_around=240, height=600.0)
        paths.append(tmp_path / f"p{k}.npz")
        np.savez(paths[-1], V=Mesh(s.V, s.F).V, F=s.F)
    cmd = [sys.executable, "-m", "igl_slicer.cli", "batch", *map(str, paths), "--out", str(tmp_path / "out"),
           "--jobs", "2", "--layer-height", "2", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((tmp_path / "out").glob("*")):
        time.sleep(0.2)  # the output folder appears once the run has started
    time.sleep(3.0)  # the cluster is up and both workers are slicing
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert [line for line in err.splitlines() if line.strip()] == ["igl-slicer: interrupted (SIGINT)"], err

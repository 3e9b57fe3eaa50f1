"""Hostile input through the command line: nothing crashes, nothing lies, nothing is lost (issue 15).

Every refusal is one line on stderr starting ``igl-slicer: error:`` and exit status 2, before any
output is touched; an interrupted run exits 130 (SIGINT) or 143 (SIGTERM) with one line and leaves
the complete old output set or the complete new one, never a temporary file.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import igl_slicer
from igl_slicer.cli import main
from igl_slicer.cli._common import Outputs, json_bytes, normalise_argv
from igl_slicer.config import SliceConfig
from igl_slicer.errors import EmptyResultError, LayerCountError, OutputPathError
from igl_slicer.examples import branch, example_path, tube
from igl_slicer.levels import level_cap, tagas_levels
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import check_layer_count, slice_mesh
from igl_slicer.slices import schema

SRC = Path(igl_slicer.__file__).parent
ROOT = SRC.parent


def one_error_line(capsys, *needles) -> str:
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("igl-slicer: error:"), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".igl-tmp", ".journal")))


def write_obj(path: Path, V, F) -> Path:
    with open(path, "w") as fh:
        fh.writelines(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in np.asarray(V, float))
        fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(F))
    return path


@pytest.fixture(scope="module")
def tube_part():
    s = tube(n_around=16)
    return np.asarray(s.V, np.float64), np.asarray(s.F, np.int64)


@pytest.fixture(scope="module")
def files(tmp_path_factory, tube_part):
    """A tube mesh, its slices file (sliced through the CLI), and a branch mesh."""
    d = tmp_path_factory.mktemp("hostile_cli")
    V, F = tube_part
    mesh = write_obj(d / "tube.obj", V, F)
    s = branch(target_vertices=2000)
    other = write_obj(d / "branch.obj", s.V, s.F)
    sl = d / "tube_slices.json"
    assert main(["slice", str(mesh), "-q", "--samples", "40", "--layer-height", "30", "--out", str(sl)]) == 0
    return {"dir": d, "mesh": mesh, "slices": sl, "other": other}


# ----------------------------------------------------------------------------- 1. layer height
@pytest.mark.parametrize("h", ["inf", "-inf", "nan", "0", "-1", "1e400"])
def test_bad_layer_height_is_refused_before_anything_is_written(files, tmp_path, capsys, h):
    out, pp = tmp_path / "s.json", tmp_path / "new.csv"
    out.write_text("previous")
    argv = ["slice", str(files["mesh"]), "-q", "--layer-height", h, "--out", str(out), "--printpoints", str(pp)]
    assert main(argv) == 2
    one_error_line(capsys, "layer_height")
    assert out.read_text() == "previous" and not pp.exists() and leftovers(tmp_path) == []


def test_no_writer_can_write_nan_or_infinity():
    assert json_bytes({"a": float("nan"), "b": [np.float64("inf"), 1.5], "c": np.arange(2)}) == \
        b'{\n "a": null,\n "b": [\n  null,\n  1.5\n ],\n "c": [\n  0,\n  1\n ]\n}\n'
    # every json.dumps in the package refuses NaN/Infinity (the journal holds only file names)
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        for i, line in enumerate(text.splitlines()):
            if "json.dumps(" in line and "allow_nan=False" not in line and not line.lstrip().startswith(('"', "#")):
                assert path.name == "files.py" and "doc" in line, f"{path}:{i + 1}: {line.strip()}"


def test_slice_outputs_land_together_or_not_at_all(files, tmp_path, capsys, monkeypatch):
    """Disk full while writing the second output: both old files stay, no temp file, exit 2 naming it."""
    out, pp = tmp_path / "s.json", tmp_path / "p.csv"
    out.write_text("old json")
    pp.write_text("old csv")
    from igl_slicer.cli import slicing

    def full(fh):
        fh.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(slicing, "collect_exports", lambda slices, mesh, args, outputs: outputs.add(args.robot_csv, full))
    argv = ["slice", str(files["mesh"]), "-q", "--samples", "40", "--layer-height", "30",
            "--out", str(out), "--robot-csv", str(pp)]
    assert main(argv) == 2
    line = one_error_line(capsys, "No space left on device", str(pp))
    assert ".igl-tmp" not in line
    assert out.read_text() == "old json" and pp.read_text() == "old csv" and leftovers(tmp_path) == []
    monkeypatch.undo()
    assert main(argv) == 0
    assert json.loads(out.read_text())["format"] == "igl_slicer.slices/1" and pp.read_text().startswith("# format:")


def test_disk_full_on_fsync_is_exit_2_naming_the_users_path(files, tmp_path, capsys, monkeypatch):
    import igl_slicer.files as files_module

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "s.json"
    monkeypatch.setattr(files_module.os, "fsync", no_space)
    argv = ["slice", str(files["mesh"]), "-q", "--samples", "40", "--layer-height", "30", "--out", str(out)]
    assert main(argv) == 2
    one_error_line(capsys, "No space left on device", str(out))
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize("target", ["/dev/full", "/dev/null", "{dir}", "- --printpoints {dir}/p.csv"])
def test_refused_targets_fail_before_slicing(files, tmp_path, capsys, target):
    t0 = time.perf_counter()
    argv = ["slice", str(files["mesh"]), "-q", "--out", *target.format(dir=tmp_path).split()]
    assert main(argv) == 2
    one_error_line(capsys)
    assert time.perf_counter() - t0 < 5  # nothing was sliced (no timing assertion on the slicer itself)


@pytest.mark.parametrize("command", [
    "slice {mesh} -q --out {mesh}",
    "slice {mesh} -q --out {dir}/s.json --gcode {mesh}",
    "slice {mesh} -q --out {dir}/s.json --config {dir}/c.toml --report {dir}/c.toml",
    "evaluate {slices} {mesh} --json {slices}",
    "export {slices} {mesh} --gcode {slices}",
    "report {slices} {mesh} --out {mesh}",
])
def test_an_output_never_replaces_an_input(files, tmp_path, capsys, command):
    """An output path naming one of the run's own input files (also through a symlink) is refused
    before any work, and the input is left as it was."""
    mesh, slices = tmp_path / "part.obj", tmp_path / "part.json"
    shutil.copy(files["mesh"], mesh)
    shutil.copy(files["slices"], slices)
    (tmp_path / "c.toml").write_text("[curves]\nsamples = 40\n")
    (tmp_path / "link.obj").symlink_to(mesh)
    before = {p.name: p.read_bytes() for p in (mesh, slices, tmp_path / "c.toml")}
    for argv in (command, command.replace("--out {mesh}", "--out {dir}/link.obj")):
        assert main(argv.format(mesh=mesh, slices=slices, dir=tmp_path).split()) == 2
        one_error_line(capsys, "is also an input")
    assert {p.name: p.read_bytes() for p in (mesh, slices, tmp_path / "c.toml")} == before
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("out, needle", [("/proc/x.json", "not writable"), ("/proc/new/x.json", "not writable"),
                                         ("{dir}/new/", "ends with a slash"), ("", "empty")])
def test_an_unusable_output_folder_is_refused_before_slicing(files, tmp_path, capsys, out, needle):
    t0 = time.perf_counter()
    assert main(["slice", str(files["mesh"]), "-q", "--out", out.format(dir=tmp_path)]) == 2
    one_error_line(capsys, needle)
    assert time.perf_counter() - t0 < 5  # refused before slicing (no timing assertion on the slicer itself)
    assert not (tmp_path / "new").exists() and leftovers(tmp_path) == []


def test_a_missing_output_folder_is_created(files, tmp_path):
    out = tmp_path / "results" / "run1" / "s.json"
    assert main(["slice", str(files["mesh"]), "-q", "--samples", "40", "--layer-height", "30", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["format"] == "igl_slicer.slices/1"


def test_report_writes_its_page_and_picture_together_or_not_at_all(files, tmp_path, capsys):
    page = tmp_path / "r.html"
    page.write_text("the old good report")
    assert main(["report", str(files["slices"]), str(files["mesh"]), "--out", str(page), "--plot", str(tmp_path)]) == 2
    one_error_line(capsys, "not a regular file")
    assert page.read_text() == "the old good report"
    assert main(["report", str(files["slices"]), str(files["mesh"]), "--out", str(page), "--plot", str(page)]) == 2
    one_error_line(capsys, "same file")
    png = tmp_path / "r.png"
    assert main(["report", str(files["slices"]), str(files["mesh"]), "--out", str(page), "--plot", str(png)]) == 0
    assert page.read_text().startswith("<!DOCTYPE html>") and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("command, out", [("report", "--out"), ("export", "--gcode")])
def test_another_slicers_layers_take_a_layer_height(files, tmp_path, capsys, command, out):
    other = tmp_path / "other.json"
    other.write_text(json.dumps(_layers_only(json.loads(files["slices"].read_text()), normals=True)))
    target = tmp_path / "out.file"
    assert main([command, str(other), str(files["mesh"]), out, str(target)]) == 2
    one_error_line(capsys, "layer height", "--layer-height")
    assert not target.exists()
    assert main([command, str(other), str(files["mesh"]), out, str(target), "--layer-height", "30"]) == 0
    assert target.stat().st_size > 0
    assert main([command, str(other), str(files["mesh"]), out, str(target), "--layer-height", "-1"]) == 2
    one_error_line(capsys, "--layer-height")


@pytest.mark.parametrize("argv, needle", [
    ("slice --layer-height abc", "invalid float value: 'abc'"),
    ("slice --method bogus", "invalid choice: 'bogus'"),
    ("slice --no-such-option", "unrecognized arguments: --no-such-option"),
    ("evaluate", "the following arguments are required: slices, mesh"),
    ("frobnicate", "invalid choice: 'frobnicate'"),
])
def test_command_line_mistakes_are_one_line(argv, needle, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv.split())
    assert stop.value.code == 2
    line = one_error_line(capsys, needle)
    assert "--help" in line


def test_text_files_that_are_not_utf8_are_named_errors(files, tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("[curves]\n# r\xe9glages\nsamples = 40\n".encode("latin-1"))
    assert main(["slice", str(files["mesh"]), "-q", "--config", str(bad), "--out", str(tmp_path / "s.json")]) == 2
    one_error_line(capsys, "not UTF-8")
    assert main(["slice", str(files["mesh"]), "-q", "--config", str(tmp_path), "--out", str(tmp_path / "s.json")]) == 2
    one_error_line(capsys, "is a directory")


@pytest.mark.parametrize("flag, value, needle", [("--max-tilt", "200", "max_tilt_deg"),
                                                ("--nozzle-cone", "95", "nozzle_cone_deg"),
                                                ("--out-units", "parsec", "--out-units 'parsec'")])
def test_bad_toolpath_options_fail_before_slicing(files, tmp_path, capsys, monkeypatch, flag, value, needle):
    from igl_slicer.slicer import Slicer

    def never(*_, **__):
        raise AssertionError("sliced before refusing the option")

    monkeypatch.setattr(Slicer, "slice", never)
    argv = ["slice", str(files["mesh"]), "-q", "--out", str(tmp_path / "s.json"), "--robot-csv", str(tmp_path / "r.csv")]
    assert main(argv + [flag, value]) == 2
    one_error_line(capsys, needle)
    assert not (tmp_path / "s.json").exists()


def test_samples_are_bounded(files, tmp_path, capsys):
    assert main(["slice", str(files["mesh"]), "-q", "--samples", "100001", "--out", str(tmp_path / "s.json")]) == 2
    one_error_line(capsys, "curves.samples must lie in [4, 100000]")


def test_slices_to_standard_output_alone(files, capsys):
    argv = ["slice", str(files["mesh"]), "-q", "--samples", "40", "--layer-height", "30", "--out", "-"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["format"] == "igl_slicer.slices/1" and "wrote -" in captured.err


def test_outputs_helper_checks_targets(tmp_path):
    o = Outputs()
    o.expect(tmp_path / "a.json", None)
    with pytest.raises(OutputPathError, match="side by side"):
        o.expect(tmp_path / "sub" / "b.csv")
    with pytest.raises(OutputPathError, match="standard output"):
        o.expect("-")
    alone = Outputs()
    alone.expect("-")
    with pytest.raises(OutputPathError, match="standard output"):
        alone.expect(tmp_path / "a.json")
    o.add(tmp_path / "a.json", b"1")
    o.add_json(tmp_path / "b.json", {"x": float("nan")})
    o.add_text(tmp_path / "c.txt", "c")
    o.add(None, b"skipped")
    with pytest.raises(OutputPathError, match="twice"):
        o.add(tmp_path / "a.json", b"2")
    assert [p.name for p in o.commit()] == ["a.json", "b.json", "c.txt"]
    assert json.loads((tmp_path / "b.json").read_text()) == {"x": None}


# ----------------------------------------------------------------------------- 2. layer counts
def test_part_in_other_units_is_refused_with_the_likely_cause(files, tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["slice", str(files["mesh"]), "-q", "--units", "m", "--out", str(out)]) == 2
    one_error_line(capsys, "mm tall", "pass --units mm", "--force")
    assert main(["slice", str(files["mesh"]), "-q", "--units", "um", "--out", str(out)]) == 2
    one_error_line(capsys, "fewer than 3", "pass --units mm")
    assert not out.exists()


def test_a_part_in_metres_without_units_is_refused(tube_part, tmp_path, capsys):
    V, F = tube_part
    metres = write_obj(tmp_path / "tube_m.obj", V / 1000.0, F)  # 0.3 units tall: metres, read as mm
    assert main(["slice", str(metres), "-q", "--out", str(tmp_path / "s.json")]) == 2
    one_error_line(capsys, "0.3 mm tall", "pass --units m")
    assert main(["slice", str(metres), "-q", "--units", "m", "--samples", "40", "--layer-height", "30",
                 "--out", str(tmp_path / "s.json")]) == 0


def test_a_few_layers_short_is_told_the_layer_height_not_the_units(tube_part):
    """300 mm at h = 120 mm is 2.5 layers: a thick layer, not a unit slip (units differ by 10x or
    more), so the message gives a layer height and no --units."""
    with pytest.raises(LayerCountError, match=r"about 2.5 layers \(fewer than 3\); give a layer height near 15 mm") as err:
        check_layer_count(Mesh(*tube_part), SliceConfig().replace(**{"levels.layer_height_mm": 120.0}))
    assert "--units" not in str(err.value)


def test_a_part_1e9_times_too_large_is_refused(tube_part):
    V, F = tube_part
    with pytest.raises(LayerCountError, match=r"3e\+11 mm tall.*more than 1e\+05.*check the units"):
        check_layer_count(Mesh(V * 1e9, F), SliceConfig())


def test_too_fine_a_layer_height_names_the_controller_cap(files, capsys):
    assert main(["slice", str(files["mesh"]), "-q", "--layer-height", "0.001"]) == 2
    one_error_line(capsys, "300 mm tall", "3e+05 layers", "--force")
    assert main(["slice", str(files["mesh"]), "-q", "--layer-height", "0.01"]) == 2
    one_error_line(capsys, "at most 10001", "levels.step_min")


def test_layer_count_check_and_force(tube_part):
    mesh = Mesh(*tube_part)
    cfg = SliceConfig().replace(**{"levels.layer_height_mm": 0.01})
    with pytest.raises(LayerCountError, match="at most 10001"):
        check_layer_count(mesh, cfg)
    (note,) = check_layer_count(mesh, cfg, force=True)
    assert "sliced anyway" in note and "--force" not in note
    assert check_layer_count(mesh, SliceConfig()) == []


def test_a_step_max_that_forces_thinner_layers_is_refused(tube_part):
    """Every step is at most levels.step_max of the field, so the controller takes at least
    1 / step_max steps: a 300 mm tube at h = 75 mm (4 layers' worth) with the default 0.2 gets 5
    steps of 60 mm (a warning), and step_max = 1e-3 at h = 15 mm would take 1000 steps of 0.3 mm
    (refused: 50 times thinner than asked)."""
    mesh = Mesh(*tube_part)
    cfg = SliceConfig().replace(**{"levels.layer_height_mm": 75.0})
    (note,) = check_layer_count(mesh, cfg)  # 1.25 times thinner on a short part: a warning
    assert "levels.step_max = 0.2 makes the level controller take at least 5 steps, so layers are about 1.25 " \
           "times thinner than asked (60 mm)" in note and "--force" not in note
    cfg = SliceConfig().replace(**{"levels.step_max": 1e-3, "levels.step_min": 1e-5})
    with pytest.raises(LayerCountError, match=r"at least 1000 steps, so layers would be about 50 times thinner"):
        check_layer_count(mesh, cfg)
    (note,) = check_layer_count(mesh, cfg, force=True)
    assert "sliced anyway" in note
    # 60 mm is 5 steps of 0.2 exactly: allowed; the slice has 6 layers 60 mm apart
    r = slice_mesh(mesh, layer_height_mm=60.0, geodesic="dijkstra")
    assert r.summary()["layers"] == 6


def test_controller_reports_its_cap():
    cfg = SliceConfig().levels.replace(step_min=1e-3, step_max=0.2)
    plan = tagas_levels(lambda tau: 1.0, 1e-6, 1.0, cfg)  # steps far below step_min: clamped
    assert level_cap(cfg) == 1001 and level_cap(cfg) - 1 <= len(plan.tau) <= level_cap(cfg)
    assert plan.clamped_steps > 900 and not plan.truncated
    plan = tagas_levels(lambda tau: 1.0, 1e-6, 1.0, cfg, max_levels=50)
    assert plan.truncated and len(plan.tau) == 50 and plan.to_dict()["truncated"] is True


# ----------------------------------------------------------------------------- 3. empty results
def test_min_length_beyond_every_curve_is_a_named_error(files, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[curves]\nmin_length_mm = 1e9\n")
    out = tmp_path / "s.json"
    assert main(["slice", str(files["mesh"]), "-q", "--config", str(cfg), "--out", str(out)]) == 2
    one_error_line(capsys, "0 curves", "min_length_mm")
    assert not out.exists()
    with pytest.raises(EmptyResultError):
        slice_mesh(files["mesh"], config=SliceConfig.from_toml(cfg))


def test_a_tiny_part_keeps_its_curves(tube_part):
    """A part 1e-9 of the size with a layer height to match: the default length threshold follows."""
    V, F = tube_part
    small = slice_mesh(Mesh(V * 1e-9, F), layer_height_mm=30e-9)
    big = slice_mesh(Mesh(V, F), layer_height_mm=30.0)
    assert len(small.layers) == len(big.layers) and len(small.curves) == len(big.curves) > 0


# ----------------------------------------------------------------------------- 5. repairs
def test_slice_reports_and_records_repairs(tube_part, tmp_path, capsys):
    V, F = tube_part
    mesh = write_obj(tmp_path / "dup.obj", V, np.vstack([F, F[:3]]))  # three duplicate faces
    out = tmp_path / "s.json"
    assert main(["slice", str(mesh), "-q", "--samples", "40", "--layer-height", "30", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "repaired 3 duplicate_faces" in printed and "repaired mesh" in printed
    data = json.loads(out.read_text())
    jsonschema.validate(data, schema())
    assert data["mesh"]["repairs"] == {"duplicate_faces": 3} and "repairs" in data["mesh"]["note"]
    assert data["mesh"]["faces"] == len(F)


def test_clean_slice_records_no_repairs(files):
    data = json.loads(files["slices"].read_text())
    assert data["mesh"]["repairs"] == {} and "note" not in data["mesh"]


# ----------------------------------------------------------------------------- 8. flags
def test_signed_axis_is_accepted_as_a_value(files, capsys):
    assert normalise_argv(["info", "m.obj", "--axis", "-z", "-v"]) == ["info", "m.obj", "--axis=-z", "-v"]
    assert normalise_argv(["info", "--", "--axis", "-z"]) == ["info", "--", "--axis", "-z"]
    assert normalise_argv(["--axis", "-q"]) == ["--axis", "-q"]
    assert main(["info", str(files["mesh"]), "--axis", "-z", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["vertices"] > 0
    # a vector whose first component is negative is a value too
    assert normalise_argv(["slice", "--axis", "-0.5,0,0.87"]) == ["slice", "--axis=-0.5,0,0.87"]
    assert main(["info", str(files["mesh"]), "--axis", "-1e-3,0,1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["vertices"] > 0


def test_the_schema_loads_in_older_jsonschema_resolvers():
    """An absolute ``$id``: jsonschema 4.17 (the one compas<2 pins) resolves local $refs against it."""
    from urllib.parse import urlparse

    assert urlparse(schema()["$id"]).scheme


def unwelded_seam(tube_part, path: Path) -> tuple[Path, int]:
    """The tube split along one seam (the vertices of one column duplicated, 1e-6 apart), written
    to ``path``; and how many vertices were duplicated."""
    V, F = tube_part
    col = np.flatnonzero((np.abs(np.arctan2(V[:, 1], V[:, 0])) < 1e-9) & (V[:, 0] > 0))
    assert col.size
    V2 = np.vstack([V, V[col] + [0.0, 1e-6, 0.0]])
    remap = {int(v): len(V) + k for k, v in enumerate(col)}
    cen = V[F].mean(axis=1)
    F2 = F.copy()
    for j in np.flatnonzero(cen[:, 1] > 0):  # faces on one side of the seam use the copies
        F2[j] = [remap.get(int(v), int(v)) for v in F[j]]
    return write_obj(path, V2, F2), int(col.size)


def test_weld_tolerance_reaches_the_loader(files, tube_part, tmp_path, capsys):
    seam, n_col = unwelded_seam(tube_part, tmp_path / "seam.obj")
    assert main(["info", str(seam), "--json"]) == 2
    one_error_line(capsys, "weld")
    assert main(["info", str(seam), "--json", "--weld-tolerance", "1e-3"]) == 0
    assert json.loads(capsys.readouterr().out)["repairs"]["merged_close_vertices"] == n_col
    assert main(["info", str(files["mesh"]), "--weld-tolerance", "-1"]) == 2
    one_error_line(capsys, "weld")
    assert main(["evaluate", str(files["slices"]), str(files["mesh"]), "--weld-tolerance", "1e-9"]) == 0


def test_commands_on_a_slices_file_read_its_mesh_as_the_slice_run_did(files, tube_part, tmp_path, capsys):
    """After ``slice --keep-largest`` or ``--weld-tolerance``, ``evaluate``, ``export`` and ``report``
    read the same mesh file the same way without the flags: the slices file records them."""
    V, F = tube_part
    small = tube(n_around=8)  # a second, smaller component beside the tube
    two = write_obj(tmp_path / "two.obj", np.vstack([V, np.asarray(small.V) + [1000.0, 0.0, 0.0]]),
                    np.vstack([F, np.asarray(small.F) + len(V)]))
    seam, _ = unwelded_seam(tube_part, tmp_path / "seam.obj")
    common = ["-q", "--samples", "40", "--layer-height", "30"]
    for part, flags, record in ((two, ["--keep-largest"], {"keep_largest": True}),
                                (seam, ["--weld-tolerance", "1e-3"], {"weld_tolerance": 1e-3})):
        sl = tmp_path / f"{part.stem}.json"
        assert main(["slice", str(part), *common, *flags, "--out", str(sl)]) == 0
        data = json.loads(sl.read_text())
        assert data["mesh"]["intake"] == record
        jsonschema.validate(data, schema())
        capsys.readouterr()
        assert main(["evaluate", str(sl), str(part)]) == 0
        assert "warning" not in capsys.readouterr().err  # the fingerprints match: the same mesh
        g, html = tmp_path / f"{part.stem}.gcode", tmp_path / f"{part.stem}.html"
        assert main(["export", str(sl), str(part), "--gcode", str(g)]) == 0 and g.stat().st_size > 0
        assert main(["report", str(sl), str(part), "--out", str(html)]) == 0 and html.stat().st_size > 0
        slices = igl_slicer.read_slices(sl)
        assert igl_slicer.load_sliced_mesh(part, slices).fingerprint == data["mesh"]["fingerprint"]
    # a flag given still wins over the record: without welding the seam does not load
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "seam.json"), str(seam), "--weld-tolerance", "0"]) == 2
    one_error_line(capsys, "unwelded seam")
    # a file written before the record: its dropped components say keep_largest
    data = json.loads((tmp_path / "two.json").read_text())
    del data["mesh"]["intake"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data, allow_nan=False))
    assert main(["evaluate", str(old), str(two)]) == 0
    assert "warning" not in capsys.readouterr().err
    # a default load records nothing
    assert "intake" not in json.loads(files["slices"].read_text())["mesh"]


# ----------------------------------------------------------------------------- 4. evaluate
def _layers_only(data, normals: bool):
    return {"layers": [{"curves": [{"points": c["points"], **({"normals": c["normals"]} if normals else {})}
                                   for c in layer["curves"]]} for layer in data["layers"]]}


MALFORMED = {
    "layers an object": {"layers": {}},
    "layers a list of numbers": {"layers": [5]},
    "a layer without curves": {"layers": [{"index": 0}]},
    "curves a string": {"layers": [{"curves": "none"}]},
    "a curve without points": {"layers": [{"curves": [{"normals": [[0, 0, 1], [0, 0, 1]]}]}]},
    "points as strings": {"layers": [{"curves": [{"points": [["0", "0", "0"], ["1", "0", "0"]]}]}]},
    "ragged points": {"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0], [1, 1, 1]]}]}]},
    "one point": {"layers": [{"curves": [{"points": [[0, 0, 0]]}]}]},
    "points null": {"layers": [{"curves": [{"points": None}]}]},
    "normals short": {"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0, 0]], "normals": [[0, 0, 1]]}]}]},
    "normals as booleans": {"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0, 0]],
                                                   "normals": [[True, 0, 0], [0, 0, 1]]}]}]},
    "closed a string": {"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0, 0]], "closed": "yes"}]}]},
    "negative face": {"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0, 0]], "faces": [-1, 0]}]}]},
    "level a string": {"layers": [{"level": "x", "curves": []}]},
    "partial a number": {"layers": [{"partial": 1, "curves": []}]},
    "units a number": {"units": 5, "layers": []},
    "unknown units": {"units": "furlong", "layers": [{"curves": [[[0, 0, 0], [1, 0, 0]]]}]},
    "layer height negative": {"layer_height": -1, "layers": []},
    "axis zero": {"axis": [0, 0, 0], "layers": []},
    "another format": {"format": "other/1", "layers": []},
    "a top-level list": [],
    "no layers at all": {"layers": []},
    "layers without curves": {"layers": [{"curves": []}, {"curves": []}]},
    "igl file missing its keys": {"format": "igl_slicer.slices/1", "config": {}, "layers": []},
    "coordinates beyond floats": {"layers": [{"curves": [{"points": [[0, 0, 1e308], [0, 0, -1e308]]}]}]},
}
RAW = {
    "NaN literal": '{"layers": [{"curves": [{"points": [[NaN, 0, 0], [1, 0, 0]]}]}]}',
    "Infinity literal": '{"layers": [{"curves": [{"points": [[Infinity, 0, 0], [1, 0, 0]]}]}]}',
    "truncated": '{"layers": [{"curves": [{"points": [[0, 0',
    "empty file": "",
    "binary": "\x00\x01\x02\xff",
    "deeply nested": "[" * 100_000 + "]" * 100_000,
}


@pytest.mark.filterwarnings("error::RuntimeWarning")  # a numpy warning would be a second stderr line
@pytest.mark.parametrize("name", sorted(MALFORMED) + sorted(RAW))
def test_evaluate_never_crashes_on_a_malformed_slices_file(files, tmp_path, capsys, name):
    path = tmp_path / "bad.json"
    if name in RAW:
        path.write_bytes(RAW[name].encode("utf-8", errors="surrogateescape") if name != "binary" else b"\x00\x01\xff")
    else:
        path.write_text(json.dumps(MALFORMED[name]))
    assert main(["evaluate", str(path), str(files["mesh"])]) == 2
    one_error_line(capsys)


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("name", ["no layers at all", "layers without curves", "a layer without curves"])
def test_evaluate_never_reports_success_on_no_curves(files, tmp_path, capsys, name):
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(MALFORMED[name]))
    assert main(["evaluate", str(path), str(files["mesh"]), "--layer-height", "30"]) == 2
    one_error_line(capsys)


@pytest.mark.parametrize("what", ["missing", "directory"])
def test_evaluate_on_a_missing_slices_file(files, tmp_path, capsys, what):
    path = tmp_path / "nope.json"
    if what == "directory":
        path.mkdir()
    assert main(["evaluate", str(path), str(files["mesh"])]) == 2
    one_error_line(capsys)


@pytest.mark.parametrize("command, out", [("evaluate", None), ("export", "--gcode"), ("report", "--out")])
def test_commands_refuse_another_part(files, tmp_path, capsys, command, out):
    target = tmp_path / "out.file"
    argv = [command, str(files["slices"]), str(files["other"])] + ([out, str(target)] if out else [])
    assert main(argv) == 2
    one_error_line(capsys, "do not lie on", "--force")
    assert not target.exists() and leftovers(tmp_path) == []
    if out:  # --force goes on, with the warning
        assert main(argv + ["--force"]) == 0 and target.stat().st_size > 0
        assert "going on anyway" in capsys.readouterr().err


def test_evaluate_refuses_the_part_moved(files, tube_part, tmp_path, capsys):
    V, F = tube_part
    moved = write_obj(tmp_path / "moved.obj", V + [500.0, 0.0, 0.0], F)
    assert main(["evaluate", str(files["slices"]), str(moved)]) == 2
    one_error_line(capsys, "do not lie on", "moved")
    assert main(["evaluate", str(files["slices"]), str(moved), "--force"]) == 0
    err = capsys.readouterr().err
    assert "igl-slicer: warning:" in err and "going on anyway" in err


def test_evaluate_warns_on_a_reexported_mesh(files, tube_part, tmp_path, capsys):
    V, F = tube_part
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(V))
    inv = np.argsort(perm)
    again = write_obj(tmp_path / "reexported.obj", V[perm], inv[F])
    assert main(["evaluate", str(files["slices"]), str(again)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "re-exported" in err[0]


def test_evaluate_on_its_own_mesh_is_silent(files, capsys):
    assert main(["evaluate", str(files["slices"]), str(files["mesh"])]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "conformance" in captured.out


@pytest.mark.parametrize("normals", [True, False])
def test_evaluate_judges_layers_from_another_slicer(files, tmp_path, capsys, normals):
    data = json.loads(files["slices"].read_text())
    path = tmp_path / "other_slicer.json"
    path.write_text(json.dumps(_layers_only(data, normals)))
    out = tmp_path / "e.json"
    assert main(["evaluate", str(path), str(files["mesh"]), "--layer-height", "30", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    ours = tmp_path / "ours.json"
    assert main(["evaluate", str(files["slices"]), str(files["mesh"]), "--json", str(ours)]) == 0
    a, b = json.loads(out.read_text()), json.loads(ours.read_text())
    assert a["conformance"] == b["conformance"]
    assert "NaN" not in out.read_text() and "Infinity" not in out.read_text()


def test_evaluate_json_to_stdout(files, capsys):
    assert main(["evaluate", str(files["slices"]), str(files["mesh"]), "--json", "-"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out[out.index("{"):])["conformance"] is not None


def test_evaluate_rejects_a_bad_layer_height(files, capsys):
    for h in ("inf", "nan", "0", "-2"):
        assert main(["evaluate", str(files["slices"]), str(files["mesh"]), "--layer-height", h]) == 2
        one_error_line(capsys, "layer")


# ----------------------------------------------------------------------------- 6. signals
def _run_and_signal(argv, sig, trigger: str, delay: float, cwd: Path, preexec):
    """Start the CLI (-v, so progress lines show it is running), send ``sig`` ``delay`` s after the
    first stderr line containing ``trigger``; return (exit code, stderr lines that are not log lines)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "igl_slicer.cli", "-v", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
    lines = []
    deadline = time.monotonic() + 120
    try:
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            if trigger in line:
                time.sleep(delay)
                proc.send_signal(sig)
                break
            assert time.monotonic() < deadline, "the CLI did not get going"
        rest = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines += rest.splitlines()
    # the run's own log and warnings (e.g. the toolpath's points under printed material) come before
    # the signal; what is checked is the interrupted run's one line
    chatter = ("INFO ", "DEBUG ", "WARNING ", "igl-slicer: warning:")
    return proc.returncode, [ln for ln in lines if not ln.startswith(chatter)]


@pytest.mark.skipif(not example_path().exists(), reason="the shipped example is not built")
@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize(
    "sig, trigger, delay",
    [
        (signal.SIGINT, "INFO", 0.0),  # while loading
        (signal.SIGTERM, "INFO", 0.0),
        (signal.SIGINT, "sliced", 0.0),  # while writing the set
        (signal.SIGTERM, "sliced", 0.05),
        (signal.SIGINT, "INFO", 1.0),  # while slicing
        (signal.SIGTERM, "sliced", 1.0),  # late: while writing or committing, or after
        (signal.SIGINT, "sliced", 2.5),
    ],
)
def test_signals_exit_cleanly_and_keep_a_whole_output_set(tmp_path, sig, trigger, delay, as_from_a_terminal):
    out, pp = tmp_path / "s.json", tmp_path / "p.csv"
    out.write_text("old json")
    pp.write_text("old csv")
    code, err = _run_and_signal(["slice", "-q", "--out", str(out), "--robot-csv", str(pp)], sig, trigger,
                                delay, tmp_path, as_from_a_terminal)
    assert "Traceback" not in "\n".join(err)
    if code == 0 or (code == -sig and not out.read_text().startswith("old")):
        # the signal came after the commit began (or after main returned and restored the default
        # handler, so the signal ended the finished process): the new set is complete
        assert json.loads(out.read_text())["format"] == "igl_slicer.slices/1"
        assert pp.read_text().startswith("# format:")
    else:
        assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], err
        assert len(err) == 1 and err[0].startswith("igl-slicer:"), err
        pair = (out.read_text()[:9], pp.read_text()[:7])
        assert pair in {("old json", "old csv"), ('{"format"', "# forma")}, pair
    assert leftovers(tmp_path) == []


def test_a_flat_part_is_not_told_a_layer_height_that_cannot_work(tmp_path, capsys):
    """A flat annulus (both loops at z = 0) was told "give a layer height near 0 mm"; no layer height
    works for a part without height. The message says it is flat and names --axis and --force."""
    n = 24
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = [np.c_[r * np.cos(t), r * np.sin(t), np.zeros(n)] for r in (50.0, 75.0, 100.0)]
    V = np.vstack(ring)
    F = [[k * n + j, k * n + (j + 1) % n, (k + 1) * n + (j + 1) % n] for k in range(2) for j in range(n)]
    F += [[k * n + j, (k + 1) * n + (j + 1) % n, (k + 1) * n + j] for k in range(2) for j in range(n)]
    part = write_obj(tmp_path / "annulus.obj", V, np.array(F))
    out = tmp_path / "s.json"
    for h in ("5", "0.001"):
        assert main(["slice", str(part), "-q", "--lower", "0", "--upper", "1", "--layer-height", h, "--out", str(out)]) == 2
        msg = one_error_line(capsys, "flat along the build axis", "--axis", "--force")
        assert "near 0 mm" not in msg
    assert main(["slice", str(part), "-q", "--lower", "0", "--upper", "1", "--layer-height", "5", "--force",
                 "--out", str(out)]) == 0  # the fix it names works
    assert out.exists()


def test_a_dome_is_refused_by_the_default_field_in_one_line_and_sliced_by_lower(tmp_path, capsys):
    import igl

    V, F = igl.icosahedron()
    for _ in range(3):
        V, F = igl.upsample(V, F, 1)
        V = V / np.linalg.norm(V, axis=1, keepdims=True)
    F = F[(V[F][:, :, 2] > -0.4).all(axis=1)]  # a dome of radius 50 mm, open at its base
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(used.size)
    path = tmp_path / "dome.npz"
    np.savez(path, V=50.0 * V[used], F=remap[F])
    out = tmp_path / "dome.json"
    assert main(["info", str(path)]) == 0
    said = capsys.readouterr().out
    assert "1 boundary loop:" in said and "one interface side (lower): slice with --method lower" in said
    assert main(["slice", str(path), "--layer-height", "5", "--out", str(out)]) == 2
    one_error_line(capsys, "dome.npz: the part has 1 boundary loop, lower interface", "--method lower")
    assert not out.exists() and leftovers(tmp_path) == []
    assert main(["slice", str(path), "--layer-height", "5", "--method", "lower", "-q", "--out", str(out)]) == 0
    layers = json.loads(out.read_text())["layers"]
    assert layers and all(layer["curves"] for layer in layers)
    assert main(["export", str(out), str(path), "--gcode", str(tmp_path / "dome.gcode")]) == 0
    assert (tmp_path / "dome.gcode").read_text().count(";PATH:") == sum(len(layer["curves"]) for layer in layers)

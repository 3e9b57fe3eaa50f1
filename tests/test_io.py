"""Slices files: schema, round trip, atomic writes."""

import json
import os

import jsonschema
import numpy as np
import pytest

from igl_slicer.config import SliceConfig
from igl_slicer.errors import SlicesFileError
from igl_slicer.examples import tube
from igl_slicer.io import atomic_write_text, read_slices_json, schema, write_slices_json
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import slice_mesh


@pytest.fixture(scope="module")
def result():
    s = tube(radius=30.0, height=90.0, n_around=24, tilt_upper_deg=10.0)
    return slice_mesh(Mesh(s.V * 0.1, s.F, units="cm"), SliceConfig().replace(**{"curves.samples": 50}))


def test_output_validates_against_the_shipped_schema(result, tmp_path):
    path = write_slices_json(result, tmp_path / "s.json")
    data = json.loads(path.read_text())
    jsonschema.validate(data, schema())
    assert data["format"] == "igl_slicer.slices/1" and data["units"] == "cm"
    assert data["layer_height"] == 15.0  # always mm
    assert data["method"] == "conformal" and data["geodesic_backend"] == "heat"


def test_round_trip(result, tmp_path):
    back = read_slices_json(write_slices_json(result, tmp_path / "s.json"))
    assert len(back["layers"]) == len(result.layers)
    for layer, orig in zip(back["layers"], result.layers):
        assert layer["level"] == orig.level
        for c, o in zip(layer["curves"], orig.curves):
            np.testing.assert_array_equal(c["points"], o.points)  # repr floats: exact
            np.testing.assert_array_equal(c["faces"], o.faces)
            assert c["closed"] == o.closed
    # the layers' points are in the mesh's units (cm): the tube is 9 cm tall
    assert back["layers"][-1]["curves"][0]["points"][:, 2].max() == pytest.approx(9.0 + 3.0 * np.tan(np.radians(10)), abs=0.01)


def test_schema_rejects_a_broken_file(result, tmp_path):
    data = json.loads(write_slices_json(result, tmp_path / "s.json").read_text())
    data["layers"][0]["curves"][0]["points"][0] = [1.0, 2.0]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, schema())


def test_atomic_write_gives_the_usual_file_mode(tmp_path):
    umask = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "m.json", "{}")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    atomic_write_text(target, "good")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(target, "bad")
    assert target.read_text() == "good"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temp file left


@pytest.mark.parametrize(
    "content, match",
    [("{not json", "not valid JSON"), ('{"format": "other/1"}', "format"), ('{"format": "igl_slicer.slices/1"}', "lacks")],
)
def test_bad_slices_files(tmp_path, content, match):
    p = tmp_path / "x.json"
    p.write_text(content)
    with pytest.raises(SlicesFileError, match=match):
        read_slices_json(p)
    with pytest.raises(SlicesFileError, match="does not exist"):
        read_slices_json(tmp_path / "missing.json")

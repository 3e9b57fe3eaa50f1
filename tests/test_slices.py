"""Slices files: schema, round trip into the layer model, broken files."""

import json

import jsonschema
import numpy as np
import pytest

from igl_slicer.config import SliceConfig
from igl_slicer.errors import SlicesFileError
from igl_slicer.model import Layer
from igl_slicer.slices import NORMAL_DECIMALS, point_decimals, read_slices, schema, write_slices
from igl_slicer.mesh import Mesh
from igl_slicer.examples import tube
from igl_slicer.slicer import slice_mesh


@pytest.fixture(scope="module")
def result():
    s = tube(radius=30.0, height=90.0, n_around=24, tilt_upper_deg=10.0)
    return slice_mesh(Mesh(s.V * 0.1, s.F, units="cm"), config=SliceConfig().replace(**{"curves.samples": 50}))


def test_output_validates_against_the_shipped_schema(result, tmp_path):
    path = result.save(tmp_path / "s.json")
    data = json.loads(path.read_text())
    jsonschema.validate(data, schema())
    assert data["format"] == "igl_slicer.slices/1" and data["units"] == "cm"
    assert data["layer_height"] == 15.0  # always mm
    assert data["method"] == "conformal" and data["geodesic_backend"] == "heat"


def test_round_trip(result, tmp_path):
    back = read_slices(write_slices(result.slices, tmp_path / "s.json"))
    assert len(back.layers) == len(result.layers)
    assert back.units == "cm" and back.layer_height_mm == 15.0 and back.axis == (0.0, 0.0, 1.0)
    assert back.mesh["fingerprint"] == result.mesh.fingerprint
    d = point_decimals(result.slices)
    diag = np.linalg.norm(np.ptp(np.concatenate([c.points for c in result.slices.curves]), axis=0))
    assert 1e-10 * diag < 10.0**-d <= 1e-9 * diag  # the stated precision
    for layer, orig in zip(back.layers, result.layers):
        assert isinstance(layer, Layer) and layer.level == orig.level and layer.partial is False
        for c, o in zip(layer.curves, orig.curves):
            # exact to the written precision: the rounded values come back bit for bit
            np.testing.assert_array_equal(c.points, np.round(o.points, d))
            assert np.abs(c.points - o.points).max() <= 0.5 * 10.0**-d * (1 + 1e-6)
            # normals: rounded to 9 decimals, then made unit again by the reader
            assert np.abs(c.normals - o.normals).max() <= 1.5 * 10.0**-NORMAL_DECIMALS
            np.testing.assert_array_equal(c.faces, o.faces)
            assert c.closed == o.closed and c.component == o.component
    # the layers' points are in the mesh's units (cm): the tube is 9 cm tall
    assert back.layers[-1].curves[0].points[:, 2].max() == pytest.approx(9.0 + 3.0 * np.tan(np.radians(10)), abs=0.01)
    # same result, same bytes
    assert result.save(tmp_path / "a.json").read_bytes() == result.save(tmp_path / "b.json").read_bytes()


def test_schema_rejects_a_broken_file(result, tmp_path):
    data = json.loads(result.save(tmp_path / "s.json").read_text())
    data["layers"][0]["curves"][0]["points"][0] = [1.0, 2.0]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, schema())


@pytest.mark.parametrize(
    "content, match",
    [("{not json", "not valid JSON"), ('{"format": "other/1"}', "format"), ('{"format": "igl_slicer.slices/1"}', "lacks")],
)
def test_bad_slices_files(tmp_path, content, match):
    p = tmp_path / "x.json"
    p.write_text(content)
    with pytest.raises(SlicesFileError, match=match):
        read_slices(p)
    with pytest.raises(SlicesFileError, match="does not exist"):
        read_slices(tmp_path / "missing.json")

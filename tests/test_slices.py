"""Slices files: schema, round trip into the layer model, broken files."""

import json

import jsonschema
import numpy as np
import pytest

from igl_slicer.config import SliceConfig
from igl_slicer.errors import SlicesFileError
from igl_slicer.model import Layer
from igl_slicer.slices import (
    NORMAL_DECIMALS, _rows_json, point_decimals, read_slices, schema, slices_json, slices_to_dict, write_slices,
)
from igl_slicer.mesh import Mesh
from igl_slicer.examples import tube
from igl_slicer.slicer import slice_mesh


@pytest.fixture(scope="module")
def result():
    s = tube(radius=30.0, height=90.0, n_around=24, tilt_upper_deg=10.0)
    # the paper's layers of the conformal field (partial layers' round trip: tests/test_partial.py)
    cfg = SliceConfig().replace(**{"curves.samples": 50, "field.method": "conformal", "partial.enabled": False})
    return slice_mesh(Mesh(s.V * 0.1, s.F, units="cm"), config=cfg)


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
            # normals: rounded to 9 decimals (unit to 1e-8, so the reader keeps them as they are)
            assert np.abs(c.normals - o.normals).max() <= 1.5 * 10.0**-NORMAL_DECIMALS
            np.testing.assert_array_equal(c.faces, o.faces)
            assert c.closed == o.closed and c.component == o.component
    # the layers' points are in the mesh's units (cm): the tube is 9 cm tall
    assert back.layers[-1].curves[0].points[:, 2].max() == pytest.approx(9.0 + 3.0 * np.tan(np.radians(10)), abs=0.01)
    # same result, same bytes; and a file read and written again is the same file
    first = result.save(tmp_path / "a.json").read_bytes()
    assert first == result.save(tmp_path / "b.json").read_bytes()
    assert write_slices(read_slices(tmp_path / "a.json"), tmp_path / "c.json").read_bytes() == first
    assert json.loads(first)["summary"]["path_length"] == pytest.approx(result.slices.summary()["path_length"], rel=1e-9)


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


# ---------------------------------------------------------------------------- reader == schema
# igl_slicer files (with "format" and the writer's "config" or "mesh") are checked against the shipped schema on read, by hand
# (igl_slicer.slices.schema_problem; jsonschema stays a test dependency). On these mutations of a
# real file the reader accepts exactly what jsonschema accepts. Rules the schema cannot state
# (one normal per point, finite numbers, a curve of distinct points) only the reader enforces.
def _set(path, value):
    def mutate(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return mutate


def _drop(path):
    def mutate(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
    return mutate


C0 = ("layers", 0, "curves", 0)
MUTATIONS = {
    "unchanged": lambda d: None,
    "units unknown": _set(("units",), "furlong"),
    "units cm": _set(("units",), "cm"),
    "method unknown": _set(("method",), "magic"),
    "backend unknown": _set(("geodesic_backend",), "fast"),
    "layer height zero": _set(("layer_height",), 0),
    "layer height a string": _set(("layer_height",), "15"),
    "no method": _drop(("method",)),
    "no config": _drop(("config",)),
    "no mesh": _drop(("mesh",)),
    "no mesh nor config, no partial (hand-made: lenient)": lambda d: [d.pop("mesh"), d.pop("config"),
                                                                      d["layers"][0].pop("partial")],
    "config a list": _set(("config",), []),
    "mesh a string": _set(("mesh",), "tube"),
    "mesh vertices negative": _set(("mesh", "vertices"), -1),
    "mesh fingerprint a number": _set(("mesh", "fingerprint"), 5),
    "mesh bbox short": _set(("mesh", "bbox"), [[0, 0, 0]]),
    "mesh repairs a list": _set(("mesh", "repairs"), []),
    "mesh repairs counted": _set(("mesh", "repairs"), {"duplicate_faces": 2}),
    "axis of two": _set(("axis",), [0, 1]),
    "level above 1": _set(("layers", 0, "level"), 1.5),
    "level negative": _set(("layers", 0, "level"), -0.1),
    "index negative": _set(("layers", 0, "index"), -1),
    "index a float": _set(("layers", 0, "index"), 0.5),
    "no index": _drop(("layers", 0, "index")),
    "no partial": _drop(("layers", 0, "partial")),
    "partial a number": _set(("layers", 0, "partial"), 0),
    "closed missing": _drop((*C0, "closed")),
    "normals missing": _drop((*C0, "normals")),
    "normals null": _set((*C0, "normals"), None),
    "component negative": _set((*C0, "component"), -2),
    "component a float": _set((*C0, "component"), 1.5),
    "faces negative": _set((*C0, "faces"), [-1] * 2),
    "point of two numbers": _set((*C0, "points", 0), [1.0, 2.0]),
    "point of four numbers": _set((*C0, "points", 1), [1.0, 2.0, 3.0, 4.0]),
    "point a string": _set((*C0, "points", 2, 0), "1"),
    "points empty": _set((*C0, "points"), []),
    "summary a list": _set(("summary",), []),
    "layers an object": _set(("layers",), {}),
    "format other": _set(("format",), "igl_slicer.slices/2"),
}


@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_reader_accepts_exactly_what_the_schema_accepts(result, tmp_path, name):
    data = json.loads(result.save(tmp_path / "s.json").read_text())
    MUTATIONS[name](data)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(data))
    try:
        jsonschema.validate(data, schema())
        schema_ok = True
    except jsonschema.ValidationError:
        schema_ok = False
    try:
        read_slices(path)
        reader_ok = True
    except SlicesFileError:
        reader_ok = False
    if "lenient" in name:  # not an igl_slicer file: the structure is enough
        assert reader_ok and not schema_ok
    else:
        assert reader_ok == schema_ok, name


def test_schema_check_names_the_place(result, tmp_path):
    data = json.loads(result.save(tmp_path / "s.json").read_text())
    data["layers"][1]["curves"][0]["component"] = -3
    path = tmp_path / "m.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SlicesFileError, match=r"layers\[1\]\.curves\[0\]\.component: must be >= 0"):
        read_slices(path)


def test_files_of_other_slicers_need_only_points(tmp_path):
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"layers": [{"curves": [{"points": [[0, 0, 0], [1, 0, 0], [1, 1, 0]]}]}]}))
    s = read_slices(path)
    assert len(s.layers) == 1 and s.units == "mm" and s.mesh is None


# --------------------------------------------------------------------------- the fast writer
def _json_of(X, d):
    return json.dumps(np.round(X, d).tolist(), separators=(",", ":"), allow_nan=False)


@pytest.mark.parametrize("d", [0, 1, 4, 6, 9, 10, 12, 17])
def test_rows_are_written_as_json_writes_them(d):
    """The fixed-point writer gives json's bytes: shortest decimals, exponent form below 1e-4,
    -0.0, integral values, huge values, every decimal count."""
    rng = np.random.default_rng(d)
    X = np.concatenate([
        rng.normal(scale=100.0, size=(200, 3)),
        rng.normal(scale=1e-5, size=(50, 3)),  # exponent form (or 0.0, -0.0 once rounded)
        np.round(rng.normal(scale=50.0, size=(50, 3))),  # integral values: "3.0"
        [[-0.0, 0.0, 1e-4], [-1e-4, 9.99e-5, 0.5], [123456.0, -7.25, 1e13], [1e16, -3e15, 2.0]],
    ])
    for rows in (X, X[:, :2], X[:0], X[:1]):
        assert _rows_json(rows, d) == _json_of(rows, d)


def test_rows_with_a_non_finite_value_are_refused():
    X = np.array([[0.5, np.nan, 1.0]])
    with pytest.raises(ValueError):
        _rows_json(X, 4)
    with pytest.raises(ValueError):
        _rows_json(np.array([[np.inf, 0.0, 0.0]]), 4)


def test_slices_file_is_the_json_of_its_dict(result):
    text = json.dumps(slices_to_dict(result.slices), separators=(",", ":"), allow_nan=False) + "\n"
    assert slices_json(result.slices) == text.encode("utf-8")


@pytest.mark.parametrize("h", [1e308, 1e6, 10000.5])
def test_an_implausible_layer_height_is_refused_by_name(tmp_path, h):
    path = tmp_path / "other.json"
    layers = [{"curves": [{"points": [[0, 0, z], [1, 0, z], [1, 1, z]]}]} for z in (0, 1)]
    path.write_text(json.dumps({"layers": layers, "layer_height": h}))
    with pytest.raises(SlicesFileError, match=r"'layer_height' = .* mm is implausible .* at most 10000 mm"):
        read_slices(path)
    path.write_text(json.dumps({"layers": layers, "layer_height": 1e4}))
    assert read_slices(path).layer_height_mm == 1e4  # the bound itself is a (large) bead


def test_compas_slicer_files_are_read_as_they_write_them(tmp_path):
    """compas_slicer 0.7's to_json: layers and paths as objects keyed "0", "1", ..., points keyed
    the same, is_closed per path, its compas mesh beside them. Read in key order (10 after 9)."""
    import json

    import numpy as np

    from igl_slicer.slices import read_slices

    def ring(z, n=12):
        t = 2 * np.pi * np.arange(n + 1) / n
        return {str(i): [float(np.cos(a)), float(np.sin(a)), z] for i, a in enumerate(t)}

    layers = {str(k): {"is_brim": False, "layer_type": "horizontal_layer", "min_max_z_height": [k, k],
                       "paths": {"0": {"points": ring(float(k)), "is_closed": True}}} for k in range(12)}
    layers["3"]["paths"]["1"] = {"points": {"0": [3.0, 0.0, 3.0], "1": [4.0, 0.0, 3.0]}, "is_closed": False}
    path = tmp_path / "compas.json"
    path.write_text(json.dumps({"layer_height": 1.0, "layers": layers, "mesh": {"dva": {}, "vertex": {}}}))
    s = read_slices(path)
    assert len(s.layers) == 12 and s.layer_height_mm == 1.0 and s.mesh is None
    assert [float(layer.curves[0].points[0, 2]) for layer in s.layers] == [float(k) for k in range(12)]
    assert [c.closed for c in s.layers[3].curves] == [True, False] and len(s.layers[3].curves[0].points) == 13
    (tmp_path / "bad.json").write_text(json.dumps({"layers": {"a": {"paths": {}}}}))
    with pytest.raises(SlicesFileError, match="compas_slicer layer keys must be 0, 1, 2"):
        read_slices(tmp_path / "bad.json")


def test_a_curve_that_is_one_point_repeated_is_refused(tmp_path):
    """Such a "curve" would count as closed and on the surface: a perfect score for no layer."""
    import json

    from igl_slicer.slices import read_slices

    (tmp_path / "dot.json").write_text(json.dumps({"layers": [{"curves": [{"points": [[1.0, 2.0, 3.0]] * 4}]}]}))
    with pytest.raises(SlicesFileError, match=r"layer 0, curve 0: all its 4 points are the same point \[1.0, 2.0, 3.0\]"):
        read_slices(tmp_path / "dot.json")

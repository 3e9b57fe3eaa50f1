"""Typed configuration: defaults, TOML, validation."""

import pytest

from igl_slicer.config import FieldMethod, GeodesicBackend, SliceConfig
from igl_slicer.errors import ConfigError


def test_paper_defaults():
    c = SliceConfig()
    assert c.levels.layer_height_mm == 15.0 and c.levels.alpha == 0.5
    assert (c.levels.step_min, c.levels.step_max) == (1e-4, 0.2)
    assert c.curves.samples == 200 and (c.curves.savgol_window, c.curves.savgol_order) == (7, 2)
    assert c.boundaries.delta == 0.05 and c.field.n == 2.0
    assert c.field.method is FieldMethod.BOTH and c.geodesic is GeodesicBackend.HEAT  # both: the comparative study's pick


def test_dict_round_trip_and_replace():
    c = SliceConfig().replace(**{"levels.alpha": 0.0, "geodesic": "exact", "field.method": "both"})
    assert c.levels.alpha == 0.0 and c.geodesic is GeodesicBackend.EXACT and c.field.method is FieldMethod.BOTH
    assert SliceConfig.from_dict(c.to_dict()) == c


def test_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('geodesic = "dijkstra"\naxis = [0, 0, 1]\n[levels]\nlayer_height_mm = 10\n[curves]\nsamples = 300\n')
    c = SliceConfig.from_toml(p)
    assert c.levels.layer_height_mm == 10.0 and c.curves.samples == 300 and c.axis == (0.0, 0.0, 1.0)


@pytest.mark.parametrize(
    "text, match",
    [
        ("[levels]\nalpha = 2\n", "alpha"),
        ("[levels]\nlayer_height_mm = -1\n", "layer_height_mm"),
        ("[field]\nmethod = \"magic\"\n", "method"),
        ("[curves]\nsamples = 2.5\n", "whole number"),
        ("[curves]\nsavgol_window = 6\n", "odd"),
        ("[nonsense]\nx = 1\n", "unknown"),
        ("[levels]\nalpha = \"half\"\n", "number"),
        ("this is not toml", "TOML"),
    ],
)
def test_bad_toml(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        SliceConfig.from_toml(p)


def test_missing_toml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        SliceConfig.from_toml(tmp_path / "nope.toml")

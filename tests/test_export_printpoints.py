"""compas_slicer print points JSON, checked by compas_slicer itself when it is available.

compas_slicer 0.7 needs compas < 2 and lives in its own environment: the test runs it in
``../venv-compas`` next to the checkout (or $IGL_SLICER_COMPAS_PYTHON) as a subprocess, or imports it directly when
installed here (.ci/requirements-compas.sh); without either it is skipped, saying so.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from igl_slicer.toolpath import organize, printpoints_dict, write_printpoints_json
from igl_slicer.toolpath.organize import ToolpathOptions
from igl_slicer.model import Curve, Layer, Slices

KEYS = {"point", "layer_height", "mesh_normal", "up_vector", "frame", "extruder_toggle", "velocity", "wait_time",
        "blend_radius", "closest_support_pt", "distance_to_support", "is_feasible", "attributes"}

LOADER = r"""
import json, sys
from compas_slicer.geometry import PrintPoint
data = json.load(open(sys.argv[1]))
nested = json.load(open(sys.argv[2]))
out = []
for i in range(len(data)):
    pp = PrintPoint.from_data(data[str(i)])
    f = pp.frame
    out.append([list(pp.pt), list(f.xaxis), list(f.yaxis), list(f.zaxis), pp.layer_height, bool(pp.extruder_toggle),
                list(pp.closest_support_pt), pp.velocity])
flat = [PrintPoint.from_data(nested[lk][pk][k]).pt for lk in nested for pk in nested[lk] for k in nested[lk][pk]]
json.dump({"points": out, "nested": [list(p) for p in flat]}, sys.stdout)
"""


def _compas_python():
    exe = os.environ.get("IGL_SLICER_COMPAS_PYTHON", str(Path(__file__).resolve().parents[2] / "venv-compas" / "bin" / "python"))
    if importlib.util.find_spec("compas_slicer") is not None:
        return sys.executable
    if Path(exe).is_file():
        return exe
    return None


def ring(z, n=48, r=15.0, cw=False):
    t = 2 * np.pi * np.arange(n) / n
    t = t[::-1] if cw else t
    P = np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)
    return Curve.from_points(P, P * [1, 1, 0] / r, closed=True)


@pytest.fixture(scope="module")
def toolpath():
    layers = [Layer(k, k / 4, (ring(2.0 * k, cw=bool(k % 2)), ring(2.0 * k, r=5.0))) for k in range(5)]
    return organize(Slices(tuple(layers), layer_height_mm=2.0), options=ToolpathOptions(spacing_mm=2.0))


def test_layout_is_compas_slicers(toolpath):
    d = printpoints_dict(toolpath)
    assert list(d) == [str(i) for i in range(toolpath.n_points)]
    assert all(set(v) == KEYS for v in d.values())
    assert set(d["0"]["frame"]) == {"point", "xaxis", "yaxis"}
    assert all(v["closest_support_pt"] is not None and v["layer_height"] > 0 for v in d.values())
    assert [v["extruder_toggle"] for v in d.values()] == toolpath.extrude.tolist()
    nested = printpoints_dict(toolpath, nested=True)
    assert list(nested) == [f"layer_{i}" for i in range(5)] and list(nested["layer_0"]) == ["path_0", "path_1"]
    assert sum(len(p) for lay in nested.values() for p in lay.values()) == toolpath.n_points


def test_compas_slicer_loads_every_point(toolpath, tmp_path):
    exe = _compas_python()
    if exe is None:
        pytest.skip("compas_slicer is not importable here and ../venv-compas/bin/python is absent "
                    "(install it with .ci/requirements-compas.sh)")
    flat, nested = tmp_path / "pp.json", tmp_path / "nested.json"
    write_printpoints_json(toolpath, flat)
    write_printpoints_json(toolpath, nested, nested=True)
    run = subprocess.run([exe, "-c", LOADER, str(flat), str(nested)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout)
    pts = got["points"]
    assert len(pts) == toolpath.n_points
    P = np.array([p[0] for p in pts])
    np.testing.assert_allclose(P, toolpath.points, atol=1e-6)
    np.testing.assert_allclose(np.array([p[1] for p in pts]), toolpath.xaxis, atol=1e-9)
    np.testing.assert_allclose(np.array([p[2] for p in pts]), toolpath.yaxis, atol=1e-9)
    np.testing.assert_allclose(np.array([p[3] for p in pts]), toolpath.zaxis, atol=1e-9)  # frame z = tool axis
    np.testing.assert_allclose([p[4] for p in pts], toolpath.layer_height, atol=1e-6)
    assert [p[5] for p in pts] == toolpath.extrude.tolist()
    np.testing.assert_allclose(np.array([p[6] for p in pts]), toolpath.support, atol=1e-6)
    np.testing.assert_allclose(np.array(got["nested"]), toolpath.points, atol=1e-6)  # nested keys in print order


@pytest.mark.parametrize("field, value", [("points", np.nan), ("layer_height", np.inf), ("speed", -np.inf)])
def test_non_finite_values_are_refused_by_name(toolpath, tmp_path, field, value):
    import dataclasses

    from igl_slicer.errors import SlicerInputError
    from igl_slicer.toolpath import NonFiniteToolpathError

    A = np.array(getattr(toolpath, field), dtype=np.float64)
    i = int(toolpath.path_start[3]) + 2  # point 2 of path 3
    A[i] = value
    bad = dataclasses.replace(toolpath, **{field: A})
    target = tmp_path / "pp.json"
    with pytest.raises(NonFiniteToolpathError, match=rf"print points JSON: .* is not finite .* first at point {i} "
                                                     rf"\(point 2 of path 3, slices layer {int(toolpath.layer[i])}\)"):
        write_printpoints_json(bad, target)
    assert not target.exists()
    assert issubclass(NonFiniteToolpathError, SlicerInputError)

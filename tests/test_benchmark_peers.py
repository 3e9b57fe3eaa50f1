"""benchmarks/peers.py without compas_slicer: the layer adapter and the clean skip."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from igl_slicer.mesh import Mesh
from igl_slicer.metrics import evaluate

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_peers", ROOT / "benchmarks" / "peers.py")
peers = importlib.util.module_from_spec(spec)
spec.loader.exec_module(peers)


def _cylinder(n_theta=48, n_rings=21, r=30.0, height=60.0):
    theta = np.tile(np.arange(n_theta) * 2 * np.pi / n_theta, n_rings)
    z = np.repeat(np.linspace(0.0, height, n_rings), n_theta)
    V = np.column_stack([r * np.cos(theta), r * np.sin(theta), z])
    i, j = np.arange(n_theta), np.arange(n_rings - 1)[:, None]
    a, b = (j * n_theta + i).ravel(), (j * n_theta + (i + 1) % n_theta).ravel()
    F = np.vstack([np.column_stack([a, b, b + n_theta]), np.column_stack([a, b + n_theta, a + n_theta])])
    return Mesh(V, F.astype(np.int64), units="mm")


def test_peer_layers_become_evaluable_slices():
    mesh = _cylinder()
    h = 4.0
    t = np.linspace(0, 2 * np.pi, 97)[:-1]
    rings = [{"level": k / 10, "curves": [
        {"points": np.column_stack([30 * np.cos(t), 30 * np.sin(t), np.full(t.size, z)]).tolist(), "closed": True},
        {"points": [[30.0, 0.0, z]], "closed": False},  # a one-point curve: dropped
    ]} for k, z in enumerate(np.arange(2.0, 59.0, h))]
    slices = peers.peer_layers_to_slices(rings, mesh, h)
    assert len(slices.layers) == len(rings) and slices.units == "mm" and slices.layer_height_mm == h
    for layer in slices.layers:
        (curve,) = layer.curves
        P, N = curve.points, curve.normals
        assert N.shape == P.shape and curve.closed
        radial = P[:, :2] / np.linalg.norm(P[:, :2], axis=1, keepdims=True)
        assert np.all(np.abs(np.einsum("ij,ij->i", N[:, :2], radial)) > 0.95)  # the cylinder's face normals
    s = evaluate(slices, mesh, h, lower=[], upper=[]).summary()
    assert s["layers"] == len(rings) and s["open_curves"] == 0
    assert s["h_eff_rel_median"] == pytest.approx(1.0, abs=0.05)  # rings 4 mm apart at h = 4 mm


def test_peer_child_reports_a_missing_compas_slicer(tmp_path):
    if importlib.util.find_spec("compas_slicer") is not None:
        pytest.skip("compas_slicer is importable here")
    out = tmp_path / "peer.json"
    peers.peer_child(tmp_path / "unused.npz", out)
    assert "compas_slicer cannot be imported" in json.loads(out.read_text())["unavailable"]

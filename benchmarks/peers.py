"""A peer in the benchmark: compas_slicer 0.7's curved (interpolation) slicer against ours.

Both slice the same meshes. The peer gets the interface loops our boundary stage found
(:func:`igl_slicer.boundaries.classify_boundaries`, lower / upper vertex lists) and the same
number of layers as ours, and both layer sets are judged by :func:`igl_slicer.metrics.evaluate`
(conformance, h_eff band fraction, coverage max, ...) with the wall time, CPU time and peak memory
of the process that sliced. Results: ``benchmarks/results/peers.{md,json}``.

compas_slicer 0.7 needs ``compas<2`` and does not install next to igl_slicer's dependencies, so
it runs in its own virtual environment (``--peer-python``, default ``../venv-peers/bin/python`` next to the checkout
or ``$PEERS_PYTHON``) in a subprocess of this script; mesh and boundaries go to it in an ``.npz``
file and its layers come back as JSON. Our slicer runs in a subprocess too, so that each side's
peak resident memory is its own. When the peer cannot be imported the peer rows say so and only
ours are measured.

The peer is called through its public API only: its boundary attributes
(``create_mesh_boundary_attributes``), ``InterpolationSlicingPreprocessor.create_compound_targets``,
then per level ``assign_interpolation_distance_to_mesh_vertices`` and ``ScalarFieldContours``,
the two calls its ``InterpolationSlicer.generate_paths`` makes per level, at the levels of its
``get_interpolation_parameters_list`` for our layer count. (``generate_paths`` itself files the
curves into vertical regions, not levels; the per-level calls keep the level of every curve.)
Its geodesics: its default, ``"exact_igl"`` (``igl.exact_geodesic``). That call needs the
libigl 2.4 bindings its requirements name (``libigl>=2.4.1,<2.5``): with
libigl 2.6 the target list lands in the face-source argument, and its alternative ``"heat"``
(an explicit-Euler simulation) returns NaN on these meshes. The peer venv therefore holds, besides
``compas<2`` and ``compas_slicer==0.7.0`` (``--no-deps``): ``libigl==2.4.1``, ``numpy==1.26.4``,
``matplotlib<3.8``, ``networkx<3.2``, ``progressbar2<4.4``, scipy and pyclipper 1.4 (its pins
``numpy<=1.23.2`` and ``pyclipper<1.3`` do not resolve or build here); igl_slicer is not needed
there. Set-up::

    python3 -m venv ../venv-peers && . ../venv-peers/bin/activate
    pip install "compas<2" pyclipper "networkx<3.2" "progressbar2<4.4" rdp attrs "matplotlib<3.8" scipy \
        "libigl>=2.4.1,<2.5" && pip install --no-deps compas_slicer==0.7.0

    python benchmarks/peers.py            # the shared meshes (when present) and two truss segments
    python benchmarks/peers.py --quick    # one shared mesh and one small truss segment
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DATA = Path(os.environ.get("IGL_SLICER_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
#: layer heights of the shared meshes (mm), as in the comparative study
DATA_LAYER_HEIGHT_MM = {"y_shape.obj": 5.0, "vase.obj": 4.0, "wavy_vase.obj": 4.0, "simple_vase.obj": 4.0,
                        "facade_infill.obj": 4.0}
TRUSS_LAYER_HEIGHT_MM = 15.0
#: truss cases: name -> truss_segment keywords
TRUSSES = {
    "truss g4-flat": dict(genus=4, tilt_lower_deg=0.0, stagger=0.0, seed=2),
    "truss g6-tilted": dict(genus=6, tilt_lower_deg=8.0, stagger=60.0, seed=1),
}
FULL = dict(data=sorted(DATA_LAYER_HEIGHT_MM), trusses=[("truss g4-flat", 5000), ("truss g6-tilted", 8000)])
QUICK = dict(data=["simple_vase.obj"], trusses=[("truss g4-flat", 2500)])
#: summary keys shown side by side
METRICS = ("layers", "curves", "open_curves", "conformance", "h_eff_rel_in_band", "h_eff_rel_median", "h_eff_rel_iqr",
           "coverage_max_mm", "normalised_gradient_median_per_mm")


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def default_peer_python() -> str:
    return os.environ.get("PEERS_PYTHON", str(Path(__file__).resolve().parents[2] / "venv-peers" / "bin" / "python"))


# =============================================================================== the peer (its venv)
def peer_child(npz: Path, out: Path) -> None:
    """Runs under the peer's interpreter: slice with compas_slicer, write its layers as JSON."""
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    try:
        import logging

        logging.disable(logging.INFO)  # its progress goes to a logger called 'logger'
        from compas.datastructures import Mesh as CMesh
        from compas_slicer.pre_processing import (
            InterpolationSlicingPreprocessor,
            assign_interpolation_distance_to_mesh_vertices,
            create_mesh_boundary_attributes,
        )
        from compas_slicer.slicers.interpolation_slicer import get_interpolation_parameters_list
        from compas_slicer.slicers.slice_utilities import ScalarFieldContours
    except Exception as err:  # noqa: BLE001 - any import failure means: no peer
        out.write_text(json.dumps({"unavailable": f"compas_slicer cannot be imported: {type(err).__name__}: {err}"}))
        return
    data = np.load(npz)
    V, F = data["V"], data["F"]
    n_layers = int(data["n_layers"])
    mesh = CMesh.from_vertices_and_faces(V.tolist(), F.tolist())
    create_mesh_boundary_attributes(mesh, set(data["lower"].tolist()), set(data["upper"].tolist()))
    params = {}  # its defaults: exact geodesics (igl.exact_geodesic, libigl 2.4 in its venv)
    with tempfile.TemporaryDirectory() as tmp:
        pre = InterpolationSlicingPreprocessor(mesh, params, tmp)
        pre.create_compound_targets()
        t_targets = time.perf_counter() - t_wall
        layers = []
        for level in get_interpolation_parameters_list(max(n_layers - 1, 1)):
            assign_interpolation_distance_to_mesh_vertices(mesh, level, pre.target_LOW, pre.target_HIGH)
            contours = ScalarFieldContours(mesh)
            contours.compute()
            curves = []
            for key, pts in contours.sorted_point_clusters.items():
                if len(pts) > 3:  # the peer's own filter (add_to_vertical_layers_manager)
                    curves.append({"points": [[float(c) for c in p] for p in pts],
                                   "closed": bool(contours.closed_paths_booleans[key])})
            layers.append({"level": float(level), "curves": curves})
    out.write_text(json.dumps({"layers": layers, "wall_s": time.perf_counter() - t_wall,
                               "cpu_s": time.process_time() - t_cpu, "targets_s": t_targets,
                               "peak_mb": _peak_mb()}))


# =============================================================================== ours (this venv)
def load_case(name: str, size: int | None = None):
    """(Mesh, layer height mm) of a shared mesh file name or a truss case."""
    from igl_slicer.intake import load_mesh

    if name in TRUSSES:
        from igl_slicer.examples import truss_segment
        shape = truss_segment(target_vertices=size, **TRUSSES[name])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "truss.npz"
            np.savez(path, V=shape.V, F=shape.F)
            return load_mesh(path, units="mm"), TRUSS_LAYER_HEIGHT_MM
    # facade_infill has several components: slice the largest, as the comparative study does
    return load_mesh(DATA / name, units="mm", keep_largest=True), DATA_LAYER_HEIGHT_MM[name]


def ours_child(name: str, size: int, out: Path) -> None:
    """Slice with igl_slicer (default config at the case's layer height); write layers and boundaries."""
    from igl_slicer.slicer import slice_mesh

    mesh, h = load_case(name, size)
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    result = slice_mesh(mesh, layer_height_mm=h)
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    result.save(out.with_suffix(".slices.json"))
    out.write_text(json.dumps({"wall_s": wall, "cpu_s": cpu, "peak_mb": _peak_mb(), "layers": len(result.layers),
                               "lower": result.boundaries.lower.tolist(), "upper": result.boundaries.upper.tolist()}))


def peer_layers_to_slices(layers: list[dict], mesh, layer_height_mm: float):
    """The peer's layers as :class:`igl_slicer.model.Slices` for :func:`igl_slicer.metrics.evaluate`.

    Every point gets the normal of the mesh face nearest to it (the peer's paths carry none);
    curves with fewer than two points are dropped, empty layers kept.
    """
    from igl_slicer.model import Curve, Layer, Slices

    out = []
    for k, layer in enumerate(layers):
        curves = []
        for c in layer["curves"]:
            P = np.asarray(c["points"], dtype=np.float64).reshape(-1, 3)
            if len(P) < 2:
                continue
            _, face, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, P)
            N = mesh.face_normals[np.asarray(face, dtype=np.int64)]
            curves.append(Curve.from_points(P, N, bool(c["closed"])))
        out.append(Layer(k, layer.get("level", np.nan), tuple(curves)))
    return Slices(tuple(out), units=mesh.units, layer_height_mm=layer_height_mm)


def _run(cmd: list[str], timeout: float) -> tuple[int, str]:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return -1, f"timed out after {timeout:.0f} s"
    tail = (proc.stderr.strip().splitlines() or [""])[-1]
    return proc.returncode, tail


def run_case(name: str, size: int | None, peer_python: str, timeout: float, log) -> list[dict]:
    """Both slicers on one mesh; one row per slicer."""
    from igl_slicer.metrics import evaluate
    from igl_slicer.slices import read_slices

    label = name if size is None else f"{name} ({size} target v)"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log(f"[peers] {label}: igl_slicer")
        code, tail = _run([sys.executable, __file__, "--ours-child", name, str(size or 0), str(tmp / "ours.json")],
                          timeout)
        if code != 0:
            return [{"mesh": label, "slicer": "igl_slicer", "error": tail}]
        ours = json.loads((tmp / "ours.json").read_text())
        mesh, h = load_case(name, size)
        base = {"mesh": label, "vertices": mesh.n_vertices, "layer_height_mm": h}
        ev = evaluate(read_slices(tmp / "ours.slices.json"), mesh, h, lower=ours["lower"], upper=ours["upper"])
        rows = [{**base, "slicer": "igl_slicer", "wall_s": ours["wall_s"], "cpu_s": ours["cpu_s"],
                 "peak_mb": ours["peak_mb"], **{k: ev.summary().get(k) for k in METRICS}}]
        np.savez(tmp / "case.npz", V=mesh.V, F=mesh.F, lower=np.asarray(ours["lower"], np.int64),
                 upper=np.asarray(ours["upper"], np.int64), n_layers=ours["layers"])
        log(f"[peers] {label}: compas_slicer ({ours['layers']} layers)")
        if not Path(peer_python).exists():
            rows.append({**base, "slicer": "compas_slicer 0.7", "skipped": f"no peer interpreter at {peer_python}"})
            return rows
        code, tail = _run([peer_python, __file__, "--peer-child", str(tmp / "case.npz"), str(tmp / "peer.json")],
                          timeout)
        if code != 0 or not (tmp / "peer.json").exists():
            rows.append({**base, "slicer": "compas_slicer 0.7", "error": tail})
            return rows
        peer = json.loads((tmp / "peer.json").read_text())
        if "unavailable" in peer:
            rows.append({**base, "slicer": "compas_slicer 0.7", "skipped": peer["unavailable"]})
            return rows
        slices = peer_layers_to_slices(peer["layers"], mesh, h)
        row = {**base, "slicer": "compas_slicer 0.7", "wall_s": peer["wall_s"], "cpu_s": peer["cpu_s"],
               "peak_mb": peer["peak_mb"], "targets_s": peer["targets_s"]}
        try:
            ev = evaluate(slices, mesh, h, lower=ours["lower"], upper=ours["upper"])
            row.update({k: ev.summary().get(k) for k in METRICS})
        except Exception as err:  # noqa: BLE001 - e.g. the peer produced no curves at all
            row["error"] = f"evaluate: {type(err).__name__}: {err}"
        rows.append(row)
        return rows


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def to_markdown(rows: list[dict], meta: dict) -> str:
    out = ["# Peer benchmark: compas_slicer 0.7 (interpolation slicer) and igl_slicer", "",
           f"Run {meta['date']} on {meta['cpus']} cores (load average {meta['load_start']:.1f} at the start, "
           f"{meta['load_end']:.1f} at the end; {meta['seconds']:.0f} s). Both slicers get the same interface loops "
           "(ours) and the same number of layers; both are judged by `igl_slicer.metrics.evaluate`. Time: wall / "
           "CPU seconds of the slicing call (mesh loading excluded; the peer's includes building its mesh "
           "object and its geodesics); peak MB: peak resident set of the slicing subprocess. in band: "
           "fraction of h_eff samples in [0.5 h, 1.5 h].", "",
           "| mesh | vertices | h mm | slicer | time s | peak MB | layers | curves | open | conformance | "
           "in band | h_eff/h median | IQR | coverage max mm | ng median 1/mm |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "wall_s" not in r or "layers" not in r:
            why = r.get("skipped") or r.get("error")
            out.append(f"| {r['mesh']} | {r.get('vertices', '-')} | {r.get('layer_height_mm', '-')} | {r['slicer']} | "
                       f"{why} | | | | | | | | | | |")
            continue
        out.append(
            f"| {r['mesh']} | {r['vertices']} | {r['layer_height_mm']:g} | {r['slicer']} | "
            f"{r['wall_s']:.1f} / {r['cpu_s']:.1f} | {r['peak_mb']:.0f} | {r['layers']} | {r['curves']} | "
            f"{r['open_curves']} | {_fmt(r['conformance'], '.3f')} | {_fmt(r['h_eff_rel_in_band'], '.3f')} | "
            f"{_fmt(r['h_eff_rel_median'], '.3f')} | {_fmt(r['h_eff_rel_iqr'], '.3f')} | "
            f"{_fmt(r['coverage_max_mm'], '.1f')} | {_fmt(r['normalised_gradient_median_per_mm'], '.4f')} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="one shared mesh and one small truss")
    p.add_argument("--peer-python", default=default_peer_python(), help="interpreter of the compas_slicer venv")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds one slicing subprocess may take")
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--peer-child", nargs=2, type=Path, help=argparse.SUPPRESS)
    p.add_argument("--ours-child", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.peer_child:
        peer_child(*args.peer_child)
        return 0
    if args.ours_child:
        name, size, out = args.ours_child
        ours_child(name, int(size) or None, Path(out))
        return 0

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    preset = QUICK if args.quick else FULL
    cases: list[tuple[str, int | None]] = []
    for name in preset["data"]:
        if (DATA / name).exists():
            cases.append((name, None))
        else:
            log(f"[peers] {DATA / name} is absent: skipped")
    cases += preset["trusses"]
    t0 = time.perf_counter()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(), "load_start": os.getloadavg()[0],
            "mode": "quick" if args.quick else "full", "peer_python": args.peer_python}
    rows = []
    for name, size in cases:
        rows += run_case(name, size, args.peer_python, args.timeout, log)
        log("    " + json.dumps(rows[-2:])[:400])
    meta.update(load_end=os.getloadavg()[0], seconds=time.perf_counter() - t0)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "peers.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (args.out / "peers.md").write_text(to_markdown(rows, meta))
    print(to_markdown(rows, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())

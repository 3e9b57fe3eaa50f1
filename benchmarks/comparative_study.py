"""Comparative study (paper sec. 3-4): six scalar fields on truss-beam segments and real meshes.

Test parts, in the spirit of the paper's Table 1: three truss "beams" of different designs (layout
seed, member diameter, width), each cut into an outer segment (a), a central one (b) and a mirrored
outer one (a*). a* is a mirror image of a, so it slices identically and only the six unique
segments are run. Central segments have more cells (genus 5-9) than outer ones (genus 2-5); the
interfaces are planar, tilted and staggered (non-coplanar). Every segment is 1 m tall (mm).
The real meshes of ``../shared/data`` (relative to the repository) are added when that folder exists,
with a layer height scaled to their size (4-5 mm instead of 15 mm: they are 180-280 mm tall).

Methods (``igl_slicer.config.FieldMethod``): conformal (the default variant), paper (the literal
eq. 20-23), planar, upper, lower, both. All share the layer height, alpha, curve samples and one
geodesic solver per part.

Outputs in ``benchmarks/results/comparative/`` (or ``--out``):

* ``conformance.{md,csv}``: eq. 47 per part and method (the paper's Table 2);
* ``gradient_heff_{pooled,per_part}.{md,csv}``: the normalised gradient (eq. 45, 1/mm: median,
  IQR, p95) and h_eff / h (median, IQR, p5, p95, fraction in [0.5h, 1.5h]) per method, pooled over
  the beam segments and per part;
* ``coverage_{pooled,per_part}.{md,csv}``: coverage max and boundary adherence;
* ``backend_check.{md,csv}``: the beam segments' pooled statistics and slicing times with a
  second geodesic backend (``--check-backend``, default heat) next to the main one;
* ``tables.md``: every table in one file;
* ``gradient_box_kde.png``: box plot and Gaussian kernel density of the normalised gradient per
  method, pooled over the beam segments (like Fig. 18);
* ``layers_<segment>.png``: the layers of one central segment per method, open curves red, closed
  green (like Fig. 19);
* ``study.json``: every number (per-run metric summaries, slice summaries, pooled statistics,
  timings, configuration).

    python benchmarks/comparative_study.py            # the full study (~18k vertices per segment)
    python benchmarks/comparative_study.py --quick    # ~5k vertices, fewer samples, for a smoke run

Progress goes to stderr. Measures only; asserts nothing.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "comparative"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

METHODS = ("conformal", "paper", "planar", "upper", "lower", "both")

#: Target physical layer height of the beam segments (the paper's 15 mm).
BEAM_LAYER_HEIGHT_MM = 15.0
#: Points per resampled curve. The paper uses 1800; 600 keeps the longest beam curves (~1.2 m)
#: sampled every ~2 mm and the metric statistics within a few per cent of 900 samples, at a
#: quarter of the evaluation time.
SAMPLES = 600
#: Vertex count requested per beam segment (full / --quick).
TARGET_VERTICES = 18_000
QUICK_VERTICES = 5_000
QUICK_SAMPLES = 300
#: Geodesic backend: heat, the library's default. Dijkstra is a little faster here but its metric
#: distortion on mesh edges makes the layers wavy and raises the gradient 2.6-4.6x
#: (benchmarks/results/README.md), which swamps the differences between the fields.
BACKEND = "heat"
#: Second backend the beam segments are sliced with, to show how much the backend moves the numbers.
CHECK_BACKEND = "dijkstra"
#: Most samples given to the kernel density estimate per method (a deterministic subsample).
KDE_MAX_POINTS = 20_000


@dataclass(frozen=True)
class BeamSegment:
    """One segment of a truss beam, built by :func:`igl_slicer.examples.truss_segment`."""

    name: str  #: "1a", "1b", ...
    beam: int
    position: str  #: "outer" or "central"
    genus: int
    seed: int
    member_diameter: float
    width: float
    tilt_lower_deg: float = 0.0
    tilt_upper_deg: float = 0.0
    stagger: float = 0.0
    height: float = 1000.0

    @property
    def interfaces(self) -> str:
        """Short description of the two interfaces, lower / upper."""

        def side(tilt: float, stagger: float) -> str:
            parts = []
            if tilt:
                parts.append(f"tilted {tilt:g} deg")
            if stagger:
                parts.append(f"staggered {stagger:g} mm")
            return ", ".join(parts) if parts else "planar"

        return f"{side(self.tilt_lower_deg, 0.0)} / {side(self.tilt_upper_deg, self.stagger)}"

    @property
    def tilted(self) -> bool:
        return bool(self.tilt_lower_deg or self.tilt_upper_deg)

    def build(self, target_vertices: int):
        """The segment as a :class:`igl_slicer.mesh.Mesh` (mm)."""
        from igl_slicer.examples import truss_segment
        from igl_slicer.mesh import Mesh

        shape = truss_segment(
            genus=self.genus,
            height=self.height,
            width=self.width,
            member_diameter=self.member_diameter,
            target_vertices=target_vertices,
            tilt_lower_deg=self.tilt_lower_deg,
            tilt_upper_deg=self.tilt_upper_deg,
            stagger=self.stagger,
            seed=self.seed,
        )
        return Mesh(shape.V, shape.F, units="mm")


#: Three beams of different designs (Table 1 of the paper: genus a/b = 5/9, 4/5, 2/5; ours
#: 5/9, 4/7, 2/5). Interfaces: beam 1 tilted, beam 2 staggered (non-coplanar), beam 3 mostly planar.
BEAM_SEGMENTS: tuple[BeamSegment, ...] = (
    BeamSegment("1a", 1, "outer", 5, seed=11, member_diameter=80.0, width=400.0, tilt_upper_deg=20.0),
    BeamSegment("1b", 1, "central", 9, seed=12, member_diameter=80.0, width=400.0,
                tilt_lower_deg=20.0, tilt_upper_deg=-20.0, stagger=60.0),
    BeamSegment("2a", 2, "outer", 4, seed=21, member_diameter=70.0, width=340.0, stagger=80.0),
    BeamSegment("2b", 2, "central", 7, seed=22, member_diameter=70.0, width=340.0,
                tilt_lower_deg=12.0, stagger=-80.0),
    BeamSegment("3a", 3, "outer", 2, seed=31, member_diameter=90.0, width=460.0),
    BeamSegment("3b", 3, "central", 5, seed=32, member_diameter=90.0, width=460.0, tilt_upper_deg=25.0),
)

#: Layer heights (mm) of the real meshes: 15 mm would give only 12-18 layers on these 180-280 mm
#: parts, so they get ~1/50 of their height.
DATA_LAYER_HEIGHT_MM = {
    "y_shape.obj": 5.0,
    "vase.obj": 4.0,
    "wavy_vase.obj": 4.0,
    "simple_vase.obj": 4.0,
    "facade_infill.obj": 4.0,
}


# ============================================================================ helpers
class _Progress:
    def __init__(self, stream=sys.stderr):
        self.t0 = time.perf_counter()
        self.stream = stream

    def __call__(self, message: str) -> None:
        if self.stream is not None:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {message}", file=self.stream, flush=True)


def _pct(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q)) if x.size else None


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    return x[np.isfinite(x)]


def _flat(per_layer) -> np.ndarray:
    parts = [np.asarray(a, dtype=np.float64) for arrs in per_layer for a in arrs]
    return np.concatenate(parts) if parts else np.zeros(0)


def gradient_stats(g: np.ndarray) -> dict:
    """Median, IQR, p95 and mean of finite normalised-gradient samples (1/mm)."""
    g = _finite(g)
    return {
        "n": int(g.size),
        "median": _pct(g, 50),
        "iqr": _pct(g, 75) - _pct(g, 25) if g.size else None,
        "p95": _pct(g, 95),
        "p99": _pct(g, 99),
        "max": float(g.max()) if g.size else None,
        "mean": float(g.mean()) if g.size else None,
    }


def h_eff_stats(rel: np.ndarray, n_missing: int = 0) -> dict:
    """Statistics of h_eff / h over finite samples; ``n_missing`` points had no h_eff."""
    r = _finite(rel)
    total = r.size + n_missing
    return {
        "n": int(r.size),
        "missing_fraction": n_missing / total if total else None,
        "median": _pct(r, 50),
        "iqr": _pct(r, 75) - _pct(r, 25) if r.size else None,
        "p5": _pct(r, 5),
        "p95": _pct(r, 95),
        "in_band": float(np.mean((r >= 0.5) & (r <= 1.5))) if r.size else None,
    }


def _fmt(v, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    return format(v, spec)


def _md_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_fmt(v) if not isinstance(v, str) else v for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _csv_text(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow(["" if v is None else (repr(float(v)) if isinstance(v, float) else v) for v in row])
    return buf.getvalue()


def _write_text(path: Path, text: str) -> None:
    from igl_slicer.files import atomic_write_text

    atomic_write_text(path, text)


def _save_png(fig, path: Path, dpi: int = 100) -> None:
    """Save ``fig`` to a temporary PNG in the target folder, then rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# ============================================================================ running
@dataclass
class RunRecord:
    """One (part, method) run: its metric summary and the per-point samples kept for pooling."""

    part: str
    method: str
    metrics: dict
    slice_summary: dict
    slice_s: float  #: wall time of slice_mesh (the shared solver's setup not included)
    slice_cpu_s: float  #: CPU time of this process during slice_mesh
    evaluate_s: float
    gradient: np.ndarray  #: (k,) finite normalised gradient samples, 1/mm
    h_eff_rel: np.ndarray  #: (p,) finite h_eff / h samples
    h_eff_missing: int
    curves: list | None = None  #: [(points (s, 3), closed)] for the figure segment


def run_part(
    name: str,
    mesh,
    layer_height_mm: float,
    methods: Sequence[str],
    *,
    samples: int,
    alpha: float,
    backend: str,
    keep_curves: bool,
    progress: Callable[[str], None],
) -> tuple[list[RunRecord], float]:
    """Slice ``mesh`` with every method (one shared solver) and evaluate each layer set.

    Returns
    -------
    records : list of RunRecord
        One per method, in order.
    solver_s : float
        Wall time of building the solver (the heat method's factorisation).
    """
    from igl_slicer.config import SliceConfig
    from igl_slicer.geodesics import make_solver
    from igl_slicer.slicer import Slicer

    t = time.perf_counter()
    solver = make_solver(mesh, backend)
    solver_s = time.perf_counter() - t
    records = []
    for method in methods:
        cfg = SliceConfig(geodesic=backend).replace(
            **{
                "field.method": method,
                "levels.layer_height_mm": float(layer_height_mm),
                "levels.alpha": float(alpha),
                "curves.samples": int(samples),
                "partial.enabled": False,  # the paper's layers: the fields are compared, not the gap filling
            }
        )
        t, c = time.perf_counter(), time.process_time()
        result = Slicer(mesh, cfg, solver=solver).slice()
        t_slice, c_slice = time.perf_counter() - t, time.process_time() - c
        t = time.perf_counter()
        ev = result.evaluate()
        t_eval = time.perf_counter() - t
        metrics = ev.summary()
        he = ev.h_eff_points()
        rec = RunRecord(
            part=name,
            method=method,
            metrics=metrics,
            slice_summary=result.summary(),
            slice_s=t_slice,
            slice_cpu_s=c_slice,
            evaluate_s=t_eval,
            gradient=_finite(_flat(ev.normalised_gradient)),
            h_eff_rel=_finite(he) / layer_height_mm,
            h_eff_missing=int(np.isnan(he).sum()),
            curves=[(np.asarray(c.points), bool(c.closed)) for c in result.curves] if keep_curves else None,
        )
        records.append(rec)
        progress(
            f"{name:>14s} {backend[:4]} {method:9s} {metrics['layers']:4d} layers {metrics['curves']:4d} curves "
            f"conformance {metrics['conformance']:.3f}  slice {t_slice:5.1f} s  evaluate {t_eval:5.1f} s"
        )
    return records, solver_s


def _part_info(mesh) -> dict:
    return {
        "vertices": int(mesh.n_vertices),
        "faces": int(mesh.n_faces),
        "genus": int(mesh.genus),
        "boundary_loops": len(mesh.boundary_loops),
        "height_mm": float(np.ptp(mesh.V[:, 2]) * mesh.mm_per_unit),
    }


def run_study(
    out: str | Path = RESULTS,
    *,
    segments: Sequence[BeamSegment] = BEAM_SEGMENTS,
    target_vertices: int = TARGET_VERTICES,
    data_dir: str | Path | None = DATA,
    data_layer_heights: dict[str, float] | None = None,
    methods: Sequence[str] = METHODS,
    samples: int = SAMPLES,
    alpha: float = 0.5,
    layer_height_mm: float = BEAM_LAYER_HEIGHT_MM,
    backend: str = BACKEND,
    check_backend: str | None = CHECK_BACKEND,
    figure_segment: str | None = None,
    stream=sys.stderr,
) -> dict:
    """Run the study and write every output into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    segments : sequence of BeamSegment
        Beam segments to generate and slice.
    target_vertices : int
        Vertex count requested per segment.
    data_dir : path or None
        Folder with the real meshes; skipped when None or absent.
    data_layer_heights : dict, optional
        File name -> layer height (mm) of the real meshes to use (default
        :data:`DATA_LAYER_HEIGHT_MM`); files not listed are not used.
    methods : sequence of str
        Field methods, in table order.
    samples, alpha, layer_height_mm, backend
        Shared slicing parameters (the layer height applies to the beam segments).
    check_backend : str or None
        Slice the beam segments once more with this geodesic backend and tabulate the pooled
        statistics and times of both backends (``backend_check.{md,csv}``); None or ``backend``
        skips it.
    figure_segment : str, optional
        Segment drawn in the layer figure; default the first central segment (else the first).
    stream : file or None
        Progress output (stderr); None for silence.

    Returns
    -------
    dict
        The content of ``study.json``.
    """
    from igl_slicer.intake import load_mesh

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    progress = _Progress(stream)
    t_start = time.perf_counter()
    methods = tuple(methods)
    if figure_segment is None and segments:
        central = [s for s in segments if s.position == "central"]
        figure_segment = (central or list(segments))[0].name

    parts: dict[str, dict] = {}
    records: list[RunRecord] = []
    meshes = {}
    for seg in segments:
        t = time.perf_counter()
        mesh = seg.build(target_vertices)
        t_build = time.perf_counter() - t
        info = {"kind": "beam", **asdict(seg), "interfaces": seg.interfaces, **_part_info(mesh),
                "layer_height_mm": layer_height_mm, "build_s": t_build}
        parts[seg.name] = info
        meshes[seg.name] = mesh
        progress(f"built segment {seg.name}: {info['vertices']} vertices, genus {info['genus']}, "
                 f"interfaces {seg.interfaces} ({t_build:.1f} s)")
        recs, info["solver_s"] = run_part(seg.name, mesh, layer_height_mm, methods, samples=samples, alpha=alpha,
                                          backend=backend, keep_curves=seg.name == figure_segment,
                                          progress=progress)
        records += recs

    heights = DATA_LAYER_HEIGHT_MM if data_layer_heights is None else data_layer_heights
    data_dir = Path(data_dir) if data_dir is not None else None
    if data_dir is None or not data_dir.is_dir():
        progress(f"no real meshes: {data_dir} is absent, skipped")
    else:
        for fname, h in heights.items():
            path = data_dir / fname
            if not path.is_file():
                progress(f"{path} is absent, skipped")
                continue
            mesh = load_mesh(path, keep_largest=True)
            name = path.stem
            parts[name] = {"kind": "data", "file": fname, **_part_info(mesh), "layer_height_mm": h}
            progress(f"loaded {fname}: {mesh.n_vertices} vertices, h = {h:g} mm")
            recs, parts[name]["solver_s"] = run_part(name, mesh, h, methods, samples=samples, alpha=alpha,
                                                     backend=backend, keep_curves=False, progress=progress)
            records += recs

    check = None
    if check_backend is not None and check_backend != backend and meshes:
        progress(f"backend check: the beam segments again with {check_backend}")
        solver_s = {}
        check_records = []
        for name, mesh in meshes.items():
            recs, solver_s[name] = run_part(name, mesh, layer_height_mm, methods, samples=samples, alpha=alpha,
                                            backend=check_backend, keep_curves=False, progress=progress)
            check_records += recs
        beam_parts = {k: v for k, v in parts.items() if k in meshes}
        check = {
            backend: _backend_summary([r for r in records if r.part in meshes], beam_parts, methods,
                                      {k: parts[k]["solver_s"] for k in meshes}),
            check_backend: _backend_summary(check_records, beam_parts, methods, solver_s),
        }

    t_runs = time.perf_counter() - t_start
    study = _aggregate(parts, records, methods)
    if check is not None:
        study["backend_check"] = check
    study["config"] = {
        "methods": list(methods),
        "beam_layer_height_mm": layer_height_mm,
        "alpha": alpha,
        "samples": samples,
        "geodesic": backend,
        "check_backend": check_backend if check is not None else None,
        "target_vertices": target_vertices,
        "figure_segment": figure_segment,
        # relative to the checkout, so the committed results name no path of this machine
        "data_dir": os.path.relpath(data_dir, Path(__file__).resolve().parents[1]) if data_dir is not None else None,
    }
    study["environment"] = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    _write_tables(out, study, methods)
    progress("tables written")
    beam_names = [s.name for s in segments]
    _plot_distributions(out / "gradient_box_kde.png", records, methods, beam_names)
    fig_rec = [r for r in records if r.part == figure_segment and r.curves is not None]
    if fig_rec:
        _plot_layers(out / f"layers_{figure_segment}.png", fig_rec, parts[figure_segment])
    progress("figures written")
    study["timings_s"] = {"runs": t_runs, "total": time.perf_counter() - t_start}
    _write_text(out / "study.json", json.dumps(study, indent=1, allow_nan=False) + "\n")
    progress(f"done in {study['timings_s']['total']:.1f} s; outputs in {out}")
    return study


# ============================================================================ aggregation
def _aggregate(parts: dict, records: list[RunRecord], methods: Sequence[str]) -> dict:
    runs = {}
    for r in records:
        runs.setdefault(r.part, {})[r.method] = {
            "metrics": r.metrics,
            "slice": r.slice_summary,
            "gradient": gradient_stats(r.gradient),
            "h_eff_rel": h_eff_stats(r.h_eff_rel, r.h_eff_missing),
            "slice_s": r.slice_s,
            "evaluate_s": r.evaluate_s,
        }
    beams = [p for p, info in parts.items() if info["kind"] == "beam"]
    pooled = {}
    for m in methods:
        rs = [r for r in records if r.method == m and r.part in beams]
        if not rs:
            continue
        n_curves = sum(r.metrics["curves"] for r in rs)
        n_open = sum(r.metrics["open_curves"] for r in rs)
        cov = [r.metrics["coverage_max_mm"] for r in rs if r.metrics["coverage_max_mm"] is not None]
        lo = [r.metrics["lower_adherence_max_mm"] for r in rs if r.metrics["lower_adherence_max_mm"] is not None]
        up = [r.metrics["upper_adherence_max_mm"] for r in rs if r.metrics["upper_adherence_max_mm"] is not None]
        within = [r.metrics["coverage_within_h"] for r in rs if r.metrics["coverage_within_h"] is not None]
        pooled[m] = {
            "segments": [r.part for r in rs],
            "layers": int(sum(r.metrics["layers"] for r in rs)),
            "curves": int(n_curves),
            "open_curves": int(n_open),
            "conformance": 1.0 - n_open / n_curves if n_curves else 1.0,
            "conformance_min": float(min(r.metrics["conformance"] for r in rs)),
            "gradient": gradient_stats(np.concatenate([r.gradient for r in rs])),
            "h_eff_rel": h_eff_stats(np.concatenate([r.h_eff_rel for r in rs]), sum(r.h_eff_missing for r in rs)),
            "coverage_max_mm": max(cov) if cov else None,
            "coverage_within_h_min": min(within) if within else None,
            "lower_adherence_max_mm": max(lo) if lo else None,
            "upper_adherence_max_mm": max(up) if up else None,
        }
    return {"parts": parts, "runs": runs, "pooled_beam_segments": pooled}


def _backend_summary(records: list[RunRecord], parts: dict, methods: Sequence[str], solver_s: dict) -> dict:
    """Pooled statistics and total times of one backend over the beam segments."""
    pooled = _aggregate(parts, records, methods)["pooled_beam_segments"]
    return {
        "pooled": pooled,
        "solver_s": float(sum(solver_s.values())),
        "slice_s": float(sum(r.slice_s for r in records)),
        "slice_cpu_s": float(sum(r.slice_cpu_s for r in records)),
        "slice_s_per_method": {m: float(sum(r.slice_s for r in records if r.method == m)) for m in methods},
    }


# ============================================================================ tables
_GH_HEADER = ["layers", "grad median (1/mm)", "grad IQR", "grad p95", "h_eff/h median", "h_eff/h IQR",
              "h_eff/h p5", "h_eff/h p95", "in [0.5h,1.5h]", "no h_eff"]
_COV_HEADER = ["coverage max (mm)", "coverage max / h", "vertices within h", "lower adherence max (mm)",
               "upper adherence max (mm)"]


def _gh_values(layers, g: dict, he: dict) -> list:
    return [layers, g["median"], g["iqr"], g["p95"], he["median"], he["iqr"], he["p5"], he["p95"],
            he["in_band"], he["missing_fraction"]]


def _write_tables(out: Path, study: dict, methods: Sequence[str]) -> None:
    parts, runs, pooled = study["parts"], study["runs"], study["pooled_beam_segments"]
    names = [p for p in parts if p in runs]
    md = ["# Comparative study: tables\n",
          "Generated by `benchmarks/comparative_study.py`; every number is also in `study.json`.\n"]

    # conformance, segment x method (Table 2)
    header = ["part", *methods]
    rows = [[p, *[runs[p][m]["metrics"]["conformance"] if m in runs[p] else None for m in methods]] for p in names]
    _write_text(out / "conformance.csv", _csv_text(header, rows))
    info_header = ["part", "kind", "genus", "vertices", "interfaces", "h (mm)", *methods]
    info_rows = [[p, parts[p]["kind"], parts[p]["genus"], parts[p]["vertices"],
                  parts[p].get("interfaces", "real mesh"), parts[p]["layer_height_mm"], *row[1:]]
                 for p, row in zip(names, rows)]
    conf_md = "## Interface boundary conformance (eq. 47), part x method\n\n" + _md_table(info_header, info_rows)
    if pooled:
        conf_md += "\nBeam segments pooled (1 - open / total curves): " + ", ".join(
            f"{m} {pooled[m]['conformance']:.3f}" for m in methods if m in pooled) + "\n"
    _write_text(out / "conformance.md", conf_md)
    md.append(conf_md)

    # normalised gradient and h_eff
    ph = ["method", *_GH_HEADER]
    prow = [[m, *_gh_values(pooled[m]["layers"], pooled[m]["gradient"], pooled[m]["h_eff_rel"])]
            for m in methods if m in pooled]
    _write_text(out / "gradient_heff_pooled.csv", _csv_text(ph, prow))
    g_md = ("## Normalised gradient (eq. 45) and h_eff / h, beam segments pooled\n\n"
            "`layers` is the total over the segments; `no h_eff` the fraction of points of layers 1.. "
            "without a crossing of the previous layer.\n\n" + _md_table(ph, prow))
    sh = ["part", "method", *_GH_HEADER]
    srow = [[p, m, *_gh_values(runs[p][m]["metrics"]["layers"], runs[p][m]["gradient"], runs[p][m]["h_eff_rel"])]
            for p in names for m in methods if m in runs[p]]
    _write_text(out / "gradient_heff_per_part.csv", _csv_text(sh, srow))
    g_md += "\n### Per part\n\n" + _md_table(sh, srow)
    _write_text(out / "gradient_heff_pooled.md", g_md)
    md.append(g_md)

    # coverage and adherence
    ch = ["method", *_COV_HEADER]
    h = study.get("config", {}).get("beam_layer_height_mm", BEAM_LAYER_HEIGHT_MM)
    crow = [[m, pooled[m]["coverage_max_mm"],
             pooled[m]["coverage_max_mm"] / h if pooled[m]["coverage_max_mm"] is not None else None,
             pooled[m]["coverage_within_h_min"], pooled[m]["lower_adherence_max_mm"],
             pooled[m]["upper_adherence_max_mm"]] for m in methods if m in pooled]
    _write_text(out / "coverage_pooled.csv", _csv_text(ch, crow))
    c_md = ("## Coverage and boundary adherence, beam segments (max over segments; "
            "`vertices within h`: the smallest fraction over segments)\n\n" + _md_table(ch, crow))
    sch = ["part", "method", *_COV_HEADER]
    scrow = []
    for p in names:
        for m in methods:
            if m not in runs[p]:
                continue
            s = runs[p][m]["metrics"]
            scrow.append([p, m, s["coverage_max_mm"], s["coverage_max_rel"], s["coverage_within_h"],
                          s["lower_adherence_max_mm"], s["upper_adherence_max_mm"]])
    _write_text(out / "coverage_per_part.csv", _csv_text(sch, scrow))
    c_md += "\n### Per part\n\n" + _md_table(sch, scrow)
    _write_text(out / "coverage_pooled.md", c_md)
    md.append(c_md)
    if "backend_check" in study:
        md.append(_write_backend_check(out, study["backend_check"], methods))
    _write_text(out / "tables.md", "\n".join(md))


def _write_backend_check(out: Path, check: dict, methods: Sequence[str]) -> str:
    """Write ``backend_check.{md,csv}``; return the markdown."""
    header = ["backend", "method", "layers", "conformance", "grad median (1/mm)", "grad IQR", "grad p95",
              "h_eff/h median", "h_eff/h IQR", "h_eff/h p5", "in [0.5h,1.5h]", "coverage max (mm)", "slice (s)"]
    rows = []
    for b, c in check.items():
        for m in methods:
            p = c["pooled"].get(m)
            if p is None:
                continue
            g, he = p["gradient"], p["h_eff_rel"]
            rows.append([b, m, p["layers"], p["conformance"], g["median"], g["iqr"], g["p95"], he["median"],
                         he["iqr"], he["p5"], he["in_band"], p["coverage_max_mm"], c["slice_s_per_method"][m]])
    _write_text(out / "backend_check.csv", _csv_text(header, rows))
    times = "\n".join(
        f"- {b}: solver setup {c['solver_s']:.1f} s, slicing {c['slice_s']:.1f} s wall / {c['slice_cpu_s']:.1f} s CPU"
        for b, c in check.items()
    )
    text = ("## Geodesic backend check: beam segments pooled, per backend\n\n" + _md_table(header, rows)
            + "\nTotal times over the beam segments (every method; wall times depend on the machine's load):\n\n"
            + times + "\n")
    _write_text(out / "backend_check.md", text)
    return text


# ============================================================================ figures
_COLOURS = {"conformal": "#1b9e77", "paper": "#d95f02", "planar": "#7570b3", "upper": "#e7298a",
            "lower": "#66a61e", "both": "#e6ab02"}


def robust_bandwidth(x: np.ndarray) -> float:
    """Silverman's rule with the robust spread ``min(std, IQR / 1.34)``: ``0.9 s n^(-1/5)``.

    Scott's rule (scipy's default) scales with the standard deviation, which a few huge gradient
    samples (h_eff jumping to another wall) inflate until the density is smeared flat.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size < 2:
        return 0.0
    q75, q25 = np.percentile(x, [75, 25])
    spread = min(float(x.std(ddof=1)), (q75 - q25) / 1.34) or float(x.std(ddof=1))
    return 0.9 * spread * x.size ** -0.2


def _plot_distributions(path: Path, records: list[RunRecord], methods: Sequence[str], parts: Sequence[str]) -> None:
    """Box plot (no fliers) and Gaussian KDE of the pooled normalised gradient per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import gaussian_kde

    data = {}
    for m in methods:
        arrs = [r.gradient for r in records if r.method == m and r.part in parts]
        if arrs:
            data[m] = np.concatenate(arrs)
    data = {m: g for m, g in data.items() if g.size > 1}
    if not data:
        return
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    names = list(data)
    ax0.boxplot([data[m] for m in names], tick_labels=names, showfliers=False, whis=(5, 95))
    ax0.set_ylabel("normalised gradient (eq. 45), 1/mm")
    ax0.set_title("box: quartiles, whiskers p5-p95")
    top = max(float(np.percentile(g, 97.5)) for g in data.values())
    x = np.linspace(0.0, top, 400)
    rng = np.random.default_rng(0)
    curves = {}
    for m in names:
        g = data[m]
        sample = g if g.size <= KDE_MAX_POINTS else rng.choice(g, KDE_MAX_POINTS, replace=False)
        bw = robust_bandwidth(sample)
        if not bw > 0:
            continue
        kde = gaussian_kde(sample, bw_method=bw / sample.std(ddof=1))
        curves[m] = kde(x) + kde(-x)  # reflected at 0: the gradient is never negative
    peaks = sorted((float(c.max()) for c in curves.values()), reverse=True)
    # one very sharp method (planar: most of its gradient is exactly 0) would flatten the others
    ymax = 1.3 * peaks[1] if len(peaks) > 1 and peaks[0] > 3.0 * peaks[1] else 1.05 * peaks[0] if peaks else 1.0
    for m, c in curves.items():
        label = m if c.max() <= ymax else f"{m} (peak {c.max():.3g}, clipped)"
        ax1.plot(x, c, label=label, color=_COLOURS.get(m), lw=1.4)
    ax1.set_ylim(0.0, ymax)
    ax1.set_xlabel("normalised gradient (eq. 45), 1/mm")
    ax1.set_ylabel("density")
    ax1.set_xlim(0.0, top)
    ax1.set_title("Gaussian KDE, reflected at 0 (x up to p97.5)", fontsize=10)
    ax1.legend()
    fig.suptitle(f"Beam segments {', '.join(parts)} pooled")
    _save_png(fig, path)
    plt.close(fig)


def _plot_layers(path: Path, recs: list[RunRecord], info: dict) -> None:
    """One 3D panel per method: closed curves green, open curves red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n = len(recs)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(4.0 * cols, 4.6 * rows), layout="constrained")
    allpts = np.concatenate([p for r in recs for p, _ in r.curves]) if any(r.curves for r in recs) else np.zeros((1, 3))
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    for i, r in enumerate(recs):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        closed = [p for p, c in r.curves if c]
        opened = [p for p, c in r.curves if not c]
        if closed:
            ax.add_collection3d(Line3DCollection(closed, colors="#2ca02c", linewidths=0.4))
        if opened:
            ax.add_collection3d(Line3DCollection(opened, colors="#d62728", linewidths=0.9))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(span, 0.15 * span.max())))
        ax.view_init(elev=12, azim=-70)
        ax.set_axis_off()
        s = r.metrics
        ax.set_title(f"{r.method}: {s['layers']} layers, {s['open_curves']} of {s['curves']} curves open\n"
                     f"conformance {s['conformance']:.3f}", fontsize=9)
    fig.suptitle(f"Segment {recs[0].part} (genus {info['genus']}, {info['vertices']} vertices, "
                 f"interfaces {info.get('interfaces', '')}): closed curves green, open red", fontsize=10)
    _save_png(fig, path)
    plt.close(fig)


# ============================================================================ command line
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=RESULTS, help=f"output folder (default {RESULTS})")
    p.add_argument("--quick", action="store_true",
                   help=f"smaller segments ({QUICK_VERTICES} vertices) and {QUICK_SAMPLES} samples per curve")
    p.add_argument("--vertices", type=int, default=None, help=f"vertices per segment (default {TARGET_VERTICES})")
    p.add_argument("--samples", type=int, default=None, help=f"points per curve (default {SAMPLES})")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--segments", nargs="+", default=None, choices=[s.name for s in BEAM_SEGMENTS],
                   help="beam segments to run (default all)")
    p.add_argument("--backend", default=BACKEND, choices=("heat", "dijkstra", "exact"),
                   help=f"geodesic backend (default {BACKEND})")
    p.add_argument("--check-backend", default=CHECK_BACKEND, choices=("heat", "dijkstra", "exact", "none"),
                   help=f"re-slice the beam segments with this backend for comparison (default {CHECK_BACKEND}; none skips)")
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--data", type=Path, default=DATA, help="folder of real meshes (skipped when absent)")
    p.add_argument("--no-data", action="store_true", help="skip the real meshes")
    args = p.parse_args(argv)

    vertices = args.vertices or (QUICK_VERTICES if args.quick else TARGET_VERTICES)
    samples = args.samples or (QUICK_SAMPLES if args.quick else SAMPLES)
    segments = BEAM_SEGMENTS if args.segments is None else tuple(s for s in BEAM_SEGMENTS if s.name in args.segments)
    run_study(args.out, segments=segments, target_vertices=vertices, data_dir=None if args.no_data else args.data,
              methods=args.methods, samples=samples, alpha=args.alpha, backend=args.backend,
              check_backend=None if args.check_backend == "none" else args.check_backend)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

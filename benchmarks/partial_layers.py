"""Partial layers (issue 12): coverage and h_eff with and without them, per part.

Every part is sliced twice with the default configuration (field ``both``, heat geodesics), once
with partial layers (the default) and once with ``partial.enabled = false`` (the paper's layers),
and both layer sets are evaluated with :func:`igl_slicer.metrics.evaluate`. Parts: the tube,
the branch, the inclined ladder, truss segments of genus 2-10 with tilted and staggered cuts
(:mod:`igl_slicer.examples`) and the meshes of ``../shared/data`` when that folder exists.

Targets (issue 12): every vertex within 0.75 h of a layer (coverage max), >= 99 % of h_eff in
[0.5 h, 1.5 h], every full layer closed (conformance 1), the first and last full layers on the
interfaces (adherence).

Writes ``benchmarks/results/partial_layers.{md,json}`` (or ``--out``)::

    python benchmarks/partial_layers.py            # ~12k-vertex trusses, 300 samples per curve
    python benchmarks/partial_layers.py --quick    # ~5k-vertex trusses, 200 samples, no real meshes

Progress goes to stderr. Measures only; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
LAYER_HEIGHT_MM = 15.0
#: real meshes: ~1/50 of their height (as in the comparative study)
DATA_LAYER_HEIGHT_MM = {"y_shape.obj": 5.0, "vase.obj": 4.0, "wavy_vase.obj": 4.0, "simple_vase.obj": 4.0,
                        "facade_infill.obj": 4.0}
#: truss segments: (genus, tilt lower, tilt upper, stagger, seed)
TRUSSES = ((2, 0.0, 15.0, 0.0, 1), (4, 10.0, 0.0, 60.0, 2), (6, 0.0, -20.0, 80.0, 3), (8, 15.0, 15.0, 0.0, 4),
           (10, -12.0, 20.0, 60.0, 5))
KEYS = ("layers", "partial_layers", "curves", "conformance", "coverage_max_rel", "coverage_p95_rel",
        "coverage_within_h", "h_eff_rel_in_band", "h_eff_rel_median", "h_eff_rel_iqr", "h_eff_rel_p5", "h_eff_rel_p95",
        "h_eff_missing_fraction", "normalised_gradient_median_per_mm", "normalised_gradient_iqr_per_mm",
        "lower_adherence_max_rel", "upper_adherence_max_rel", "path_length_mm")


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parts(quick: bool, data_dir: Path | None):
    """(name, description, build() -> Mesh, layer height mm) of every part."""
    from igl_slicer import examples
    from igl_slicer.mesh import Mesh

    def shape(make, **kw):
        return lambda: (lambda s: Mesh(s.V, s.F, units="mm"))(make(**kw))

    n = 5000 if quick else 12000
    out = [
        ("tube", "tube r 50, 300 mm", shape(examples.tube), LAYER_HEIGHT_MM),
        ("branch", "Y branch, 600 mm", shape(examples.branch), LAYER_HEIGHT_MM),
        ("ladder", "ladder, 3 rungs inclined 20 deg", shape(examples.ladder), LAYER_HEIGHT_MM),
    ]
    for g, tl, tu, st, seed in TRUSSES:
        desc = f"truss genus {g}, tilt {tl:g}/{tu:g} deg, stagger {st:g} mm, 1000 mm"
        out.append((f"truss_g{g}", desc, shape(examples.truss_segment, genus=g, target_vertices=n, tilt_lower_deg=tl,
                                                tilt_upper_deg=tu, stagger=st, seed=seed), LAYER_HEIGHT_MM))
    if data_dir is not None and data_dir.is_dir():
        from igl_slicer.intake import load_mesh

        for fname, h in DATA_LAYER_HEIGHT_MM.items():
            path = data_dir / fname
            if path.is_file():
                out.append((path.stem, f"{fname} (largest component)",
                            lambda path=path: load_mesh(path, keep_largest=True), h))
    elif data_dir is not None:
        _say(f"no real meshes: {data_dir} is absent, skipped")
    return out


def run_part(name, build, h_mm, samples, placement=None):
    from igl_slicer.config import SliceConfig
    from igl_slicer.slicer import Slicer

    t = time.perf_counter()
    mesh = build()
    t_build = time.perf_counter() - t
    cfg = SliceConfig().replace(**{"levels.layer_height_mm": h_mm, "curves.samples": samples})
    if placement is not None:
        cfg = cfg.replace(**{"partial.placement": placement})
    slicer = Slicer(mesh, cfg)
    slicer.slice(cfg.replace(**{"partial.enabled": False}))  # warm: solver factorisation and features
    rec = {"vertices": mesh.n_vertices, "genus": int(mesh.genus), "layer_height_mm": h_mm, "build_s": t_build}
    for label, enabled in (("without", False), ("with", True)):
        c = cfg.replace(**{"partial.enabled": enabled})
        t = time.perf_counter()
        r = slicer.slice(c)
        t_slice = time.perf_counter() - t
        t = time.perf_counter()
        s = r.evaluate().summary()
        t_eval = time.perf_counter() - t
        rec[label] = {**{k: s.get(k) for k in KEYS}, "slice_s": t_slice, "partial_stage_s": r.timings.get("partial_layers"),
                      "evaluate_s": t_eval}
        _say(f"  {name:14s} {label:7s} layers {s['layers']:3d} + {s['partial_layers']:3d} partial  coverage max "
             f"{s['coverage_max_rel']:.3f} h  in band {s['h_eff_rel_in_band']:.4f}  slice {t_slice:.1f} s")
    return rec


def _f(v, spec=".3f"):
    return "-" if v is None else format(v, spec)


def markdown(study: dict) -> str:
    lines = [
        "# Partial layers (issue 12): with and without, per part",
        "",
        f"Generated by `python benchmarks/partial_layers.py{' --quick' if study['quick'] else ''}` on "
        f"{study['machine']} ({study['total_s']:.0f} s). Default configuration: field `both`, heat geodesics, "
        f"alpha 0.5, {study['samples']} samples per curve, partial placement `{study['placement']}`; h = 15 mm "
        "(real meshes: 4-5 mm). Coverage = largest distance from a mesh vertex to the nearest layer; band = "
        "fraction of h_eff in [0.5 h, 1.5 h]; adherence = largest distance from an interface vertex to the "
        "first / last full layer. Targets: coverage <= 0.75 h, band >= 0.99, conformance 1, adherence <= 0.1 h.",
        "",
        "| part | vertices | full layers | partial layers | coverage max / h (without -> with) | coverage p95 / h | "
        "h_eff in band (without -> with) | h_eff/h IQR | conformance | adherence lo / up (h) | slice s (without / with) | targets met |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, rec in study["parts"].items():
        a, b = rec["without"], rec["with"]
        met = []
        met.append("coverage" if (b["coverage_max_rel"] or 9) <= 0.75 else f"**coverage {_f(b['coverage_max_rel'])}**")
        met.append("band" if (b["h_eff_rel_in_band"] or 0) >= 0.99 else f"**band {_f(b['h_eff_rel_in_band'], '.4f')}**")
        met.append("closed" if b["conformance"] == 1.0 else f"**conformance {_f(b['conformance'])}**")
        adh = max(b["lower_adherence_max_rel"] or 0, b["upper_adherence_max_rel"] or 0)
        met.append("interfaces" if adh <= 0.1 else f"**adherence {_f(adh)}**")
        lines.append(
            f"| {name} | {rec['vertices']} | {b['layers']} | {b['partial_layers']} | "
            f"{_f(a['coverage_max_rel'])} -> {_f(b['coverage_max_rel'])} | {_f(a['coverage_p95_rel'])} -> "
            f"{_f(b['coverage_p95_rel'])} | {_f(a['h_eff_rel_in_band'], '.4f')} -> {_f(b['h_eff_rel_in_band'], '.4f')} | "
            f"{_f(a['h_eff_rel_iqr'])} -> {_f(b['h_eff_rel_iqr'])} | {_f(b['conformance'])} | "
            f"{_f(b['lower_adherence_max_rel'], '.2g')} / {_f(b['upper_adherence_max_rel'], '.2g')} | "
            f"{a['slice_s']:.1f} / {b['slice_s']:.1f} (stage {b['partial_stage_s']:.2f}) | {', '.join(met)} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="smaller trusses, fewer samples, no real meshes")
    p.add_argument("--out", type=Path, default=RESULTS, help=f"output folder (default {RESULTS})")
    p.add_argument("--data", type=Path, default=DATA, help="folder of real meshes (skipped when absent)")
    p.add_argument("--placement", choices=("auto", "distance", "field"), default=None,
                   help="partial.placement (default: the config's)")
    p.add_argument("--only", nargs="+", default=None, help="run only these parts")
    p.add_argument("--name", default="partial_layers", help="output file stem")
    args = p.parse_args(argv)
    from igl_slicer.config import SliceConfig
    from igl_slicer.files import atomic_write_text

    samples = 200 if args.quick else 300
    t0 = time.perf_counter()
    study = {"quick": args.quick, "samples": samples,
             "placement": args.placement or SliceConfig().partial.placement,
             "partial_config": SliceConfig().to_dict()["partial"],
             "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", "parts": {}}
    for name, desc, build, h in parts(args.quick, None if args.quick else args.data):
        if args.only and name not in args.only:
            continue
        _say(f"{name}: {desc}")
        study["parts"][name] = {"description": desc, **run_part(name, build, h, samples, args.placement)}
    study["total_s"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / f"{args.name}.json", json.dumps(study, indent=1))
    atomic_write_text(args.out / f"{args.name}.md", markdown(study))
    _say(f"done in {study['total_s']:.0f} s; {args.out / (args.name + '.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``igl-slicer``: the command line. Progress bars and messages live here, never in the kernels.

Bad input (any :class:`~igl_slicer.errors.SlicerInputError`) is one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from tqdm import tqdm

from .config import SliceConfig
from .errors import ConfigError, SlicerInputError
from .examples import example_path
from .export.toolpath import write_printpoints_csv
from .files import atomic_write_text
from .intake import load_mesh
from .metrics import evaluate, format_table
from .slicer import Slicer
from .slices import read_slices



def _axis(text: str):
    if "," in text:
        try:
            return tuple(float(x) for x in text.split(","))
        except ValueError:
            raise ConfigError(f"--axis {text!r}: give x, y, z or three numbers such as 0,0,1") from None
    return text


def _load(args):
    source = args.mesh if args.mesh is not None else example_path()
    return load_mesh(source, units=args.units, keep_largest=args.keep_largest)


def _print_info(info: dict) -> None:
    u = info["units"]
    print(f"{info['name']}: {info['vertices']} vertices, {info['faces']} faces, {info['components']} component(s)")
    print(f"  genus {info['genus']}, Euler characteristic {info['euler_characteristic']}, "
          f"manifold edges {info['manifold']['edge']}, vertices {info['manifold']['vertex']}")
    lo, hi = np.round(info["bbox"]["min"], 3), np.round(info["bbox"]["max"], 3)
    print(f"  bounding box {lo.tolist()} .. {hi.tolist()} {u}; mean edge {info['mean_edge_length']:.4g} {u}")
    print(f"  {len(info['loops'])} boundary loops:")
    for loop in info["loops"]:
        print(f"    {loop['side']:5s} mean height {loop['mean_height']:10.3f} {u}, {loop['n_vertices']} vertices")
    cp = info["critical_points"]
    print(f"  critical points: {len(cp['saddles'])} saddles (multiplicity {sum(s['multiplicity'] for s in cp['saddles'])}), "
          f"{len(cp['maxima'])} maxima, {len(cp['minima'])} minima; Euler balance {cp['euler_balance']}")
    repairs = {k: v for k, v in info["repairs"].items() if v}
    print(f"  repairs: {repairs if repairs else 'none'}; self-intersecting faces: {info['self_intersecting_faces']}")


def cmd_info(args) -> int:
    mesh = _load(args)
    info = Slicer(mesh, SliceConfig().replace(axis=_axis(args.axis))).describe()
    if args.json:
        print(json.dumps(info, default=_jsonable))
    else:
        _print_info(info)
    return 0


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _config(args):
    cfg = SliceConfig.from_toml(args.config) if args.config else SliceConfig()
    changes = {}
    if args.axis is not None:
        changes["axis"] = _axis(args.axis)
    if args.geodesic is not None:
        changes["geodesic"] = args.geodesic
    if args.method is not None:
        changes["field.method"] = args.method
    if args.layer_height is not None:
        changes["levels.layer_height_mm"] = args.layer_height
    if args.alpha is not None:
        changes["levels.alpha"] = args.alpha
    if args.samples is not None:
        changes["curves.samples"] = args.samples
    return cfg.replace(**changes) if changes else cfg


def cmd_slice(args) -> int:
    cfg = _config(args)
    mesh = _load(args)
    out = Path(args.out) if args.out else Path(f"{Path(mesh.name).stem}_slices.json")
    bar = tqdm(total=1.0, desc="layers", unit="field", file=sys.stderr, disable=args.quiet,
               bar_format="{l_bar}{bar}| tau {n:.3f}/1 [{elapsed}]")

    def progress(index: int, tau: float) -> None:
        bar.n = tau
        bar.set_postfix_str(f"layer {index}", refresh=False)
        bar.refresh()

    try:
        result = Slicer(mesh, cfg).slice(on_level=progress)
    finally:
        bar.close()
    result.save(out)
    if args.printpoints:
        write_printpoints_csv(result.slices, args.printpoints)
    s = result.summary()
    print(f"{mesh.name}: {s['layers']} layers, {s['curves']} curves "
          f"({s['closed_fraction']:.1%} closed, {s['open_curves']} open), {s['saddles']} saddles, "
          f"path {s['path_length']:.1f} {mesh.units}")
    print("time per stage: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items()))
    print(f"wrote {out}" + (f" and {args.printpoints}" if args.printpoints else ""))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="igl-slicer", description="Non-planar slicing of high-genus surface meshes.")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress of the library")
    sub = p.add_subparsers(dest="command", required=True)

    def mesh_args(q, axis_default):
        q.add_argument("mesh", nargs="?", help="OBJ/STL/PLY/OFF/NPZ mesh (default: the shipped example)")
        q.add_argument("--units", default="mm", help="units of the mesh coordinates (default mm)")
        q.add_argument("--axis", default=axis_default, help="build axis: x, y, z or a vector 0,0,1")
        q.add_argument("--keep-largest", action="store_true", help="keep the largest connected component")

    q = sub.add_parser("info", help="describe a mesh: topology, boundary loops, critical points")
    mesh_args(q, "z")
    q.add_argument("--json", action="store_true", help="one JSON object on stdout")
    q.set_defaults(func=cmd_info)

    q = sub.add_parser("slice", help="slice a mesh into non-planar layers (JSON)")
    mesh_args(q, None)
    q.add_argument("--layer-height", type=float, help="target layer height in mm (default 15)")
    q.add_argument("--method", choices=["conformal", "paper", "planar", "upper", "lower", "both"])
    q.add_argument("--geodesic", choices=["heat", "dijkstra", "exact"])
    q.add_argument("--alpha", type=float, help="controller blend in [0, 1] (default 0.5)")
    q.add_argument("--samples", type=int, help="points per curve (default 200)")
    q.add_argument("--config", help="TOML configuration file")
    q.add_argument("--out", help="output slices JSON (default <mesh>_slices.json)")
    q.add_argument("--printpoints", help="also write the seam-aligned toolpath as CSV (one row per print point)")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_slice)

    q = sub.add_parser("evaluate", help="evaluate a slices file: h_eff, gradients, conformance, coverage")
    q.add_argument("slices", help="slices JSON (igl-slicer slice, or any file of layers of curves of points)")
    q.add_argument("mesh", help="the mesh that was sliced")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--axis", default=None, help="build axis for classifying the interface loops (default: the file's)")
    q.add_argument("--layer-height", type=float, default=None, help="target layer height in mm (default: the file's)")
    q.add_argument("--json", metavar="OUT", help="also write the summary as JSON (atomically)")
    q.set_defaults(func=cmd_evaluate)
    return p


def cmd_evaluate(args) -> int:
    """``igl-slicer evaluate``: print the table; with ``--json`` also write the summary."""
    slices = read_slices(args.slices)
    units = args.units if args.units is not None else slices.units
    if units != slices.units:
        raise ConfigError(
            f"{args.slices!r} is in {slices.units!r} but --units says {units!r}; omit --units to use the "
            "slices file's units"
        )
    mesh = load_mesh(args.mesh, units=units)
    axis = _axis(args.axis) if args.axis is not None else None
    summary = evaluate(slices, mesh, args.layer_height, axis=axis).summary()
    print(format_table(summary))
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except SlicerInputError as err:
        print(f"igl-slicer: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"igl-slicer: error: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

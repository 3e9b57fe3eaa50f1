"""``igl-slicer info``: topology, interface loops, critical points and repairs of a mesh."""

from __future__ import annotations

import json

import numpy as np

from ..config import GeodesicBackend, SliceConfig
from ._common import add_boundary_arguments, add_mesh_arguments, boundary_changes, finite_json, jsonable, load, parse_axis


def add_parser(sub):
    q = sub.add_parser("info", help="describe a mesh: topology, boundary loops, critical points")
    add_mesh_arguments(q, None)
    add_boundary_arguments(q)
    q.add_argument("--geodesic", choices=[b.value for b in GeodesicBackend],
                   help="geodesic backend of the loop and saddle rules (default heat), as slice takes it")
    q.add_argument("--config", help="TOML configuration file (its axis, boundaries, critical and geodesic settings)")
    q.add_argument("--json", action="store_true", help="one JSON object on stdout")
    return q


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..slicer import Slicer

    cfg = SliceConfig.from_toml(args.config) if args.config else SliceConfig()
    changes = boundary_changes(args)
    if args.axis is not None:
        changes["axis"] = parse_axis(args.axis)
    if args.geodesic is not None:
        changes["geodesic.backend"] = args.geodesic
    cfg = cfg.replace(**changes) if changes else cfg  # bad settings fail before the mesh is read
    mesh = load(args)
    info = Slicer(mesh, cfg).describe()
    if args.json:
        print(json.dumps(finite_json(info), default=jsonable, allow_nan=False))
    else:
        print_info(info)
    return 0


def print_info(info: dict) -> None:
    u = info["units"]
    print(f"{info['name']}: {info['vertices']} vertices, {info['faces']} faces, {info['components']} component(s)")
    print(f"  genus {info['genus']}, Euler characteristic {info['euler_characteristic']}, "
          f"manifold edges {info['manifold']['edge']}, vertices {info['manifold']['vertex']}")
    lo, hi = np.round(info["bbox"]["min"], 3), np.round(info["bbox"]["max"], 3)
    print(f"  bounding box {lo.tolist()} .. {hi.tolist()} {u}; mean edge {info['mean_edge_length']:.4g} {u}")
    print(f"  {len(info['loops'])} boundary loop{'s' if len(info['loops']) != 1 else ''}:")
    for loop in info["loops"]:
        margin = "-" if loop["margin"] is None else f"{loop['margin']:.3g} {loop.get('margin_unit', '')}".rstrip()
        print(f"    id {loop['id']:<3d} {loop['side']:5s} rule {loop['rule']:9s} margin {margin:>14s}  "
              f"mean height {loop['mean_height']:10.3f} {u}, {loop['n_vertices']} vertices, "
              f"rises {loop['rise_deg']:.0f} deg, {'surface below' if loop['below'] else 'nothing below'}"
              + (f"; {loop['defect']}" if loop.get("defect") else ""))
    sides = {loop["side"] for loop in info["loops"]}
    if len(sides) == 1:  # one opening, or loops at one height: a one-sided part
        (side,) = sides
        print(f"  one interface side ({side}): slice with --method {side} or --method planar (the two-sided "
              "fields need a lower and an upper loop)")
    cp = info["critical_points"]
    print(f"  critical points: {len(cp['saddles'])} saddles (multiplicity {sum(s['multiplicity'] for s in cp['saddles'])}), "
          f"{len(cp['maxima'])} maxima, {len(cp['minima'])} minima; Euler balance {cp['euler_balance']}"
          + (f" + boundary {cp['boundary_balance']:+d}" if cp.get("boundary_balance") else "")
          + f" (Euler characteristic {info['euler_characteristic']})")
    repairs = {k: v for k, v in info["repairs"].items() if v}
    print(f"  repairs: {repairs if repairs else 'none'}; self-intersecting faces: {info['self_intersecting_faces']}")

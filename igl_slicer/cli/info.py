"""``igl-slicer info``: topology, interface loops, critical points and repairs of a mesh."""

from __future__ import annotations

import json

import numpy as np

from ..config import SliceConfig
from ._common import add_mesh_arguments, jsonable, load, parse_axis


def add_parser(sub):
    q = sub.add_parser("info", help="describe a mesh: topology, boundary loops, critical points")
    add_mesh_arguments(q, "z")
    q.add_argument("--json", action="store_true", help="one JSON object on stdout")
    return q


def run(args) -> int:
    from ..slicer import Slicer  # deferred: start-up time (see the package docstring)

    mesh = load(args)
    info = Slicer(mesh, SliceConfig().replace(axis=parse_axis(args.axis))).describe()
    if args.json:
        print(json.dumps(info, default=jsonable))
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
    print(f"  {len(info['loops'])} boundary loops:")
    for loop in info["loops"]:
        print(f"    {loop['side']:5s} mean height {loop['mean_height']:10.3f} {u}, {loop['n_vertices']} vertices")
    cp = info["critical_points"]
    print(f"  critical points: {len(cp['saddles'])} saddles (multiplicity {sum(s['multiplicity'] for s in cp['saddles'])}), "
          f"{len(cp['maxima'])} maxima, {len(cp['minima'])} minima; Euler balance {cp['euler_balance']}")
    repairs = {k: v for k, v in info["repairs"].items() if v}
    print(f"  repairs: {repairs if repairs else 'none'}; self-intersecting faces: {info['self_intersecting_faces']}")

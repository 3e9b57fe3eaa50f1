"""Toolpath export benchmark on the shipped example.

Organisation and writer times, file sizes, travel counts and lengths per order and spacing.
Writes ``benchmarks/results/toolpath.json``.
Measures only; asserts nothing.

    python benchmarks/toolpath.py
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from igl_slicer.examples import load_example
from igl_slicer.toolpath import organize, write_gcode, write_printpoints_json, write_robot_csv
from igl_slicer.toolpath.organize import ToolpathOptions
from igl_slicer.slicer import slice_mesh

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    mesh = load_example()
    t0 = time.perf_counter()
    slices = slice_mesh(mesh).slices
    slice_s = time.perf_counter() - t0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for order in ("layers", "branches"):
            for spacing in (None, 5.0):
                opt = ToolpathOptions(order=order, spacing_mm=spacing)
                t = time.perf_counter()
                tp = organize(slices, mesh, opt)
                row = {"order": order, "spacing_mm": spacing or slices.layer_height_mm,
                       "organize_s": time.perf_counter() - t}
                for name, write in (("printpoints", write_printpoints_json), ("gcode", write_gcode),
                                    ("robot_csv", write_robot_csv)):
                    path = Path(tmp) / name
                    t = time.perf_counter()
                    write(tp, path)
                    row[f"{name}_s"] = time.perf_counter() - t
                    row[f"{name}_bytes"] = path.stat().st_size
                s = tp.summary()
                row.update({k: s[k] for k in ("points", "paths", "travels", "travel_median_mm", "travel_total_mm",
                                               "travel_lifted_total_mm")})
                ds = np.linalg.norm(np.diff(tp.points, axis=0), axis=1)[tp.extrude[:-1]]
                row["spacing_min_mm"], row["spacing_max_mm"] = float(ds.min()), float(ds.max())
                R = np.stack([tp.xaxis, tp.yaxis, tp.zaxis], axis=2)
                row["frame_orthonormality_error"] = float(np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max())
                rows.append(row)
    out = {"mesh": mesh.identity() if hasattr(mesh, "identity") else {}, "slice_s": slice_s, "runs": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "toolpath.json").write_text(json.dumps(out, indent=1) + "\n")
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, no options
    main()

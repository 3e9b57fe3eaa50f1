"""Regenerate the README's picture ``docs/example.png``: the shipped example truss, sliced with the
defaults, drawn by :func:`igl_slicer.report.write_png` (layers by print order, interface loops,
saddles, and the h_eff / h histogram with the [0.5, 1.5] band).

Run from the repository root (needs the ``viz`` extra)::

    python tools/make_figures.py                 # docs/example.png
    python tools/make_figures.py --color-by h    # coloured by h_eff / h instead
    python tools/make_figures.py --html docs/example.html   # also the interactive report (~7 MB)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing
from igl_slicer.examples import example_path  # noqa: E402
from igl_slicer.mesh import Mesh  # noqa: E402
from igl_slicer.report import write_html_report, write_png  # noqa: E402
from igl_slicer.slicer import Slicer  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "example.png"
#: pixels of the README picture (kept under ~300 kB)
SIZE_PX = (1400, 620)


def main(argv=None) -> Path:
    p = argparse.ArgumentParser(description="Regenerate docs/example.png from the shipped example.")
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--color-by", choices=["order", "h"], default="order")
    p.add_argument("--html", type=Path, help="also write the HTML report there")
    args = p.parse_args(argv)
    with np.load(example_path()) as d:
        mesh = Mesh(d["V"], d["F"].astype(np.int64), units=str(d["units"]), name="example truss (genus 6)")
    result = Slicer(mesh).slice()
    options = dict(boundaries=result.boundaries, saddles=result.critical.saddles, evaluation=result.evaluate())
    out = write_png(result.slices, mesh, args.out, color_by=args.color_by, size_px=SIZE_PX, dpi=100, **options)
    print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")
    if args.html:
        print(f"wrote {write_html_report(result.slices, mesh, args.html, **options)}")
    return out


if __name__ == "__main__":
    main()

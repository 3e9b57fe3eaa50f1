"""Regenerate the shipped example mesh ``igl_slicer/examples/data/example_truss.npz``.

One truss segment (paper sec. 3.1): genus 6, about 1 m tall, with non-coplanar interfaces (the
upper cuts of the two chords are 60 mm apart in height, and both interfaces are tilted).

Run from the repository root::

    python tools/make_example.py

The file holds ``V`` (n, 3) float64 in mm, ``F`` (m, 3) int32, ``units`` ("mm"), ``genus``,
``n_lower``, ``n_upper`` and a one-line ``description``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing
from igl_slicer.examples import truss_segment  # noqa: E402

PARAMS = dict(
    genus=6,
    height=1000.0,
    width=400.0,
    member_diameter=80.0,
    target_vertices=15000,
    tilt_lower_deg=8.0,
    tilt_upper_deg=-12.0,
    stagger=60.0,
    seed=1,
)
OUT = Path(__file__).resolve().parents[1] / "igl_slicer" / "examples" / "data" / "example_truss.npz"


def main(argv=None) -> Path:
    """Write the example and return its path."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="output .npz (default: %(default)s)")
    args = parser.parse_args(argv)
    s = truss_segment(**PARAMS)
    description = (
        f"igl_slicer.examples.truss_segment({', '.join(f'{k}={v!r}' for k, v in PARAMS.items())}): "
        f"planar truss segment of tube members, genus {s.genus}, {s.n_lower} lower and {s.n_upper} upper "
        "boundary loops; interfaces tilted about x and staggered (non-coplanar); build axis +z; mm"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out,
        V=s.V.astype(np.float64),
        F=s.F.astype(np.int32),
        units="mm",
        genus=np.int64(s.genus),
        n_lower=np.int64(s.n_lower),
        n_upper=np.int64(s.n_upper),
        description=description,
    )
    print(f"{args.out}: {len(s.V)} vertices, {len(s.F)} faces, genus {s.genus}, {args.out.stat().st_size} bytes")
    return args.out


if __name__ == "__main__":
    main()

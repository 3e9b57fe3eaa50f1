#!/usr/bin/env bash
# Test-only: install compas_slicer 0.7 into the active environment, after igl_slicer[test], so that
# tests/test_export_printpoints.py checks the print points JSON with compas_slicer's own
# PrintPoint.from_data (it is skipped, saying why, without it).
#
# compas_slicer 0.7 pins numpy<=1.23.2, libigl<2.5, networkx<3.2, ... and compas<2 pins
# jsonschema<4.18: installed normally they would downgrade what igl_slicer needs (numpy>=2, libigl
# 2.6, and jsonschema>=4.20 of the test extra; with jsonschema 4.17 three schema tests fail). Both are
# therefore installed without dependencies, and their runtime dependencies are named here; numpy,
# scipy, libigl and jsonschema stay at igl_slicer's versions (checked below). Measured: the full
# suite passes with this install.
set -euo pipefail
python -m pip install --quiet pyclipper networkx progressbar2 rdp attrs matplotlib pillow schema sympy \
    typing-extensions watchdog imageio
python -m pip install --quiet --no-deps "compas>=1.17,<2" compas_slicer==0.7.0
python - <<'PY'
from importlib.metadata import version

from compas_slicer.geometry import PrintPoint  # noqa: F401  (fails loudly if the install is broken)

major = lambda name: tuple(int(x) for x in version(name).split(".")[:2])  # noqa: E731
assert major("numpy") >= (2, 0), f"numpy {version('numpy')}: igl_slicer needs >= 2"
assert major("jsonschema") >= (4, 20), f"jsonschema {version('jsonschema')}: igl_slicer[test] needs >= 4.20"
print(f"compas_slicer {version('compas_slicer')} ready: compas {version('compas')}, numpy {version('numpy')}, "
      f"scipy {version('scipy')}, libigl {version('libigl')}, jsonschema {version('jsonschema')}")
PY

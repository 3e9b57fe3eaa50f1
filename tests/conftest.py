"""Shared test geometry: open cylinders from :func:`igl_slicer.examples.cylinder`.

Fixtures
--------
regular_cylinder, irregular_cylinder
    The two grids the geodesic tests compare with analytic distances (radius 1, square cells):
    64 x 40 regular, and 80 x 41 jittered with random diagonals (seed 3). Built once per session,
    arrays read-only.
float32_tube
    A fresh, writable 8 x 4 tube of height 1 (32 vertices, 48 triangles, vertex
    ``8 * ring + column``) whose coordinates are exactly representable in float32, for the intake
    tests that write and read files.

Helpers (for tests that need other sizes)
-----------------------------------------
:func:`float32_cylinder` (any size, float32-exact), and :func:`igl_slicer.examples.cylinder`
itself.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest

from igl_slicer.examples import Cylinder, cylinder


def _read_only(c: Cylinder) -> Cylinder:
    for a in c:
        a.flags.writeable = False
    return c


def float32_cylinder(n_around: int = 8, n_rings: int = 4, height: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(V, F)`` of a regular open cylinder of radius 1 with float32-exact coordinates.

    Binary STL (and any float32 file) then round-trips the vertices exactly.
    """
    V, F, _, _ = cylinder(n_around, n_rings, height=height)
    return V.astype(np.float32).astype(np.float64), F


@pytest.fixture(scope="session")
def regular_cylinder() -> Cylinder:
    """64 vertices per ring, 40 rings, radius 1, square cells (read-only)."""
    return _read_only(cylinder(n_around=64, n_rings=40))


@pytest.fixture(scope="session")
def irregular_cylinder() -> Cylinder:
    """80 vertices per ring, 41 rings, radius 1, jittered with random diagonals, seed 3 (read-only)."""
    return _read_only(cylinder(n_around=80, n_rings=41, irregular=True, seed=3))


@pytest.fixture
def float32_tube() -> tuple[np.ndarray, np.ndarray]:
    """A fresh 8 x 4 tube of height 1 (32 vertices, 48 triangles), float32-exact, writable."""
    return float32_cylinder(8, 4, 1.0)


def _default_signals() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


@pytest.fixture
def as_from_a_terminal():
    """``preexec_fn`` for a child that is sent signals: SIGINT and SIGTERM at their defaults, as for
    a command typed in a terminal (a test run started in the background ignores SIGINT, and its
    children would inherit that)."""
    return _default_signals

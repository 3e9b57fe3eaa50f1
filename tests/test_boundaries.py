"""Interface loops: lower / upper classification (paper 2.1.2-2.1.3)."""

import json
from pathlib import Path

import numpy as np
import pytest

from igl_slicer.boundaries import classify_boundaries
from igl_slicer.errors import BoundaryError
from igl_slicer.examples import branch, truss_segment, tube
from igl_slicer.mesh import Mesh


def mesh_of(shape, units="mm"):
    return Mesh(shape.V, shape.F, units=units)


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_tube_loops(tilt):
    m = mesh_of(tube(n_around=32, height=200.0, tilt_lower_deg=tilt, tilt_upper_deg=-tilt))
    b = classify_boundaries(m)
    assert sorted(loop.side for loop in b.loops) == ["lower", "upper"]
    lower = b.loops_on("lower")[0]
    assert lower.mean_height == pytest.approx(0.0, abs=1e-9)  # eq. 12 on a tilted circle: its centre
    assert b.upper.size == 32 and b.lower.size == 32
    assert np.all(m.V[b.lower, 2] < m.V[b.upper, 2].min())


def test_staggered_and_tilted_truss():
    s = truss_segment(genus=3, target_vertices=6000, tilt_lower_deg=10.0, tilt_upper_deg=-8.0, stagger=80.0)
    b = classify_boundaries(mesh_of(s))
    assert len(b.loops_on("lower")) == s.n_lower == 2
    assert len(b.loops_on("upper")) == s.n_upper == 2
    heights = [loop.mean_height for loop in b.loops_on("upper")]
    assert abs(heights[0] - heights[1]) == pytest.approx(80.0, abs=0.5)  # non-coplanar, still both upper


def test_branch_and_other_axes():
    s = branch(target_vertices=3000)
    m = mesh_of(s)
    b = classify_boundaries(m)
    assert len(b.loops_on("lower")) == 1 and len(b.loops_on("upper")) == 2
    # the build axis reversed swaps the sides; a vector axis works like the named one
    flipped = classify_boundaries(m, axis="-z")
    assert len(flipped.loops_on("lower")) == 2 and len(flipped.loops_on("upper")) == 1
    same = classify_boundaries(m, axis=(0.0, 0.0, 2.0))
    assert [loop.side for loop in same.loops] == [loop.side for loop in b.loops]


def test_middle_loop_rules():
    # the right chord's upper cut is 300 mm (30% of the spread) lower: a middle-range loop
    s = truss_segment(genus=2, target_vertices=5000, stagger=300.0)
    m = mesh_of(s)
    b = classify_boundaries(m, delta=0.05)
    mid = [loop for loop in b.loops if loop.middle_range]
    assert len(mid) == 1 and mid[0].side == "upper"  # the material leaves it downwards: a top cut
    assert len(b.loops_on("upper")) == 2 and len(b.loops_on("lower")) == 2
    # the paper's rule picks the geodesically nearest classified loop: the same chord's bottom cut
    paper = classify_boundaries(m, delta=0.05, middle="geodesic")
    assert [loop.side for loop in paper.loops if loop.middle_range] == ["lower"]


def test_rigid_motion_and_units_invariant():
    s = truss_segment(genus=2, target_vertices=5000, tilt_lower_deg=12.0)
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    moved = Mesh(1e-3 * (s.V @ Q.T) + [5.0, -2.0, 1.0], s.F, units="m")
    b0 = classify_boundaries(mesh_of(s))
    b1 = classify_boundaries(moved, axis=Q @ [0.0, 0.0, 1.0])
    assert [loop.side for loop in b0.loops] == [loop.side for loop in b1.loops]
    np.testing.assert_array_equal(b0.lower, b1.lower)


def test_one_loop_and_flat_loops_are_errors():
    s = tube(n_around=16, height=50.0)
    m = mesh_of(s)
    with pytest.raises(BoundaryError, match="same mean height"):
        classify_boundaries(m, axis="x")  # both rings centred on x = 0
    keep = m.V[m.F[:, 0], 2] < 25.0
    with pytest.raises(BoundaryError, match="1 boundary loop"):
        # a disk: close the top by keeping a cap only - emulate with one loop by cutting faces
        F = m.F[keep]
        used = np.unique(F)
        remap = -np.ones(m.n_vertices, dtype=np.int64)
        remap[used] = np.arange(used.size)
        V2 = np.vstack([m.V[used], [[0.0, 0.0, 0.0]]])
        ring = [v for v in remap[m.boundary_loops[0]] if v >= 0]
        cap = np.array([[ring[i], ring[(i + 1) % len(ring)], len(used)] for i in range(len(ring))])
        classify_boundaries(Mesh(V2, np.vstack([remap[F], cap])))


SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.skipif(not (SHARED / "y_shape.obj").exists(), reason="../shared/data is not present")
def test_y_shape_finds_the_loops_a_user_picks_by_hand():
    from igl_slicer.intake import load_mesh

    b = classify_boundaries(load_mesh(SHARED / "y_shape.obj"))
    low = json.loads((SHARED / "y_shape.boundaryLOW.json").read_text())
    high = json.loads((SHARED / "y_shape.boundaryHIGH.json").read_text())
    assert b.lower.tolist() == sorted(low) and b.upper.tolist() == sorted(high)
    assert len(b.loops_on("upper")) == 2  # two non-coplanar upper interfaces

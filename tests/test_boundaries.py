"""Interface loops: lower / upper classification (paper 2.1.2-2.1.3)."""

import functools
import json
import logging
from pathlib import Path

import numpy as np
import pytest

from igl_slicer.boundaries import classify_boundaries
from igl_slicer.config import BoundaryConfig, MiddleRule, SliceConfig
from igl_slicer.errors import BoundaryError, ConfigError
from igl_slicer.examples import branch, drooping_branch, flanged_tube, ladder, t_pipe, truss_segment, tube
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import Slicer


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


def test_loops_at_one_height_and_a_single_loop_take_the_side_the_part_lies_on():
    s = tube(n_around=16, height=50.0)
    m = mesh_of(s)
    b = classify_boundaries(m, axis="x")  # both rings centred on x = 0, and so is the tube
    assert [(loop.side, loop.rule, loop.margin_unit) for loop in b.loops] == [("lower", "bottom", "part")] * 2
    # naming a side tells them apart: the named loop is lower, the other takes the middle rule
    b = classify_boundaries(m, axis="x", lower=[1])
    assert [(loop.side, loop.rule) for loop in b.loops] == [("upper", "printable"), ("lower", "override")]
    # a cup: the tube's lower half with its bottom ring closed by a fan; its one loop is the rim
    keep = m.V[m.F[:, 0], 2] < 25.0
    F = m.F[keep]
    used = np.unique(F)
    remap = -np.ones(m.n_vertices, dtype=np.int64)
    remap[used] = np.arange(used.size)
    V2 = np.vstack([m.V[used], [[0.0, 0.0, 0.0]]])
    ring = [v for v in remap[m.boundary_loops[0]] if v >= 0]
    cap = np.array([[ring[i], ring[(i + 1) % len(ring)], len(used)] for i in range(len(ring))])
    cup = Mesh(V2, np.vstack([remap[F], cap]))
    assert len(cup.boundary_loops) == 1
    b = classify_boundaries(cup)  # the part lies below its rim: upper
    assert [(loop.side, loop.rule, loop.id) for loop in b.loops] == [("upper", "top", 0)] and b.lower.size == 0
    assert 0.0 < b.loops[0].margin <= 1.0 and b.loops[0].margin_unit == "part"
    upside_down = classify_boundaries(cup, axis=[0.0, 0.0, -1.0])  # printed rim down: lower
    assert [(loop.side, loop.rule) for loop in upside_down.loops] == [("lower", "bottom")]
    assert [loop.side for loop in classify_boundaries(cup, lower=[0]).loops] == ["lower"]  # an override names it


SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.skipif(not (SHARED / "y_shape.obj").exists(), reason="../shared/data is not present")
def test_y_shape_finds_the_loops_a_user_picks_by_hand():
    from igl_slicer.intake import load_mesh

    b = classify_boundaries(load_mesh(SHARED / "y_shape.obj"))
    low = json.loads((SHARED / "y_shape.boundaryLOW.json").read_text())
    high = json.loads((SHARED / "y_shape.boundaryHIGH.json").read_text())
    assert b.lower.tolist() == sorted(low) and b.upper.tolist() == sorted(high)
    assert len(b.loops_on("upper")) == 2  # two non-coplanar upper interfaces


# ---------------------------------------------------------------------------------------- issue 12
# the printable rule, stable ids, overrides and warnings


@functools.lru_cache(maxsize=None)
def shape(name):
    return {
        "t_pipe": t_pipe, "flanged_tube": flanged_tube, "drooping_branch": drooping_branch,
        "staggered": lambda: truss_segment(genus=2, target_vertices=5000, stagger=300.0),
        "ladder": lambda: ladder(k_rungs=2, target_vertices=2500),
    }[name]()


def loop_table(b):
    return [(loop.id, loop.side, loop.rule) for loop in b.loops]


#: the middle loop's rise (deg) of each new shape: a side outlet and a flange rim leave sideways,
#: the drooping arm 30 deg below the horizontal leaves at 60 deg from +z
RISE = {"t_pipe": 90.0, "flanged_tube": 90.0, "drooping_branch": 60.0}


@pytest.mark.parametrize("name", sorted(RISE))
def test_printable_rule_on_loops_at_mid_height(name, caplog):
    s = shape(name)
    m = mesh_of(s)
    with caplog.at_level(logging.WARNING):
        b = classify_boundaries(m)
    assert loop_table(b) == [(0, "lower", "bottom"), (1, "upper", "printable"), (2, "upper", "top")]
    assert len(b.loops_on("lower")) == s.n_lower and len(b.loops_on("upper")) == s.n_upper
    mid = b.loop(1)
    assert mid.middle_range and not mid.printable and not mid.below
    assert mid.rise_deg == pytest.approx(RISE[name], abs=3.0)
    assert mid.margin == pytest.approx(RISE[name] - 45.0, abs=3.0)
    assert (mid.margin_unit, b.loop(0).margin_unit, b.loop(2).margin_unit) == ("deg", "spread", "spread")
    assert b.loop(0).printable and b.loop(0).rise_deg < 5.0 and b.loop(0).margin == pytest.approx(0.05)
    assert b.warnings == () and not caplog.records
    # the paper's rule sends all three to the side of the nearest loop: the bottom (wrong)
    assert classify_boundaries(m, middle="geodesic").loop(1).side == "lower"


def test_material_rule_makes_the_drooping_rim_a_lower_interface():
    # the surface leaves the rim upwards, so "material" starts the print there, in mid-air
    b = classify_boundaries(mesh_of(shape("drooping_branch")), middle="material")
    assert loop_table(b)[1] == (1, "lower", "material")
    assert len(b.warnings) == 1 and "loop 1 " in b.warnings[0] and "60 deg" in b.warnings[0]


def test_overriding_the_drooping_rim_to_lower_warns_with_its_id(caplog):
    m = mesh_of(shape("drooping_branch"))
    with caplog.at_level(logging.WARNING, logger="igl_slicer.boundaries"):
        b = classify_boundaries(m, lower=[1])
    assert loop_table(b)[1] == (1, "lower", "override") and np.isnan(b.loop(1).margin)
    assert [r.getMessage() for r in caplog.records] == list(b.warnings)
    assert len(b.warnings) == 1 and b.warnings[0].startswith("loop 1 is a lower interface")
    assert "--upper 1" in b.warnings[0]


def test_staggered_bottom_cut_is_lower_and_staggered_top_cut_upper():
    m = mesh_of(shape("staggered"))
    top = classify_boundaries(m)  # right chord's top cut 300 mm low: the surface leaves it downwards
    assert loop_table(top) == [(0, "lower", "bottom"), (1, "lower", "bottom"), (2, "upper", "printable"),
                               (3, "upper", "top")]
    assert top.loop(2).rise_deg > 170
    # printed the other way up the same cut is a staggered bottom cut: it rests on the segment below
    flipped = classify_boundaries(m, axis="-z")
    assert loop_table(flipped) == [(0, "lower", "bottom"), (1, "lower", "printable"), (2, "upper", "top"),
                                   (3, "upper", "top")]
    low = flipped.loop(1)
    assert low.printable and not low.below and low.rise_deg < 10 and low.margin > 35
    assert flipped.warnings == ()


@pytest.mark.parametrize("name", ["ladder", "staggered"])
def test_bottom_and_top_loops_keep_eq_13_14(name):
    b = classify_boundaries(mesh_of(shape(name)))
    ends = [loop for loop in b.loops if not loop.middle_range]
    assert all(loop.rule == ("bottom" if loop.side == "lower" else "top") for loop in ends)
    assert all(0 < loop.margin <= 0.05 + 1e-12 for loop in ends)


def test_tilted_truss_and_tube_loops_are_printable_bottoms():
    s = truss_segment(genus=3, target_vertices=6000, tilt_lower_deg=10.0, tilt_upper_deg=-8.0, stagger=80.0)
    b = classify_boundaries(mesh_of(s))
    # the right chord's top cut is 80 mm (8% of the spread) low: middle range, decided by the rule
    assert [loop.rule for loop in b.loops] == ["bottom", "bottom", "printable", "top"]
    assert [loop.side for loop in b.loops] == ["lower", "lower", "upper", "upper"]
    assert all(loop.printable and loop.rise_deg < 15 for loop in b.loops_on("lower"))
    t = classify_boundaries(mesh_of(tube(n_around=32, height=200.0, tilt_lower_deg=25.0)))
    assert t.loop(0).rise_deg < 25.0 and t.loop(0).printable


def test_loop_ids_do_not_depend_on_the_vertex_numbering():
    s = shape("t_pipe")
    rng = np.random.default_rng(1)
    perm = rng.permutation(len(s.V))
    inv = np.argsort(perm)
    F = inv[s.F][rng.permutation(len(s.F))]
    F = np.roll(F, 1, axis=1)  # same orientation, other first corner
    a, b = classify_boundaries(mesh_of(s)), classify_boundaries(Mesh(s.V[perm], F))
    assert loop_table(a) == loop_table(b)
    for la, lb in zip(a.loops, b.loops):
        np.testing.assert_array_equal(np.sort(la.vertices), np.sort(perm[lb.vertices]))
        assert la.rise_deg == pytest.approx(lb.rise_deg, abs=1e-9)


def test_override_by_ids_and_by_files(tmp_path):
    m = mesh_of(shape("t_pipe"))
    auto = classify_boundaries(m)
    b = classify_boundaries(m, upper=[0], lower=[1, 2])  # print it upside down, by hand
    assert loop_table(b) == [(0, "upper", "override"), (1, "lower", "override"), (2, "lower", "override")]
    low, high = tmp_path / "LOW.json", tmp_path / "HIGH.json"
    low.write_text(json.dumps(auto.loop(0).vertices.tolist()))
    high.write_text(json.dumps(auto.upper.tolist()))
    same = classify_boundaries(m, boundary_files=(low, high))
    assert [loop.side for loop in same.loops] == [loop.side for loop in auto.loops]
    assert all(loop.rule == "override" for loop in same.loops)
    # a file may name only some loops; the others keep their automatic side
    high.write_text(json.dumps(auto.loop(1).vertices.tolist()))
    part = classify_boundaries(m, boundary_files=(None, high))
    assert loop_table(part) == [(0, "lower", "bottom"), (1, "upper", "override"), (2, "upper", "top")]


def test_partly_listed_loop_is_taken_whole_and_logged(tmp_path, caplog):
    m = mesh_of(shape("t_pipe"))
    auto = classify_boundaries(m)
    high = tmp_path / "HIGH.json"
    high.write_text(json.dumps(auto.loop(0).vertices[:5].tolist()))
    low = tmp_path / "LOW.json"
    low.write_text(json.dumps(auto.loop(1).vertices.tolist()))
    with caplog.at_level(logging.WARNING, logger="igl_slicer.boundaries"):
        b = classify_boundaries(m, boundary_files=(low, high))
    assert [loop.side for loop in b.loops] == ["upper", "lower", "upper"]
    assert any("of loop 0's vertices" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(lower=[5]), r"lower loop id\(s\) \[5\] do not exist: the mesh has 3 boundary loops with ids 0-2"),
        (dict(upper=[-1]), r"do not exist"),
        (dict(lower=[1], upper=[1]), r"loop id\(s\) \[1\] are named both lower and upper"),
        (dict(upper=[0]), r"leave no lower loop \(0 lower, 3 upper of 3 loops"),
        (dict(lower=[1, 2]), r"leave no upper loop"),
    ],
)
def test_bad_overrides_are_named_errors(kw, match):
    with pytest.raises(BoundaryError, match=match):
        classify_boundaries(mesh_of(shape("t_pipe")), **kw)


def test_bad_boundary_files_are_named_errors(tmp_path):
    m = mesh_of(shape("t_pipe"))
    auto = classify_boundaries(m)
    inner = np.setdiff1d(np.arange(m.n_vertices), np.concatenate([loop.vertices for loop in auto.loops]))
    good = tmp_path / "good.json"
    good.write_text(json.dumps(auto.upper.tolist()))
    cases = {
        "off.json": (json.dumps([int(auto.lower[0]), int(inner[3]), int(inner[7])]),
                     rf"2 of 3 vertices lie on no boundary loop \(first \[{inner[3]}, {inner[7]}\]\)"),
        "range.json": (json.dumps([m.n_vertices + 4]), r"outside 0-"),
        "text.json": ("not json", r"not readable JSON"),
        "dict.json": (json.dumps({"a": 1}), r"JSON list of vertex indices"),
        "empty.json": ("[]", r"lists no vertices"),
    }
    for name, (text, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(BoundaryError, match=match):
            classify_boundaries(m, boundary_files=(tmp_path / name, good))
    with pytest.raises(BoundaryError, match="does not exist"):
        classify_boundaries(m, boundary_files=(tmp_path / "missing.json", good))
    both = tmp_path / "both.json"
    both.write_text(json.dumps(auto.lower.tolist()))
    with pytest.raises(BoundaryError, match="named both lower and upper"):
        classify_boundaries(m, boundary_files=(both, both))


def test_config_keys_and_slicer_pass_the_overrides(tmp_path):
    assert BoundaryConfig().middle is MiddleRule.PRINTABLE
    toml = tmp_path / "c.toml"
    toml.write_text('[boundaries]\nmiddle = "material"\nlower_ids = [1]\nmax_rise_deg = 40\n')
    cfg = SliceConfig.from_toml(toml)
    assert cfg.boundaries.middle is MiddleRule.MATERIAL and cfg.boundaries.lower_ids == (1,)
    assert cfg.to_dict()["boundaries"]["middle"] == "material"
    b, c = Slicer(mesh_of(shape("drooping_branch")), cfg).features()
    assert loop_table(b)[1] == (1, "lower", "override") and len(b.warnings) == 1
    assert c.euler_balance == c.euler_characteristic
    for bad in ({"lower_ids": ["x"]}, {"upper_ids": [1.5]}, {"boundary_files": ["only-one.json"]},
                {"middle": "nearest"}, {"max_rise_deg": 95.0}, {"max_below_fraction": 1.0}):
        with pytest.raises(ConfigError, match="boundaries"):
            SliceConfig.from_dict({"boundaries": bad})


def test_cli_info_and_slice_show_rules_overrides_and_warnings(tmp_path, capsys, caplog):
    from igl_slicer.cli import main

    s = shape("drooping_branch")
    path = tmp_path / "droop.npz"
    np.savez(path, V=s.V, F=s.F)
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [(d["id"], d["side"], d["rule"]) for d in info["loops"]] == loop_table(classify_boundaries(mesh_of(s)))
    assert info["loops"][1]["margin"] == pytest.approx(15.0, abs=3.0) and info["warnings"] == []
    assert info["critical_points"]["euler_balance"] == info["euler_characteristic"] == -1
    with caplog.at_level(logging.WARNING, logger="igl_slicer"):  # the CLI's logging sends it to stderr
        assert main(["info", str(path), "--lower", "1"]) == 0
    assert "id 1   lower rule override" in capsys.readouterr().out
    assert any(r.getMessage().startswith("loop 1 is a lower interface") for r in caplog.records)
    assert main(["info", str(path), "--upper", "0,1"]) == 2
    assert "leave no lower loop" in capsys.readouterr().err
    assert main(["info", str(path), "--upper", "x"]) == 2
    low, high = tmp_path / "LOW.json", tmp_path / "HIGH.json"
    b = classify_boundaries(mesh_of(s))
    low.write_text(json.dumps(b.lower.tolist()))
    high.write_text(json.dumps(b.upper.tolist()))
    assert main(["info", str(path), "--json", "--boundaries", str(low), str(high)]) == 0
    assert all(d["rule"] == "override" for d in json.loads(capsys.readouterr().out)["loops"])
    out_file = tmp_path / "droop_slices.json"
    assert main(["slice", str(path), "--layer-height", "40", "--samples", "24", "-q", "--out", str(out_file)]) == 0
    err = capsys.readouterr().err
    assert "warning: loop 1 lies in the middle of the build range; the printable rule made it upper" in err
    # the warning's advice works on slice: the override reaches the slices file, and no warning
    assert "--lower/--upper 1" in err
    assert main(["slice", str(path), "--layer-height", "40", "--samples", "24", "-q", "--lower", "1",
                 "--out", str(out_file)]) == 0
    assert "warning: loop 1" not in capsys.readouterr().err
    data = json.loads(out_file.read_text())
    assert data["config"]["boundaries"]["lower_ids"] == [1]
    # layer 0 runs along loop 1 now: every vertex of the loop lies near a point of the first layer
    first = np.concatenate([c["points"] for c in data["layers"][0]["curves"]])
    m = mesh_of(s)
    loop1 = s.V[next(d.vertices for d in classify_boundaries(m).loops if d.id == 1)]
    assert np.linalg.norm(loop1[:, None] - first[None], axis=2).min(axis=1).max() < m.mean_edge_length
    assert main(["slice", str(path), "--layer-height", "40", "--samples", "24", "-q",
                 "--boundaries", str(low), str(high), "--out", str(out_file)]) == 0
    assert json.loads(out_file.read_text())["config"]["boundaries"]["boundary_files"] == [str(low), str(high)]
    assert main(["slice", str(path), "-q", "--upper", "0,1", "--out", str(out_file)]) == 2
    assert "leave no lower loop" in capsys.readouterr().err


@pytest.mark.skipif(not (SHARED / "y_shape.obj").exists(), reason="../shared/data is not present")
def test_y_shape_rules_and_its_files_as_overrides():
    from igl_slicer.intake import load_mesh

    m = load_mesh(SHARED / "y_shape.obj")
    files = (SHARED / "y_shape.boundaryLOW.json", SHARED / "y_shape.boundaryHIGH.json")
    auto = classify_boundaries(m)
    assert loop_table(auto) == [(0, "lower", "bottom"), (1, "upper", "printable"), (2, "upper", "top")]
    assert auto.warnings == ()
    forced = classify_boundaries(m, boundary_files=files)
    assert [loop.side for loop in forced.loops] == [loop.side for loop in auto.loops]
    np.testing.assert_array_equal(forced.lower, auto.lower)
    np.testing.assert_array_equal(forced.upper, auto.upper)


def test_a_loop_with_the_part_below_it_is_upper():
    # tube B (z 300..500) stands right above a horizontal tube A (axis z = 100, x -150..150); tube C
    # spans the whole range beside them. B's bottom cut rises straight up, but A lies below it.
    a = tube(radius=40.0, height=300.0, n_around=24)
    rot = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # z -> x
    parts = [(a.V @ rot.T + [-150.0, 0.0, 100.0], a.F),
             (tube(radius=40.0, height=200.0, n_around=24).V + [0.0, 0.0, 300.0], tube(n_around=24, height=200.0, radius=40.0).F),
             (tube(radius=40.0, height=500.0, n_around=24).V + [400.0, 0.0, 0.0], tube(radius=40.0, height=500.0, n_around=24).F)]
    V, F, off = [], [], 0
    for P, T in parts:
        V.append(P)
        F.append(T + off)
        off += len(P)
    m = Mesh(np.vstack(V), np.vstack(F))
    b = classify_boundaries(m)
    b_bottom = [loop for loop in b.loops if round(loop.mean_height) == 300]
    assert len(b_bottom) == 1
    b_bottom = b_bottom[0]
    assert b_bottom.middle_range and b_bottom.rise_deg < 1.0 and b_bottom.below and b_bottom.below_fraction == 1.0
    assert (b_bottom.side, b_bottom.rule, b_bottom.margin, b_bottom.margin_unit) == ("upper", "printable", 1.0, "fraction")
    ends_of_a = [loop for loop in b.loops if round(loop.mean_height) == 100]
    assert len(ends_of_a) == 2 and all(loop.side == "upper" and loop.rise_deg > 80 for loop in ends_of_a)
    forced = classify_boundaries(m, lower=[b_bottom.id])
    assert len(forced.warnings) == 1 and "part of the surface lies directly below 100% of its points" in forced.warnings[0]


def test_cracks_and_pinholes_in_the_wall_are_named_as_defects(caplog):
    """A hole of one missing face, or a crack of no area (a vertex duplicated 1e-7 away for one
    face), is a defect of the mesh: the loop is named so in a warning and in ``defect``. A window
    several faces wide, and the interfaces, are not."""
    from igl_slicer.boundaries import loop_defect
    from igl_slicer.examples import cylinder

    V, F, z, theta = cylinder(24, 13, height=6.0)
    ring = np.flatnonzero(z == 3.0)

    def middle(mesh):
        with caplog.at_level(logging.WARNING, logger="igl_slicer.boundaries"):
            caplog.clear()
            b = classify_boundaries(mesh)
        assert [loop.defect for loop in (b.loops[0], b.loops[-1])] == ["", ""]
        return [loop for loop in b.loops if loop.middle_range], b

    face = int(np.flatnonzero(np.isin(F, ring).any(axis=1))[0])
    (pin,), b = middle(Mesh(V, np.delete(F, face, axis=0)))
    assert pin.defect.startswith("a pinhole (3 vertices") and pin.side == "upper"
    assert len(b.warnings) == 1 and f"loop {pin.id} is a pinhole" in b.warnings[0] and "Close Holes" in caplog.text

    v = ring[5]
    f = int(np.flatnonzero((F == v).any(axis=1))[0])
    W, G = np.vstack([V, V[v] * (1 + 1e-7)]), F.copy()
    G[f][G[f] == v] = len(V)
    (crack,), b = middle(Mesh(W, G))
    assert crack.defect.startswith("a crack (4 vertices") and "enclosing no area" in crack.defect
    assert crack.vertices.size == 4 and "weld" in b.warnings[0]

    # a window 4 faces wide and 2 tall: an opening, not a defect (and the generic rule decides it)
    window = (np.abs(z[F].mean(axis=1) - 3.0) < 0.5) & (theta[F].max(axis=1) < 1.2)
    (win,), b = middle(Mesh(V, F[~window]))
    assert win.defect == "" and win.vertices.size > 6 and b.warnings == ()
    assert loop_defect(Mesh(V, F[~window]), win.vertices) == ""
    # a coarse CAD tube (4 vertices around): a missing quad is a 4-vertex window, 2 mean edges
    # across but 40 % of the part: an opening, not a pinhole
    V, F, z, theta = cylinder(4, 4, height=3.0)
    quad = (np.abs(z[F].mean(axis=1) - 1.5) < 0.5) & (theta[F].max(axis=1) < 2.0)
    assert quad.sum() == 2
    (win,), b = middle(Mesh(V, F[~quad]))
    assert win.vertices.size == 4 and win.defect == ""

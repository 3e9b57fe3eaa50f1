"""Non-planar G-code parsed back: moves on the print points, Z everywhere, E by volume, safe travels."""

import math
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from igl_slicer.errors import ConfigError
from igl_slicer.examples import branch
from igl_slicer.toolpath import gcode_text, load_printer, organize
from igl_slicer.toolpath.gcode import to_machine
from igl_slicer.toolpath.organize import ToolpathOptions
from igl_slicer.toolpath.printer import default_profile_path
from igl_slicer.mesh import Mesh
from igl_slicer.slicer import slice_mesh

WORD = re.compile(r"([XYZEF])(-?\d+(?:\.\d*)?)")


@pytest.fixture(scope="module")
def small_branch():
    s = branch(radius=6.0, height=60.0, target_vertices=2000)
    r = slice_mesh(Mesh(s.V, s.F), layer_height_mm=0.3)
    return organize(r.slices, options=ToolpathOptions(spacing_mm=0.6, order="branches", clearance_height_mm=10.0))


def parse(text):
    """Moves (start, end, E, F) of every G1, and the G1 lines lacking Z."""
    pos, moves, missing_z = None, [], []
    for line in text.splitlines():
        code = line.split(";")[0].strip()
        if not code.startswith("G1 "):
            continue
        w = dict((k, float(v)) for k, v in WORD.findall(code))
        if "Z" not in w:
            missing_z.append(line)
        new = np.array([w.get("X", np.nan if pos is None else pos[0]), w.get("Y", np.nan if pos is None else pos[1]),
                        w.get("Z", np.nan if pos is None else pos[2])])
        if pos is not None:
            moves.append((pos, new, w.get("E", 0.0), w.get("F")))
        pos = new
    return moves, missing_z


def test_gcode_parses_back_onto_the_toolpath(small_branch):
    tp = small_branch
    profile = load_printer()
    text = gcode_text(tp, profile)
    assert "G90" in text and "M83" in text and "M104 S210" in text and "M140 S60" in text
    moves, missing_z = parse(text)
    assert not missing_z  # every G1 carries Z
    M = to_machine(tp, profile, tp.points)
    tree = cKDTree(M)
    prints = [(a, b, e) for a, b, e, _ in moves if e > 0 and np.linalg.norm(b - a) > 0]
    assert len(prints) == tp.n_points - tp.n_paths
    ends = np.array([b for _, b, _ in prints])
    d, idx = tree.query(ends)
    assert d.max() < 1e-3  # every extrusion move ends on a print point
    starts = np.array([a for a, _, _ in prints])
    d0, idx0 = tree.query(starts)
    assert d0.max() < 1e-3
    E = np.array([e for _, _, e in prints])
    assert (E > 0).all()
    u = tp.mm_per_unit
    ds_exact = np.linalg.norm(M[idx] - M[idx0], axis=1)
    h = tp.layer_height[idx] * u
    ratio = E / (ds_exact * h)
    expected = profile.bead_width_mm / (math.pi * profile.filament_diameter_mm ** 2 / 4) * profile.flow
    np.testing.assert_allclose(ratio, expected, rtol=2e-3)  # E proportional to length x layer height
    ds_parsed = np.linalg.norm(ends - starts, axis=1)
    np.testing.assert_allclose(E / (ds_parsed * h), expected, rtol=0.02)
    # no travel passes within the clearance radius of a point printed higher than itself minus the lift
    r, lift = tp.clearance_radius * u, tp.lift * u
    printed = []
    checked = 0
    for a, b, e, _ in moves:
        if e > 0 and np.linalg.norm(b - a) > 0:
            printed.append(b)
            continue
        if e != 0 or np.linalg.norm((b - a)[:2]) == 0 or not printed:
            continue
        assert a[2] == pytest.approx(b[2])  # travels are horizontal at their safe height
        P = np.array(printed)
        D = b[:2] - a[:2]
        lam = np.clip(((P[:, :2] - a[:2]) @ D) / (D @ D), 0, 1)
        near = np.linalg.norm(P[:, :2] - (a[:2] + lam[:, None] * D), axis=1) <= r
        assert (P[near, 2] <= a[2] - lift + 2e-3).all()
        checked += 1
    across = [np.round(to_machine(tp, profile, w), 3) for w in tp.travels[1:]]
    assert checked == sum(bool(np.any(w[2, :2] != w[1, :2])) for w in across) > tp.n_paths // 2



def test_positions_equal_the_per_path_transform(small_branch):
    """The writer maps every point and waypoint with one transform; the words it writes are those of
    the former computation, ``to_machine`` called once per path on the travel and the path's points."""
    tp = small_branch
    profile = load_printer()
    blocks = {}
    for line in gcode_text(tp, profile).splitlines():
        if line.startswith(";PATH:"):
            j = int(line.split()[0][len(";PATH:"):])
            blocks[j] = []
        elif line.startswith("G1 X") and blocks:
            blocks[max(blocks)].append(" ".join(line.split()[1:4]))
    assert sorted(blocks) == list(range(tp.n_paths))
    fmt = lambda Q: [f"X{q[0]:.3f} Y{q[1]:.3f} Z{q[2]:.3f}" for q in Q]  # noqa: E731
    for j, sl in enumerate(tp.paths()):
        W = fmt(to_machine(tp, profile, tp.travels[j]))
        P = fmt(to_machine(tp, profile, tp.points)[sl])
        got = blocks[j]
        if j == tp.n_paths - 1:
            got = got[:-2] if profile.retract_mm > 0 else got[:-1]  # the closing retract and lift
        assert got[len(got) - len(P) + 1:] == P[1:]
        moves_in = got[:len(got) - len(P) + 1]  # the travel (retract at W[0], unretract at W[-1])
        assert [w for w in moves_in if w not in W] == []
        assert set(W[1:]) <= set(moves_in)

def test_profile_keys_override_and_are_checked(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text("[printer]\nbead_width_mm = 0.6\n[temperature]\nnozzle_c = 240\n")
    pr = load_printer(p)
    assert pr.bead_width_mm == 0.6 and pr.nozzle_c == 240 and pr.filament_diameter_mm == 1.75
    p.write_text("[printer]\nbead_width = 0.6\n")
    with pytest.raises(ConfigError, match="unknown key printer.bead_width"):
        load_printer(p)
    p.write_text("[printer]\nfilament_diameter_mm = -1\n")
    with pytest.raises(ConfigError, match="filament_diameter_mm"):
        load_printer(p)
    assert default_profile_path().is_file()


def test_mesh_units_become_millimetres_and_the_axis_becomes_z():
    from igl_slicer.model import Curve, Layer, Slices

    t = 2 * np.pi * np.arange(32) / 32
    rings = []
    for k in range(3):  # rings across the x axis, in cm, printed along +x
        P = np.stack([np.full(32, 0.2 * k), 2.0 * np.cos(t), 2.0 * np.sin(t)], axis=1)
        N = np.stack([np.zeros(32), np.cos(t), np.sin(t)], axis=1)
        rings.append(Layer(k, k / 2, (Curve.from_points(P, N, closed=True),)))
    tp = organize(Slices(tuple(rings), units="cm", layer_height_mm=2.0, axis=(1.0, 0.0, 0.0)),
                  options=ToolpathOptions(spacing_mm=2.0))
    profile = load_printer()
    moves, missing = parse(gcode_text(tp, profile))
    assert not missing
    Z = np.array([b[2] for a, b, e, _ in moves if e > 0 and np.linalg.norm(b - a) > 0])
    layers = np.unique(np.round(Z, 3))
    np.testing.assert_allclose(layers, [2.0, 4.0, 6.0], atol=2e-3)  # bed at Z = 0, 2 mm layers, in mm
    M = to_machine(tp, profile, tp.points)
    np.testing.assert_allclose(np.ptp(M[:, 0]), 40.0, atol=0.1)  # the 2 cm radius is 20 mm
    np.testing.assert_allclose(tp.layer_height * tp.mm_per_unit, 2.0, rtol=1e-6)


def test_layers_too_high_for_the_nozzle_are_warned_about(small_branch, caplog):
    """0.3 mm layers on the 0.4 mm nozzle print without a word; 2 mm layers get a warning naming
    both heights and the fix."""
    from igl_slicer.model import Curve, Layer, Slices

    with caplog.at_level("WARNING", logger="igl_slicer"):
        gcode_text(small_branch, load_printer())
    assert not [r for r in caplog.records if "nozzle" in r.getMessage()]
    t = 2 * np.pi * np.arange(32) / 32
    rings = [Layer(k, k / 2, (Curve.from_points(np.stack([20 * np.cos(t), 20 * np.sin(t), np.full(32, 2.0 * k)], 1),
                                                np.stack([np.cos(t), np.sin(t), np.zeros(32)], 1), closed=True),))
             for k in range(3)]
    tp = organize(Slices(tuple(rings), units="mm", layer_height_mm=2.0), options=ToolpathOptions(spacing_mm=2.0))
    caplog.clear()
    with caplog.at_level("WARNING", logger="igl_slicer"):
        gcode_text(tp, load_printer())
    (msg,) = [r.getMessage() for r in caplog.records if "nozzle" in r.getMessage()]
    assert "2 mm high" in msg and "nozzle is 0.4 mm" in msg and "0.32 mm" in msg and "--layer-height" in msg


# ------------------------------------------------------------------------ hostile profiles
def test_a_profile_that_is_not_utf8_is_a_config_error(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('[printer]\nname = "Drucker für PLA"\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match=r"printer profile '.*latin1.toml' is not UTF-8 text"):
        load_printer(p)


@pytest.mark.parametrize("template, match", [
    ("M104 S{nozle_c}", r"gcode.start has the unknown placeholder \{nozle_c\}; allowed placeholders: \{bed_c\}, "
                        r"\{nozzle_c\}, \{wait_bed\}, \{wait_nozzle\}; write a literal brace as \{\{ or \}\}"),
    ("M117 {", r"gcode.start is not a valid template \(Single '\{' encountered.*allowed placeholders"),
    ("M117 }", r"gcode.start is not a valid template \(Single '\}' encountered"),
    ("M117 {}", r"gcode.start has the unknown placeholder \{\}"),
    ("M117 {0}", r"gcode.start has the unknown placeholder \{0\}"),
    ("M104 S{nozzle_c:d}", r"gcode.start cannot be filled in \(ValueError"),
    # attribute and index access would write Python's internals into the program
    ("M104 S{nozzle_c.__class__}", r"gcode.start has the unknown placeholder \{nozzle_c.__class__\}"),
    ("M140 S{bed_c[0]}", r"gcode.start has the unknown placeholder \{bed_c\[0\]\}"),
])
def test_start_and_end_templates_are_checked_when_loaded(tmp_path, template, match):
    p = tmp_path / "p.toml"
    p.write_text(f"[gcode]\nstart = '''{template}'''\n")
    with pytest.raises(ConfigError, match=match):
        load_printer(p)
    p.write_text(f"[gcode]\nend = '''{template}'''\n")
    with pytest.raises(ConfigError, match=match.replace("gcode.start", "gcode.end")):
        load_printer(p)


def test_literal_braces_and_every_placeholder_are_written(small_branch, tmp_path):
    p = tmp_path / "p.toml"
    p.write_text("[gcode]\nstart = '''M117 {{hot}} {nozzle_c}/{bed_c}\n{wait_nozzle}'''\nend = 'M117 bye {{}}'\n")
    text = gcode_text(small_branch, load_printer(p))
    assert "M117 {hot} 210/60\nM109 S210\n" in text and text.endswith("M117 bye {}\n")


@pytest.mark.parametrize("toml, match", [
    ("[temperature]\nnozzle_c = 1e9", r"temperature.nozzle_c = 1000000000.0 must be a number in \[0, 500\]"),
    ("[temperature]\nbed_c = 250", r"temperature.bed_c = 250 must be a number in \[0, 200\]"),
    ("[printer]\nbed_center_mm = [1e308, 1e308]", r"printer.bed_center_mm = \[1e\+308, 1e\+308\] must be 2 numbers"),
    ("[printer]\nfilament_diameter_mm = 0.01", r"printer.filament_diameter_mm = 0.01 must be a number in \[1, 200\]"),
    ("[printer]\nnozzle_diameter_mm = 400", r"printer.nozzle_diameter_mm = 400 must be a number in \(0, 100\]"),
    ("[printer]\nbead_width_mm = 450", r"printer.bead_width_mm = 450 must be a number in \(0, 200\]"),
    ("[printer]\nbuild_volume_mm = [200, 200]", r"printer.build_volume_mm = \[200, 200\] must be 3 numbers"),
    ("[speed]\ntravel_mm_s = 1e6", r"speed.travel_mm_s = 1000000.0 must be a number in \(0, 2000\]"),
    ("[fan]\nspeed_percent = 150", r"fan.speed_percent = 150 must be a number in \[0, 100\]"),
    ("[retraction]\nlength_mm = 1e3", r"retraction.length_mm = 1000.0 must be a number in \[0, 50\]"),
])
def test_implausible_profile_values_name_key_value_and_range(tmp_path, toml, match):
    p = tmp_path / "p.toml"
    p.write_text(toml + "\n")
    with pytest.raises(ConfigError, match=r"printer profile '.*p.toml': " + match):
        load_printer(p)


def test_a_concrete_printer_profile_loads_and_fits_the_shipped_example(tmp_path, caplog):
    # the shipped example is a 1 m truss segment in 15 mm layers: 3D concrete printing, with a 30 mm
    # nozzle, 45 mm beads and a pump fed volumetrically (E in mm3); no heating, no retraction
    from igl_slicer.examples import load_example

    p = tmp_path / "concrete.toml"
    p.write_text('[printer]\nname = "gantry 3DCP, 30 mm nozzle"\nnozzle_diameter_mm = 30\nbead_width_mm = 45\n'
                 "filament_diameter_mm = 1.1284\nbed_center_mm = [1500, 1500]\n[temperature]\nnozzle_c = 0\n"
                 "bed_c = 0\nwait = false\n[retraction]\nlength_mm = 0\n[fan]\nspeed_percent = 0\n")
    pr = load_printer(p)
    assert (pr.nozzle_diameter_mm, pr.bead_width_mm) == (30.0, 45.0)
    mesh = load_example()
    result = slice_mesh(mesh, layer_height_mm=15.0)
    tp = organize(result.slices, mesh, options=ToolpathOptions(spacing_mm=15.0))
    caplog.clear()
    with caplog.at_level("WARNING", logger="igl_slicer"):
        text = gcode_text(tp, pr)
    assert not [r for r in caplog.records if "the printer's nozzle is" in r.getMessage()]
    with caplog.at_level("WARNING", logger="igl_slicer"):
        gcode_text(tp, load_printer())  # the default 0.4 mm nozzle: told
    assert [r for r in caplog.records if "the printer's nozzle is 0.4 mm" in r.getMessage()]
    E = np.array([float(w[1:]) for line in text.splitlines() if line.startswith("G1") and " E" in line
                  for w in line.split() if w.startswith("E")])
    moves = E[E > 0]  # the volume of a 15 x 45 mm bead over 15 mm of path: about 1e4 mm3 a move
    assert 2e3 < float(np.median(moves)) < 3e4


def test_the_shipped_profile_is_valid_and_sets_no_build_volume():
    pr = load_printer()
    assert pr.build_volume_mm is None and pr.nozzle_c == 210 and pr.bed_center_mm == (110.0, 110.0)


def test_moves_must_lie_in_the_build_volume_when_given(small_branch, tmp_path):
    from igl_slicer.toolpath import BuildVolumeError

    tp = small_branch
    moves, _ = parse(gcode_text(tp, load_printer()))
    top = max(float(b[2]) for _, b, _, _ in moves)  # the highest move (a travel or the final lift)
    p = tmp_path / "p.toml"
    p.write_text(f"[printer]\nbuild_volume_mm = [220, 220, {top + 0.01:.3f}]\n")
    assert gcode_text(tp, load_printer(p)).startswith(";FLAVOR:Marlin")
    p.write_text(f"[printer]\nbuild_volume_mm = [220, 220, {top - 0.01:.3f}]\n")
    with pytest.raises(BuildVolumeError, match=r"(travel waypoint \d+|the final lift above the part) at X.* lies "
                                               r"outside the printer's build_volume_mm = \[220, 220,"):
        gcode_text(tp, load_printer(p))
    p.write_text("[printer]\nbuild_volume_mm = [220, 220, 20]\n")  # the branch is 60 mm tall
    with pytest.raises(BuildVolumeError, match=r"print point \d+ \(path \d+, slices layer \d+\) at X.* lies outside"):
        gcode_text(tp, load_printer(p))


# ------------------------------------------------------------------------ no NaN or infinity in any file
def test_gcode_and_robot_csv_refuse_non_finite_values_by_name(small_branch, tmp_path):
    import dataclasses

    from igl_slicer.toolpath import NonFiniteToolpathError, write_gcode, write_robot_csv

    tp = small_branch
    i = int(tp.path_start[5]) + 3
    where = rf"first at point {i} \(point 3 of path 5, slices layer {int(tp.layer[i])}\)"
    for field, value, writer, what in [
        ("points", np.nan, write_gcode, r"G-code: print point is not finite"),
        ("points", 1e300, write_gcode,
         r"G-code: print point's distance from the median point \(mm\) exceeds 1e\+06 mm"),
        ("layer_height", np.inf, write_gcode, r"G-code: extrusion E \(mm of filament\) is not finite"),
        ("speed", np.nan, write_gcode, r"G-code: feed \(mm/s\) is not finite"),
        ("points", np.inf, write_robot_csv, r"robot CSV: x is not finite"),
        ("flow", np.nan, write_robot_csv, r"robot CSV: flow is not finite"),
        ("xaxis", np.nan, write_robot_csv, r"robot CSV: frame xaxis is not finite"),
    ]:
        A = np.array(getattr(tp, field), dtype=np.float64)
        A[i] = value
        bad = dataclasses.replace(tp, **{field: A})
        target = tmp_path / "out.txt"
        with pytest.raises(NonFiniteToolpathError, match=what + r" .*" + where + r".*layer_height_mm"):
            writer(bad, target)
        assert not target.exists()
    # a waypoint of a travel
    travels = list(tp.travels)
    travels[2] = travels[2].copy()
    travels[2][1, 2] = np.inf
    bad = dataclasses.replace(tp, travels=tuple(travels))
    with pytest.raises(NonFiniteToolpathError, match=r"G-code: travel waypoint is not finite .* first at waypoint"):
        write_gcode(bad, tmp_path / "out.gcode")
    with pytest.raises(NonFiniteToolpathError, match=r"robot CSV: z of a travel waypoint is not finite"):
        write_robot_csv(bad, tmp_path / "out.csv")


#: One G-code line as strict parsers (pygcode, LinuxCNC) read it: a command, then words that are
#: each a letter with a number, then an optional comment.
STRICT_LINE = re.compile(r"(?:[GM]\d+(?: [A-Z]-?\d+(?:\.\d+)?)*)?\s*(?:;.*)?")


def test_every_line_is_a_command_with_numeric_words(small_branch):
    lines = gcode_text(small_branch, load_printer()).splitlines()
    bad = [line for line in lines if not STRICT_LINE.fullmatch(line)]
    assert not bad, bad[:5]
    assert any(line.startswith("G28 X0 Y0") for line in lines)  # the end code homes X and Y with values


def test_names_in_the_header_cannot_inject_commands(small_branch, tmp_path):
    """A mesh file may be named "part\\nG1 Z-50": written into a ';' comment verbatim, the line
    break would make the rest a move the machine runs before homing. Names are escaped there, and a
    printer name must be one line."""
    import dataclasses

    tp = dataclasses.replace(small_branch, source={**(small_branch.source or {}), "name": "part\nG1 Z-50 F9000\r;x.npz"})
    lines = gcode_text(tp, load_printer()).splitlines()
    assert not [line for line in lines if "Z-50" in line and not line.startswith(";")]
    assert any(line.startswith("; source mesh part\\nG1 Z-50 F9000\\r;x.npz fingerprint") for line in lines)
    assert all(STRICT_LINE.fullmatch(line) for line in lines)
    p = tmp_path / "p.toml"
    p.write_text('[printer]\nname = "my printer\\nG1 Z-100"\n')
    with pytest.raises(ConfigError, match=r"printer.name = 'my printer\\nG1 Z-100' must be one line of printable text"):
        load_printer(p)

"""Typed configuration: defaults, TOML, validation."""

import pytest

from igl_slicer.config import FieldMethod, GeodesicBackend, SliceConfig
from igl_slicer.errors import ConfigError


def test_paper_defaults():
    c = SliceConfig()
    assert c.levels.layer_height_mm == 15.0 and c.levels.alpha == 0.5
    assert (c.levels.step_min, c.levels.step_max) == (1e-4, 0.2)
    assert c.curves.samples == 200 and (c.curves.savgol_window, c.curves.savgol_order) == (7, 2)
    assert c.boundaries.delta == 0.05 and c.field.n == 2.0
    assert c.field.method is FieldMethod.BOTH and c.geodesic.backend is GeodesicBackend.HEAT  # both: the comparative study's pick


def test_dict_round_trip_and_replace():
    c = SliceConfig().replace(**{"levels.alpha": 0.0, "geodesic": "exact", "field.method": "both"})
    assert c.levels.alpha == 0.0 and c.geodesic.backend is GeodesicBackend.EXACT and c.field.method is FieldMethod.BOTH
    assert SliceConfig.from_dict(c.to_dict()) == c


def test_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('geodesic = "dijkstra"\naxis = [0, 0, 1]\n[levels]\nlayer_height_mm = 10\n[curves]\nsamples = 300\n')
    c = SliceConfig.from_toml(p)
    assert c.levels.layer_height_mm == 10.0 and c.curves.samples == 300 and c.axis == (0.0, 0.0, 1.0)


@pytest.mark.parametrize(
    "text, match",
    [
        ("[levels]\nalpha = 2\n", "alpha"),
        ("[levels]\nlayer_height_mm = -1\n", "layer_height_mm"),
        ("[field]\nmethod = \"magic\"\n", "method"),
        ("[curves]\nsamples = 2.5\n", "whole number"),
        ("[curves]\nsavgol_window = 6\n", "odd"),
        ("[nonsense]\nx = 1\n", "unknown"),
        ("[levels]\nalpha = \"half\"\n", "number"),
        ("this is not toml", "TOML"),
    ],
)
def test_bad_toml(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        SliceConfig.from_toml(p)


def test_missing_toml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        SliceConfig.from_toml(tmp_path / "nope.toml")


# =========================================================================== typed, validated sections
import dataclasses  # noqa: E402
import math  # noqa: E402

import numpy as np  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from igl_slicer import geodesics  # noqa: E402
from igl_slicer.cli import build_parser  # noqa: E402
from igl_slicer.cli._common import config_from  # noqa: E402
from igl_slicer.config import (  # noqa: E402
    BoundaryConfig,
    BoundaryReading,
    CriticalConfig,
    CurvesConfig,
    ExactOptions,
    FieldConfig,
    GeodesicConfig,
    HeatLibrary,
    HeatOptions,
    LevelsConfig,
    MiddleRule,
    cli_options,
    solver_options,
)
from igl_slicer.config import settings as config_settings  # noqa: E402
from igl_slicer.mesh import Mesh  # noqa: E402
from igl_slicer.examples import tube  # noqa: E402
from igl_slicer.tolerances import TOL, Tolerances  # noqa: E402


def _toml(data: dict, prefix: str = "") -> str:
    """A minimal TOML writer for config dicts (scalars, strings, lists, nested tables)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            name = f"{prefix}.{k}" if prefix else k
            lines += ["", f"[{name}]", _toml(v, name)]
    return "\n".join(lines)


def test_direct_construction_converts():
    c = SliceConfig(axis="-Z", geodesic="exact", field=FieldConfig(method="both", reading="loops", n=3),
                    boundaries=BoundaryConfig(middle="geodesic"), levels={"layer_height_mm": 10})
    assert c.axis == "-z" and c.geodesic.backend is GeodesicBackend.EXACT
    assert c.field.method is FieldMethod.BOTH and c.field.reading is BoundaryReading.LOOPS
    assert type(c.field.n) is float and c.field.n == 3.0
    assert c.boundaries.middle is MiddleRule.GEODESIC
    assert isinstance(c.levels, LevelsConfig) and type(c.levels.layer_height_mm) is float
    assert type(CurvesConfig(samples=300.0).samples) is int
    assert SliceConfig(axis=[0, 0, 1]).axis == (0.0, 0.0, 1.0)
    assert SliceConfig(axis=np.array([1, 0, 0])).axis == (1.0, 0.0, 0.0)
    assert type(SliceConfig(axis=(0, 1, 0)).axis[1]) is float
    assert HeatOptions(library="potpourri3d").library is HeatLibrary.POTPOURRI3D


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: FieldConfig(method="x"), r"field\.method = 'x' is not one of: conformal"),
        (lambda: FieldConfig(reading=3), r"field\.reading"),
        (lambda: SliceConfig(field=FieldConfig(method="x")), r"field\.method"),
        (lambda: SliceConfig(geodesic="magic"), r"geodesic\.backend = 'magic' is not one of: heat, dijkstra, exact"),
        (lambda: BoundaryConfig(middle="nearest"), r"boundaries\.middle .* printable, material, geodesic"),
        (lambda: HeatOptions(library="cgal"), r"geodesic\.heat\.library .* igl, potpourri3d"),
        (lambda: SliceConfig(axis="q"), r"axis must be x, y or z"),
        (lambda: SliceConfig(axis="zz"), "axis"),
        (lambda: SliceConfig(axis=[0, 0]), "axis"),
        (lambda: SliceConfig(axis=[0, 0, 0]), "non-zero"),
        (lambda: SliceConfig(axis=[0, 0, math.inf]), "finite"),
        (lambda: SliceConfig(axis=[0, 0, math.nan]), "finite"),
        (lambda: SliceConfig(axis=["a", "b", "c"]), "axis"),
        (lambda: SliceConfig(axis=[True, False, False]), "axis"),
        (lambda: SliceConfig(axis={"x": 1}), "axis"),
        (lambda: SliceConfig(axis=None), "axis"),
        (lambda: LevelsConfig(layer_height_mm=math.inf), r"levels\.layer_height_mm must be a finite number in \(0, 10000\]"),
        (lambda: LevelsConfig(layer_height_mm=math.nan), r"levels\.layer_height_mm .*finite"),
        (lambda: LevelsConfig(layer_height_mm=0), r"levels\.layer_height_mm must lie in \(0, 10000\]"),
        (lambda: LevelsConfig(layer_height_mm=True), r"levels\.layer_height_mm must be a number"),
        (lambda: LevelsConfig(layer_height_mm="15"), r"levels\.layer_height_mm must be a number"),
        (lambda: LevelsConfig(alpha=-0.1), r"levels\.alpha must lie in \[0, 1\]"),
        (lambda: LevelsConfig(step_min=0.3), r"step_min < levels\.step_max"),
        (lambda: FieldConfig(n=math.inf), r"field\.n must be a finite number"),
        (lambda: FieldConfig(n=-1), r"field\.n must lie in \[0, 64\]"),
        # plausibility bounds: a value no part needs is a typo, not a setting
        (lambda: SliceConfig().replace(**{"geodesic.heat.t_coef": 1e300}), r"geodesic\.heat\.t_coef must lie in \(0, 10000\]"),
        (lambda: SliceConfig().replace(**{"critical.eps_global": 2.0}), r"critical\.eps_global must lie in \[0, 1\)"),
        (lambda: FieldConfig(memory_budget_mb=0), r"field\.memory_budget_mb"),
        (lambda: CurvesConfig(min_length_mm=-1), r"curves\.min_length_mm must lie in \[0, inf\)"),
        (lambda: CurvesConfig(samples=True), r"curves\.samples must be a whole number"),
        (lambda: CurvesConfig(samples=10**400), r"curves\.samples must be a finite number"),
        (lambda: CurvesConfig(samples=2), r"curves\.samples must lie in \[4, 100000\]"),
        (lambda: CurvesConfig(samples=10**20), r"curves\.samples must lie in \[4, 100000\]"),
        (lambda: CurvesConfig(savgol_window=8), "odd"),
        (lambda: CurvesConfig(savgol_order=7), r"savgol_order must be < curves\.savgol_window"),
        (lambda: CriticalConfig(persistence=1.0), r"critical\.persistence must lie in \[0, 1\)"),
        (lambda: CriticalConfig(eps_global=-1e-9), r"critical\.eps_global"),
        (lambda: BoundaryConfig(delta=0.5), r"boundaries\.delta must lie in \(0, 0\.5\)"),
        (lambda: HeatOptions(t_coef=0), r"geodesic\.heat\.t_coef"),
        (lambda: HeatOptions(intrinsic_delaunay=1), r"geodesic\.heat\.intrinsic_delaunay must be true or false"),
        (lambda: ExactOptions(workers=0), r"geodesic\.exact\.workers"),
        (lambda: ExactOptions(workers=1.5), r"geodesic\.exact\.workers must be a whole number"),
        (lambda: ExactOptions(truncate_fraction=2), r"geodesic\.exact\.truncate_fraction"),
        (lambda: SliceConfig(levels=5), r"\[levels\] must be a table"),
        (lambda: SliceConfig(geodesic=[1, 2]), r"\[geodesic\] must be a table"),
        (lambda: SliceConfig(levels={"alpha": 2}), r"levels\.alpha"),
        # unknown keywords are ConfigErrors too, never TypeErrors
        (lambda: SliceConfig(layer_height=5), r"unknown setting\(s\) layer_height; known in \[config\]: axis"),
        (lambda: LevelsConfig(height=5), r"unknown setting\(s\) levels\.height"),
        (lambda: GeodesicConfig(heat={"tcoef": 1}), r"unknown setting\(s\) geodesic\.heat\.tcoef"),
        (lambda: SliceConfig("z", axis="x"), "axis given both by position and by name"),
        (lambda: LevelsConfig(1, 2, 3, 4, 5), "at most 4"),
    ],
)
def test_bad_values_are_config_errors_at_construction(build, match):
    with pytest.raises(ConfigError, match=match):
        build()


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"levels.nope": 1}, r"unknown setting\(s\) levels\.nope"),
        ({"nope": 1}, r"unknown setting\(s\) nope"),
        ({"geodesic.heat.nope": 1}, r"geodesic\.heat\.nope"),
        ({"geodesic.nope.x": 1}, r"geodesic\.nope"),
        ({"axis.x": 1}, "not a section"),
        ({"levels": {"nope": 1}}, r"levels\.nope"),
        ({"levels.layer_height_mm": math.inf}, r"levels\.layer_height_mm"),
        ({"field.method": "x"}, r"field\.method"),
        ({"axis": "q"}, "axis"),
        ({"geodesic": 3}, r"geodesic\.backend"),
        ({"levels": 3}, r"\[levels\] must be a table"),
        ({"levels": {1: 2}}, "non-string key"),
    ],
)
def test_bad_replace(changes, match):
    with pytest.raises(ConfigError, match=match):
        SliceConfig().replace(**changes)


@pytest.mark.parametrize(
    "data, match",
    [
        ({"nope": 1}, r"unknown setting\(s\) nope"),
        ({"levels": {"nope": 1}}, r"levels\.nope"),
        ({"geodesic": {"heat": {"nope": 1}}}, r"geodesic\.heat\.nope"),
        ({"geodesic": {"exact": {"workers": "two"}}}, r"geodesic\.exact\.workers"),
        ({"geodesic": "magic"}, r"geodesic\.backend"),
        ({"axis": {"x": 1}}, "axis"),
        ({1: 2}, "non-string key"),
        ([1, 2], "table"),
        ({"levels": [1]}, r"\[levels\] must be a table"),
    ],
)
def test_bad_from_dict(data, match):
    with pytest.raises(ConfigError, match=match):
        SliceConfig.from_dict(data)


@pytest.mark.parametrize(
    "text, match",
    [
        ("[axis]\nx = 1\n", "axis"),
        ('axis = ["a", "b", "c"]\n', "axis"),
        ('axis = "q"\n', "axis"),
        ("axis = [0, 0, 0]\n", "non-zero"),
        ("[levels]\nlayer_height_mm = inf\n", r"levels\.layer_height_mm must be a finite number"),
        ("[levels]\nlayer_height_mm = nan\n", r"levels\.layer_height_mm"),
        ("[field]\nn = inf\n", r"field\.n must be a finite number"),
        ("[curves]\nmin_length_mm = -1\n", r"curves\.min_length_mm"),
        ("[curves]\nsamples = true\n", r"curves\.samples"),
        ("[boundaries]\nmiddle = \"nearest\"\n", r"boundaries\.middle"),
        ("[geodesic]\nbackend = \"magic\"\n", r"geodesic\.backend"),
        ("[geodesic.heat]\nlibrary = \"cgal\"\n", r"geodesic\.heat\.library"),
        ("[geodesic.exact]\nspeed = 2\n", r"geodesic\.exact\.speed"),
        ("[levels.sub]\nx = 1\n", r"levels\.sub"),
        ("levels = 3\n", r"\[levels\] must be a table"),
    ],
)
def test_hostile_toml(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        SliceConfig.from_toml(p)


def test_geodesic_as_string_and_as_table(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('geodesic = "exact"\n')
    assert SliceConfig.from_toml(p).geodesic == GeodesicConfig(backend="exact")
    p.write_text('[geodesic]\nbackend = "exact"\n[geodesic.exact]\nworkers = 1\n[geodesic.heat]\nt_coef = 2\n')
    g = SliceConfig.from_toml(p).geodesic
    assert g.backend is GeodesicBackend.EXACT and g.exact.workers == 1 and g.heat.t_coef == 2.0
    assert g.options() == {"workers": 1, "min_parallel_work": 20000, "truncate_fraction": 0.8}
    assert SliceConfig.from_dict({"geodesic": "dijkstra"}).geodesic.options() == {}
    assert SliceConfig(geodesic=GeodesicBackend.DIJKSTRA).geodesic.backend is GeodesicBackend.DIJKSTRA
    # a bare backend in replace changes only the backend, not the options already set
    c = SliceConfig().replace(**{"geodesic.heat.t_coef": 3.0}).replace(geodesic="exact")
    assert c.geodesic.backend is GeodesicBackend.EXACT and c.geodesic.heat.t_coef == 3.0
    c = c.replace(**{"geodesic.backend": "heat"})
    assert c.geodesic.options() == {"t_coef": 3.0, "library": "auto", "intrinsic_delaunay": True,
                                    "linear_solver": "direct", "tol": 1e-6, "auto_vertices": 30000}


def test_replace_accepts_sections_tables_and_dotted_keys():
    c = SliceConfig().replace(levels=LevelsConfig(alpha=0.0), curves={"samples": 50}, axis="x")
    assert c.levels == LevelsConfig(alpha=0.0) and c.curves.samples == 50 and c.curves.savgol_window == 7
    assert c.axis == "x"
    c2 = c.replace(**{"levels.layer_height_mm": 5, "levels.alpha": 1})
    assert c2.levels.layer_height_mm == 5.0 and c2.levels.alpha == 1.0 and c2.curves.samples == 50
    assert c2.replace(**{"geodesic.exact.workers": 4}).geodesic.exact.workers == 4
    assert SliceConfig().replace() == SliceConfig()


def test_round_trip_dict_and_toml(tmp_path):
    c = SliceConfig(axis=(0, 1, 1), geodesic="exact").replace(**{
        "boundaries.middle": "geodesic", "field.method": "paper", "field.reading": "loops",
        "levels.layer_height_mm": 7, "curves.samples": 120, "geodesic.heat.library": "potpourri3d",
        "geodesic.exact.truncate_fraction": 0.5,
    })
    d = c.to_dict()
    assert d["geodesic"]["backend"] == "exact" and d["axis"] == [0.0, 1.0, 1.0]
    assert d["boundaries"]["middle"] == "geodesic"
    assert SliceConfig.from_dict(d) == c
    p = tmp_path / "round.toml"
    p.write_text(_toml(d))
    assert SliceConfig.from_toml(p) == c
    for sec in (c.levels, c.geodesic, c.geodesic.heat):
        assert type(sec).from_dict(sec.to_dict()) == sec
    import copy
    import pickle

    assert pickle.loads(pickle.dumps(c)) == c and copy.deepcopy(c) == c and hash(c) == hash(SliceConfig.from_dict(d))


def test_options_reach_make_solver(monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    def fake(mesh, backend, *, progress=None, **options):
        seen.update(backend=backend, options=options)
        raise Stop

    from igl_slicer import slicer

    monkeypatch.setattr(slicer, "make_solver", fake)
    s = tube(n_around=16, n_along=8)
    cfg = SliceConfig().replace(**{"geodesic.backend": "exact", "geodesic.exact.workers": 1,
                                   "geodesic.exact.truncate_fraction": 0.25})
    with pytest.raises(Stop):
        slicer.slice_mesh(Mesh(s.V, s.F), config=cfg)
    assert seen == {"backend": GeodesicBackend.EXACT,
                    "options": {"workers": 1, "min_parallel_work": 20000, "truncate_fraction": 0.25}}


def test_make_solver_checks_options_against_the_dataclass():
    s = tube(n_around=16, n_along=8)
    mesh = Mesh(s.V, s.F)
    cfg = SliceConfig().replace(**{"geodesic.heat.t_coef": 2, "geodesic.heat.intrinsic_delaunay": False})
    solver = geodesics.make_solver(mesh, cfg.geodesic.backend, **cfg.geodesic.options())
    assert solver.t_coef == 2.0 and solver.intrinsic_delaunay is False and solver.library == "auto"
    exact = geodesics.make_solver(mesh, "exact", **SliceConfig(geodesic="exact").geodesic.options())
    assert exact.workers == 2 and exact.truncate_fraction == 0.8
    with pytest.raises(ConfigError, match="unknown option"):
        geodesics.make_solver(mesh, "heat", workers=2)
    with pytest.raises(ConfigError, match=r"geodesic\.exact\.workers must be a whole number"):
        geodesics.make_solver(mesh, "exact", workers=1.5)
    with pytest.raises(ConfigError, match=r"geodesic\.heat\.library"):
        geodesics.make_solver(mesh, "heat", library="cgal")
    with pytest.raises(ConfigError, match="not one of"):
        geodesics.make_solver(mesh, 3)
    assert not hasattr(geodesics, "_OPTIONS")
    # only the options given are passed on, as plain values
    assert solver_options("heat", {"library": HeatLibrary.POTPOURRI3D}) == {"library": "potpourri3d"}
    # every option field is a keyword of its solver (adding an option is one line in config)
    import inspect

    for backend in GeodesicBackend:
        kind = GeodesicConfig.option_type(backend)
        params = inspect.signature(geodesics.BACKENDS[backend.value].__init__).parameters
        assert {f.name for f in dataclasses.fields(kind)} <= set(params)


def test_settings_metadata_and_cli_options():
    keys = {s.key: s for s in config_settings()}
    assert keys["levels.layer_height_mm"].unit == "mm" and keys["levels.layer_height_mm"].range == "(0, 10000]"
    assert keys["geodesic.heat.t_coef"].default == 1.0 and all(s.help for s in keys.values())
    opts = {o.flag: o for o in cli_options()}
    assert set(opts) >= {"--layer-height", "--method", "--geodesic", "--alpha", "--samples", "--middle"}
    assert opts["--method"].choices == tuple(m.value for m in FieldMethod)
    assert opts["--geodesic"].key == "geodesic.backend" and opts["--geodesic"].default == "heat"
    assert opts["--middle"].choices == ("printable", "material", "geodesic")
    assert opts["--layer-height"].type is float and opts["--samples"].type is int
    assert "default 15.0 mm" in opts["--layer-height"].help
    assert opts["--alpha"].default == LevelsConfig().alpha


def test_cli_flags_reach_the_config(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[levels]\nalpha = 0.25\n[curves]\nsamples = 99\n')
    args = build_parser().parse_args(["slice", "--middle", "geodesic", "--geodesic", "exact", "--method", "both",
                                      "--layer-height", "7", "--samples", "40", "--axis", "0,1,0",
                                      "--config", str(p)])
    c = config_from(args)
    assert c.boundaries.middle is MiddleRule.GEODESIC and c.geodesic.backend is GeodesicBackend.EXACT
    assert c.field.method is FieldMethod.BOTH and c.levels.layer_height_mm == 7.0
    assert c.curves.samples == 40 and c.levels.alpha == 0.25 and c.axis == (0.0, 1.0, 0.0)
    assert config_from(build_parser().parse_args(["slice"])) == SliceConfig()
    with pytest.raises(SystemExit):
        build_parser().parse_args(["slice", "--method", "magic"])


def test_tolerances_are_one_frozen_table():
    assert isinstance(TOL, Tolerances) and TOL.flat_spread == 1e-9 and TOL.tiny > 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        TOL.tiny = 1.0
    assert all(0 < getattr(TOL, f.name) < 1e-5 for f in dataclasses.fields(Tolerances))


# --------------------------------------------------------------------------- fuzz
_NAMES = sorted({s.key.split(".")[-1] for s in config_settings()} | {"geodesic", "heat", "exact", "dijkstra", "backend",
                                                                     "boundaries", "critical", "field", "levels", "curves"})
_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.sampled_from([m.value for m in (*FieldMethod, *GeodesicBackend, *MiddleRule, *HeatLibrary, *BoundaryReading)]
                    + ["x", "-z", "q"]),
)
_key = st.one_of(st.sampled_from([*_NAMES, 0]), st.text(max_size=6))  # known names, junk, a non-string
_small = st.one_of(_leaf, st.lists(_leaf, max_size=4))
_tree = st.one_of(  # three levels of tables reach geodesic.heat.t_coef
    _small,
    st.dictionaries(_key, st.one_of(_small, st.dictionaries(_key, _small, max_size=4)), max_size=5),
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_key, _tree, max_size=6))
def test_from_dict_fuzz_only_config_errors(data):
    try:
        c = SliceConfig.from_dict(data)
    except ConfigError:
        return
    assert SliceConfig.from_dict(c.to_dict()) == c


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({}, optional={
    "axis": _tree, "geodesic": _tree,
    "levels": st.dictionaries(st.sampled_from(["layer_height_mm", "alpha", "step_min", "step_max"]), _leaf),
    "curves": st.dictionaries(st.sampled_from(["samples", "savgol_window", "savgol_order", "min_points",
                                               "min_length_mm"]), _leaf),
}))
def test_from_dict_fuzz_near_valid_keys(data):
    try:
        c = SliceConfig.from_dict(data)
    except ConfigError:
        return
    for v in (c.levels.layer_height_mm, c.levels.alpha, c.curves.min_length_mm):
        assert math.isfinite(v)


def test_to_toml_reads_back_equal(tmp_path):
    configs = [SliceConfig(), SliceConfig().replace(**{
        "axis": (0.1, -0.2, 0.97), "geodesic": "dijkstra", "boundaries.lower_ids": [2, 0],
        "boundaries.boundary_files": ['dir with "quotes"/LOW.json', "héhé/HIGH.json"],
        "levels.layer_height_mm": 2.5e-3, "partial.enabled": False, "field.method": "conformal"})]
    for i, cfg in enumerate(configs):
        path = tmp_path / f"c{i}.toml"
        path.write_text(cfg.to_toml(), encoding="utf-8")
        back = SliceConfig.from_toml(path)
        assert back == cfg and back.to_dict() == cfg.to_dict()


def test_numpy_numbers_and_arrays_are_settings():
    cfg = SliceConfig().replace(**{"levels.layer_height_mm": np.array(7.5), "curves.samples": np.int64(300),
                                   "boundaries.upper_ids": np.array([3, 1])})
    assert cfg.levels.layer_height_mm == 7.5 and cfg.curves.samples == 300 and cfg.boundaries.upper_ids == (3, 1)
    with pytest.raises(ConfigError, match="layer_height_mm"):
        SliceConfig().replace(**{"levels.layer_height_mm": np.array([7.5, 8.0])})


def test_field_lift_minima_switch(tmp_path):
    assert SliceConfig().field.lift_minima is True
    p = tmp_path / "c.toml"
    p.write_text("[field]\nlift_minima = false\n")
    assert SliceConfig.from_toml(p).field.lift_minima is False
    with pytest.raises(ConfigError, match="field.lift_minima must be true or false"):
        SliceConfig.from_dict({"field": {"lift_minima": "yes"}})

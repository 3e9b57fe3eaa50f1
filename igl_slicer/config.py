"""One typed configuration tree with the paper's defaults (sec. 3.3) and units in the names.

Physical lengths are always in millimetres (``*_mm``), whatever the mesh's declared units; the
pipeline converts them with :meth:`igl_slicer.mesh.Mesh.to_units`. Lengths tied to the mesh
resolution are in multiples of the mean edge length (``*_edges``). Everything else is
dimensionless.

Every section is a frozen dataclass that validates *and converts* its values when it is built,
whichever way it is built (constructor, :meth:`SliceConfig.replace`, :meth:`SliceConfig.from_dict`,
:meth:`SliceConfig.from_toml`): strings become enums, whole numbers become floats where a float is
meant, every number must be finite and in its range, a bool is not a number, nested tables become
sections. Any unknown key or bad value is a :class:`~igl_slicer.errors.ConfigError` naming the
dotted key (``levels.layer_height_mm``) and what is allowed.

``SliceConfig.from_toml(path)`` reads the same tree from TOML::

    geodesic = "heat"              # shorthand for [geodesic] backend = "heat"
    [levels]
    layer_height_mm = 15.0
    alpha = 0.5
    [field]
    method = "both"
    [partial]
    enabled = true
    [geodesic.heat]
    t_coef = 1.0

Each setting carries metadata (help text, unit, range, CLI flag); :func:`settings` lists them and
:func:`cli_options` gives the command line its flags, choices, defaults and help.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from .errors import ConfigError
from .files import read_regular_file

#: a config file is a few kB: anything past this is not one (a device, a wrong path)
MAX_CONFIG_BYTES = 1 << 24

__all__ = [
    "FieldMethod",
    "GeodesicBackend",
    "BoundaryReading",
    "MiddleRule",
    "HeatLibrary",
    "BoundaryConfig",
    "CriticalConfig",
    "FieldConfig",
    "LevelsConfig",
    "CurvesConfig",
    "HeatOptions",
    "ExactOptions",
    "DijkstraOptions",
    "GeodesicConfig",
    "SliceConfig",
    "Setting",
    "CliOption",
    "settings",
    "cli_options",
    "as_enum",
    "solver_options",
]


# ============================================================================ enums
class FieldMethod(str, Enum):
    """Scalar-field variants (paper sec. 2.2 and the comparison fields of sec. 3.2)."""

    CONFORMAL = "conformal"  #: saddle-aware, unit-free, interface-exact (our default)
    PAPER = "paper"  #: the literal eq. 20-23 (stable evaluation), for comparison
    BOTH = "both"  #: d_lo / (d_lo + d_up), no bias
    UPPER = "upper"  #: distance from the upper loops only
    LOWER = "lower"  #: distance from the lower loops only
    PLANAR = "planar"  #: normalised height along the build axis


class GeodesicBackend(str, Enum):
    """Geodesic distance backends (see :mod:`igl_slicer.geodesics`)."""

    HEAT = "heat"
    DIJKSTRA = "dijkstra"
    EXACT = "exact"


class BoundaryReading(str, Enum):
    """What N_b indexes in eq. A1/A3: boundary vertices (authors' code) or whole loops."""

    VERTICES = "vertices"
    LOOPS = "loops"


class MiddleRule(str, Enum):
    """Side of a boundary loop in the middle range of eq. 13-14."""

    PRINTABLE = "printable"  #: lower only where a print can start: leaves upwards, nothing below (our default)
    MATERIAL = "material"  #: the side the surface leaves the loop towards
    GEODESIC = "geodesic"  #: the paper's: the side of the geodesically nearest classified loop


class HeatLibrary(str, Enum):
    """Implementation of the heat method."""

    AUTO = "auto"  #: libigl below ``auto_vertices`` vertices per part, scipy from there on
    SCIPY = "scipy"  #: ours on libigl's intrinsic operators, factored once with SuperLU
    IGL = "igl"  #: libigl's heat_geodesics
    POTPOURRI3D = "potpourri3d"  #: geometry-central's, through potpourri3d


class Placement(str, Enum):
    """Where the curves of a partial layer go between two full layers."""

    AUTO = "auto"  #: distance if the mean edge length is <= h, else field
    DISTANCE = "distance"  #: iso-curves of d_lo / (d_lo + d_up) between the two layers: equal physical spacing
    FIELD = "field"  #: iso-curves of F at equal field steps


class LinearSolver(str, Enum):
    """How the scipy heat method solves its Poisson step."""

    DIRECT = "direct"  #: factored once (fast queries)
    AMG = "amg"  #: AMG-preconditioned CG per query (less memory, slower queries)


# ============================================================================ metadata
def setting(default: Any, help: str, *, unit: str = "", lo: float | None = None, hi: float | None = None,
            lo_open: bool = False, hi_open: bool = False, flag: str | None = None, convert=None):
    """A dataclass field with its help text, unit, allowed range and optional CLI flag."""
    meta = {"help": help, "unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "flag": flag, "convert": convert}
    return dataclasses.field(default=default, metadata=meta)


def section(kind: type, help: str):
    """A dataclass field holding a nested section (built from its defaults)."""
    return dataclasses.field(default_factory=kind, metadata={"help": help, "section": kind})


def _interval(meta: Mapping[str, Any]) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(-inf" if lo is None else ("(" if meta.get("lo_open") else "[") + f"{lo:g}"
    right = "inf)" if hi is None else f"{hi:g}" + (")" if meta.get("hi_open") else "]")
    return f"{left}, {right}"


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _is_real(value: Any) -> bool:
    """A real number: Python's or numpy's scalars, or a 0-d numpy array of them; not a bool."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu":
        return True
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _number(value: Any, key: str, kind: type, meta: Mapping[str, Any]) -> int | float:
    what = "a whole number" if kind is int else "a number"
    if not _is_real(value):
        raise ConfigError(f"{key} must be {what} in {_interval(meta)}, got {value!r}")
    try:
        x = float(value)
    except (OverflowError, ValueError):
        x = math.inf
    if not math.isfinite(x):
        raise ConfigError(f"{key} must be a finite number in {_interval(meta)}, got {value!r}")
    if kind is int:
        if not x.is_integer():
            raise ConfigError(f"{key} must be a whole number in {_interval(meta)}, got {value!r}")
        out: int | float = int(value) if isinstance(value, numbers.Integral) else int(x)
    else:
        out = x
    lo, hi = meta.get("lo"), meta.get("hi")
    below = lo is not None and (x <= lo if meta.get("lo_open") else x < lo)
    above = hi is not None and (x >= hi if meta.get("hi_open") else x > hi)
    if below or above:
        raise ConfigError(f"{key} must lie in {_interval(meta)}, got {value!r}")
    return out


def _bool(value: Any, key: str) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ConfigError(f"{key} must be true or false, got {value!r}")


def as_enum(kind: type[Enum], value: Any, key: str):
    """``value`` (an enum member or its string value) as a member of ``kind``, else ConfigError."""
    if isinstance(value, kind):
        return value
    if isinstance(value, str):
        try:
            return kind(value)
        except ValueError:
            pass
    choices = ", ".join(m.value for m in kind)
    raise ConfigError(f"{key} = {value!r} is not one of: {choices}")


def _axis(value: Any, key: str) -> str | tuple[float, float, float]:
    """``"x"|"y"|"z"`` with an optional sign (normalised, ``"+Z"`` -> ``"z"``) or a 3-tuple of floats."""
    if isinstance(value, str):
        text = value.strip().lower()
        sign = "-" if text.startswith("-") else ""
        name = text[1:] if text[:1] in ("+", "-") else text
        if name in ("x", "y", "z"):
            return sign + name
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = list(value) if not isinstance(value, np.ndarray) else (list(value) if value.ndim == 1 else [])
        if len(items) == 3 and all(_is_real(v) for v in items):
            try:
                vec = tuple(float(v) for v in items)
            except OverflowError:
                vec = (math.inf,) * 3
            if all(math.isfinite(v) for v in vec) and any(v != 0.0 for v in vec):
                return vec  # type: ignore[return-value]
    raise ConfigError(
        f"{key} must be x, y or z with an optional sign (e.g. \"-z\") or a finite non-zero 3-vector "
        f"such as [0, 0, 1], got {value!r}"
    )


def _str_keys(data: Mapping, where: str) -> dict[str, Any]:
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"[{where or 'config'}] has non-string key(s): {', '.join(repr(k) for k in bad[:5])}")
    return dict(data)


# ============================================================================ sections
class _Section:
    """Base of every section: conversion and validation on construction, replace, dict I/O."""

    _key: ClassVar[str] = ""  #: dotted position in the tree, for messages ("levels")
    _shorthand: ClassVar[str | None] = None  #: field a bare (non-table) value sets, if any

    def __new__(cls, *args, **kwargs):
        names = [f.name for f in dataclasses.fields(cls)]
        if len(args) > len(names):
            raise ConfigError(f"{cls.__name__} takes at most {len(names)} settings, got {len(args)} positional")
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise ConfigError(cls._unknown(unknown))
        twice = [n for n in names[: len(args)] if n in kwargs]
        if twice:
            raise ConfigError(f"{', '.join(_join(cls._key, n) for n in twice)} given both by position and by name")
        return super().__new__(cls)

    @classmethod
    def _unknown(cls, names) -> str:
        known = ", ".join(f.name for f in dataclasses.fields(cls)) or "none"
        dotted = ", ".join(_join(cls._key, n) if n.isidentifier() else repr(_join(cls._key, n)) for n in map(str, names))
        return f"unknown setting(s) {dotted}; known in [{cls._key or 'config'}]: {known}"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, self._convert(f, getattr(self, f.name)))
        self._check()

    def _convert(self, f: dataclasses.Field, value: Any) -> Any:
        key = _join(self._key, f.name)
        meta = f.metadata
        kind = meta.get("section")
        if kind is not None:
            if isinstance(value, kind):
                return value
            if isinstance(value, Mapping):
                return kind.from_dict(value)
            if kind._shorthand is not None and not isinstance(value, (list, tuple, dict)):
                return kind(**{kind._shorthand: value})
            raise ConfigError(f"[{key}] must be a table of settings, got {type(value).__name__} {value!r}")
        if meta.get("convert") is not None:
            return meta["convert"](value, key)
        default = f.default
        if isinstance(default, Enum):
            return as_enum(type(default), value, key)
        if isinstance(default, bool):
            return _bool(value, key)
        if isinstance(default, (int, float)):
            return _number(value, key, type(default), meta)
        return value

    def _check(self) -> None:
        """Constraints between fields (none by default)."""

    def validate(self) -> None:
        """Check the values again (construction already did; kept for callers that call it)."""
        self.__post_init__()

    def replace(self, **changes: Any):
        """A copy with fields changed; dotted keys reach into sections.

        ``replace(**{"levels.alpha": 0})``, ``replace(levels=LevelsConfig(alpha=0))``,
        ``replace(levels={"alpha": 0})`` (a table changes only the keys it names) and, where a
        section has a shorthand, ``replace(geodesic="exact")`` (sets ``geodesic.backend``).
        """
        fields = {f.name: f for f in dataclasses.fields(self)}
        top: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {}
        for key, value in changes.items():
            name, dot, rest = key.partition(".")
            if name not in fields:
                raise ConfigError(self._unknown([key]))
            if dot:
                if "section" not in fields[name].metadata:
                    raise ConfigError(f"{_join(self._key, name)} is a setting, not a section: {_join(self._key, key)}")
                nested.setdefault(name, {})[rest] = value
            else:
                top[name] = value
        values: dict[str, Any] = {}
        for name, value in top.items():
            kind = fields[name].metadata.get("section")
            if kind is not None and not isinstance(value, kind):
                current = getattr(self, name)
                if isinstance(value, Mapping):
                    value = current.replace(**_str_keys(value, _join(self._key, name)))
                elif kind._shorthand is not None and not isinstance(value, (list, tuple)):
                    value = current.replace(**{kind._shorthand: value})
            values[name] = value
        for name, sub in nested.items():
            base = values.get(name, getattr(self, name))
            if not isinstance(base, _Section):
                base = self._convert(fields[name], base)
            values[name] = base.replace(**sub)
        return dataclasses.replace(self, **values)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/TOML-ready dict (enums as their values, tuples as lists)."""

        def plain(x):
            if isinstance(x, _Section):
                return x.to_dict()
            if isinstance(x, Enum):
                return x.value
            if isinstance(x, (list, tuple)):
                return [plain(v) for v in x]
            return x

        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        """Build from a (nested) dict such as TOML gives; unknown keys are errors."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"[{cls._key or 'config'}] must be a table of settings, got {type(data).__name__}")
        data = _str_keys(data, cls._key)
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ConfigError(cls._unknown(unknown))
        return cls(**data)


def _loop_ids(value: Any, key: str) -> tuple[int, ...]:
    items = [value] if _is_real(value) else value
    if isinstance(items, np.ndarray) and items.ndim == 1:
        items = list(items)
    try:
        ok = isinstance(items, (list, tuple)) and all(_is_real(v) and float(v).is_integer() for v in items)
    except (OverflowError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(f"{key} must be a list of loop ids (whole numbers), got {value!r}")
    return tuple(int(v) for v in items)


def _file_pair(value: Any, key: str) -> tuple[str, ...]:
    items = list(value) if isinstance(value, (list, tuple)) else None
    if items is None or len(items) not in (0, 2) or not all(isinstance(v, (str, Path)) or v is None for v in items):
        raise ConfigError(f"{key} must be two paths [LOW.json, HIGH.json], got {value!r}")
    return tuple("" if v is None else str(v) for v in items)


@dataclass(frozen=True)
class BoundaryConfig(_Section):
    """Classification of the boundary loops (paper eq. 12-14)."""

    _key: ClassVar[str] = "boundaries"
    delta: float = setting(0.05, "classification tolerance of eq. 13-14, a fraction of the spread of loop heights",
                           lo=0.0, hi=0.5, lo_open=True, hi_open=True)
    middle: MiddleRule = setting(MiddleRule.PRINTABLE, "rule for loops in the middle range: printable (lower only "
                                 "where a print can start: the surface leaves it upwards and nothing lies below it), "
                                 "material (the side the surface leaves the loop towards) or geodesic (the paper's: "
                                 "nearest classified loop)", flag="--middle")
    max_rise_deg: float = setting(45.0, "printable rule: the surface must leave a lower loop within this angle of "
                                  "+axis", unit="deg", lo=0.0, hi=90.0, lo_open=True, hi_open=True)
    max_below_fraction: float = setting(0.05, "printable rule: largest fraction of a lower loop's points with part "
                                        "of the surface directly below them", lo=0.0, hi=1.0, hi_open=True)
    lower_ids: tuple = setting((), "loop ids forced to be lower interfaces (as igl-slicer info shows them)",
                               convert=_loop_ids)
    upper_ids: tuple = setting((), "loop ids forced to be upper interfaces", convert=_loop_ids)
    boundary_files: tuple = setting((), "compas_slicer boundary files [LOW.json, HIGH.json]: JSON lists of vertex "
                                    "indices (\"\" for none; relative to the working directory)",
                                    convert=_file_pair)


@dataclass(frozen=True)
class CriticalConfig(_Section):
    """Critical points of the height field (paper eq. 4-10)."""

    _key: ClassVar[str] = "critical"
    eps_global: float = setting(1e-9, "floor of the adaptive epsilon (eq. 5), relative to the field range", lo=0.0,
                                hi=1.0, hi_open=True)
    cluster_radius_edges: float = setting(1.5, "clustering radius tau of eq. 10", unit="mean edge lengths", lo=0.0,
                                          hi=1e4)
    persistence: float = setting(0.02, "saddle/extremum pairs below this fraction of the field range cancel",
                                 lo=0.0, hi=1.0, hi_open=True)


@dataclass(frozen=True)
class FieldConfig(_Section):
    """The scalar field (paper sec. 2.2)."""

    _key: ClassVar[str] = "field"
    #: both: ranked best by the comparative study with heat geodesics (benchmarks/results/README.md)
    method: FieldMethod = setting(FieldMethod.BOTH, "scalar-field variant", flag="--method")
    n: float = setting(2.0, "exponent of R_k in eq. 20", lo=0.0, hi=64.0)
    reading: BoundaryReading = setting(BoundaryReading.VERTICES, "what N_b indexes in eq. A1/A3")
    memory_budget_mb: float = setting(256.0, "cap for chunked (|V| x |N_b|) distance blocks", unit="MB",
                                      lo=0.0, lo_open=True)
    lift_minima: bool = setting(True, "lift the field's interior minima that are no minima of the height (each "
                                "starts a layer in mid-air); false: the variant's field as defined")


@dataclass(frozen=True)
class LevelsConfig(_Section):
    """The TAGAS level controller (paper sec. 2.3, eq. 26-32)."""

    _key: ClassVar[str] = "levels"
    layer_height_mm: float = setting(15.0, "target layer height h", unit="mm", lo=0.0, lo_open=True, hi=1e4,
                                     flag="--layer-height")  # hi: the slices reader's MAX_LAYER_HEIGHT_MM
    alpha: float = setting(0.5, "controller blend (eq. 31): 0 uniform, 1 purely adaptive", lo=0.0, hi=1.0,
                           flag="--alpha")
    step_min: float = setting(1e-4, "delta_min of eq. 32", unit="field units", lo=0.0, hi=1.0,
                              lo_open=True, hi_open=True)
    step_max: float = setting(0.2, "delta_max of eq. 32", unit="field units", lo=0.0, hi=1.0, lo_open=True)

    def _check(self) -> None:
        if not self.step_min < self.step_max:
            raise ConfigError(f"need 0 < levels.step_min < levels.step_max <= 1, got step_min={self.step_min}, "
                              f"step_max={self.step_max}")


@dataclass(frozen=True)
class CurvesConfig(_Section):
    """Curve extraction and clean-up (paper sec. 2.3, eq. 36-41)."""

    _key: ClassVar[str] = "curves"
    samples: int = setting(200, "points per resampled curve (paper's study: 1800)", lo=4, hi=100_000, flag="--samples")
    savgol_window: int = setting(7, "Savitzky-Golay window w (odd)", unit="points", lo=3, hi=100_001)
    savgol_order: int = setting(2, "Savitzky-Golay polynomial degree p (< savgol_window)", lo=0)
    min_points: int = setting(3, "n_min of eq. 41: shorter curves are dropped", unit="points", lo=2)
    min_length_mm: float = setting(1e-6, "eps_length of eq. 41: shorter curves are dropped", unit="mm", lo=0.0)

    def _check(self) -> None:
        if self.savgol_window % 2 != 1:
            raise ConfigError(f"curves.savgol_window must be odd and >= 3, got {self.savgol_window}")
        if not self.savgol_order < self.savgol_window:
            raise ConfigError(f"curves.savgol_order must be < curves.savgol_window ({self.savgol_window}), "
                              f"got {self.savgol_order}")


@dataclass(frozen=True)
class PartialConfig(_Section):
    """Partial layers between full layers where their gap is too wide (:mod:`igl_slicer.partial`).

    Lengths are in units of the target layer height h (dimensionless).
    """

    _key: ClassVar[str] = "partial"
    enabled: bool = setting(True, "insert partial layers where a gap is too wide (false: the paper's layers)")
    h_max: float = setting(1.5, "a gap wider than h_max * h gets partial layers", unit="h", lo=1.0)
    h_split: float = setting(1.25, "a gap wider than 2^(d-1) h_split h (d >= 2) is halved d times", unit="h",
                             lo=0.0, lo_open=True)
    end_spacing: float = setting(1.2, "a partial piece of depth d runs on until the gap falls to "
                                 "2^(d-1) end_spacing h", unit="h", lo=0.0, lo_open=True)
    min_length: float = setting(1.0, "partial pieces shorter than this are dropped", unit="h", lo=0.0)
    min_spacing: float = setting(0.5, "points of a partial curve closer than this to a full layer are dropped",
                                 unit="h", lo=0.0)
    max_depth: int = setting(3, "most halvings of one gap (2^max_depth - 1 partial levels)", lo=1, hi=8)
    placement: Placement = setting(Placement.AUTO, "where the extra curves go between two full layers")
    cover_max: float = setting(0.7, "hole filling: a vertex farther than this from its gap's curves gets one",
                               unit="h", lo=0.5)
    fill_passes: int = setting(4, "hole-filling passes (one curve per candidate gap and pass); 0 disables it",
                               lo=0, hi=1000)

    def _check(self) -> None:
        if not self.h_max / 2 <= self.h_split <= self.h_max:
            raise ConfigError(f"partial.h_split must lie in [partial.h_max / 2, partial.h_max] = "
                              f"[{self.h_max / 2:g}, {self.h_max:g}], got {self.h_split}")
        if not self.end_spacing <= self.h_split:
            raise ConfigError(f"partial.end_spacing must lie in (0, partial.h_split = {self.h_split:g}], "
                              f"got {self.end_spacing}")
        if not self.min_spacing < self.end_spacing:
            raise ConfigError(f"partial.min_spacing must be < partial.end_spacing ({self.end_spacing:g}), "
                              f"got {self.min_spacing}")
        if not self.cover_max <= self.h_max:
            raise ConfigError(f"partial.cover_max must lie in [0.5, partial.h_max = {self.h_max:g}], "
                              f"got {self.cover_max}")


# --------------------------------------------------------------------------- geodesics
# Options of one backend: one field per keyword of its solver's constructor. Adding an option is
# one line here (the solver takes a keyword of the same name).
@dataclass(frozen=True)
class HeatOptions(_Section):
    """Options of :class:`igl_slicer.geodesics.HeatSolver`."""

    _key: ClassVar[str] = "geodesic.heat"
    # t = t_coef * (mean edge)^2 (Crane et al.: 1); at 1e4 the heat has spread 100 edges: a blur, not a distance
    t_coef: float = setting(1.0, "heat time step", unit="mean squared edge lengths", lo=0.0, lo_open=True, hi=1e4)
    library: HeatLibrary = setting(HeatLibrary.AUTO, "implementation of the heat method")
    intrinsic_delaunay: bool = setting(True, "factor the intrinsic Delaunay Laplacian (robust on poor triangles)")
    linear_solver: LinearSolver = setting(LinearSolver.DIRECT, "scipy heat method: how the Poisson step is solved")
    tol: float = setting(1e-6, "scipy heat method with amg: relative residual of CG", lo=0.0, hi=1.0,
                         lo_open=True, hi_open=True)
    auto_vertices: int = setting(30_000, "library auto: vertices per part from which scipy is used", lo=0)


@dataclass(frozen=True)
class ExactOptions(_Section):
    """Options of :class:`igl_slicer.geodesics.ExactSolver`."""

    _key: ClassVar[str] = "geodesic.exact"
    workers: int = setting(2, "processes for batched queries", lo=1, hi=1024)
    min_parallel_work: int = setting(20_000, "smallest batch (source sets x vertices) sent to the pool", lo=0)
    truncate_fraction: float = setting(0.8, "a truncated query uses the sub-mesh if it keeps at most this "
                                       "fraction of the faces", lo=0.0, hi=1.0)


@dataclass(frozen=True)
class DijkstraOptions(_Section):
    """Options of :class:`igl_slicer.geodesics.DijkstraSolver` (none)."""

    _key: ClassVar[str] = "geodesic.dijkstra"


@dataclass(frozen=True)
class GeodesicConfig(_Section):
    """The geodesic backend and the options of each backend (only the chosen one's are used).

    A bare backend name stands for the section: ``geodesic = "exact"``.
    """

    _key: ClassVar[str] = "geodesic"
    _shorthand: ClassVar[str | None] = "backend"
    backend: GeodesicBackend = setting(GeodesicBackend.HEAT, "geodesic distance backend", flag="--geodesic")
    heat: HeatOptions = section(HeatOptions, "options of the heat backend")
    exact: ExactOptions = section(ExactOptions, "options of the exact backend")
    dijkstra: DijkstraOptions = section(DijkstraOptions, "options of the dijkstra backend")

    @staticmethod
    def option_type(backend: GeodesicBackend | str) -> type[_Section]:
        """The options dataclass of ``backend``."""
        backend = as_enum(GeodesicBackend, backend, "geodesic.backend")
        return _field(GeodesicConfig, backend.value).metadata["section"]

    def options(self) -> dict[str, Any]:
        """Keyword options of the chosen backend: ``make_solver(mesh, backend, **options())``."""
        return getattr(self, self.backend.value).to_dict()


def solver_options(backend: GeodesicBackend | str, options: Mapping[str, Any]) -> dict[str, Any]:
    """Check keyword ``options`` of ``backend`` against its options dataclass; plain values back.

    Only the keys given are returned, so the solvers' own defaults apply to the rest.
    """
    backend = as_enum(GeodesicBackend, backend, "geodesic backend")
    kind = GeodesicConfig.option_type(backend)
    known = [f.name for f in dataclasses.fields(kind)]
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ConfigError(f"unknown option(s) for the {backend.value} backend: {', '.join(unknown)}; "
                          f"known: {', '.join(known) or 'none'}")
    plain = kind(**options).to_dict()
    return {k: plain[k] for k in options}


# --------------------------------------------------------------------------- the tree
@dataclass(frozen=True)
class SliceConfig(_Section):
    """The whole pipeline's configuration."""

    axis: str | tuple[float, float, float] = setting(
        "z", "build axis: x, y, z (optionally signed, -z) or a vector such as [0, 0, 1]", convert=_axis)
    geodesic: GeodesicConfig = section(GeodesicConfig, "geodesic distances (backend and its options)")
    boundaries: BoundaryConfig = section(BoundaryConfig, "boundary-loop classification")
    critical: CriticalConfig = section(CriticalConfig, "critical points")
    field: FieldConfig = section(FieldConfig, "scalar field")
    levels: LevelsConfig = section(LevelsConfig, "level controller")
    curves: CurvesConfig = section(CurvesConfig, "curves")
    partial: PartialConfig = section(PartialConfig, "partial layers in wide gaps")

    def to_toml(self) -> str:
        """The configuration as TOML text; :meth:`from_toml` of it gives an equal configuration."""
        data = self.to_dict()
        lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]

        def table(name: str, values: dict) -> None:
            lines.extend(["", f"[{name}]"])
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in values.items() if not isinstance(v, dict))
            for k, v in values.items():
                if isinstance(v, dict):
                    table(f"{name}.{k}", v)

        for k, v in data.items():
            if isinstance(v, dict):
                table(k, v)
        return "\n".join(lines).lstrip("\n") + "\n"

    @classmethod
    def from_toml(cls, path: str | Path) -> SliceConfig:
        raw = read_regular_file(path, "config", ConfigError, MAX_CONFIG_BYTES)
        if raw.startswith(b"\xef\xbb\xbf"):
            raise ConfigError(f"config file {str(path)!r} starts with a byte-order mark (EF BB BF, as Windows "
                              "Notepad writes), which TOML does not allow: save it as UTF-8 without BOM")
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as err:
            raise ConfigError(f"config file {str(path)!r} is not UTF-8 text (byte {err.start}: {err.reason}); "
                              "TOML files are UTF-8: save it as UTF-8") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {err}") from None
        return cls.from_dict(data)


def as_config(config) -> SliceConfig:
    """``config`` as a :class:`SliceConfig`: ``None`` gives the defaults, a mapping is read as a TOML
    table would be (``{"levels": {"layer_height_mm": 10}}``); anything else is a :class:`ConfigError`."""
    if config is None:
        return SliceConfig()
    if isinstance(config, SliceConfig):
        return config
    if isinstance(config, Mapping):
        return SliceConfig.from_dict(config)
    raise ConfigError(f"config must be a SliceConfig (or a dict of its sections), got {type(config).__name__} "
                      f"{config!r:.60}; build one with SliceConfig(), SliceConfig.from_toml(path) or SliceConfig.from_dict(d)")


def _toml_value(v: Any) -> str:
    """One value of :meth:`SliceConfig.to_dict` in TOML (numbers, words, booleans and lists of them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)  # finite: every setting is checked; Python's repr of a float is valid TOML
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False, allow_nan=False)  # JSON string escapes are TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {v!r} ({type(v).__name__}) as TOML")


# ============================================================================ introspection
def _field(kind: type, name: str) -> dataclasses.Field:
    return next(f for f in dataclasses.fields(kind) if f.name == name)


class Setting(NamedTuple):
    """One leaf of the configuration tree."""

    key: str  #: dotted key, e.g. ``"levels.layer_height_mm"``
    type: type  #: python type of the value (an Enum class for choices)
    default: Any  #: the dataclass default, plain (enum value)
    help: str
    unit: str
    range: str | None  #: allowed interval of a number, e.g. ``"(0, inf)"``
    flag: str | None  #: command-line flag, if any


def settings(kind: type = SliceConfig, prefix: str = "") -> Iterator[Setting]:
    """Every leaf setting under ``kind``, depth first, in declaration order."""
    for f in dataclasses.fields(kind):
        key = _join(prefix, f.name)
        sub = f.metadata.get("section")
        if sub is not None:
            yield from settings(sub, key)
            continue
        default = f.default
        typ = type(default)
        number = isinstance(default, (int, float)) and not isinstance(default, bool)
        plain = default.value if isinstance(default, Enum) else default
        yield Setting(key, typ, plain, f.metadata.get("help", ""), f.metadata.get("unit", ""),
                      _interval(f.metadata) if number else None, f.metadata.get("flag"))


class CliOption(NamedTuple):
    """What the command line needs to declare one option."""

    flag: str  #: ``"--layer-height"``
    key: str  #: dotted config key it sets
    type: type  #: argparse ``type`` (str for choices)
    choices: tuple[str, ...] | None
    default: Any  #: the config default (shown in the help; the parser's own default is None)
    help: str  #: help text with unit, range and default


def cli_options() -> Iterator[CliOption]:
    """The command-line options of ``igl-slicer slice``, derived from the settings' metadata."""
    for s in settings():
        if s.flag is None:
            continue
        choices = tuple(m.value for m in s.type) if issubclass(s.type, Enum) else None
        typ = str if choices else s.type
        unit = f" {s.unit}" if s.unit else ""
        extent = f", in {s.range}" if s.range and s.range != "(-inf, inf)" else ""
        text = f"{s.help}{extent} (default {s.default}{unit})"
        yield CliOption(s.flag, s.key, typ, choices, s.default, text)

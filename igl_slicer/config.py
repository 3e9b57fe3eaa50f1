"""One typed configuration tree with the paper's defaults (sec. 3.3) and units in the names.

Physical lengths are always in millimetres (``*_mm``), whatever the mesh's declared units; the
pipeline converts them with :meth:`igl_slicer.mesh.Mesh.to_units`. Lengths tied to the mesh
resolution are in multiples of the mean edge length (``*_edges``). Everything else is
dimensionless.

``SliceConfig.from_toml(path)`` reads the same tree from TOML::

    geodesic = "heat"
    [levels]
    layer_height_mm = 15.0
    alpha = 0.5
    [field]
    method = "both"
    [partial]
    enabled = true
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from .errors import ConfigError


class FieldMethod(str, Enum):
    """Scalar-field variants (paper sec. 2.2 and the comparison fields of sec. 3.2)."""

    CONFORMAL = "conformal"  #: saddle-aware, unit-free, interface-exact
    PAPER = "paper"  #: the literal eq. 20-23 (stable evaluation), for comparison
    BOTH = "both"  #: d_lo / (d_lo + d_up), no bias (the default: see benchmarks/results/README.md)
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


@dataclass(frozen=True)
class BoundaryConfig:
    delta: float = 0.05  #: classification tolerance of eq. 13-14, in (0, 0.5)
    #: rule for loops in the middle range: "material" (the side the surface leaves the loop towards)
    #: or "geodesic" (the paper's: the side of the geodesically nearest classified loop)
    middle: str = "material"

    def validate(self) -> None:
        _check(0.0 < self.delta < 0.5, f"boundaries.delta must lie in (0, 0.5), got {self.delta}")
        _check(self.middle in ("material", "geodesic"), f"boundaries.middle must be material or geodesic, got {self.middle!r}")


@dataclass(frozen=True)
class CriticalConfig:
    eps_global: float = 1e-9  #: floor of the adaptive epsilon (eq. 5), relative to the field range
    cluster_radius_edges: float = 1.5  #: clustering radius tau of eq. 10, in mean edge lengths
    persistence: float = 0.02  #: saddle/extremum pairs below this fraction of the field range cancel

    def validate(self) -> None:
        _check(self.eps_global >= 0, f"critical.eps_global must be >= 0, got {self.eps_global}")
        _check(self.cluster_radius_edges >= 0, "critical.cluster_radius_edges must be >= 0")
        _check(0 <= self.persistence < 1, "critical.persistence must lie in [0, 1)")


@dataclass(frozen=True)
class FieldConfig:
    method: FieldMethod = FieldMethod.BOTH  #: ranked best by the comparative study (heat)
    n: float = 2.0  #: exponent of R_k in eq. 20
    reading: BoundaryReading = BoundaryReading.VERTICES
    memory_budget_mb: float = 256.0  #: cap for chunked (|V| x |N_b|) distance blocks

    def validate(self) -> None:
        _check(self.n >= 0, f"field.n must be >= 0, got {self.n}")
        _check(self.memory_budget_mb > 0, "field.memory_budget_mb must be > 0")


@dataclass(frozen=True)
class LevelsConfig:
    layer_height_mm: float = 15.0  #: target physical layer height h
    alpha: float = 0.5  #: controller blend (eq. 31): 0 uniform, 1 purely adaptive
    step_min: float = 1e-4  #: delta_min of eq. 32 (normalised field units)
    step_max: float = 0.2  #: delta_max of eq. 32

    def validate(self) -> None:
        _check(self.layer_height_mm > 0, f"levels.layer_height_mm must be > 0, got {self.layer_height_mm}")
        _check(0.0 <= self.alpha <= 1.0, f"levels.alpha must lie in [0, 1], got {self.alpha}")
        _check(0 < self.step_min < self.step_max <= 1, "need 0 < levels.step_min < levels.step_max <= 1")


@dataclass(frozen=True)
class CurvesConfig:
    samples: int = 200  #: points per resampled curve (paper's study: 1800)
    savgol_window: int = 7  #: Savitzky-Golay window w (odd)
    savgol_order: int = 2  #: Savitzky-Golay polynomial degree p
    min_points: int = 3  #: n_min of eq. 41
    min_length_mm: float = 1e-6  #: eps_length of eq. 41

    def validate(self) -> None:
        _check(self.samples >= 4, f"curves.samples must be >= 4, got {self.samples}")
        _check(self.savgol_window >= 3 and self.savgol_window % 2 == 1, "curves.savgol_window must be odd and >= 3")
        _check(0 <= self.savgol_order < self.savgol_window, "curves.savgol_order must be < savgol_window")
        _check(self.min_points >= 2, "curves.min_points must be >= 2")


@dataclass(frozen=True)
class PartialConfig:
    """Partial layers between full layers where their gap is too wide (:mod:`igl_slicer.partial`).

    Lengths are in units of the target layer height h (dimensionless).
    """

    enabled: bool = True  #: insert partial layers (False: the paper's layers only)
    h_max: float = 1.5  #: a gap wider than h_max * h gets partial layers
    h_split: float = 1.25  #: a gap wider than 2^(d-1) h_split h (d >= 2) is halved d times
    end_spacing: float = 1.2  #: a partial piece of depth d runs on until the gap falls to 2^(d-1) end_spacing h
    min_length: float = 1.0  #: pieces shorter than min_length * h are dropped
    min_spacing: float = 0.5  #: points of a partial curve closer than min_spacing * h to a full layer are dropped
    max_depth: int = 3  #: most halvings of one gap (2^max_depth - 1 partial levels)
    #: where the extra curves go: "distance" (iso-curves of d_lo / (d_lo + d_up) between the two
    #: full layers: equal physical spacing), "field" (iso-curves of F at equal field steps) or
    #: "auto" (distance if the mean edge length is <= h, else field)
    placement: str = "auto"
    cover_max: float = 0.7  #: hole filling: a vertex farther than cover_max * h from its gap's curves gets one
    fill_passes: int = 4  #: hole-filling passes (one curve per candidate gap and pass); 0 disables it

    def validate(self) -> None:
        _check(isinstance(self.enabled, bool), f"partial.enabled must be true or false, got {self.enabled!r}")
        _check(self.h_max >= 1.0, f"partial.h_max must be >= 1 (in layer heights), got {self.h_max}")
        _check(self.h_max / 2 <= self.h_split <= self.h_max,
               f"partial.h_split must lie in [h_max / 2, h_max], got {self.h_split}")
        _check(0.0 < self.end_spacing <= self.h_split,
               f"partial.end_spacing must lie in (0, partial.h_split], got {self.end_spacing}")
        _check(self.min_length >= 0, f"partial.min_length must be >= 0, got {self.min_length}")
        _check(0 <= self.min_spacing < self.end_spacing,
               f"partial.min_spacing must lie in [0, end_spacing), got {self.min_spacing}")
        _check(1 <= self.max_depth <= 8, f"partial.max_depth must lie in [1, 8], got {self.max_depth}")
        _check(0.5 <= self.cover_max <= self.h_max, f"partial.cover_max must lie in [0.5, h_max], got {self.cover_max}")
        _check(self.fill_passes >= 0, f"partial.fill_passes must be >= 0, got {self.fill_passes}")
        _check(self.placement in ("auto", "distance", "field"),
               f"partial.placement must be auto, distance or field, got {self.placement!r}")


@dataclass(frozen=True)
class SliceConfig:
    """The whole pipeline's configuration."""

    axis: str | tuple[float, float, float] = "z"  #: build axis
    geodesic: GeodesicBackend = GeodesicBackend.HEAT
    boundaries: BoundaryConfig = dataclasses.field(default_factory=BoundaryConfig)
    critical: CriticalConfig = dataclasses.field(default_factory=CriticalConfig)
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    levels: LevelsConfig = dataclasses.field(default_factory=LevelsConfig)
    curves: CurvesConfig = dataclasses.field(default_factory=CurvesConfig)
    partial: PartialConfig = dataclasses.field(default_factory=PartialConfig)

    def __post_init__(self):
        # accept plain strings for the enums (TOML, CLI)
        object.__setattr__(self, "geodesic", _enum(GeodesicBackend, self.geodesic, "geodesic"))
        for part in (self.boundaries, self.critical, self.field, self.levels, self.curves, self.partial):
            part.validate()

    def replace(self, **changes: Any) -> SliceConfig:
        """A copy with top-level fields or dotted sub-fields changed: ``replace(**{"levels.alpha": 0})``."""
        top: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {}
        for key, value in changes.items():
            if "." in key:
                section, name = key.split(".", 1)
                nested.setdefault(section, {})[name] = value
            else:
                top[key] = value
        for section, values in nested.items():
            top[section] = _build(type(getattr(self, section)), {**dataclasses.asdict(getattr(self, section)), **values}, section)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (enums as their values)."""

        def plain(x):
            if isinstance(x, Enum):
                return x.value
            if isinstance(x, dict):
                return {k: plain(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [plain(v) for v in x]
            return x

        return plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SliceConfig:
        return _build(cls, data, "config")

    @classmethod
    def from_toml(cls, path: str | Path) -> SliceConfig:
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"config file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {err}") from None
        return cls.from_dict(data)


_SECTIONS = {
    "boundaries": BoundaryConfig,
    "critical": CriticalConfig,
    "field": FieldConfig,
    "levels": LevelsConfig,
    "curves": CurvesConfig,
    "partial": PartialConfig,
}
_ENUMS = {"method": FieldMethod, "reading": BoundaryReading, "geodesic": GeodesicBackend}


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _enum(kind: type[Enum], value: Any, name: str):
    try:
        return kind(value.value if isinstance(value, Enum) else value)
    except ValueError:
        choices = ", ".join(m.value for m in kind)
        raise ConfigError(f"{name} = {value!r} is not one of: {choices}") from None


def _build(kind: type, data: dict[str, Any], where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"[{where}] must be a table of settings, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(kind)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"unknown setting(s) in [{where}]: {', '.join(unknown)}; known: {', '.join(names)}")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if kind is SliceConfig and key in _SECTIONS:
            values[key] = value if isinstance(value, _SECTIONS[key]) else _build(_SECTIONS[key], value, key)
        elif key in _ENUMS:
            values[key] = _enum(_ENUMS[key], value, f"{where}.{key}")
        elif key == "axis" and isinstance(value, list):
            values[key] = tuple(float(v) for v in value)
        else:
            default = names[key].default
            if isinstance(default, (int, float)) and not isinstance(default, bool):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(f"{where}.{key} must be a number, got {value!r}")
                if isinstance(default, int) and not float(value).is_integer():
                    raise ConfigError(f"{where}.{key} must be a whole number, got {value!r}")
                value = type(default)(value)
            values[key] = value
    return kind(**values)

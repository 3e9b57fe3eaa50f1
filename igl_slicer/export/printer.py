"""Printer profiles for the G-code writer: a TOML file, validated into a :class:`PrinterProfile`.

The shipped default (``igl_slicer/data/printer_default.toml``) is a generic Marlin printer with a
0.4 mm nozzle; a user profile overrides any of its keys (the rest keep the default's values).
Every key is documented in docs/toolpath_formats.md.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import ConfigError

__all__ = ["PrinterProfile", "default_profile_path", "load_printer"]


def default_profile_path() -> Path:
    return Path(str(resources.files("igl_slicer").joinpath("data", "printer_default.toml")))


@dataclass(frozen=True)
class PrinterProfile:
    """The G-code writer's settings (mm, mm/s, degrees Celsius)."""

    name: str
    nozzle_diameter_mm: float
    filament_diameter_mm: float
    bead_width_mm: float
    flow: float
    max_overhang_deg: float
    bed_center_mm: tuple[float, float]
    z_offset_mm: float
    nozzle_c: float
    bed_c: float
    wait: bool
    fan_percent: float
    fan_from_layer: int
    travel_mm_s: float
    z_mm_s: float
    first_layer_factor: float
    retract_mm: float
    retract_mm_s: float
    retract_min_travel_mm: float
    start: str
    end: str

    @property
    def filament_area_mm2(self) -> float:
        return math.pi * self.filament_diameter_mm ** 2 / 4.0


#: (section, key) -> (field, kind); kind: "pos" > 0, "nonneg" >= 0, "num", "int", "bool", "str", "xy"
_KEYS = {
    ("printer", "name"): ("name", "str"),
    ("printer", "nozzle_diameter_mm"): ("nozzle_diameter_mm", "pos"),
    ("printer", "filament_diameter_mm"): ("filament_diameter_mm", "pos"),
    ("printer", "bead_width_mm"): ("bead_width_mm", "pos"),
    ("printer", "flow"): ("flow", "pos"),
    ("printer", "max_overhang_deg"): ("max_overhang_deg", "pos"),
    ("printer", "bed_center_mm"): ("bed_center_mm", "xy"),
    ("printer", "z_offset_mm"): ("z_offset_mm", "num"),
    ("temperature", "nozzle_c"): ("nozzle_c", "nonneg"),
    ("temperature", "bed_c"): ("bed_c", "nonneg"),
    ("temperature", "wait"): ("wait", "bool"),
    ("fan", "speed_percent"): ("fan_percent", "nonneg"),
    ("fan", "from_layer"): ("fan_from_layer", "int"),
    ("speed", "travel_mm_s"): ("travel_mm_s", "pos"),
    ("speed", "z_mm_s"): ("z_mm_s", "pos"),
    ("speed", "first_layer_factor"): ("first_layer_factor", "pos"),
    ("retraction", "length_mm"): ("retract_mm", "nonneg"),
    ("retraction", "speed_mm_s"): ("retract_mm_s", "pos"),
    ("retraction", "min_travel_mm"): ("retract_min_travel_mm", "nonneg"),
    ("gcode", "start"): ("start", "str"),
    ("gcode", "end"): ("end", "str"),
}


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"printer profile {str(path)!r} is not valid TOML: {err}") from None


def _check(where: str, kind: str, v):
    bad = None
    if kind == "str":
        bad = None if isinstance(v, str) else "a string"
    elif kind == "bool":
        bad = None if isinstance(v, bool) else "true or false"
    elif kind == "int":
        bad = None if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else "an integer >= 0"
    elif kind == "xy":
        ok = isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                         and math.isfinite(x) for x in v)
        bad = None if ok else "two numbers [x, y]"
        if ok:
            return (float(v[0]), float(v[1]))
    else:
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (kind == "num" or (v > 0 if kind == "pos" else v >= 0))
        bad = None if ok else {"pos": "a positive number", "nonneg": "a number >= 0", "num": "a number"}[kind]
        if ok:
            return float(v)
    if bad:
        raise ConfigError(f"printer profile: {where} = {v!r} must be {bad}")
    return v


def load_printer(path: str | Path | None = None) -> PrinterProfile:
    """The default profile, with the keys of the TOML file ``path`` (if given) over it."""
    base = _read(default_profile_path())
    user = _read(Path(path)) if path is not None else {}
    for section, table in user.items():
        if not isinstance(table, dict):
            raise ConfigError(f"printer profile {str(path)!r}: {section!r} must be a [table]")
        for key in table:
            if (section, key) not in _KEYS:
                known = ", ".join(f"{s}.{k}" for s, k in _KEYS)
                raise ConfigError(f"printer profile {str(path)!r}: unknown key {section}.{key}; known keys: {known}")
    values = {}
    for (section, key), (name, kind) in _KEYS.items():
        v = user.get(section, {}).get(key, base.get(section, {}).get(key))
        values[name] = _check(f"{section}.{key}", kind, v)
    return PrinterProfile(**values)

"""Printer profiles for the G-code writer: a TOML file, validated into a :class:`PrinterProfile`.

The shipped default (``igl_slicer/data/printer_default.toml``) is a generic Marlin printer with a
0.4 mm nozzle; a user profile overrides any of its keys (the rest keep the default's values).
Every key is documented in docs/toolpath_formats.md.
"""

from __future__ import annotations

import math
import string
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..config import MAX_CONFIG_BYTES
from ..errors import ConfigError
from ..files import read_regular_file

__all__ = ["PLACEHOLDERS", "PrinterProfile", "default_profile_path", "load_printer", "template_values"]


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
    build_volume_mm: tuple[float, float, float] | None = None

    @property
    def filament_area_mm2(self) -> float:
        return math.pi * self.filament_diameter_mm ** 2 / 4.0


#: (section, key) -> (field, kind, range); kind: "num", "int", "bool", "str", "xy", "xyz?" (optional);
#: range (lo, hi, lo_open) for numbers, in the key's unit. The ranges are plausibility bounds, wide
#: enough for every real machine from desktop to large-format and robotic extrusion, so that a typo
#: or a unit slip (1e9 degrees, a bed centre at 1e308 mm) is an error instead of G-code no machine runs.
_KEYS = {
    ("printer", "name"): ("name", "line", None),  # one line: it is written into a G-code comment
    # 0.1 mm micro nozzles to the 20-60 mm nozzles of 3D concrete printing
    ("printer", "nozzle_diameter_mm"): ("nozzle_diameter_mm", "num", (0.0, 100.0, True)),
    # 1.75, 2.85, 3 mm filament; the bore of a clay or paste cartridge's piston (E in mm of piston
    # travel); a d of 1.1284 mm gives volumetric E, in mm3 (a pump's)
    ("printer", "filament_diameter_mm"): ("filament_diameter_mm", "num", (1.0, 200.0, False)),
    ("printer", "bead_width_mm"): ("bead_width_mm", "num", (0.0, 200.0, True)),
    ("printer", "flow"): ("flow", "num", (0.0, 5.0, True)),
    ("printer", "max_overhang_deg"): ("max_overhang_deg", "num", (0.0, 180.0, True)),
    # machine coordinates: within 100 m of the origin
    ("printer", "bed_center_mm"): ("bed_center_mm", "xy", (-1e5, 1e5, False)),
    ("printer", "z_offset_mm"): ("z_offset_mm", "num", (-1e3, 1e3, False)),
    # optional; when given, every move must lie in [0, x] x [0, y] x [0, z] (machine mm)
    ("printer", "build_volume_mm"): ("build_volume_mm", "xyz?", (0.0, 1e5, True)),
    # hot ends reach about 500 C (PEEK, PEI), heated beds about 200 C
    ("temperature", "nozzle_c"): ("nozzle_c", "num", (0.0, 500.0, False)),
    ("temperature", "bed_c"): ("bed_c", "num", (0.0, 200.0, False)),
    ("temperature", "wait"): ("wait", "bool", None),
    ("fan", "speed_percent"): ("fan_percent", "num", (0.0, 100.0, False)),
    ("fan", "from_layer"): ("fan_from_layer", "int", None),
    # the fastest printers travel at about 1000 mm/s
    ("speed", "travel_mm_s"): ("travel_mm_s", "num", (0.0, 2000.0, True)),
    ("speed", "z_mm_s"): ("z_mm_s", "num", (0.0, 1000.0, True)),
    ("speed", "first_layer_factor"): ("first_layer_factor", "num", (0.0, 5.0, True)),
    ("retraction", "length_mm"): ("retract_mm", "num", (0.0, 50.0, False)),
    ("retraction", "speed_mm_s"): ("retract_mm_s", "num", (0.0, 500.0, True)),
    ("retraction", "min_travel_mm"): ("retract_min_travel_mm", "num", (0.0, 1e5, False)),
    ("gcode", "start"): ("start", "str", None),
    ("gcode", "end"): ("end", "str", None),
}

#: The placeholders of the start and end templates (``str.format``); literal braces are ``{{`` ``}}``.
PLACEHOLDERS = ("bed_c", "nozzle_c", "wait_bed", "wait_nozzle")


def template_values(profile: PrinterProfile) -> dict[str, str]:
    """What the placeholders of ``gcode.start`` / ``gcode.end`` stand for in this profile."""
    return {"bed_c": f"{profile.bed_c:g}", "nozzle_c": f"{profile.nozzle_c:g}",
            "wait_bed": f"M190 S{profile.bed_c:g}" if profile.wait else "",
            "wait_nozzle": f"M109 S{profile.nozzle_c:g}" if profile.wait else ""}


def _read(path: Path) -> dict:
    raw = read_regular_file(path, "printer profile", ConfigError, MAX_CONFIG_BYTES)
    if raw.startswith(b"\xef\xbb\xbf"):
        raise ConfigError(f"printer profile {str(path)!r} starts with a byte-order mark (EF BB BF), which TOML "
                          "does not allow: save it as UTF-8 without BOM")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"printer profile {str(path)!r} is not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"printer profile {str(path)!r} is not UTF-8 text (byte {err.start}: "
                          f"{err.object[err.start:err.start + 1]!r}): save it as UTF-8") from None


def _range_text(r) -> str:
    lo, hi, lo_open = r
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"


def _in_range(x: float, r) -> bool:
    lo, hi, lo_open = r
    return (x > lo if lo_open else x >= lo) and x <= hi


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(where: str, kind: str, rng, v):
    bad = None
    if kind == "str":
        bad = None if isinstance(v, str) else "a string"
    elif kind == "line":
        bad = None if isinstance(v, str) and v.isprintable() else "one line of printable text (no line breaks or control characters)"
    elif kind == "bool":
        bad = None if isinstance(v, bool) else "true or false"
    elif kind == "int":
        bad = None if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else "an integer >= 0"
    elif kind in ("xy", "xyz?"):
        if kind == "xyz?" and v is None:
            return None
        n = 2 if kind == "xy" else 3
        ok = isinstance(v, list) and len(v) == n and all(_number(x) for x in v)
        ok = ok and all(_in_range(x, rng) for x in v)
        if ok:
            return tuple(float(x) for x in v)
        names = "[x, y]" if n == 2 else "[x, y, z]"
        bad = f"{n} numbers {names}, each in {_range_text(rng)}"
    else:
        if _number(v) and _in_range(v, rng):
            return float(v)
        bad = f"a number in {_range_text(rng)}"
    if bad:
        raise ConfigError(f"{where} = {v!r} must be {bad}")
    return v


def _check_template(where: str, text: str, values: dict[str, str]) -> None:
    """Format the template as the writer will, naming an unknown placeholder or a stray brace."""
    allowed = ", ".join("{" + k + "}" for k in PLACEHOLDERS)
    hint = f"allowed placeholders: {allowed}; write a literal brace as {{{{ or }}}}"
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(text) if f is not None]
    except ValueError as err:  # "Single '{' encountered", "Single '}' encountered", ...
        raise ConfigError(f"{where} is not a valid template ({err}); {hint}") from None
    for f in fields:
        if f not in PLACEHOLDERS:  # also "{nozzle_c.__class__}" or "{bed_c[0]}": no attribute or index access
            shown = "{" + f + "}" if f else "{}"
            raise ConfigError(f"{where} has the unknown placeholder {shown}; {hint}")
    try:
        text.format(**values)
    except (KeyError, IndexError, ValueError, AttributeError, TypeError) as err:
        raise ConfigError(f"{where} cannot be filled in ({type(err).__name__}: {err}); "
                          f"{hint}") from None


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
    who = f"printer profile {str(path)!r}" if path is not None else "the default printer profile"
    values = {}
    for (section, key), (name, kind, rng) in _KEYS.items():
        v = user.get(section, {}).get(key, base.get(section, {}).get(key))
        values[name] = _check(f"{who}: {section}.{key}", kind, rng, v)
    profile = PrinterProfile(**values)
    filled = template_values(profile)
    for key in ("start", "end"):
        _check_template(f"{who}: gcode.{key}", getattr(profile, key), filled)
    return profile

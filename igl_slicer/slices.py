"""Slices files: the JSON form of :class:`~igl_slicer.model.Slices` (format ``igl_slicer.slices/1``).

:func:`write_slices` writes a layer set atomically (same layers, same bytes); :func:`read_slices`
reads a file back into the same :class:`~igl_slicer.model.Layer` / :class:`~igl_slicer.model.Curve`
types, checking its structure on the way: every problem is a
:class:`~igl_slicer.errors.SlicesFileError` that names the layer and curve. Files from other
slicers need only ``{"layers": [{"curves": [{"points": [[x, y, z], ...]}, ...]}, ...]}``: normals
default to zero (fill them from the mesh with :func:`igl_slicer.metrics.with_surface_normals`),
``closed`` to "first point equals last", the units to mm and the layer height to ``None`` (give it
when evaluating). The schema shipped in ``igl_slicer/data/slices.schema.json`` describes the
full form.

Precision. Points are written rounded to a decimal quantum of at most 1e-9 of the diagonal of
their bounding box (:func:`point_decimals`: e.g. 6 decimals, 1e-6 mm, for a part 1.1 m across),
normals to :data:`NORMAL_DECIMALS` decimals; every other number is written exactly. The numbers
are the shortest decimals that read back as the rounded values, so reading a file gives exactly
``np.round(points, point_decimals(...))``, within half a quantum of the computed points, and the
same layers give the same bytes. Full double precision (17 digits) would add nothing a printer
resolves and doubles the file size and its writing time.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from itertools import chain
from pathlib import Path

import numpy as np

from .errors import SlicesFileError
from .files import atomic_write_bytes, read_regular_file
from .model import Curve, Layer, Slices, polyline_length

FORMAT = "igl_slicer.slices/1"

#: largest accepted coordinate (as for meshes, igl_slicer.intake.MAX_COORDINATE)
MAX_COORDINATE = 1e15
#: Decimals of the unit normals in a slices file (a quantum of 1e-9).
NORMAL_DECIMALS = 9
#: Points are rounded to 10**-d with the smallest d for which that is <= this fraction of the
#: bounding-box diagonal of all points.
POINT_RELATIVE_PRECISION = 1e-9
#: Largest layer height a slices file may give (mm). A layer is one bead: the largest beads laid
#: by any extrusion process (large-format polymer and concrete printing) are a few cm high, so 10 m
#: is beyond every printer while leaving room for any real one. Larger values (1e6, 1e308) are a
#: corrupt or hand-edited file: travel lifts of 2 h and volumes of h x width overflow or leave the
#: machine. The part's own extent is not known to the reader; :func:`igl_slicer.toolpath.organize`
#: also refuses a layer height larger than the extent of the layers it organises.
MAX_LAYER_HEIGHT_MM = 1e4

__all__ = [
    "FORMAT", "MAX_LAYER_HEIGHT_MM", "NORMAL_DECIMALS", "as_written", "POINT_RELATIVE_PRECISION", "point_decimals", "read_slices", "schema",
    "slices_from_dict", "slices_from_json", "slices_json", "slices_to_dict", "write_slices",
]


def schema() -> dict:
    """The JSON Schema of slices files, shipped with the package."""
    return json.loads(resources.files("igl_slicer").joinpath("data/slices.schema.json").read_text())


def point_decimals(slices: Slices) -> int:
    """Decimals the points of ``slices`` are written with (see the module docstring); 0 to 17."""
    curves = [c.points for layer in slices.layers for c in layer.curves if len(c.points)]
    if not curves:
        return 17
    lo = np.min([P.min(axis=0) for P in curves], axis=0)
    hi = np.max([P.max(axis=0) for P in curves], axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if not (math.isfinite(diag) and diag > 0):
        diag = float(np.abs(np.concatenate(curves)).max()) or 1.0  # a single point: its magnitude
    return int(min(17, max(0, -math.floor(math.log10(POINT_RELATIVE_PRECISION * diag)))))


def slices_to_dict(slices: Slices) -> dict:
    """The JSON-ready dict of a layer set (points and normals rounded: see the module docstring)."""
    d = point_decimals(slices)
    layers = [
        {
            "index": layer.index,
            "level": layer.level,
            "partial": layer.partial,
            "curves": [
                {
                    "closed": c.closed,
                    "component": c.component,
                    "points": np.round(c.points, d).tolist(),
                    "normals": np.round(c.normals, NORMAL_DECIMALS).tolist(),
                    **({"faces": c.faces.tolist()} if c.faces is not None else {}),
                }
                for c in layer.curves
            ],
        }
        for layer in slices.layers
    ]
    return {**_header(slices, d), "layers": layers}


def _header(slices: Slices, d: int) -> dict:
    """Everything of a slices file but its layers (keys whose value is None left out); the summary's
    path length is that of the points as written (``d`` decimals), so a file read and written again
    gives the same bytes."""
    summary = slices.summary()
    summary["path_length"] = float(sum(polyline_length(np.round(c.points, d)) for c in slices.curves))
    out = {
        "format": FORMAT,
        "units": slices.units,
        "method": slices.method,
        "geodesic_backend": slices.geodesic,
        "layer_height": slices.layer_height_mm,
        "axis": list(slices.axis),
        "config": slices.config,
        "mesh": slices.mesh,
        "summary": summary,
    }
    return {k: v for k, v in out.items() if v is not None}


def slices_json(slices: Slices) -> bytes:
    """The bytes of the slices file of ``slices`` (compact JSON, never ``NaN``/``Infinity``).

    The same text as :mod:`json` writes for :func:`slices_to_dict` (compact separators), written
    without the nested lists: the header and the scalars go through :mod:`json`, the point and
    normal arrays through :func:`_rows_json`.
    """
    d = point_decimals(slices)
    try:
        head = json.dumps(_header(slices, d), separators=_COMPACT, allow_nan=False)
        layers = ",".join(_layer_json(layer, d) for layer in slices.layers)
    except ValueError as err:  # a non-finite value: a bug upstream, never written as NaN/Infinity
        raise SlicesFileError(f"the slices hold a non-finite value ({err}); nothing was written") from None
    text = f'{head[:-1]},"layers":[{layers}]}}' if head != "{}" else f'{{"layers":[{layers}]}}'
    return (text + "\n").encode("utf-8")


_COMPACT = (",", ":")
#: printf formats by number of decimals (index 0: ``%r``, the exponent form of tiny values)
_FORMATS = np.array(["%r"] + [f"%.{i}f" for i in range(1, 18)], dtype=object)


def _layer_json(layer: Layer, d: int) -> str:
    """The JSON text of one layer of :func:`slices_to_dict`."""

    def dump(x) -> str:
        return json.dumps(x, allow_nan=False)

    curves = ",".join(
        f'{{"closed":{dump(c.closed)},"component":{dump(c.component)},'
        f'"points":{_rows_json(c.points, d)},"normals":{_rows_json(c.normals, NORMAL_DECIMALS)}'
        + (f',"faces":{json.dumps(c.faces.tolist(), separators=_COMPACT, allow_nan=False)}' if c.faces is not None else "")
        + "}"
        for c in layer.curves
    )
    return f'{{"index":{dump(layer.index)},"level":{dump(layer.level)},"partial":{dump(layer.partial)},"curves":[{curves}]}}'


def _rows_json(A: np.ndarray, d: int) -> str:
    """The compact JSON of ``np.round(A, d).tolist()`` for a 2-D float array, as :mod:`json` writes it, fast.

    Python writes a float as the shortest decimal that reads back as it (``repr``). For
    ``x = np.round(a, d)`` with ``1 <= d`` and ``|x| * 10**d < 1e15`` that decimal is ``k / 10**d``
    (``k`` the rounded integer) with its trailing zeros removed: ``x`` is the double nearest to
    ``k / 10**d``, and any shorter decimal lies at least ``10**-d`` away from it, more than a unit
    in the last place of ``x``. So each number is printed with ``"%.{e}f"``, ``e`` the decimals of
    ``k / 10**d`` without its trailing zeros (at least one: ``3.0``); ``repr`` uses that positional
    form for zero and ``1e-4 <= |x| < 1e16``, and the few non-zero values below 1e-4 are written
    with ``%r``. Other arrays (empty, huge values, ``d = 0``, non-finite values) go through
    :mod:`json` itself.
    """
    X = np.round(A, d)
    mag = np.abs(X)
    if X.ndim != 2 or X.size == 0 or d < 1 or not np.all(mag * 10.0**d < 1e15):
        return json.dumps(X.tolist(), separators=_COMPACT, allow_nan=False)  # also rejects NaN, inf
    k = np.rint(mag * 10.0**d).astype(np.int64)  # exact: the rounding recovers the integer
    decimals = np.full(X.shape, d, dtype=np.int64)
    for _ in range(d - 1):  # strip trailing zeros, keeping one decimal
        zero = (k % 10 == 0) & (decimals > 1)
        if not zero.any():
            break
        k[zero] //= 10
        decimals[zero] -= 1
    decimals[(mag < 1e-4) & (mag > 0)] = 0  # exponent form
    cells = np.empty(X.shape + (2,), dtype=object)
    cells[..., 0] = _FORMATS[decimals]
    cells[..., 1] = ","
    cells[:, -1, 1] = "],["
    cells[-1, -1, 1] = "]]"
    return ("[[" + "".join(cells.ravel().tolist())) % tuple(X.ravel().tolist())


def as_written(slices: Slices) -> Slices:
    """``slices`` as :func:`read_slices` gives them back from their file (numbers at the file's
    precision), so that what is made from a result and from its file agrees to the byte."""
    return slices_from_json(slices_json(slices))


def slices_from_json(data: bytes, where: str = "the slices") -> Slices:
    """The layers of the slices file bytes ``data`` (what :func:`slices_json` wrote)."""
    return slices_from_dict(json.loads(data), where=where)


def write_slices(slices: Slices, path: str | Path) -> Path:
    """Write ``slices`` as a slices file, atomically. Same layers, same bytes."""
    return atomic_write_bytes(path, slices_json(slices))


def read_slices(path: str | Path) -> Slices:
    """Read and check a slices file.

    Raises
    ------
    SlicesFileError
        Missing or unreadable file, invalid JSON, another format, or a layer/curve that is not of
        the documented form (the message names it).
    """
    path = Path(path)
    raw = read_regular_file(path, "slices", SlicesFileError)
    try:
        text = raw.decode("utf-8")
        data = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise SlicesFileError(f"slices file {str(path)!r} is not valid JSON ({err}); was it truncated?") from None
    except RecursionError:
        raise SlicesFileError(f"slices file {str(path)!r} is nested too deeply to be a slices file") from None
    return slices_from_dict(data, where=repr(str(path)))


def _reject_constant(name: str):
    raise SlicesFileError(f"the slices file contains {name}, which is not a number in JSON; write finite values")


def slices_from_dict(data, where: str = "the slices") -> Slices:
    """:class:`~igl_slicer.model.Slices` from a parsed slices file (see the module docstring)."""
    if not isinstance(data, dict):
        raise SlicesFileError(f"{where} is a JSON {type(data).__name__}, expected an object with 'layers'")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise SlicesFileError(f"{where} has format {fmt!r}, expected {FORMAT!r}: write it with igl-slicer slice")
    if "layers" not in data:
        raise SlicesFileError(f"{where} lacks the required key 'layers'")
    if _is_compas_slicer(data):
        data = _from_compas_slicer(data, where)
    layers = data["layers"]
    if not isinstance(layers, list):
        raise SlicesFileError(f"{where}: 'layers' is a {type(layers).__name__}, expected a list of layers")
    units = data.get("units", "mm")
    if not isinstance(units, str):
        raise SlicesFileError(f"{where}: 'units' must be a string such as \"mm\", got {units!r}")
    h = data.get("layer_height")
    if h is not None and not (_is_number(h) and h > 0):
        raise SlicesFileError(f"{where}: 'layer_height' must be a positive number of mm, got {h!r}")
    if h is not None and h > MAX_LAYER_HEIGHT_MM:
        raise SlicesFileError(f"{where}: 'layer_height' = {h!r} mm is implausible (a layer is one bead; at most "
                              f"{MAX_LAYER_HEIGHT_MM:g} mm = 10 m is accepted): the file is corrupt or was written in "
                              f"other units; fix its layer_height (always mm) or write it again with igl-slicer slice")
    axis = data.get("axis", [0.0, 0.0, 1.0])
    if not (isinstance(axis, list) and len(axis) == 3 and all(_is_number(a) for a in axis) and any(axis)):
        raise SlicesFileError(f"{where}: 'axis' must be a non-zero [x, y, z], got {axis!r}")
    out = []
    for k, layer in enumerate(layers):
        out.append(_layer(layer, k, where))
    if is_igl_slicer_file(data):  # written by igl-slicer slice: it must follow the shipped schema in full
        problem = schema_problem(data, vectors_checked=True)
        if problem is not None:
            raise SlicesFileError(f"{where} does not follow the {FORMAT} schema: {problem}")
    mesh = data.get("mesh")
    return Slices(
        layers=tuple(out),
        units=units,
        layer_height_mm=float(h) if h is not None else math.nan,
        axis=tuple(float(a) for a in axis),
        method=data.get("method"),
        geodesic=data.get("geodesic_backend"),
        config=data.get("config") if isinstance(data.get("config"), dict) else None,
        mesh=mesh if isinstance(mesh, dict) else None,
    )


def _is_compas_slicer(data: dict) -> bool:
    """compas_slicer's ``to_json`` / ``to_data``: ``layers`` a dict of layers keyed "0", "1"...,
    each with ``paths``, a dict of paths with ``points`` (a dict of [x, y, z] keyed "0", "1"...)
    and ``is_closed``."""
    layers = data.get("layers")
    return isinstance(layers, dict) and bool(layers) and all(isinstance(v, dict) and "paths" in v for v in layers.values())


def _from_compas_slicer(data: dict, where: str) -> dict:
    """A compas_slicer file in this module's form: layers in key order, each path one curve
    (``closed`` from ``is_closed``), ``layer_height`` kept; its ``mesh`` (compas mesh data, not a
    mesh record) is dropped, so the pairing check relies on the geometry."""

    def ordered(table, what: str) -> list:
        if isinstance(table, list):
            return table
        if not isinstance(table, dict):
            raise SlicesFileError(f"{where}: compas_slicer {what}s must be an object keyed 0, 1, 2..., "
                                  f"got {type(table).__name__}")
        try:
            keys = sorted(table, key=int)
        except (TypeError, ValueError):
            raise SlicesFileError(f"{where}: compas_slicer {what} keys must be 0, 1, 2..., got "
                                  f"{list(table)[:5]}") from None
        return [table[k] for k in keys]

    layers = []
    for k, layer in enumerate(ordered(data["layers"], "layer")):
        curves = []
        for j, path in enumerate(ordered(layer["paths"], "path")):
            if not isinstance(path, dict) or "points" not in path:
                raise SlicesFileError(f"{where}, layer {k}, path {j}: a compas_slicer path needs 'points'")
            closed = path.get("is_closed")
            curves.append({"points": ordered(path["points"], "point"),
                           **({"closed": closed} if isinstance(closed, bool) else {})})
        layers.append({"curves": curves})
    out = {"layers": layers}
    if "layer_height" in data:
        out["layer_height"] = data["layer_height"]
    return out


def _layer(layer, k: int, where: str) -> Layer:
    at = f"{where}, layer {k}"
    if isinstance(layer, list):  # a bare list of curves
        layer = {"curves": layer}
    if not isinstance(layer, dict):
        raise SlicesFileError(f"{at} is a JSON {type(layer).__name__}, expected an object with 'curves'")
    curves = layer.get("curves")
    if not isinstance(curves, list):
        raise SlicesFileError(f"{at} has no list 'curves' (got {type(curves).__name__}); every layer needs its curves")
    level = layer.get("level", math.nan)
    if "level" in layer and not _is_number(level):
        raise SlicesFileError(f"{at}: 'level' must be a number, got {level!r}")
    partial = layer.get("partial", False)
    if not isinstance(partial, bool):
        raise SlicesFileError(f"{at}: 'partial' must be true or false, got {partial!r}")
    return Layer(k, float(level), tuple(_curve(c, f"{at}, curve {j}") for j, c in enumerate(curves)), partial)


def _curve(curve, at: str) -> Curve:
    if isinstance(curve, list):  # a bare list of points
        curve = {"points": curve}
    if not isinstance(curve, dict):
        raise SlicesFileError(f"{at} is a JSON {type(curve).__name__}, expected an object with 'points'")
    if "points" not in curve:
        raise SlicesFileError(f"{at} has no 'points'")
    P = _vec3(curve["points"], at, "points")
    if len(P) >= 2 and not np.any(P != P[0]):
        raise SlicesFileError(f"{at}: all its {len(P)} points are the same point {P[0].tolist()}, a curve of no "
                              "length; drop it or give its points")
    N = _vec3(curve["normals"], at, "normals") if curve.get("normals") is not None else None
    if N is not None and N.shape != P.shape:
        raise SlicesFileError(f"{at} has {len(N)} normals for {len(P)} points; give one normal per point")
    closed = curve.get("closed")
    if closed is not None and not isinstance(closed, bool):
        raise SlicesFileError(f"{at}: 'closed' must be true or false, got {closed!r}")
    faces = curve.get("faces")
    if faces is not None:
        ok = isinstance(faces, list) and set(map(type, faces)) <= {int} and (not faces or min(faces) >= 0)
        ok = ok or isinstance(faces, list) and all(isinstance(f, int) and not isinstance(f, bool) and f >= 0 for f in faces)
        if not ok:
            raise SlicesFileError(f"{at}: 'faces' must be a list of non-negative face indices")
        if len(faces) != len(P):
            faces = None  # the face list belongs to a different resampling: drop it rather than lie
    component = curve.get("component", 0)
    if not (isinstance(component, int) and not isinstance(component, bool)):
        raise SlicesFileError(f"{at}: 'component' must be an integer, got {component!r}")
    try:
        return Curve.from_points(P, N, closed, faces=faces, component=component)
    except SlicesFileError as err:
        raise SlicesFileError(f"{at}: {err}") from None


def _vec3(value, at: str, name: str) -> np.ndarray:
    if not isinstance(value, list):
        raise SlicesFileError(f"{at}: '{name}' must be a list of [x, y, z] triples")
    rows_ok = set(map(type, value)) <= {list} and set(map(len, value)) <= {3}  # C speed; else per row
    if not (rows_ok or all(isinstance(p, list) and len(p) == 3 for p in value)):
        raise SlicesFileError(f"{at}: '{name}' must be a list of [x, y, z] triples")
    A = None
    if set(map(type, chain.from_iterable(value))) <= {float, int}:  # the common case, checked at C speed
        with np.errstate(over="ignore"):
            try:
                A = np.asarray(value, dtype=np.float64).reshape(-1, 3)
            except OverflowError:
                A = None
        if A is not None and not np.isfinite(A).all():
            A = None  # NaN, inf or overflow: the per-entry check below says which message
    if A is None:
        if not all(_is_number(x) for p in value for x in p):
            raise SlicesFileError(f"{at}: '{name}' has entries that are not numbers (strings, null or booleans)")
        A = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    if len(A) < 2:
        raise SlicesFileError(f"{at}: '{name}' has {len(A)} point(s); a curve needs at least 2")
    if not np.isfinite(A).all():
        raise SlicesFileError(f"{at}: '{name}' has non-finite values")
    if np.abs(A).max() > MAX_COORDINATE:
        raise SlicesFileError(f"{at}: '{name}' has values beyond {MAX_COORDINATE:g}, where lengths overflow or "
                              "lose all precision; check the units")
    return A


# ====================================================================== schema check
def is_igl_slicer_file(data: dict) -> bool:
    """A file written by igl_slicer: it declares ``format`` and carries the writer's record of the
    run (``config`` or ``mesh``). Such a file is checked against the shipped schema in full; other
    files (from other slicers, or assembled by hand with only some of the keys) need only the
    structure described in the module docstring."""
    return "format" in data and ("config" in data or "mesh" in data)


def schema_problem(data, spec: dict | None = None, *, vectors_checked: bool = False) -> str | None:
    """The first way ``data`` breaks the shipped schema (``'layers[2].curves[0].closed: ...'``), or None.

    A small validator for the keywords the schema uses (``type``, ``const``, ``enum``,
    ``required``, ``properties``, ``items``, ``minItems``, ``maxItems``, ``minimum``,
    ``maximum``, ``exclusiveMinimum``, local ``$ref``), so reading needs no ``jsonschema``
    (a test checks that both accept the same files). Runs on :func:`is_igl_slicer_file` files.
    ``vectors_checked``: the arrays of number triples (points, normals) were checked already (the
    reader does, with the same rule), so they are not walked again.
    """
    root = schema() if spec is None else spec
    return _check(data, root, root, "", vectors_checked)


_TYPES = {
    "object": lambda x: isinstance(x, dict),
    "array": lambda x: isinstance(x, list),
    "string": lambda x: isinstance(x, str),
    "boolean": lambda x: isinstance(x, bool),
    "integer": lambda x: (isinstance(x, int) and not isinstance(x, bool)) or (isinstance(x, float) and x.is_integer()),
    "number": lambda x: isinstance(x, (int, float)) and not isinstance(x, bool),
}
_KNOWN = {"type", "const", "enum", "required", "properties", "items", "minItems", "maxItems", "minimum", "maximum",
          "exclusiveMinimum", "$ref", "description", "title", "$schema", "$id", "$defs"}


def _check(x, spec: dict, root: dict, at: str, trusted: bool = False) -> str | None:
    here = at or "the file"
    unknown = set(spec) - _KNOWN
    if unknown:  # the schema grew a keyword this validator does not know: say so, never pass silently
        raise RuntimeError(f"slices schema keyword(s) {sorted(unknown)} are not checked by slices.schema_problem")
    if "$ref" in spec:
        ref = spec["$ref"]
        node = root
        for part in ref.lstrip("#/").split("/"):
            node = node[part]
        return _check(x, node, root, at, trusted)
    t = spec.get("type")
    if t is not None and not _TYPES[t](x):
        return f"{here}: expected {t}, got {type(x).__name__} {_short(x)}"
    if "const" in spec and x != spec["const"]:
        return f"{here}: must be {spec['const']!r}, got {_short(x)}"
    if "enum" in spec and x not in spec["enum"]:
        return f"{here}: must be one of {', '.join(map(str, spec['enum']))}, got {_short(x)}"
    if _TYPES["number"](x):
        if "minimum" in spec and x < spec["minimum"]:
            return f"{here}: must be >= {spec['minimum']}, got {x!r}"
        if "maximum" in spec and x > spec["maximum"]:
            return f"{here}: must be <= {spec['maximum']}, got {x!r}"
        if "exclusiveMinimum" in spec and x <= spec["exclusiveMinimum"]:
            return f"{here}: must be > {spec['exclusiveMinimum']}, got {x!r}"
    if isinstance(x, dict):
        for key in spec.get("required", ()):
            if key not in x:
                return f"{here}: lacks the required key {key!r}"
        for key, sub in spec.get("properties", {}).items():
            if key in x:
                problem = _check(x[key], sub, root, f"{at}.{key}" if at else key, trusted)
                if problem is not None:
                    return problem
    if isinstance(x, list):
        if "minItems" in spec and len(x) < spec["minItems"]:
            return f"{here}: needs at least {spec['minItems']} items, has {len(x)}"
        if "maxItems" in spec and len(x) > spec["maxItems"]:
            return f"{here}: takes at most {spec['maxItems']} items, has {len(x)}"
        items = spec.get("items")
        if items is not None and _is_number_vector(items) and (trusted or _all_number_vectors(x, items)):
            return None  # fast path for the points and normals (most of a file): all fine
        if items is not None:
            for i, item in enumerate(x):
                problem = _check(item, items, root, f"{at}[{i}]", trusted)
                if problem is not None:
                    return problem
    return None


def _is_number_vector(spec: dict) -> bool:
    """``spec`` is an array of plain numbers with only length bounds (a point)."""
    return (spec.get("type") == "array" and spec.get("items") == {"type": "number"}
            and set(spec) <= {"type", "items", "minItems", "maxItems", "description"})


def _all_number_vectors(x: list, spec: dict) -> bool:
    lo, hi = spec.get("minItems", 0), spec.get("maxItems", float("inf"))
    number = _TYPES["number"]
    return all(isinstance(p, list) and lo <= len(p) <= hi and all(number(v) for v in p) for p in x)


def _short(x) -> str:
    text = repr(x) if not isinstance(x, (dict, list)) else type(x).__name__
    return text if len(text) <= 40 else text[:37] + "..."


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

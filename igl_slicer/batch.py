"""Slice many parts at once: the segments of a beam, a design study's sweep, on this machine or a cluster.

:func:`slice_many` runs one task per (variant, part) on :mod:`dask.distributed`: by default a
:class:`~distributed.LocalCluster` of worker *processes* on this machine (one thread each, bound to
127.0.0.1), or the workers of an existing scheduler (``scheduler="tcp://host:8786"``) - the same
code. Each task loads its part, slices it, evaluates it and writes the part's outputs together
(:class:`igl_slicer.files.OutputSet`: the slices JSON, the exports asked for and a stamp), and sends
back a small record (counts and the main metrics); the layers never travel over the wire.

Output layout::

    DIR/summary.csv, DIR/summary.json         one row per (variant, part), written atomically together
    DIR/<variant>/<part>/<part>.json           slices (igl_slicer.slices/1), same bytes as ``igl-slicer slice``
    DIR/<variant>/<part>/<part>.<suffix>       each export, e.g. <part>.printpoints.csv
    DIR/<variant>/<part>/<part>.stamp.json     what the outputs were made from, and the part's record

``<variant>`` names the swept values in the sweep's order (``h10_both`` for
``{"levels.layer_height_mm": 10, "field.method": "both"}``; ``igl-slicer batch`` sweeps in its
options' order, giving ``both_h10``); distinct combinations must get distinct names (else a
ConfigError before anything runs). Without a sweep the part folders sit directly in ``DIR``.
Each part has its own folder because an output set, its journal and
:func:`~igl_slicer.files.recover` work per folder: recovering one
part's folder never touches another task's temporary files (on a cluster, process ids of other
hosts mean nothing to the local liveness check).

Skip rule: before scheduling, the part folder is recovered (an interrupted commit rolls forward)
and its stamp read. A part is *reused* (not sliced again) when the stamp's key equals the key of
this run and every output the stamp lists exists with its recorded size. The key hashes the
configuration of the part (after segment overrides and sweep values), the units and intake options,
the input file's resolved path, size and modification time (ns), the list of exports and the
igl_slicer version; so changing the config, the input, the exports or the slicer re-runs the part.
The stamp is committed in the same output set as the outputs, so a worker killed mid-part leaves the
old set (old stamp, old outputs) or the new one. Outputs of the old set that the new one lacks are
removed right after the commit (and, if that was interrupted, by the next run: they are the files
the stamp does not list). Failed parts write nothing, lose their previous set (made from other
inputs, else the part would have been reused) and are tried again on the next run.

Failures stay isolated: a bad part's task catches its exception (a
:class:`~igl_slicer.errors.SlicerInputError` is a clean failure with its message; any other
exception is recorded with its type) and the other parts finish. A lost worker (killed, out of
memory) is retried by dask on another worker; if it keeps dying the part is recorded as failed
(``KilledWorker``).

Exports are a list of ``(suffix, writer)`` with ``writer(slices, mesh) -> bytes``: :data:`EXPORTS`
names the built-in ones; adding a format is one line there.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import os
import re
import socket
import signal
import stat
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import product
from pathlib import Path
from typing import Any

import dask
import numpy as np
from distributed import Client, LocalCluster, as_completed
from scipy.optimize import linear_sum_assignment

from . import __version__
from .config import SliceConfig
from .errors import ConfigError, OutputPathError, SlicerInputError
from .toolpath.gcode import gcode_text
from .toolpath.organize import Toolpath, organize
from .toolpath.printpoints import printpoints_json
from .toolpath.robot import robot_csv
from .files import OutputSet, _kind, check_writable, read_regular_file, recover
from .intake import load_mesh
from .mesh import Mesh, mm_per_unit
from .metrics import polyline_distance
from .model import Curve, Slices
from .slicer import Slicer
from .slices import as_written, slices_json

log = logging.getLogger(__name__)

__all__ = [
    "EXPORTS",
    "SUMMARY_COLUMNS",
    "BatchSummary",
    "Manifest",
    "Part",
    "as_parts",
    "check_joints",
    "read_manifest",
    "slice_many",
    "variant_label",
]

STAMP_FORMAT = "igl_slicer.batch-stamp/1"
SUMMARY_FORMAT = "igl_slicer.batch/1"

#: A writer of one export: ``writer(slices, mesh) -> bytes``.
ExportWriter = Callable[[Slices, Mesh], bytes]


@lru_cache(maxsize=1)
def _toolpath(slices: Slices, mesh: Mesh) -> Toolpath:
    """The default toolpath of a part, organised once for all its exports (keyed by identity)."""
    return organize(slices, mesh)


def printpoints_bytes(slices: Slices, mesh: Mesh) -> bytes:
    """The compas_slicer print points JSON of ``igl-slicer slice --printpoints`` (same bytes)."""
    return (printpoints_json(_toolpath(slices, mesh)) + "\n").encode()


def gcode_bytes(slices: Slices, mesh: Mesh) -> bytes:
    """The G-code of ``igl-slicer slice --gcode`` with the shipped printer profile (same bytes)."""
    return gcode_text(_toolpath(slices, mesh)).encode()


def robot_csv_bytes(slices: Slices, mesh: Mesh) -> bytes:
    """The robot CSV of ``igl-slicer slice --robot-csv`` in mm (same bytes)."""
    return robot_csv(_toolpath(slices, mesh)).encode()


#: Built-in exports by name: ``name -> (file suffix, writer(slices, mesh) -> bytes)``.
EXPORTS: dict[str, tuple[str, ExportWriter]] = {
    "printpoints": ("printpoints.json", printpoints_bytes),
    "gcode": ("gcode", gcode_bytes),
    "robot": ("robot.csv", robot_csv_bytes),
}

#: The columns of ``summary.csv`` (``summary.json`` has the same rows, plus the joints).
SUMMARY_COLUMNS = (
    "variant", "part", "status", "error_type", "error", "reused", "path", "units",
    "vertices", "faces", "genus", "loops", "lower_loops", "upper_loops", "saddles",
    "layers", "partial_layers", "curves", "open_curves",
    "conformance", "h_eff_rel_in_band", "h_eff_rel_median", "coverage_max_mm", "coverage_max_rel",
    "path_length_mm", "layer_height_mm", "method", "time_s", "slice_s", "cpu_s", "worker",
)


# ============================================================================ parts and manifests
@dataclass(frozen=True)
class Part:
    """One part of a batch.

    Attributes
    ----------
    path : Path
        The mesh file (OBJ/STL/PLY/OFF/NPZ), made absolute; on a cluster, a path every worker can read.
    units : str
        Units of its coordinates.
    name : str
        Name of its output folder and files; default the file name without its suffix.
    config : dict
        Settings of this part over the batch's configuration (a nested table or dotted keys, as
        :meth:`SliceConfig.replace` takes them); sweep values still win.
    keep_largest : bool
        Keep the largest connected component (as ``--keep-largest``).
    weld_tolerance : float, optional
        Merge vertices closer than this, in ``units`` (as ``--weld-tolerance``); None: exact
        duplicates only.
    """

    path: Path
    units: str = "mm"
    name: str = ""
    config: Mapping[str, Any] = field(default_factory=dict)
    keep_largest: bool = False
    weld_tolerance: float | None = None

    def __post_init__(self):
        if isinstance(self.path, bool) or not isinstance(self.path, (str, os.PathLike)) or str(self.path) == "":
            raise ConfigError(f"a part's path must be a file path (a string), got {self.path!r} "
                              f"({type(self.path).__name__})")
        if not isinstance(self.name, str):
            raise ConfigError(f"{self.path}: a part's name must be a string such as \"s01\", got {self.name!r} "
                              f"({type(self.name).__name__})")
        object.__setattr__(self, "path", Path(os.path.abspath(self.path)))  # workers have another cwd
        if not self.name:
            object.__setattr__(self, "name", self.path.stem)
        if not isinstance(self.units, str):
            raise ConfigError(f"{self.path}: units must be a string such as \"mm\", got {self.units!r}")
        mm_per_unit(self.units)  # a ConfigError-like error for unknown units, early
        _check_name(self.name, self.path)
        if not isinstance(self.config, Mapping):
            raise ConfigError(f"part {self.name!r}: config must be a table of settings, got {type(self.config).__name__}")
        if not isinstance(self.keep_largest, bool):
            raise ConfigError(f"part {self.name!r}: keep_largest must be true or false, got {self.keep_largest!r}")
        tol = self.weld_tolerance
        if tol is not None and not (isinstance(tol, (int, float)) and not isinstance(tol, bool)
                                    and math.isfinite(tol) and tol >= 0):
            raise ConfigError(f"part {self.name!r}: weld_tolerance must be a finite distance >= 0 in its units, "
                              f"got {tol!r}")


_NAME = r"[A-Za-z0-9_][A-Za-z0-9_.+=-]*"


def _check_name(name: str, path) -> None:
    if not re.fullmatch(_NAME, name or ""):
        fixed = re.sub(r"[^A-Za-z0-9_.+=-]", "_", name or "").lstrip(".-") or "part"
        raise ConfigError(f"part name {name!r} (of {path}) cannot name an output folder: use letters, digits and "
                          f"_ . + = - (not starting with . or -); rename the file (e.g. to "
                          f"{fixed}{Path(path).suffix}), or list it in a manifest (--manifest beam.toml) with "
                          f"name = \"{fixed}\" in its [[segment]] (in Python: Part(path, name={fixed!r}))")


@dataclass(frozen=True)
class Manifest:
    """A beam: its segments in order (bottom to top), and optional study settings.

    See :func:`read_manifest` for the TOML form.
    """

    parts: tuple[Part, ...]
    name: str = ""
    config_path: Path | None = None
    sweep: Mapping[str, tuple] = field(default_factory=dict)
    joint_tolerance_mm: float | None = None
    path: Path | None = None


_MANIFEST_KEYS = {"name", "units", "config", "sweep", "joint_tolerance_mm", "segment"}
_SEGMENT_KEYS = {"path", "name", "units", "config", "keep_largest", "weld_tolerance"}

#: A manifest lists segments and a few settings: anything larger is not one (a wrong path, a data file).
MAX_MANIFEST_BYTES = 16 * 2**20


def read_manifest(path) -> Manifest:
    """Read a beam manifest (TOML).

    ::

        name = "beam-A"                 # optional
        units = "mm"                    # default units of the segments (default mm)
        config = "study.toml"           # optional configuration file (relative to this file)
        joint_tolerance_mm = 0.5        # optional: check the joints with this tolerance

        [sweep]                         # optional: every combination is run
        "levels.layer_height_mm" = [10, 15, 20]
        "field.method" = ["both", "conformal"]

        [[segment]]                     # in order, bottom to top
        path = "seg01.obj"              # relative to this file
        [[segment]]
        path = "seg02.stl"
        name = "s02"                    # optional (default the file stem)
        units = "m"                     # optional
        keep_largest = true             # optional
        weld_tolerance = 0.01           # optional, in the segment's units
        config = { curves = { samples = 400 } }   # optional overrides of this segment

    Raises
    ------
    ConfigError
        Not a regular file (a FIFO, a device) or larger than :data:`MAX_MANIFEST_BYTES`,
        unreadable or invalid TOML, unknown keys, keys of the wrong type, no segments, duplicate names.
    """
    path = Path(path)
    try:  # a FIFO would block forever and /dev/zero never ends: regular files only, and small ones
        raw = read_regular_file(path, "manifest", ConfigError, max_bytes=MAX_MANIFEST_BYTES)
    except ConfigError as err:
        raise ConfigError(f"manifest {err}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ConfigError(f"manifest {str(path)!r} is not UTF-8 text (byte {err.start}: {err.reason}); "
                          "TOML files are UTF-8: save it as UTF-8") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"manifest {str(path)!r} is not valid TOML: {err}") from None
    where = f"manifest {str(path)!r}"
    unknown = sorted(set(data) - _MANIFEST_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(_MANIFEST_KEYS))}")
    home = Path(os.path.abspath(path)).parent  # relative paths in it name files next to it, whatever the cwd later
    units = data.get("units", "mm")
    segments = data.get("segment")
    if not isinstance(segments, list) or not segments:
        raise ConfigError(f"{where} lists no segments; add [[segment]] tables with a path each")
    parts = []
    for i, seg in enumerate(segments):
        at = f"{where}, segment {i + 1}"
        if not isinstance(seg, dict) or "path" not in seg:
            raise ConfigError(f"{at} has no path")
        bad = sorted(set(seg) - _SEGMENT_KEYS)
        if bad:
            raise ConfigError(f"{at}: unknown key(s) {', '.join(bad)}; known: {', '.join(sorted(_SEGMENT_KEYS))}")
        for key in ("path", "name"):
            if key in seg and not isinstance(seg[key], str):
                example = "seg01.obj" if key == "path" else "seg01"
                raise ConfigError(f"{at}: {key} must be a string (in quotes), got {seg[key]!r} "
                                  f"({type(seg[key]).__name__}); e.g. {key} = \"{example}\"")
        if not seg["path"]:
            raise ConfigError(f"{at}: path is empty; give the mesh file, relative to the manifest")
        p = Path(seg["path"])
        try:
            parts.append(Part(p if p.is_absolute() else home / p, seg.get("units", units), seg.get("name", ""),
                              seg.get("config", {}), seg.get("keep_largest", False), seg.get("weld_tolerance")))
        except ConfigError as err:
            raise ConfigError(f"{at}: {err}") from None
    cfg = data.get("config")
    if cfg is not None and not isinstance(cfg, str):
        raise ConfigError(f"{where}: config must be the path of a configuration TOML file, got {type(cfg).__name__}")
    cfg_path = None if cfg is None else (Path(cfg) if Path(cfg).is_absolute() else home / cfg)
    tol = _joint_tolerance(data.get("joint_tolerance_mm"), f"{where}: joint_tolerance_mm")
    sweep = _flat_sweep(data.get("sweep", {}), where)
    return Manifest(tuple(as_parts(parts)), str(data.get("name", path.stem)), cfg_path, sweep, tol, path)


def _joint_tolerance(tol, what: str) -> float | None:
    """``tol`` (None or a positive finite number of mm), else a ConfigError naming ``what``."""
    if tol is not None and not (isinstance(tol, (int, float)) and not isinstance(tol, bool)
                                and math.isfinite(tol) and tol > 0):
        raise ConfigError(f"{what} must be a positive finite number of mm (e.g. 0.5), got {tol!r}")
    return None if tol is None else float(tol)


def _flat_sweep(table, where: str, prefix: str = "") -> dict[str, tuple]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: [sweep] must be a table of setting = [values]")
    out: dict[str, tuple] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flat_sweep(v, where, key + "."))
        else:
            vals = tuple(v) if isinstance(v, (list, tuple)) else (v,)
            if not vals:
                raise ConfigError(f"{where}: sweep of {key} has no values")
            out[key] = vals
    return out


def as_parts(parts) -> list[Part]:
    """Normalise ``parts``: a :class:`Manifest`, or items that are paths, ``(path, units)`` pairs,
    :class:`Part` objects or dicts of Part fields. Names must be unique."""
    if isinstance(parts, Manifest):
        return list(parts.parts)
    if isinstance(parts, (str, os.PathLike)):
        parts = [parts]
    out = []
    for item in parts:
        if isinstance(item, Part):
            out.append(item)
        elif isinstance(item, (str, os.PathLike)):
            out.append(Part(Path(item)))
        elif isinstance(item, Mapping):
            out.append(Part(**item))
        elif isinstance(item, (tuple, list)) and len(item) == 2:
            out.append(Part(Path(item[0]), item[1]))
        else:
            raise ConfigError(f"a part is a path, a (path, units) pair, a Part or a dict; got {item!r}")
    seen: dict[str, Path] = {}
    for p in out:
        if p.name in seen:
            raise ConfigError(f"two parts are named {p.name!r} ({seen[p.name]} and {p.path}); their outputs would "
                              "collide: give them distinct names (Part(name=...) or name = in the manifest)")
        seen[p.name] = p.path
    return out


# ============================================================================ sweeps
_SHORT = {"levels.layer_height_mm": "h", "field.method": "", "geodesic.backend": "", "geodesic": "",
          "boundaries.middle": "", "axis": "axis"}


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):  # short when that is exact (h10, alpha0.5), else every digit that tells it apart
        short = f"{v:g}"
        return short if float(short) == v else repr(v)
    if isinstance(v, (list, tuple)):
        return ",".join(_fmt(x) for x in v)
    return str(getattr(v, "value", v))


def variant_label(values: Mapping[str, Any]) -> str:
    """Folder name of one combination of sweep values: ``h10_both`` for layer height 10 and method
    both; other settings as ``<last key part><value>`` (``alpha0.3``, ``samples400``)."""
    parts = []
    for key, v in values.items():
        short = _SHORT.get(key, key.rsplit(".", 1)[-1])
        parts.append(f"{short}{_fmt(v)}")
    label = "_".join(parts)
    return re.sub(r"[^A-Za-z0-9_.+=,-]", "-", label)


def _check_labels(variants: Sequence[Mapping[str, Any]]) -> None:
    """Distinct sweep combinations must get distinct folders (else one result overwrites the other)."""
    seen: dict[str, Mapping[str, Any]] = {}
    for values in variants:
        label = variant_label(values)
        if label in seen:
            def show(vals):
                return ", ".join(f"{k} = {v!r}" for k, v in vals.items())
            raise ConfigError(f"the sweep combinations {show(seen[label])} and {show(values)} would both be written "
                              f"to the variant folder {label!r}, one over the other: sweep values that differ in "
                              "their folder names (not only in type or in characters a folder name cannot hold)")
        seen[label] = values


def _variants(sweep: Mapping[str, Sequence] | None) -> list[dict[str, Any]]:
    if not sweep:
        return [{}]
    keys = list(sweep)
    for k in keys:
        if isinstance(sweep[k], (str, bytes)) or not isinstance(sweep[k], Iterable):
            raise ConfigError(f"sweep of {k}: give a list of values, got {sweep[k]!r}")
    return [dict(zip(keys, combo)) for combo in product(*(list(dict.fromkeys(sweep[k])) for k in keys))]


# ============================================================================ one part (runs on a worker)
def _input_stat(path: Path) -> dict:
    try:
        st = os.stat(path)
    except OSError:
        return {"path": str(Path(os.path.abspath(path))), "missing": True}
    return {"path": os.path.realpath(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _stamp_key(part: Part, config: SliceConfig, exports: Sequence[tuple[str, ExportWriter]]) -> str:
    doc = {
        "format": STAMP_FORMAT,
        "version": __version__,
        "input": _input_stat(part.path),
        "units": part.units,
        "keep_largest": part.keep_largest,
        "weld_tolerance": part.weld_tolerance,
        "config": config.to_dict(),
        "exports": [[suffix, f"{getattr(w, '__module__', '')}.{getattr(w, '__qualname__', repr(w))}"]
                    for suffix, w in exports],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str, allow_nan=False).encode()).hexdigest()


@dataclass(frozen=True)
class _Task:
    part: Part
    variant: str
    config: SliceConfig
    folder: Path
    exports: tuple[tuple[str, ExportWriter], ...]
    evaluate: bool = True


def _stamp_path(folder: Path, name: str) -> Path:
    return folder / f"{name}.stamp.json"


def _one_line(err: BaseException) -> str:
    text = str(err).strip() or repr(err)
    return " ".join(text.split())


def _base_record(task: _Task) -> dict:
    cfg = task.config
    return {"variant": task.variant, "part": task.part.name, "path": str(task.part.path), "units": task.part.units,
            "layer_height_mm": cfg.levels.layer_height_mm, "method": _fmt(cfg.field.method),
            "worker": f"{socket.gethostname()}:{os.getpid()}", "reused": False}


def _interfaces_mm(result) -> dict:
    """Interface loops as closed polylines in mm (for the joint check; a few kB)."""
    mesh = result.mesh
    k = mesh.mm_per_unit
    out: dict[str, list] = {"lower": [], "upper": []}
    for loop in result.boundaries.loops:
        if loop.side in out:
            out[loop.side].append(np.round(mesh.V[loop.vertices] * k, 9).tolist())
    return out


def run_part(task: _Task) -> dict:
    """Load, slice, evaluate and write one part; the small record of the summary (never raises
    for a problem of the part: the record says ``status = failed`` and why)."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = _base_record(task)
    try:
        key = _stamp_key(task.part, task.config, task.exports)  # stat before reading: a later change re-runs
        mesh = load_mesh(task.part.path, units=task.part.units, keep_largest=task.part.keep_largest,
                         weld_tolerance=task.part.weld_tolerance)
        t1 = time.perf_counter()
        result = Slicer(mesh, task.config).slice()
        rec["slice_s"] = time.perf_counter() - t1
        s = result.summary()
        loops = result.boundaries
        rec.update(vertices=mesh.n_vertices, faces=mesh.n_faces, genus=int(mesh.genus),
                   loops=len(loops.loops), lower_loops=len(loops.loops_on("lower")),
                   upper_loops=len(loops.loops_on("upper")), saddles=s["saddles"], layers=s["layers"],
                   curves=s["curves"], open_curves=s["open_curves"])
        if task.evaluate:
            e = result.evaluate().summary()
            rec.update({k: e.get(k) for k in ("partial_layers", "conformance", "h_eff_rel_in_band", "h_eff_rel_median",
                                               "coverage_max_mm", "coverage_max_rel", "path_length_mm")})
        name = task.part.name
        blobs = {f"{name}.json": slices_json(result.slices)}
        written = as_written(result.slices) if task.exports else None  # as `slice` exports them
        for suffix, writer in task.exports:
            blobs[f"{name}.{suffix}"] = writer(written, mesh)
        rec["status"], rec["error_type"], rec["error"] = "ok", "", ""
        rec["time_s"] = time.perf_counter() - t0
        rec["cpu_s"] = time.process_time() - c0  # of the worker process: far below time_s on a busy machine
        rec["outputs"] = {n: len(b) for n, b in blobs.items()}
        stamp = {"format": STAMP_FORMAT, "key": key, "record": rec, "interfaces": _interfaces_mm(result)}
        # handle_signals=False: a worker's task thread is not the main thread anyway, and the
        # worker's own shutdown must stay in charge of its signals
        with OutputSet(task.folder, handle_signals=False) as out:
            old = _ours(task)  # after the set's recovery: the previous set, complete
            for n, b in blobs.items():
                out.add(task.folder / n, b)
            out.add_text(_stamp_path(task.folder, name), json.dumps(stamp, allow_nan=False, default=_plain) + "\n")
        _remove(task.folder, old - set(blobs) - {_stamp_path(task.folder, name).name})
        rec = dict(rec, interfaces=stamp["interfaces"])
    except SlicerInputError as err:
        rec.update(status="failed", error_type=type(err).__name__, error=_one_line(err))
    except Exception as err:  # noqa: BLE001 - one crash must not lose the batch; recorded with its type
        log.exception("part %s failed", task.part.name)
        rec.update(status="failed", error_type=type(err).__name__, error=f"{type(err).__name__}: {_one_line(err)}")
    rec.setdefault("time_s", time.perf_counter() - t0)
    return rec


# A part's folder holds one output set: the files its stamp lists, and the stamp. Files of an
# earlier set that the current one lacks (another export list) are removed right after the new set
# is committed; a part that fails loses its previous set (it was made from other inputs or
# settings, else the part would have been reused), stamp first. Only files this tool names are
# touched: <part>.json, <part>.stamp.json, <part>.<suffix> of the built-in and this run's exports,
# and what the previous stamp lists (plain <part>.* names in the folder); any other file stays.
def _ours(task: _Task) -> set[str]:
    """Names of the outputs of ``task``'s part in its folder (existing files only)."""
    name = task.part.name
    names = {f"{name}.json", _stamp_path(task.folder, name).name}
    names |= {f"{name}.{suffix}" for suffix, _ in (*EXPORTS.values(), *task.exports)}
    try:
        stamp = json.loads(_stamp_path(task.folder, name).read_text())
        listed = stamp["record"]["outputs"]
        names |= {n for n in listed if isinstance(n, str) and n.startswith(f"{name}.") and "/" not in n
                  and os.sep not in n and n not in (".", "..")}
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return {n for n in names if (task.folder / n).is_file()}


def _remove(folder: Path, names: Iterable[str]) -> None:
    for n in sorted(names):
        try:
            (folder / n).unlink()
            log.debug("removed the stale output %s", folder / n)
        except FileNotFoundError:
            pass


def _plain(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _reusable(task: _Task) -> dict | None:
    """The stamped record of ``task``'s outputs if they are up to date (module docstring), else None.
    A reused folder loses the files of an older set that its stamp does not list (:func:`_ours`)."""
    recover(task.folder)  # an interrupted commit rolls forward before we judge the outputs
    try:
        stamp = json.loads(_stamp_path(task.folder, task.part.name).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(stamp, dict) or stamp.get("format") != STAMP_FORMAT:
        return None
    if stamp.get("key") != _stamp_key(task.part, task.config, task.exports):
        return None
    rec = stamp.get("record")
    outputs = rec.get("outputs") if isinstance(rec, dict) else None
    if not isinstance(outputs, dict):
        return None
    for n, size in outputs.items():
        try:
            if (task.folder / n).stat().st_size != size:
                return None
        except OSError:
            return None
    # outputs of an earlier set the stamp does not list (the run was killed right after its commit)
    _remove(task.folder, _ours(task) - set(outputs) - {_stamp_path(task.folder, task.part.name).name})
    return dict(rec, reused=True, interfaces=stamp.get("interfaces"))


# ============================================================================ joints
def _hausdorff(A: np.ndarray, B: np.ndarray) -> float:
    """Symmetric max distance between two closed polylines (points to the other's segments)."""
    ca, cb = Curve.from_points(A, closed=True), Curve.from_points(B, closed=True)
    return float(max(polyline_distance(ca.points, [cb]).max(), polyline_distance(cb.points, [ca]).max()))


def check_joints(records: Sequence[Mapping], tolerance_mm: float) -> list[dict]:
    """Where segment i's upper interface loops and segment i+1's lower ones do not coincide.

    ``records`` are the records of one variant's parts in beam order, each with ``interfaces``
    (loop polylines in mm, as :func:`slice_many` returns them). Loops are paired by the smallest
    total distance (Hungarian assignment on the symmetric max distances); a joint is ``ok`` when
    both sides have the same number of loops and every pair is within ``tolerance_mm``. The
    segments must be in the beam's frame (as cut from it), not each moved to its own origin.

    Returns
    -------
    list of dict
        One per joint: ``variant, lower, upper`` (the part below and above), ``status`` (``ok``,
        ``mismatch`` or ``unchecked`` when a part failed), ``max_distance_mm``, ``distances_mm``
        (per loop pair) and ``message``.
    """
    out = []
    for a, b in zip(records, records[1:]):
        j = {"variant": a.get("variant", ""), "lower": a["part"], "upper": b["part"], "status": "unchecked",
             "max_distance_mm": None, "distances_mm": [], "message": ""}
        ia, ib = a.get("interfaces"), b.get("interfaces")
        if a.get("status") != "ok" or b.get("status") != "ok" or not ia or not ib:
            j["message"] = "not checked: a part failed"
            out.append(j)
            continue
        U = [np.asarray(x, dtype=np.float64) for x in ia["upper"]]
        L = [np.asarray(x, dtype=np.float64) for x in ib["lower"]]
        D = np.array([[_hausdorff(u, lo) for lo in L] for u in U]).reshape(len(U), len(L))
        rows, cols = linear_sum_assignment(D) if D.size else (np.zeros(0, int), np.zeros(0, int))
        d = D[rows, cols]
        j["distances_mm"] = [float(x) for x in d]
        j["max_distance_mm"] = float(d.max()) if d.size else None
        problems = []
        if len(U) != len(L):
            problems.append(f"{a['part']} has {len(U)} upper loop(s), {b['part']} {len(L)} lower loop(s)")
        far = [(int(r), int(c), float(x)) for r, c, x in zip(rows, cols, d) if not x <= tolerance_mm]
        for r, c, x in far:
            problems.append(f"upper loop {r} of {a['part']} and lower loop {c} of {b['part']} are {x:.3g} mm apart "
                            f"(tolerance {tolerance_mm:g} mm)")
        j["status"] = "mismatch" if problems else "ok"
        j["message"] = "; ".join(problems)
        out.append(j)
    return out


# ============================================================================ the batch
@dataclass
class BatchSummary:
    """What :func:`slice_many` did: one row per (variant, part), the joints, where it wrote."""

    out_dir: Path
    rows: list[dict]
    joints: list[dict] | None
    elapsed_s: float
    workers: int
    variants: list[str]
    summary_csv: Path | None = None
    summary_json: Path | None = None

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)

    @property
    def ok(self) -> int:
        return sum(r["status"] == "ok" for r in self.rows)

    @property
    def reused(self) -> int:
        return sum(bool(r.get("reused")) for r in self.rows)

    @property
    def ran(self) -> int:
        return len(self.rows) - self.reused

    @property
    def bad_joints(self) -> int:
        return sum(j["status"] == "mismatch" for j in self.joints or ())

    @property
    def exit_code(self) -> int:
        """``min(failed parts + joints out of tolerance, 100)``: 0 when everything is fine."""
        return min(self.failed + self.bad_joints, 100)

    def to_dict(self) -> dict:
        return {
            "format": SUMMARY_FORMAT,
            "out_dir": str(self.out_dir),
            "parts": len(self.rows),
            "ok": self.ok,
            "failed": self.failed,
            "reused": self.reused,
            "ran": self.ran,
            "workers": self.workers,
            "elapsed_s": self.elapsed_s,
            "variants": self.variants,
            "columns": list(SUMMARY_COLUMNS),
            "rows": [{k: r.get(k) for k in SUMMARY_COLUMNS} for r in self.rows],
            "joints": self.joints,
        }


#: Columns that are settings, not measurements: written with every digit (a swept 10.000001 is not 10).
_EXACT_COLUMNS = {"layer_height_mm"}


def _csv_cell(k: str, v) -> object:
    if v is None:
        return ""
    if isinstance(v, float):
        return _fmt(v) if k in _EXACT_COLUMNS else f"{v:.6g}"
    return v


def _csv_text(rows: Sequence[Mapping]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SUMMARY_COLUMNS)
    for r in rows:
        w.writerow([_csv_cell(k, r.get(k)) for k in SUMMARY_COLUMNS])
    return buf.getvalue()


def _resolve_exports(exports) -> tuple[tuple[str, ExportWriter], ...]:
    out = []
    for e in exports or ():
        if isinstance(e, str):
            if e not in EXPORTS:
                raise ConfigError(f"unknown export {e!r}; known: {', '.join(sorted(EXPORTS))}")
            out.append(EXPORTS[e])
        elif isinstance(e, tuple) and len(e) == 2 and isinstance(e[0], str) and callable(e[1]):
            out.append(e)
        else:
            raise ConfigError(f"an export is a name ({', '.join(sorted(EXPORTS))}) or a (suffix, writer) pair; got {e!r}")
    suffixes = [s for s, _ in out]
    if len(set(suffixes)) != len(suffixes) or "json" in suffixes or "stamp.json" in suffixes:
        raise ConfigError(f"export suffixes must be distinct and not json/stamp.json, got {suffixes}")
    return tuple(out)


#: the scheduler's HTTP server (health and metrics routes; it always starts one) on a free port of
#: 127.0.0.1 instead of 8787, and no dashboard
_NO_DASHBOARD = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}


@contextmanager
def _sigint_ignored():
    """SIGINT ignored while the block runs (in the main thread; elsewhere signals cannot be set)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGINT"):
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _connect(scheduler, jobs: int):
    """(client, cluster or None, close client?)"""
    if isinstance(scheduler, Client):
        return scheduler, None, False
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="30s", set_as_default=False), None, True
        except (OSError, TimeoutError) as err:
            raise ConfigError(f"cannot reach the dask scheduler at {scheduler}: {_one_line(err)}") from None
    # worker processes are not daemons, so a part may use a process pool (the exact geodesic backend);
    # they start with SIGINT ignored (inherited), so a terminal's Ctrl-C, sent to the whole process
    # group, reaches this process alone, which shuts the cluster down (no tracebacks from workers)
    with dask.config.set({"distributed.worker.daemon": False}), _sigint_ignored():
        cluster = LocalCluster(n_workers=jobs, processes=True, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR, scheduler_kwargs=_NO_DASHBOARD)
    try:
        client = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return client, cluster, True


def slice_many(
    parts,
    out_dir,
    *,
    config: SliceConfig | None = None,
    sweep: Mapping[str, Sequence] | None = None,
    exports: Sequence = ("printpoints",),
    jobs: int | None = None,
    scheduler=None,
    progress: Callable[[int, int, dict], None] | None = None,
    joint_tolerance_mm: float | None = None,
    evaluate: bool = True,
) -> BatchSummary:
    """Slice every part (under every sweep combination) into ``out_dir``; see the module docstring.

    Parameters
    ----------
    parts : Manifest or iterable
        A :class:`Manifest` (:func:`read_manifest`), or paths, ``(path, units)`` pairs, :class:`Part`
        objects or dicts of their fields.
    out_dir : str or Path
        The output folder (created). On a cluster it must be the same shared folder on every worker
        and here (docs/batch.md).
    config : SliceConfig, optional
        The batch's configuration (default: the manifest's ``config`` file, else the defaults).
        Per part, its ``config`` overrides apply over it, then the sweep values.
    sweep : mapping, optional
        Dotted setting -> values, e.g. ``{"levels.layer_height_mm": [10, 15], "field.method":
        ["both", "conformal"]}``; every combination is run into its own folder
        (:func:`variant_label`). Merged over the manifest's ``[sweep]``.
    exports : sequence
        Names in :data:`EXPORTS` or ``(suffix, writer(slices, mesh) -> bytes)`` pairs.
    jobs : int, optional
        Worker processes of the local cluster (default: the CPU count, at most one per task).
        Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of a running scheduler (``"tcp://host:8786"``) or a client to use (left open).
    progress : callable, optional
        ``progress(done, total, record)`` after each part finished or was reused (on this machine).
    joint_tolerance_mm : float, optional
        Check the joints of consecutive parts (:func:`check_joints`; default: the manifest's).
    evaluate : bool
        Compute the metrics columns (a fraction of the slicing time).

    Returns
    -------
    BatchSummary
        Also written as ``summary.csv`` and ``summary.json`` in ``out_dir``.
    """
    t_start = time.perf_counter()
    manifest = parts if isinstance(parts, Manifest) else None
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ConfigError(f"jobs must be a whole number of worker processes >= 1 (CLI: --jobs), got {jobs!r}")
    plist = as_parts(parts)
    if not plist:
        raise ConfigError("no parts to slice: give mesh files or a manifest")
    if config is None:
        config = (SliceConfig.from_toml(manifest.config_path) if manifest and manifest.config_path
                  else SliceConfig())
    merged = dict(manifest.sweep) if manifest else {}
    merged.update(sweep or {})
    if joint_tolerance_mm is None and manifest is not None:
        joint_tolerance_mm = manifest.joint_tolerance_mm
    joint_tolerance_mm = _joint_tolerance(joint_tolerance_mm, "joint_tolerance_mm (CLI: --check-joints)")
    exp = _resolve_exports(exports)

    variants = _variants(merged)
    _check_labels(variants)
    where = _origins(plist, manifest)
    from_manifest = set(manifest.sweep) - set(sweep or {}) if manifest else set()
    specs: list[tuple[Part, str, SliceConfig]] = []
    for values in variants:
        label = variant_label(values)
        for p in plist:
            try:
                cfg = config.replace(**dict(p.config)) if p.config else config
            except ConfigError as err:
                raise ConfigError(f"{where[p.name]}, config: {err}") from None
            try:
                cfg = cfg.replace(**values) if values else cfg
            except ConfigError as err:
                src = (f"manifest {str(manifest.path)!r}, [sweep]" if manifest is not None and manifest.path
                       and from_manifest & set(values) else "sweep")
                part = f", {where[p.name]}" if p.config else ""
                raise ConfigError(f"{src} (variant {label!r}{part}): {err}") from None
            specs.append((p, label, cfg))
    out_dir = _output_folder(out_dir)  # before any part is scheduled: a read-only folder fails now, not at the end
    tasks = [_Task(p, label, cfg, out_dir / label / p.name if label else out_dir / p.name, exp, evaluate)
             for p, label, cfg in specs]

    records: list[dict | None] = [None] * len(tasks)
    todo = []
    done = 0
    for i, task in enumerate(tasks):
        rec = _reusable(task)
        if rec is None:
            todo.append(i)
            continue
        records[i] = rec
        done += 1
        if progress is not None:
            progress(done, len(tasks), rec)
    n_workers = 0
    if todo:
        jobs = max(1, min(jobs or os.cpu_count() or 1, len(todo)))
        client, cluster, close = _connect(scheduler, jobs)
        stopped = False
        try:
            n_workers = len(client.nthreads()) if cluster is None else jobs
            futures = {client.submit(run_part, tasks[i], key=f"slice-{tasks[i].variant or 'part'}-{tasks[i].part.name}-"
                                     f"{os.getpid()}-{i}-{time.time_ns()}", pure=False): i for i in todo}
            for fut in as_completed(futures, loop=client.loop):
                i = futures[fut]
                try:
                    rec = fut.result()
                except Exception as err:  # noqa: BLE001 - a lost worker (KilledWorker), a pickling error
                    rec = dict(_base_record(tasks[i]), status="failed", error_type=type(err).__name__,
                               error=f"{type(err).__name__}: {_one_line(err)}", worker="")
                records[i] = rec
                done += 1
                if progress is not None:
                    progress(done, len(tasks), rec)
                fut.release()
        except BaseException:  # interrupted or failed: the workers are stopped mid-part, as they should be
            stopped = True
            raise
        finally:
            nanny = logging.getLogger("distributed.nanny")
            level = nanny.level
            if stopped:  # not "Worker process still alive after 4.0 seconds, killing" for each busy worker
                nanny.setLevel(logging.ERROR)
            try:
                if close:
                    client.close()
                if cluster is not None:
                    cluster.close()
            finally:
                nanny.setLevel(level)
    rows = [r for r in records if r is not None]

    joints = None
    if joint_tolerance_mm is not None:
        joints = []
        for values in variants:
            label = variant_label(values)
            joints += check_joints([r for r in rows if r["variant"] == label], joint_tolerance_mm)

    summary = BatchSummary(out_dir, rows, joints, time.perf_counter() - t_start, n_workers,
                           [variant_label(v) for v in variants])
    doc = summary.to_dict()
    with OutputSet(out_dir) as out:
        summary.summary_csv = out.add_text(out_dir / "summary.csv", _csv_text(rows))
        summary.summary_json = out.add_text(out_dir / "summary.json",
                                            json.dumps(doc, indent=1, allow_nan=False, default=_json_default) + "\n")
    return summary


def _origins(plist: Sequence[Part], manifest: Manifest | None) -> dict[str, str]:
    """Where each part comes from, for messages: its manifest segment, or its name."""
    out = {p.name: f"part {p.name!r}" for p in plist}
    if manifest is not None and manifest.path is not None:
        for i, p in enumerate(manifest.parts):
            if p.config:  # parts given besides the manifest (CLI) have no config of their own
                out[p.name] = f"manifest {str(manifest.path)!r}, segment {i + 1} ({p.name!r})"
    return out


def _output_folder(out_dir) -> Path:
    """``out_dir`` made absolute and created, after checking it can hold the outputs (OutputPathError)."""
    if str(out_dir) == "":
        raise OutputPathError("the output folder is empty (--out \"\"); give a folder, e.g. --out study "
                              "(--out . for the current folder)")
    folder = Path(os.path.abspath(out_dir))
    try:
        st = os.stat(folder)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise OutputPathError(f"the output folder {out_dir} cannot be inspected ({err.strerror}); "
                              "check the path") from None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)
        raise OutputPathError(f"the output folder {out_dir} is {what}, not a folder; give a folder (a new one is "
                              "created)")
    check_writable(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"the output folder {out_dir} cannot be created ({err.strerror}); "
                              "choose another folder") from None
    return folder


def _json_default(x):
    if isinstance(x, np.generic):
        v = x.item()
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return str(x)

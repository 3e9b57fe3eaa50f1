"""Slices files (schema ``igl_slicer.slices/1``) and atomic writes.

A writer never leaves a partial file and never replaces a good file with a bad one: it writes to a
temporary file in the target's folder, flushes it to disk, then renames it over the target.
"""

from __future__ import annotations

import json
import os
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import SlicesFileError

FORMAT = "igl_slicer.slices/1"


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; a written file gets the usual mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def schema() -> dict:
    """The JSON Schema of slices files, shipped with the package."""
    return json.loads(resources.files("igl_slicer").joinpath("data/slices.schema.json").read_text())


def _vec3(a: np.ndarray) -> list:
    return np.asarray(a, dtype=np.float64).tolist()


def slices_to_dict(result) -> dict:
    """The JSON-ready dict of a :class:`~igl_slicer.slicer.SliceResult`."""
    cfg = result.config
    return {
        "format": FORMAT,
        "units": result.mesh.units,
        "method": result.field.method,
        "geodesic_backend": cfg.geodesic.value,
        "layer_height": float(cfg.levels.layer_height_mm),
        "config": cfg.to_dict(),
        "mesh": {"name": result.mesh.name, "vertices": result.mesh.n_vertices, "faces": result.mesh.n_faces},
        "summary": {k: v for k, v in result.summary().items() if k != "timings_s"},
        "layers": [
            {
                "index": layer.index,
                "level": float(layer.level),
                "curves": [
                    {
                        "closed": bool(c.closed),
                        "component": int(c.component),
                        "points": _vec3(c.points),
                        "normals": _vec3(c.normals),
                        "faces": np.asarray(c.faces, dtype=np.int64).tolist(),
                    }
                    for c in layer.curves
                ],
            }
            for layer in result.layers
        ],
    }


def write_slices_json(result, path: str | Path) -> Path:
    """Write ``result`` as a slices file, atomically. Same result, same bytes."""
    text = json.dumps(slices_to_dict(result), separators=(",", ":"), sort_keys=False)
    return atomic_write_text(path, text + "\n")


def read_slices_json(path: str | Path) -> dict:
    """Read and check a slices file; arrays come back as numpy arrays.

    Raises
    ------
    SlicesFileError
        Missing file, invalid JSON, or not of format ``igl_slicer.slices/1``.
    """
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SlicesFileError(f"slices file {str(path)!r} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise SlicesFileError(f"slices file {str(path)!r} is not valid JSON ({err}); was it truncated?") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise SlicesFileError(f"{str(path)!r} has format {found!r}, expected {FORMAT!r}: write it with igl-slicer slice")
    for key in ("units", "layers", "layer_height"):
        if key not in data:
            raise SlicesFileError(f"{str(path)!r} lacks the required key {key!r}")
    for layer in data["layers"]:
        for curve in layer["curves"]:
            curve["points"] = np.asarray(curve["points"], dtype=np.float64)
            curve["normals"] = np.asarray(curve["normals"], dtype=np.float64)
            if "faces" in curve:
                curve["faces"] = np.asarray(curve["faces"], dtype=np.int64)
    return data

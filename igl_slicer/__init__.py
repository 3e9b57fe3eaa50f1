"""igl_slicer: automatic non-planar slicing of high-genus surface meshes.

The front door::

    import igl_slicer as isl

    result = isl.slice_mesh("part.obj", layer_height_mm=10)   # or (V, F), or an isl.Mesh
    result.save("part.json")
    print(result.evaluate().summary())
    slices = isl.read_slices("part.json")                        # the same Layer / Curve types

Stages, in the paper's order: :mod:`~igl_slicer.intake` (mesh intake and validation),
:mod:`~igl_slicer.boundaries` and :mod:`~igl_slicer.critical` (critical features, sec. 2.1),
:mod:`~igl_slicer.geodesics` and :mod:`~igl_slicer.field` (scalar field, sec. 2.2),
:mod:`~igl_slicer.levels` and :mod:`~igl_slicer.curves` (TAGAS layers, sec. 2.3),
:mod:`~igl_slicer.metrics` (evaluation, sec. 3.4); :mod:`~igl_slicer.slicer` runs them.

The names below are loaded on first use, so ``import igl_slicer`` (and the command line's
``--help``) does not pay for libigl, scipy and pymeshlab until they are needed.
"""

from __future__ import annotations

import importlib
import logging

__version__ = "0.1.0"

#: public name -> module that defines it
_PUBLIC = {
    "load_mesh": "intake",
    "load_sliced_mesh": "intake",
    "Mesh": "mesh",
    "Curve": "model",
    "Layer": "model",
    "Slices": "model",
    "read_slices": "slices",
    "write_slices": "slices",
    "slice_mesh": "slicer",
    "Slicer": "slicer",
    "SliceResult": "slicer",
    "describe_mesh": "slicer",
    "SliceConfig": "config",
    "evaluate": "metrics",
    "Evaluation": "metrics",
    "make_solver": "geodesics",
    "SlicerInputError": "errors",
    "MeshFileError": "errors",
    "MeshFormatError": "errors",
    "NonFiniteVertexError": "errors",
    "NonTriangleFaceError": "errors",
    "FaceIndexError": "errors",
    "NonManifoldError": "errors",
    "NonOrientableError": "errors",
    "BoundaryError": "errors",
    "ComponentsError": "errors",
    "DegenerateMeshError": "errors",
    "ConfigError": "errors",
    "FieldError": "errors",
    "SlicesFileError": "errors",
    "GeodesicSourceError": "errors",
    "GeodesicSetupError": "errors",
    "OutputPathError": "errors",
    "CoordinateRangeError": "errors",
    "MissingDependencyError": "errors",
    "LayerCountError": "errors",
    "EmptyResultError": "errors",
    "PairingError": "errors",
    "organize": "toolpath",
    "export": "toolpath",
}
_SUBMODULES = ("examples",)

__all__ = sorted(_PUBLIC) + list(_SUBMODULES) + ["__version__"]

logging.getLogger(__name__).addHandler(logging.NullHandler())


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'igl_slicer' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return __all__

"""Named errors for bad input.

Every error subclasses :class:`SlicerInputError`, itself a :class:`ValueError`, so callers can
catch one type. Each message says *what* is wrong, *where* (counts, first offending indices) and
*how* to fix it. The CLI prints ``str(err)`` as one line on stderr and exits with status 2.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def first_indices(mask_or_idx, k: int = 5) -> str:
    """Format the first ``k`` offending indices of a boolean mask or index array."""
    arr = np.asarray(mask_or_idx)
    idx = np.flatnonzero(arr) if arr.dtype == bool else arr.ravel()
    head = ", ".join(str(int(i)) for i in idx[:k])
    return f"[{head}{', ...' if idx.size > k else ''}]"


class SlicerInputError(ValueError):
    """Base class of every input error raised by igl_slicer."""


class MeshFileError(SlicerInputError):
    """The mesh file is missing, empty, truncated or of an unsupported type."""


class MeshFormatError(SlicerInputError):
    """The arrays are not an (n,3) float vertex array and an (m,3) triangle index array."""


class NonFiniteVertexError(SlicerInputError):
    """Some vertex coordinates are NaN or infinite."""


class NonTriangleFaceError(SlicerInputError):
    """The mesh has faces with other than three corners (quads, polygons)."""


class FaceIndexError(SlicerInputError):
    """Face indices are negative or point past the vertex array."""


class NonManifoldError(SlicerInputError):
    """Edges shared by more than two faces, or vertices whose fan is not a disk or half-disk."""


class NonOrientableError(SlicerInputError):
    """The surface cannot be oriented consistently (e.g. a Moebius strip)."""


class BoundaryError(SlicerInputError):
    """The surface lacks the boundary loops the method needs (closed, or only one loop)."""


class ComponentsError(SlicerInputError):
    """The mesh has several connected components."""


class DegenerateMeshError(SlicerInputError):
    """The mesh is empty or collapses to a point or line after cleanup."""


class ConfigError(SlicerInputError):
    """A configuration value is out of range or of the wrong type."""


class FieldError(SlicerInputError):
    """A per-vertex field has the wrong shape or non-finite values."""


class SlicesFileError(SlicerInputError):
    """A slices JSON file does not follow the igl_slicer.slices/1 schema."""


def list_counts(label: str, counts: Sequence[int], k: int = 6) -> str:
    """``'3 components with 120, 40, 8 faces'``-style summary."""
    head = ", ".join(str(int(c)) for c in counts[:k])
    more = ", ..." if len(counts) > k else ""
    return f"{len(counts)} {label} ({head}{more})"


class GeodesicSourceError(SlicerInputError):
    """Geodesic source vertices are missing, out of range or not integer indices."""


class OutputPathError(SlicerInputError):
    """An output path cannot be written: it names a directory, FIFO, device or socket, a symlink
    loop, a folder that is a file, or a place without write permission."""


class CoordinateRangeError(NonFiniteVertexError):
    """Some vertex coordinates are finite but so large that lengths and areas overflow or lose all
    precision (beyond :data:`igl_slicer.mesh.MAX_COORDINATE` mesh units)."""


class MissingDependencyError(SlicerInputError):
    """An optional dependency is not installed (the message says what to ``pip install``)."""


class LayerCountError(SlicerInputError):
    """The part's height along the build axis and the layer height make too few or too many layers
    (usually undeclared units), or more layers than the level controller can place; ``--force``
    (``force=True``) goes on anyway."""


class EmptyResultError(SlicerInputError):
    """Slicing produced no curves at all (every level curve was dropped, or the part is degenerate
    at this layer height); the message gives the reason."""


class PairingError(SlicesFileError):
    """A slices file does not belong to the mesh it is evaluated on: another part, or the same part
    moved (its points do not lie on the mesh surface); ``--force`` goes on anyway."""


class GeodesicSetupError(DegenerateMeshError):
    """A geodesic solver could not be set up on a part of the mesh: a factorisation failed or was
    singular, almost always because of degenerate geometry (zero-area, needle or sliver faces, a
    part collapsed to a curve); the message names the part and suggests ``--geodesic dijkstra``."""

"""igl_slicer: automatic non-planar slicing of high-genus surface meshes.

Stages, in the paper's order: :mod:`~igl_slicer.intake` (mesh intake and validation),
:mod:`~igl_slicer.boundaries` and :mod:`~igl_slicer.critical` (critical features, sec. 2.1),
:mod:`~igl_slicer.geodesics` and :mod:`~igl_slicer.field` (scalar field, sec. 2.2),
:mod:`~igl_slicer.levels` and :mod:`~igl_slicer.curves` (TAGAS layers, sec. 2.3),
:mod:`~igl_slicer.metrics` (evaluation, sec. 3.4).
"""

import logging

from .config import SliceConfig
from .errors import SlicerInputError
from .mesh import Mesh

__version__ = "0.1.0"
__all__ = ["Mesh", "SliceConfig", "SlicerInputError", "__version__"]

logging.getLogger(__name__).addHandler(logging.NullHandler())

"""Toolpaths for the tools people print with, each reading the one layer model.

:mod:`.organize` turns a :class:`~igl_slicer.model.Slices` into a :class:`~.organize.Toolpath`
(direction, seams, order, resampling, lifted travels, frames, layer heights, speeds); one writer
per format reads the Toolpath: :mod:`.printpoints` (compas_slicer print points JSON),
:mod:`.gcode` (non-planar Marlin G-code, with :mod:`.printer` profiles) and :mod:`.robot` (robot
targets CSV). :func:`export` writes any of them in one call. Formats: docs/toolpath_formats.md.
"""

from __future__ import annotations

from pathlib import Path

from ..mesh import Mesh
from ..model import Slices
from .gcode import gcode_text, write_gcode
from .organize import BuildVolumeError, NonFiniteToolpathError, Toolpath, ToolpathOptions, organize
from .printer import PrinterProfile, load_printer
from .printpoints import printpoints_dict, write_printpoints_json
from .robot import robot_csv, write_robot_csv

__all__ = [
    "BuildVolumeError",
    "NonFiniteToolpathError",
    "PrinterProfile",
    "Toolpath",
    "ToolpathOptions",
    "export",
    "gcode_text",
    "load_printer",
    "organize",
    "printpoints_dict",
    "robot_csv",
    "write_gcode",
    "write_printpoints_json",
    "write_robot_csv",
]


def export(slices: Slices, mesh: Mesh | None = None, *, printpoints=None, gcode=None, robot=None,
           options: ToolpathOptions | None = None, printer: PrinterProfile | str | Path | None = None,
           nested: bool = False, out_units: str = "mm", toolpath: Toolpath | None = None,
           layer_height_mm: float | None = None) -> tuple[Toolpath, list[Path]]:
    """Organise ``slices`` once and write the requested files; returns the toolpath and the paths written.

    ``printpoints`` (compas_slicer JSON), ``gcode`` and ``robot`` (robot CSV) are output paths.
    ``printer`` is a profile or a TOML path (default: the shipped 0.4 mm profile); ``out_units``
    is the robot CSV's length unit; ``nested`` writes the print points in compas_slicer's
    layer/path form. ``layer_height_mm`` overrides the slices' target layer height (mm; needed
    for a file of another slicer, which gives none), as in :func:`organize`.
    """
    tp = toolpath if toolpath is not None else organize(slices, mesh, options, layer_height_mm=layer_height_mm)
    written = []
    if printpoints:
        written.append(write_printpoints_json(tp, printpoints, nested=nested))
    if gcode:
        profile = printer if isinstance(printer, PrinterProfile) else load_printer(printer)
        written.append(write_gcode(tp, gcode, profile))
    if robot:
        written.append(write_robot_csv(tp, robot, out_units))
    return tp, written

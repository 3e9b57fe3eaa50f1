"""``igl-slicer report``: the HTML report (and optionally a PNG) of a slices file on its mesh."""

from __future__ import annotations

from pathlib import Path

from ..config import SliceConfig
from ..errors import ConfigError
from ._common import Outputs, add_sliced_mesh_arguments, check_layer_height, input_files, load_sliced, parse_axis


def add_parser(sub):
    q = sub.add_parser("report", help="draw a slices file on its mesh: HTML report (plotly) and/or PNG (matplotlib)")
    q.add_argument("slices", help="slices JSON (igl-slicer slice, or any file of layers of curves of points)")
    q.add_argument("mesh", help="the mesh that was sliced")
    q.add_argument("--out", metavar="HTML", help="the HTML report (default <slices>_report.html unless only --plot)")
    q.add_argument("--plot", metavar="PNG", help="also (or only) write a PNG picture")
    q.add_argument("--color-by", choices=["order", "h"], default="order",
                   help="colour the layers by print order or by h_eff / h (default order; the HTML page has a toggle)")
    q.add_argument("--units", default=None, help="units of the mesh (default: the slices file's units)")
    q.add_argument("--axis", default=None, help="build axis for the interface loops (default: the file's)")
    q.add_argument("--layer-height", type=float, default=None,
                   help="target layer height in mm, for h_eff / h (default: the file's)")
    add_sliced_mesh_arguments(q)
    return q


def _config(slices) -> SliceConfig:
    """The file's configuration where it still reads (loop and saddle rules), else the defaults."""
    try:
        return SliceConfig.from_dict(slices.config) if slices.config else SliceConfig()
    except (ConfigError, TypeError):
        return SliceConfig()


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..metrics import evaluate
    from ..report import html_report, png_bytes, require_matplotlib, require_plotly
    from ..slicer import Slicer
    from ..slices import read_slices

    out = args.out if args.out is not None or args.plot else f"{Path(args.slices).stem}_report.html"
    if out is not None:
        require_plotly()
    if args.plot:
        require_matplotlib()
    h = check_layer_height(args.layer_height)
    outputs = Outputs()  # the page and the picture land together or not at all
    outputs.inputs(*input_files(args))
    outputs.expect(out, args.plot)
    slices = read_slices(args.slices)
    units = args.units if args.units is not None else slices.units
    if units != slices.units:
        raise ConfigError(f"{args.slices!r} is in {slices.units!r} but --units says {units!r}; omit --units to use "
                          "the slices file's units")
    if h is None and not slices.layer_height_mm == slices.layer_height_mm:  # NaN: not in the file
        raise ConfigError(f"{args.slices!r} does not give its layer height; pass --layer-height (mm)")
    mesh = load_sliced(args, slices)
    axis = parse_axis(args.axis) if args.axis is not None else slices.axis
    cfg = _config(slices).replace(axis=axis)
    boundaries, critical = Slicer(mesh, cfg).features()  # the loops and saddles the pipeline uses
    saddles = critical.saddles
    evaluation = evaluate(slices, mesh, h, lower=boundaries.lower, upper=boundaries.upper)
    options = dict(boundaries=boundaries, saddles=saddles, evaluation=evaluation, color_by=args.color_by,
                   layer_height_mm=h)
    if out is not None:
        outputs.add_text(out, html_report(slices, mesh, **options))
    if args.plot:
        outputs.add(args.plot, png_bytes(slices, mesh, **options))
    outputs.commit()
    print(f"{mesh.name}: {len(slices.layers)} layers, {len(saddles)} saddles; wrote " + ", ".join(outputs.paths))
    return 0

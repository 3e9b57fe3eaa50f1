"""``igl-slicer slice``: slice a mesh into non-planar layers (slices JSON, optional toolpath exports)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from ._common import (Outputs, add_boundary_arguments, add_export_arguments, add_mesh_arguments, add_slice_arguments,
                      collect_exports, config_from, export_settings, export_targets, input_files, load, shipped_example,
                      wants_export)


def add_parser(sub):
    q = sub.add_parser("slice", help="slice a mesh into non-planar layers (JSON)")
    add_mesh_arguments(q, None)
    add_boundary_arguments(q)
    add_slice_arguments(q)
    q.add_argument("--out", help="output slices JSON (default <mesh>_slices.json)")
    q.add_argument("--report", metavar="HTML", help="also write the self-contained HTML report (needs plotly)")
    q.add_argument("--plot", metavar="PNG", help="also write a PNG picture of the layers (needs matplotlib)")
    q.add_argument("--force", action="store_true",
                   help="slice even when the part and the layer height make fewer than 3 or more than 1e5 layers")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_export_arguments(q)
    return q


def default_out(args) -> Path:
    """``<mesh stem>_slices.json`` in the current folder."""
    source = Path(args.mesh) if args.mesh is not None else shipped_example()
    return Path(f"{source.stem}_slices.json")


def collect_outputs(args, result, outputs: Outputs, out: str) -> None:
    """Every file of this run, in one set (add an output here: ``outputs.add(path, bytes or writer)``)."""
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..slices import slices_json, slices_from_json

    data = slices_json(result.slices)
    outputs.add(out, data)
    toolpath = None
    if wants_export(args):
        # exports from the layers as the file holds them: `igl-slicer export` of the file gives the same bytes
        toolpath = collect_exports(slices_from_json(data), result.mesh, args, outputs)
    if args.report or args.plot:
        from ..report import html_report, png_bytes  # deferred: start-up time

        # the pictures draw the exported toolpath (organised once, so its warnings come once)
        pictures = dict(boundaries=result.boundaries, saddles=result.critical.saddles, evaluation=result.evaluate(),
                        toolpath=toolpath if toolpath is not None else result.toolpath())
        if args.report:
            outputs.add_text(args.report, html_report(result.slices, result.mesh, **pictures))
        if args.plot:
            outputs.add(args.plot, png_bytes(result.slices, result.mesh, **pictures))


class ProgressBars:
    """Progress on stderr: the geodesic solver's setup (the heat method's factorisations, seconds
    on a large part), then the field levels.

    A bar is redrawn at most every 0.1 s on a terminal and every 10 s otherwise (a log file or a
    cluster job's stderr keeps a few lines, not one per level), and always when it closes.
    """

    def __init__(self):
        from tqdm import tqdm  # deferred: start-up time (-q does not import it)

        self._tqdm = tqdm
        self._setup = None
        self._levels = None
        try:
            tty = sys.stderr.isatty()
        except (AttributeError, ValueError):  # a replaced or closed stream
            tty = False
        self._every = 0.1 if tty else 10.0
        self._drawn = {}  # bar -> time of its last redraw

    def _redraw(self, bar) -> None:
        now = time.monotonic()
        if now - self._drawn.get(id(bar), -math.inf) >= self._every:
            self._drawn[id(bar)] = now
            bar.refresh()

    def setup(self, stage: str, fraction: float) -> None:
        if self._setup is None:
            self._setup = self._tqdm(total=1.0, desc="geodesic setup", file=sys.stderr, mininterval=self._every,
                                     bar_format="{l_bar}{bar}| [{elapsed}]")
            self._drawn[id(self._setup)] = time.monotonic()  # tqdm drew it just now
        self._setup.n = fraction
        self._setup.set_description_str(f"geodesic setup ({stage} done)", refresh=False)
        self._redraw(self._setup)

    def level(self, index: int, tau: float) -> None:
        if self._levels is None:
            if self._setup is not None:
                self._setup.close()
            self._levels = self._tqdm(total=1.0, desc="layers", unit="field", file=sys.stderr, mininterval=self._every,
                                      bar_format="{l_bar}{bar}| tau {n:.3f}/1 [{elapsed}]")
            self._drawn[id(self._levels)] = time.monotonic()
        self._levels.n = tau
        self._levels.set_postfix_str(f"layer {index}", refresh=False)
        self._redraw(self._levels)

    def close(self) -> None:
        for bar in (self._setup, self._levels):
            if bar is not None:
                bar.close()  # closing twice is harmless


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from ..slicer import Slicer, mesh_record, middle_range_notes

    cfg = config_from(args)  # bad settings (--layer-height inf) fail here, before anything is read or written
    export_settings(args)  # and so do bad toolpath options, output units and printer profiles
    if args.report or args.plot:
        from ..report import require_matplotlib, require_plotly  # deferred: start-up time

        if args.report:
            require_plotly()  # fail before the slicing, not after it
        if args.plot:
            require_matplotlib()
    out = args.out if args.out is not None else str(default_out(args))  # as given: a trailing slash is refused
    outputs = Outputs()
    outputs.inputs(*input_files(args), args.mesh if args.mesh is not None else shipped_example())
    outputs.expect(out, *export_targets(args), args.report, args.plot)  # refused targets fail before slicing
    say = sys.stderr if str(out) == "-" else sys.stdout  # the slices JSON may go to standard output
    mesh = load(args)
    repairs = mesh_record(mesh)["repairs"]
    if repairs:
        print(f"{mesh.name}: intake repaired {', '.join(f'{v} {k}' for k, v in repairs.items())}; "
              "counts and face indices in the output refer to the repaired mesh", file=say)
    bars = None if args.quiet else ProgressBars()
    try:
        slicer = Slicer(mesh, cfg, on_setup=None if bars is None else bars.setup)
        result = slicer.slice(on_level=None if bars is None else bars.level, force=args.force)
    finally:
        if bars is not None:
            bars.close()
    collect_outputs(args, result, outputs, out)
    outputs.commit()
    for note in middle_range_notes(result.boundaries):
        print(f"igl-slicer: warning: {note}", file=sys.stderr)
    s = result.summary()
    print(f"{mesh.name}: {s['layers']} full + {s['partial_layers']} partial layers, {s['curves']} curves "
          f"({s['closed_fraction']:.1%} of the full layers' closed, {s['open_curves']} open), {s['saddles']} saddles, "
          f"path {s['path_length']:.1f} {mesh.units}", file=say)
    print("time per stage: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items()), file=say)
    print("wrote " + ", ".join(outputs.paths), file=say)
    return 0

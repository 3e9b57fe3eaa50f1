"""``igl-slicer batch``: slice many parts (a beam's segments, a sweep) on this machine or a Dask cluster.

The slicing options are those of ``slice`` (:func:`._common.add_slice_arguments`); each of them
also takes a comma-separated list (``--layer-height 10,15,20 --method both,conformal``), and every
combination of the listed values is run into its own folder, named after the swept values in the
order of the options' list (:func:`igl_slicer.config.cli_options`): ``DIR/both_h10/``,
``DIR/both_h15/``, ``DIR/conformal_h10/``... for ``--layer-height 10,15 --method both,conformal``.

Exit code: 0 when every part was sliced (or reused) and every joint checked is within tolerance;
otherwise the number of failed parts plus joints out of tolerance, at most 100. Errors before any
part is sliced (a bad manifest or option, no dask, an unreachable scheduler) are one line on stderr
and exit code 2, as for every command; ``summary.json`` (``failed``) is the authoritative count.

The batch engine (:mod:`igl_slicer.batch`) needs the optional dependencies dask and distributed
(``pip install 'igl_slicer[batch]'``). It is imported inside :func:`run`, an optional-dependency
import: the other commands work without dask installed.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys

from ..config import cli_options
from ..errors import ConfigError
from ._common import add_slice_arguments, add_weld_argument, config_from

EXTRA_HINT = "pip install 'igl_slicer[batch]'"


def _list_of(kind, choices):
    """An argparse type: a comma-separated list of ``kind`` values (each checked against ``choices``)."""

    def parse(text: str):
        values = []
        for item in text.split(","):
            item = item.strip()
            try:
                v = kind(item)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{item!r} is not a {kind.__name__}") from None
            if choices is not None and v not in choices:
                raise argparse.ArgumentTypeError(f"{item!r} is not one of {', '.join(choices)}")
            values.append(v)
        return values

    parse.__name__ = f"list of {kind.__name__}"
    return parse


class _Listing:
    """Forwards ``add_argument`` to a parser, making each config option a comma-separated list."""

    def __init__(self, parser):
        self._parser = parser
        self._flags = {o.flag for o in cli_options()}

    def add_argument(self, *flags, **kw):
        if flags and flags[0] in self._flags:
            choices = kw.pop("choices", None)
            kw["type"] = _list_of(kw.get("type") or str, choices)
            kw["metavar"] = "{" + ",".join(choices) + "}[,...]" if choices else "VALUE[,...]"
            kw["help"] = kw.get("help", "") + "; a comma-separated list sweeps the values"
        return self._parser.add_argument(*flags, **kw)


def add_parser(sub):
    q = sub.add_parser("batch", help="slice many parts at once (a beam, a sweep), locally or on a Dask cluster",
                       description="Slice many parts (a beam's segments, a sweep) on this machine or a Dask cluster; "
                       "the exit code is the number of failed parts plus joints out of tolerance (at most 100).")
    q.add_argument("parts", nargs="*", metavar="PART", help="mesh files (OBJ/STL/PLY/OFF/NPZ)")
    q.add_argument("--manifest", help="beam manifest (TOML): segments in order, units, overrides, sweep")
    q.add_argument("--out", required=True, metavar="DIR", help="output folder (summary.csv/json, one folder per part)")
    q.add_argument("--units", default="mm", help="units of the PART files' coordinates (default mm)")
    q.add_argument("--axis", default=None, help="build axis: x, y, z or a vector 0,0,1")
    q.add_argument("--keep-largest", action="store_true", help="keep the largest connected component of each part")
    add_weld_argument(q)
    add_slice_arguments(_Listing(q))
    q.add_argument("--export", default="printpoints",
                   help="exports besides the slices JSON, comma-separated: printpoints (compas_slicer JSON), gcode, robot (CSV), or none (default printpoints)")
    q.add_argument("--check-joints", type=float, metavar="TOL_MM",
                   help="report joints where a part's upper loops and the next part's lower loops differ by more than TOL_MM")
    q.add_argument("--jobs", "-j", type=int, help="worker processes on this machine (default: the CPU count)")
    q.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://host:8786")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return q


def _load_engine():
    try:
        from .. import batch  # optional dependency (dask, distributed): imported only by this command
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] in ("dask", "distributed"):
            raise ConfigError(f"igl-slicer batch needs dask and distributed ({err.name} is not installed): "
                              f"{EXTRA_HINT}") from None
        raise
    return batch


def run(args) -> int:
    # deferred: start-up time (see the igl_slicer.cli docstring)
    from tqdm import tqdm

    tol = args.check_joints
    if tol is not None and not (math.isfinite(tol) and tol > 0):
        raise ConfigError(f"--check-joints must be a positive finite number of mm (e.g. 0.5), got {tol!r}")
    engine = _load_engine()
    if not logging.getLogger().isEnabledFor(logging.INFO):  # without -v: dask's start/stop chatter off
        logging.getLogger("distributed").setLevel(logging.WARNING)
    sweep = {}
    for opt in cli_options():
        dest = opt.flag.lstrip("-").replace("-", "_")
        values = getattr(args, dest)
        if values is None:
            continue
        values = list(dict.fromkeys(values))
        if len(values) > 1:
            sweep[opt.key] = values
            setattr(args, dest, None)
        else:
            setattr(args, dest, values[0])
    if args.manifest:
        manifest = engine.read_manifest(args.manifest)
        if args.config is None and manifest.config_path is not None:
            args.config = str(manifest.config_path)
        parts = list(manifest.parts) + engine.as_parts([engine.Part(p, args.units, keep_largest=args.keep_largest,
                                                                    weld_tolerance=args.weld_tolerance)
                                                        for p in args.parts])
        source = engine.Manifest(tuple(engine.as_parts(parts)), manifest.name, None, manifest.sweep,
                                 manifest.joint_tolerance_mm, manifest.path)
    else:
        if not args.parts:
            raise ConfigError("igl-slicer batch: give mesh files (PART...) or --manifest beam.toml")
        source = [engine.Part(p, args.units, keep_largest=args.keep_largest, weld_tolerance=args.weld_tolerance)
                  for p in args.parts]
    cfg = config_from(args)
    exports = [] if args.export.strip() in ("", "none") else [e.strip() for e in args.export.split(",") if e.strip()]
    bar = tqdm(total=None, desc="parts", unit="part", file=sys.stderr, disable=args.quiet)

    def progress(done: int, total: int, rec: dict) -> None:
        bar.total = total
        bar.update(done - bar.n)
        tag = "reused" if rec.get("reused") else rec["status"]
        bar.set_postfix_str(f"{rec['variant'] + '/' if rec['variant'] else ''}{rec['part']} {tag}")

    try:
        summary = engine.slice_many(source, args.out, config=cfg, sweep=sweep, exports=exports, jobs=args.jobs,
                                    scheduler=args.scheduler, progress=progress, joint_tolerance_mm=args.check_joints)
    finally:
        bar.close()
    for r in summary.rows:
        if r["status"] != "ok":
            where = f"{r['variant']}/{r['part']}" if r["variant"] else r["part"]
            print(f"igl-slicer batch: {where} failed: {r['error']}", file=sys.stderr)
    for j in summary.joints or ():
        if j["status"] == "mismatch":
            print(f"igl-slicer batch: joint {j['lower']} -> {j['upper']}"
                  f"{' (' + j['variant'] + ')' if j['variant'] else ''}: {j['message']}", file=sys.stderr)
    print(f"{len(summary.rows)} part(s): {summary.ok} ok ({summary.reused} reused), {summary.failed} failed"
          + (f", {summary.bad_joints} joint(s) out of tolerance" if summary.joints is not None else "")
          + f", {summary.elapsed_s:.1f} s on {summary.workers} worker(s)")
    print(f"wrote {summary.summary_csv} and {summary.summary_json}")
    return summary.exit_code

"""The pipeline (paper sec. 2): ``Slicer(mesh, config).slice() -> SliceResult``, and nothing else.

Stages run in the paper's order, each a call into its module; one geodesic solver per mesh and
backend serves them all (factored once, every query memoised so no distance is computed twice).
A :class:`Slicer` keeps its solvers, the surface projector and the critical features between calls,
so slicing one part with several layer heights or field methods pays for them once::

    slicer = Slicer(mesh)
    for h in (10.0, 15.0):
        result = slicer.slice(layer_height_mm=h)

:func:`slice_mesh` is the one-off form that also loads the mesh.

Start-up time. Importing this module loads what slicing needs and nothing else: the evaluation,
the toolpath exporters and the pictures (:mod:`igl_slicer.metrics`, :mod:`igl_slicer.toolpath`,
:mod:`igl_slicer.report`, which pull in ``scipy.spatial`` and plotting) are imported by the
:class:`SliceResult` methods that use them, so ``igl-slicer slice`` does not pay for them.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import igl
import numpy as np

from .boundaries import Boundaries, classify_as_configured, classify_boundaries
from .config import CurvesConfig, SliceConfig, as_config
from .critical import CriticalPoints, find_critical_points
from .curves import (
    SegmentExtractor,
    extract_segments_batch,
    finish_polylines,
    kept_polylines,
    length_weighted_gradient,
    level_polylines,
)
from .field import ScalarField, build_field, check_sides
from .geodesics import make_solver
from .intake import REPAIR_KEYS, intake_options, load_mesh
from .errors import ConfigError, EmptyResultError, LayerCountError, MeshFormatError
from .levels import COUNT_SLACK, LevelPlan, effective_gradient, face_gradient_norm, level_cap, tagas_levels
from .mesh import UNIT_MM, Mesh, axis_vector
from .model import Layer, Slices
from .partial import CLOSE_SPACING, capped_note, interleave, partial_layers
from .slices import write_slices
from .surface import SurfaceProjector

if TYPE_CHECKING:
    from .toolpath import Toolpath, ToolpathOptions
    from .metrics import Evaluation

log = logging.getLogger(__name__)

__all__ = ["SliceResult", "Slicer", "describe_mesh", "expected_layers", "mesh_record", "slice_mesh"]

#: a part and a layer height that make fewer or more layers than this are refused (``force`` goes on)
MIN_LAYERS, MAX_LAYERS = 3, 100_000
#: units in the order the layer-count hint tries them (how often CAD and scan files use them)
COMMON_UNITS = ("mm", "m", "in", "cm", "um", "ft")

#: the controller's hard stop (passed to :func:`~igl_slicer.levels.tagas_levels`)
MAX_LEVELS = 100_000

#: the default eq. 41 length threshold is also at most this fraction of the layer height, so a
#: part of any size keeps its curves (an explicit ``curves.min_length_mm`` is used as given)
MIN_LENGTH_FRACTION = 1e-6

#: what the slices file says about face indices when intake repaired the mesh
REPAIRED_NOTE = ("vertices, faces, fingerprint and every curve's face indices refer to the mesh after "
                 "these repairs, not to the file as written")


@dataclass(frozen=True, eq=False)
class SliceResult:
    """Everything the pipeline produced; metrics and exports need no recomputation.

    Attributes
    ----------
    mesh : Mesh
        The sliced (repaired) mesh.
    config : SliceConfig
    boundaries : Boundaries
        The interface loops (paper sec. 2.1.2-2.1.3).
    critical : CriticalPoints
        Saddles and extrema (sec. 2.1.1).
    field : ScalarField
        F in [0, 1], 0 on the lower loops and 1 on the upper ones (sec. 2.2).
    plan : LevelPlan
        The TAGAS controller's levels (sec. 2.3.1-2.3.2).
    layers : tuple of Layer
        In print order (sec. 2.3.3).
    face_gradient : (m,) float64
        |grad F| per face, in 1 / mesh units (NaN on sliver faces, which have none; see :func:`igl_slicer.levels.face_gradient_norm`).
    timings : dict
        Seconds per stage.

    A SliceResult pickles and deep-copies (a dask worker can return it): the copy's mesh has
    equal read-only arrays and the same fingerprint, its layers are equal.
    """

    mesh: Mesh
    config: SliceConfig
    boundaries: Boundaries
    critical: CriticalPoints
    field: ScalarField
    plan: LevelPlan
    layers: tuple[Layer, ...]
    face_gradient: np.ndarray
    timings: dict = field(default_factory=dict)
    #: one line per suspicious finding: the boundary stage's warnings (unprintable lower loops, cracks,
    #: pinholes), loops in the middle of the build range, layer cap reached, empty levels, rough gaps
    #: (all logged as warnings, except the middle-range notes, which the command line prints)
    warnings: tuple[str, ...] = ()

    @property
    def curves(self):
        """Every curve, in print order."""
        return self.slices.curves

    @cached_property
    def slices(self) -> Slices:
        """The layer set with what a file needs to stand alone (units, layer height, axis, mesh)."""
        cfg = self.config
        return Slices(
            layers=self.layers,
            units=self.mesh.units,
            layer_height_mm=cfg.levels.layer_height_mm,
            axis=tuple(self.boundaries.axis),
            method=self.field.method,
            geodesic=cfg.geodesic.backend.value,
            config=cfg.to_dict(),
            mesh=mesh_record(self.mesh),
        )

    def summary(self) -> dict:
        """Counts (layers, curves, closed fraction, saddles), path length and timings."""
        return {
            **self.slices.summary(),
            "saddles": int(len(self.critical.saddles)),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }

    def __repr__(self) -> str:
        return f"SliceResult({self.mesh!r}, {self.slices!r}, {len(self.critical.saddles)} saddles)"

    def save(self, path: str | Path) -> Path:
        """Write the slices JSON (``igl_slicer.slices/1``) atomically; read it with :func:`read_slices`."""
        return write_slices(self.slices, path)

    def evaluate(self, **options) -> Evaluation:
        """The paper's metrics and more (:func:`igl_slicer.metrics.evaluate`) on this result's mesh and loops."""
        from .metrics import evaluate  # deferred: start-up time (see the module docstring)

        options.setdefault("lower", self.boundaries.lower)
        options.setdefault("upper", self.boundaries.upper)
        return evaluate(self.slices, self.mesh, **options)

    def toolpath(self, options: ToolpathOptions | None = None) -> Toolpath:
        """The organised toolpath (:func:`igl_slicer.toolpath.organize`): ordered paths, frames, travels.

        The one with the default options is organised once and kept (the pictures draw it too)."""
        from .toolpath import organize  # deferred: start-up time (see the module docstring)

        if options is not None:
            return organize(self.slices, self.mesh, options)
        if "_toolpath" not in self.__dict__:  # a frozen dataclass: the cache goes past __setattr__
            self.__dict__["_toolpath"] = organize(self.slices, self.mesh)
        return self.__dict__["_toolpath"]

    def export(self, *, printpoints=None, gcode=None, robot=None, **options) -> list[Path]:
        """Write the toolpath as compas_slicer print points JSON, G-code and/or robot CSV
        (:func:`igl_slicer.toolpath.export`; ``options``: ``options``, ``printer``, ``nested``,
        ``out_units``). Returns the paths written."""
        from .toolpath import export  # deferred: start-up time (see the module docstring)

        return export(self.slices, self.mesh, printpoints=printpoints, gcode=gcode, robot=robot, **options)[1]

    def plot(self, path: str | Path | None = None, *, evaluation: Evaluation | None = None, **options):
        """A static picture of the layers, loops, saddles and the h_eff / h histogram
        (:func:`igl_slicer.report.plot`; needs matplotlib). Returns the matplotlib Figure."""
        from .report import plot, require_matplotlib  # deferred: start-up time (see the module docstring)

        require_matplotlib()  # before the evaluation, not after it
        options.setdefault("toolpath", self.toolpath())
        return plot(self.slices, self.mesh, boundaries=self.boundaries, saddles=self.critical.saddles,
                     evaluation=evaluation if evaluation is not None else self.evaluate(), path=path, **options)

    def report(self, path: str | Path, *, evaluation: Evaluation | None = None, **options) -> Path:
        """Write the self-contained HTML report (:func:`igl_slicer.report.html_report`; needs plotly)."""
        from .report import require_plotly, write_html_report  # deferred: start-up time (see the module docstring)

        require_plotly()
        options.setdefault("toolpath", self.toolpath())
        return write_html_report(self.slices, self.mesh, path, boundaries=self.boundaries,
                                 saddles=self.critical.saddles,
                                 evaluation=evaluation if evaluation is not None else self.evaluate(), **options)


class _MemoSolver:
    """A solver wrapper that answers a repeated source set from memory."""

    def __init__(self, solver):
        self._solver = solver
        self.name = solver.name
        self.mesh = solver.mesh
        self.setup_seconds = getattr(solver, "setup_seconds", 0.0)
        self._memo: dict[bytes, np.ndarray] = {}

    @staticmethod
    def _key(sources) -> bytes:
        return np.unique(np.asarray(sources, dtype=np.int64)).tobytes()

    def distance(self, sources, max_distance=None):
        if max_distance is not None:
            return self._solver.distance(sources, max_distance=max_distance)
        key = self._key(sources)
        if key not in self._memo:
            self._memo[key] = self._solver.distance(sources)
        return self._memo[key]

    def distances(self, source_sets, max_distance=None):
        if max_distance is not None:
            return self._solver.distances(source_sets, max_distance=max_distance)
        keys = [self._key(s) for s in source_sets]
        todo = [i for i, k in enumerate(keys) if k not in self._memo]
        if todo:
            fresh = self._solver.distances([source_sets[i] for i in todo])
            for row, i in zip(fresh, todo):
                self._memo[keys[i]] = row
        return np.stack([self._memo[k] for k in keys]) if keys else np.zeros((0, self.mesh.n_vertices))


def _geodesic_key(config: SliceConfig):
    g = config.to_dict()["geodesic"]
    return repr(g)


class Slicer:
    """The pipeline for one mesh: solvers, projector and critical features built once, reused.

    Parameters
    ----------
    mesh : Mesh
        An open surface. A Mesh checks its arrays when built; :func:`igl_slicer.intake.load_mesh`
        also checks and repairs the topology (the front door for untrusted input).
    config : SliceConfig, optional
        The default configuration of :meth:`slice`.
    solver : GeodesicSolver, optional
        A solver already built for ``mesh`` with the config's backend (e.g. shared by benchmarks).
    on_setup : callable, optional
        ``on_setup(stage, fraction)`` while a geodesic solver factors (the heat method's setup
        takes tens of seconds on 300k vertices); the CLI draws it.

    A Slicer pickles and deep-copies (for dask, joblib, multiprocessing) with its memoised
    distances and features; native caches (the mesh's AABB tree, the solvers' factorisations) are
    left out and rebuilt on first use, and a copied heat solver does not call ``on_setup`` again.
    """

    def __init__(self, mesh: Mesh, config: SliceConfig | None = None, *, solver=None, on_setup=None):
        if not isinstance(mesh, Mesh):
            raise MeshFormatError(
                f"Slicer needs an igl_slicer.Mesh, got {type(mesh).__name__}; load the part with "
                "igl_slicer.load_mesh(path or (V, F)), or pass it to slice_mesh"
            )
        self.mesh = mesh
        self.config = as_config(config)
        self.on_setup = on_setup
        self._solvers: dict[str, _MemoSolver] = {}
        if solver is not None:
            self._solvers[_geodesic_key(self.config)] = _MemoSolver(solver)
        self._features: dict[Any, tuple[Boundaries, CriticalPoints]] = {}
        self._one_sided: dict[Any, Boundaries] = {}  # a part with fewer than two loops: classified before any setup
        self.projector = SurfaceProjector(mesh)

    def solver(self, config: SliceConfig | None = None) -> _MemoSolver:
        """The (memoised) geodesic solver of ``config``'s backend, built on first use."""
        config = config if config is not None else self.config
        key = _geodesic_key(config)
        if key not in self._solvers:
            g = config.geodesic
            self._solvers[key] = _MemoSolver(make_solver(self.mesh, g.backend, progress=self.on_setup, **g.options()))
        return self._solvers[key]

    @staticmethod
    def _features_key(config: SliceConfig) -> str:
        d = config.to_dict()
        return repr((d["axis"], d["boundaries"], d["critical"], _geodesic_key(config)))

    def features(self, config: SliceConfig | None = None) -> tuple[Boundaries, CriticalPoints]:
        """The interface loops and critical points under ``config`` (cached per axis and rules)."""
        config = config if config is not None else self.config
        key = self._features_key(config)
        if key not in self._features:
            solver = self.solver(config)
            b = self._one_sided.get(key) or classify_as_configured(self.mesh, config.boundaries, config.axis, solver=solver)
            c = find_critical_points(self.mesh, axis=config.axis, config=config.critical, solver=solver,
                                     interfaces=interface_vertices(self.mesh, b))
            _log_balance(self.mesh, b, c)
            self._features[key] = (b, c)
        return self._features[key]

    def slice(
        self,
        config: SliceConfig | None = None,
        *,
        on_level: Callable[[int, float], None] | None = None,
        layer_height_mm: float | None = None,
        method=None,
        geodesic=None,
        axis=None,
        force: bool = False,
    ) -> SliceResult:
        """Slice the mesh into non-planar layers.

        Parameters
        ----------
        config : SliceConfig, optional
            Default: the slicer's configuration.
        on_level : callable, optional
            ``on_level(index, tau)`` after each level is extracted (the CLI's progress bar).
        layer_height_mm, method, geodesic, axis : optional
            Overrides of the configuration (layer height in mm whatever the mesh's units; field
            method, geodesic backend and build axis by name).
        force : bool
            Slice even when the part's height and the layer height make fewer than
            :data:`MIN_LAYERS` or more than :data:`MAX_LAYERS` layers, or more than the controller
            can place (then the cap is reported in ``warnings``).

        Returns
        -------
        SliceResult

        Raises
        ------
        LayerCountError
            The layer count is implausible (see ``force``); the message names the part's height,
            the layer height, the count and the likely cause (undeclared units).
        EmptyResultError
            No curve survived; the message says why.
        """
        config = _override(as_config(config) if config is not None else self.config, layer_height_mm, method,
                           geodesic, axis)
        if not isinstance(force, (bool, np.bool_)):  # "no" is truthy: it would force an 80 000-layer job
            raise ConfigError(f"force must be True or False, got {type(force).__name__} {force!r:.40}")
        if on_level is not None and not callable(on_level):
            raise ConfigError(f"on_level must be a function on_level(index, tau), got {type(on_level).__name__}")
        mesh = self.mesh
        if len(mesh.boundary_loops) < 2:  # one opening: a field that needs both sides fails before any setup
            key = self._features_key(config)  # (one loop: no middle rule, no solver; kept for features())
            if key not in self._one_sided:
                self._one_sided[key] = classify_as_configured(mesh, config.boundaries, config.axis)
            check_sides(mesh, self._one_sided[key], config.field.method)
        notes = check_layer_count(mesh, config, force=force)
        config = _relative_min_length(config)
        timings: dict[str, float] = {}
        t = time.perf_counter()
        solver = self.solver(config)
        timings["geodesic_setup"] = time.perf_counter() - t

        t = time.perf_counter()
        boundaries, critical = self.features(config)
        timings["features"] = time.perf_counter() - t

        t = time.perf_counter()
        fld = build_field(mesh, boundaries, critical.saddles, solver, config.field, axis=boundaries.axis)
        timings["field"] = time.perf_counter() - t
        notes += minima_notes(mesh, fld)

        t = time.perf_counter()
        grad = face_gradient_norm(mesh.V, mesh.F, fld.values)
        extractor = SegmentExtractor(mesh, fld.values)
        h = mesh.to_units(config.levels.layer_height_mm)
        extracted: list = []  # (tau, polylines) per level, finished together below

        def measure(tau: float) -> float:
            segments, polys = level_polylines(mesh, fld.values, tau, config.curves, extractor)
            extracted.append((float(segments.tau), polys))
            if on_level is not None:
                on_level(len(extracted) - 1, tau)
            return length_weighted_gradient(segments, grad)

        point_end = _point_ends(boundaries, fld)
        plan = tagas_levels(measure, h, effective_gradient(grad), config.levels, max_levels=MAX_LEVELS,
                            point_end=point_end["upper"])
        # phases 5-6 for every level at once: the surface queries go to the AABB tree in two calls
        polys = [p for _, level_polys in extracted for p in level_polys]
        curves = finish_polylines(mesh, polys, config.curves, self.projector)
        layers, start = [], 0
        for i, (tau, level_polys) in enumerate(extracted):
            layers.append(Layer(i, tau, tuple(curves[start : start + len(level_polys)])))
            start += len(level_polys)
        layers = _without_point_ends(layers, point_end, fld.method)
        timings["levels_and_curves"] = time.perf_counter() - t

        # partial layers where two full layers lie more than partial.h_max * h apart (issue 12)
        t = time.perf_counter()

        def extract(requests):
            # requests: [(per-vertex values, levels, screen[, faces])]. The levels of requests that
            # share their values (and faces: ascending, holding every face the levels cross) are
            # extracted together, all of them assembled together; the raw polylines that pass
            # screen ([points] -> [bool] over all the request's polylines; None keeps all) are
            # finished in one batch
            sizes = [len(r[1]) for r in requests]
            first = np.cumsum([0] + sizes).tolist()
            segments: list = [None] * first[-1]
            shared: dict = {}  # (id(values), id(faces)) -> the requests that share them
            for i, (values, _, _, *faces) in enumerate(requests):
                shared.setdefault((id(values), id(faces[0]) if faces else None), []).append(i)
            for group in shared.values():
                values, _, _, *faces = requests[group[0]]
                taus = [tau for i in group for tau in requests[i][1]]
                if values is fld.values:  # the field's own levels: its face sort
                    got = [extractor.extract(tau) for tau in taus]
                else:
                    got = extract_segments_batch(mesh, values, taus, faces[0] if faces else None)
                at = 0
                for i in group:
                    segments[first[i] : first[i + 1]] = got[at : at + sizes[i]]
                    at += sizes[i]
            kept = kept_polylines(mesh, segments, config.curves)
            per_level = []
            for (_, _, screen, *_), a, b in zip(requests, first, first[1:]):
                polys = kept[a:b]
                flat = [p for ps in polys for p in ps]
                ok = iter(screen([p.points for p in flat]) if screen is not None and flat else [True] * len(flat))
                per_level.append([[p for p in ps if next(ok)] for ps in polys])
            flat = [p for req in per_level for ps in req for p in ps]
            done = finish_polylines(mesh, flat, config.curves, self.projector)
            out, i = [], 0
            for req in per_level:
                out.append([])
                for ps in req:
                    out[-1].append(tuple(done[i : i + len(ps)]))
                    i += len(ps)
            return out

        gaps = partial_layers(mesh, fld.values, layers, h, config.partial, extract, self.projector)
        layers = list(interleave(layers, gaps.layers))
        timings["partial_layers"] = time.perf_counter() - t
        capped = capped_note(mesh, gaps.gaps, h, config.partial)
        if capped:
            notes.append(capped)
        if gaps.rough:
            _, rel, angle, at = gaps.rough[0]
            notes.append(
                f"{mesh.name}: in {len(gaps.rough)} of {len(plan.tau) - 1} gaps the surface is rough at the scale of the "
                f"layer height (neighbouring faces {angle:.0f} degrees apart, median), so distances along it exceed "
                f"the height it climbs and the full layers lie closer than {CLOSE_SPACING:g} h apart (median spacing "
                f"down to {rel:.2f} h, first near {[round(x * mesh.mm_per_unit, 1) for x in at]} mm); smooth or remesh "
                "it (MeshLab: Filters > Smoothing > Taubin Smooth) or slice with a larger layer height"
            )
        timings["total"] = sum(timings.values())
        log.info("sliced %s: %d layers, %d curves", mesh.name, len(layers), sum(len(layer.curves) for layer in layers))
        notes += _check_result(mesh, config, plan, layers)
        notes += _chord_notes(mesh, config, layers, self.projector)
        for note in notes:
            log.warning("%s", note)
        # the boundary stage logged its own warnings; the middle-range notes are the command line's to print
        notes = [*boundaries.warnings, *middle_range_notes(boundaries), *notes]
        return SliceResult(mesh, config, boundaries, critical, fld, plan, tuple(layers), grad, timings, tuple(notes))

    def describe(self, config: SliceConfig | None = None) -> dict:
        """The facts ``igl-slicer info`` reports (:func:`describe_mesh`) under ``config``."""
        config = config if config is not None else self.config
        return describe_mesh(self.mesh, *self.features(config))


def mesh_record(mesh: Mesh) -> dict:
    """What a slices file records of its mesh: :meth:`Mesh.identity` and the intake repairs.

    ``repairs`` holds the non-zero repair counts (empty for a clean input); when there are any,
    ``note`` says that counts, fingerprint and face indices refer to the repaired mesh. ``intake``
    (only when set) holds the load options that are not the defaults (``keep_largest``,
    ``weld_tolerance``), so :func:`igl_slicer.intake.load_sliced_mesh` reads the mesh the same way.
    """
    out = mesh.identity()
    repairs = {k: int(mesh.report.get(k, 0)) for k in REPAIR_KEYS if mesh.report.get(k, 0)}
    out["repairs"] = repairs
    if repairs:
        out["note"] = REPAIRED_NOTE
    intake = intake_options(mesh)
    if intake:
        out["intake"] = intake
    return out


def part_height_mm(mesh: Mesh, axis) -> float:
    """The part's extent along the build axis, in mm."""
    h = mesh.heights(axis_vector(axis))
    return float(np.ptp(h)) * mesh.mm_per_unit if len(h) else 0.0


def expected_layers(mesh: Mesh, config: SliceConfig) -> float:
    """About how many layers the part makes: its height along the axis over the layer height."""
    return part_height_mm(mesh, config.axis) / config.levels.layer_height_mm


def _units_hint(mesh: Mesh, span_mm: float, h_mm: float) -> str:
    """``'; are its coordinates in m? pass --units m'`` for the unit that makes a plausible count;
    nothing for a count within 10x of :data:`MIN_LAYERS` (a short part or a thick layer, not a
    unit slip: the units differ by 10x at least)."""
    here = mesh.mm_per_unit

    def count(u: str) -> float:
        return span_mm / here * UNIT_MM[u] / h_mm

    if MIN_LAYERS / 10 <= count(mesh.units) < MIN_LAYERS:
        return ""

    for u in COMMON_UNITS:  # the most common unit that makes a plausible count
        if u != mesh.units and MIN_LAYERS <= count(u) <= MAX_LAYERS:
            return f"; are its coordinates in {u}, not {mesh.units}? pass --units {u}"
    return f"; check the units of its coordinates (--units, now {mesh.units})"


#: levels.step_max may make layers up to this many times thinner than asked with a warning; more is refused
MAX_THINNER = 2.0


def check_layer_count(mesh: Mesh, config: SliceConfig, *, force: bool = False) -> list[str]:
    """Refuse (or, with ``force``, warn about) a layer count that cannot be what the user meant.

    Returns the warnings (with ``force``); raises :class:`LayerCountError` otherwise. Checked
    before any work: the part's height along the axis over the layer height must give between
    :data:`MIN_LAYERS` and :data:`MAX_LAYERS` layers, no more than the controller's cap
    (:func:`~igl_slicer.levels.level_cap`: ``1 / levels.step_min + 1`` levels), and no fewer than
    ``levels.step_max`` lets it take (``1 / step_max`` steps): up to :data:`MAX_THINNER` times
    thinner layers than asked are a warning (a short part), more are refused.
    """
    h_mm = config.levels.layer_height_mm
    span = part_height_mm(mesh, config.axis)
    n = span / h_mm
    cap = level_cap(config.levels, MAX_LEVELS)
    what = (f"{mesh.name}: the part is {span:.4g} mm tall along the build axis and the layer height is "
            f"{h_mm:.4g} mm, about {n:.4g} layers")
    again = "--force (force=True) slices anyway"
    extent = mesh.bbox_diagonal * mesh.mm_per_unit
    if n < MIN_LAYERS and span <= 1e-6 * extent:  # no layer height makes layers of a flat part
        msg = (f"{what}: it is flat along the build axis ({span:.3g} mm tall over a {extent:.4g} mm extent), so "
               "no layer height gives layers by height; choose an axis along which it rises (--axis), or, for "
               f"layers that follow the surface between named loops (--lower/--upper), {again}")
    elif n < MIN_LAYERS:
        hint = _units_hint(mesh, span, h_mm)
        msg = (f"{what} (fewer than {MIN_LAYERS}){hint}; {'or ' if hint else ''}give a layer height "
               f"near {span / 20:.3g} mm; {again}")
    elif n > MAX_LAYERS:
        msg = (f"{what} (more than {MAX_LAYERS:.0e}){_units_hint(mesh, span, h_mm)}; or give a larger "
               f"--layer-height; {again}")
    elif n > cap:
        msg = (f"{what}, but the level controller places at most {cap} (levels.step_min = "
               f"{config.levels.step_min:g}), so layers would be up to {n / cap:.3g} times thicker than asked"
               f"{_units_hint(mesh, span, h_mm)}; or lower levels.step_min below {1.0 / n:.2g} or raise --layer-height; {again} (with the cap)")
    elif n * (1.0 + COUNT_SLACK) < 1.0 / config.levels.step_max:
        # every step is at most step_max of the field: at least 1 / step_max of them, whatever h
        fewest = math.ceil(1.0 / config.levels.step_max * (1.0 - COUNT_SLACK))
        msg = (f"{what}, but levels.step_max = {config.levels.step_max:g} makes the level controller take at least "
               f"{fewest} steps, so layers would be about {fewest / n:.3g} times thinner than asked "
               f"({span / fewest:.3g} mm); raise levels.step_max to {1.0 / n:.2g} or more, or lower --layer-height "
               f"to {span / fewest:.3g} mm; {again}")
        if fewest <= MAX_THINNER * n:  # a few layers more on a short part: said, not refused
            return [msg.replace(f"; {again}", "").replace("would be", "are")]
    else:
        return []
    if not force:
        raise LayerCountError(msg)
    return [msg.replace(f"; {again} (with the cap)", "").replace(f"; {again}", "") + " (sliced anyway: force)"]


def _point_ends(boundaries: Boundaries, fld: ScalarField) -> dict[str, bool]:
    """Per side, whether the field's extreme there is a point inside the part, not on a loop.

    A dome's field (``lower``, ``planar``) ends at its apex, a bowl's starts at its lowest point:
    the side has no loop, or the field's extreme vertex is on none of them (``planar`` on a part
    whose highest point is not on a loop; ``lower`` where the farthest point from the lower loops is
    not on an upper one). The interface-exact fields end on their loops.
    """
    out = {}
    for side, extreme in (("lower", np.argmin), ("upper", np.argmax)):
        loops = boundaries.loops_on(side)
        out[side] = not loops or not np.isin(int(extreme(fld.values)), boundaries.side_vertices(side))
    return out


def _without_point_ends(layers: list[Layer], point_end: dict[str, bool], method: str) -> list[Layer]:
    """``layers`` without the empty levels at a point end (:func:`_point_ends`), renumbered: the
    level there is a point, or a curve shorter than a print keeps, and no layer to print. The
    single-distance and ``planar`` fields' end levels are points unless a loop is level there,
    and empty ones go too. (An interface-exact field's empty terminal level is kept: its loop
    should be there.)"""
    start, stop = 0, len(layers)
    baseline = method in ("planar", "lower", "upper")
    if point_end["upper"] or baseline:
        while stop > start and not layers[stop - 1].curves:
            stop -= 1
    if point_end["lower"] or baseline:
        while start < stop and not layers[start].curves:
            start += 1
    if (start, stop) == (0, len(layers)):
        return layers
    return [Layer(i, layer.level, layer.curves) for i, layer in enumerate(layers[start:stop])]


def minima_notes(mesh: Mesh, fld: ScalarField) -> list[str]:
    """One line on the interior minima the field keeps: each starts a layer curve over nothing.

    After :func:`~igl_slicer.field.lift_minima` they lie at minima of the part's height (overhangs
    the build direction cannot avoid: bridges that need support); with ``field.lift_minima = false``
    the spurious ones are counted too.
    """
    lift = fld.minima
    if lift is None or lift.remaining.size == 0:
        return []
    air = ~lift.on_bed if lift.on_bed.size == lift.remaining.size else np.ones(lift.remaining.size, dtype=bool)
    if not air.any():  # every start stands on the bed (a cup's flat base)
        return []
    remaining, at_min = lift.remaining[air], lift.at_height_minimum[air]
    v = int(remaining[0])  # the lowest in the field: the first printed
    where = ", ".join(f"{x:.4g}" for x in mesh.V[v])
    real = int(at_min.sum())
    spurious = remaining.size - real
    line = (f"{mesh.name}: {remaining.size} layer curve(s) start in mid-air at interior minima of the field "
            f"({real} at minima of the part's height), first at vertex {v} ({where}) {mesh.units}: "
            "support them there or choose another build axis")
    if spurious and not lift.enabled:
        line += f"; {spurious} are no height minima: field.lift_minima = true removes them"
    elif spurious:
        line += (f"; {spurious} are no height minima that lifting the field (field.lift_minima) could not "
                 "remove: check the interface loops there (`igl-slicer info`)")
    return [line]


def _relative_min_length(config: SliceConfig) -> SliceConfig:
    """The default eq. 41 length threshold, at most :data:`MIN_LENGTH_FRACTION` of the layer height."""
    default = CurvesConfig().min_length_mm
    if config.curves.min_length_mm != default:
        return config
    eps = min(default, MIN_LENGTH_FRACTION * config.levels.layer_height_mm)
    return config if eps == default else config.replace(**{"curves.min_length_mm": eps})


def middle_range_notes(boundaries) -> list[str]:
    """One line per loop in the middle of the build range whose side a rule decided (not an
    override, not a crack or pinhole, which the boundary stage warns of itself)."""
    return [
        f"loop {loop.id} lies in the middle of the build range; the {loop.rule} rule made it {loop.side} (margin "
        f"{loop.margin:.3g} {loop.margin_unit}); check it with `igl-slicer info` or set it with --lower/--upper {loop.id}"
        for loop in boundaries.loops
        if loop.middle_range and loop.rule != "override" and not loop.defect
    ]


def _check_result(mesh: Mesh, config: SliceConfig, plan: LevelPlan, layers) -> list[str]:
    """Raise :class:`EmptyResultError` for no curves; return warnings for a suspicious result."""
    n_curves = sum(len(layer.curves) for layer in layers)
    if n_curves == 0:
        c = config.curves
        raise EmptyResultError(
            f"{mesh.name}: slicing gave 0 curves on {len(layers)} levels: every level curve had fewer than "
            f"curves.min_points = {c.min_points} points or was shorter than curves.min_length_mm = "
            f"{c.min_length_mm:g} mm (the part is {part_height_mm(mesh, config.axis):.4g} mm tall); lower "
            "those settings or check --units"
        )
    notes = []
    cap = level_cap(config.levels, MAX_LEVELS)
    if plan.truncated or plan.clamped_steps:  # the controller's own levels (the partial layers are extra)
        notes.append(f"{mesh.name}: the level controller clamped {plan.clamped_steps} of {len(plan.tau) - 1} steps to "
                     f"levels.step_min = {config.levels.step_min:g} (it places at most {cap} levels)"
                     + (" and stopped at max_levels before the top" if plan.truncated else "")
                     + "; layers are thicker than asked there")
    empty = sum(1 for layer in layers if not layer.curves)
    if empty > len(layers) // 2:
        notes.append(f"{mesh.name}: {empty} of {len(layers)} levels have no curves; check curves.min_length_mm "
                     "and curves.min_points")
    return notes


def _chord_notes(mesh: Mesh, config: SliceConfig, layers, projector: SurfaceProjector) -> list[str]:
    """One line if the straight moves between neighbouring curve points stray more than half a layer
    height from the surface (too few ``curves.samples`` for a long curve: its chords cut through the
    part, which the metrics, measured at the points, do not see). Only chords longer than h are
    looked at (a shorter one cannot stray by more than h / 2)."""
    h = config.levels.layer_height_mm / mesh.mm_per_unit
    pts = [c.points for layer in layers for c in layer.curves]
    if not pts:
        return []
    A = np.concatenate([P[:-1] for P in pts])
    B = np.concatenate([P[1:] for P in pts])
    long = np.flatnonzero(np.linalg.norm(B - A, axis=1) > h)
    if long.size == 0:
        return []
    mid = (A[long] + B[long]) / 2
    Q, _, _ = projector.project(mid)
    off = np.linalg.norm(Q - mid, axis=1)
    bad = off > 0.5 * h
    if not bad.any():
        return []
    mm = mesh.mm_per_unit
    return [f"{mesh.name}: {int(bad.sum())} straight moves between neighbouring curve points stray up to "
            f"{off.max() * mm:.3g} mm from the surface (more than half the layer height, "
            f"{config.levels.layer_height_mm:g} mm): curves.samples = {config.curves.samples} points per curve is "
            "too few for the longest curves; raise --samples"]


def _override(config: SliceConfig, layer_height_mm=None, method=None, geodesic=None, axis=None) -> SliceConfig:
    changes: dict[str, Any] = {}
    if layer_height_mm is not None:
        changes["levels.layer_height_mm"] = layer_height_mm
    if method is not None:
        changes["field.method"] = method
    if geodesic is not None:
        changes["geodesic"] = geodesic
    if axis is not None:
        changes["axis"] = axis
    return config.replace(**changes) if changes else config


def slice_mesh(
    source,
    *,
    layer_height_mm: float | None = None,
    units: str = "mm",
    method=None,
    geodesic=None,
    axis=None,
    config: SliceConfig | None = None,
    on_level: Callable[[int, float], None] | None = None,
    force: bool = False,
    keep_largest: bool = False,
    weld_tolerance: float | None = None,
) -> SliceResult:
    """Load (if needed) and slice a part in one call.

    Parameters
    ----------
    source : str, Path, (V, F) or Mesh
        A mesh file (OBJ/STL/PLY/OFF/NPZ), arrays ``(V (n, 3), F (m, 3))`` or a loaded mesh.
    layer_height_mm : float, optional
        Target layer height in mm (default: the config's, 15 mm).
    units : str
        The units of the file's or arrays' coordinates (ignored for a Mesh, which declares its own).
    method, geodesic, axis : optional
        Field method, geodesic backend and build axis (default: the config's).
    config : SliceConfig, optional
    on_level : callable, optional
        See :meth:`Slicer.slice`.
    force : bool
        See :meth:`Slicer.slice`.
    keep_largest, weld_tolerance : optional
        How a path or arrays are loaded (see :func:`igl_slicer.intake.load_mesh`; a Mesh is
        already loaded, so giving them with one is a :class:`ConfigError`).

    Returns
    -------
    SliceResult
    """
    if isinstance(source, Mesh):
        if keep_largest or weld_tolerance is not None:
            raise ConfigError("slice_mesh: keep_largest and weld_tolerance apply when loading; the Mesh given is "
                              "loaded already: pass them to load_mesh, or give slice_mesh the path")
        mesh = source
    else:
        mesh = load_mesh(source, units=units, keep_largest=keep_largest, weld_tolerance=weld_tolerance)
    return Slicer(mesh, config).slice(on_level=on_level, layer_height_mm=layer_height_mm, method=method,
                                      geodesic=geodesic, axis=axis, force=force)


def describe_mesh(mesh: Mesh, boundaries: Boundaries | None = None, critical: CriticalPoints | None = None) -> dict:
    """What ``igl-slicer info`` reports of a mesh, as a JSON-ready dict.

    Topology, manifoldness, bounding box, interface loops, critical points and intake repairs;
    the loops and critical points are computed with the defaults when not given.
    """
    if boundaries is None:
        boundaries = classify_boundaries(mesh)
    if critical is None:
        critical = find_critical_points(mesh, axis=boundaries.axis, interfaces=interface_vertices(mesh, boundaries))
    lo, hi = mesh.bbox
    return {
        "name": mesh.name,
        "units": mesh.units,
        "vertices": mesh.n_vertices,
        "faces": mesh.n_faces,
        "edges": int(len(mesh.edges)),
        "components": mesh.n_components,
        "genus": int(mesh.genus),
        "euler_characteristic": int(mesh.euler_characteristic),
        "manifold": {"edge": bool(igl.is_edge_manifold(mesh.F)[0]),
                     "vertex": bool(np.all(igl.is_vertex_manifold(mesh.F)))},
        "bbox": {"min": lo.tolist(), "max": hi.tolist(), "units": mesh.units},
        "mean_edge_length": mesh.mean_edge_length,
        "fingerprint": mesh.fingerprint,
        "loops": [{**d, "boundary_term": critical.loop_term(loop.vertices)}
                  for d, loop in zip(boundaries.to_dict(), boundaries.loops)],
        "warnings": list(boundaries.warnings),
        "critical_points": critical.to_dict(mesh),
        "repairs": {k: int(mesh.report.get(k, 0)) for k in REPAIR_KEYS},
        "self_intersecting_faces": int(mesh.report.get("self_intersecting_faces", 0)),
        "intake": mesh.report,
    }


def interface_vertices(mesh: Mesh, boundaries: Boundaries) -> np.ndarray:
    """(n,) int8: -1 on the vertices of lower loops, +1 on upper ones (``find_critical_points(interfaces=)``)."""
    out = np.zeros(mesh.n_vertices, dtype=np.int8)
    out[boundaries.lower] = -1
    out[boundaries.upper] = 1
    return out


def _log_balance(mesh: Mesh, boundaries: Boundaries, critical: CriticalPoints) -> None:
    """Log (INFO) the boundary loops that carry critical points: a fact, nothing to fix.

    The interior critical points and the boundary ones together always give the Euler
    characteristic; boundary ones arise where a loop is not at one height or its neighbours'
    order splits a loop vertex's lower link. The saddle-aware bias uses the interior saddles.
    """
    if critical.balanced:
        return
    loops = [loop.id for loop in boundaries.loops if critical.loop_term(loop.vertices)]
    log.info("%s: interior critical points give Euler balance %d; boundary loops (ids) %s carry %+d (Euler characteristic %d)",
             mesh.name, critical.euler_balance, loops, critical.refined_boundary_index, critical.euler_characteristic)

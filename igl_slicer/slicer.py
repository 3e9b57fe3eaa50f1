"""The pipeline (paper sec. 2): ``slice_mesh(mesh, config) -> SliceResult``, and nothing else.

Stages run in the paper's order, each a call into its module; one geodesic solver serves them all
(factored once, every query memoised so no distance is computed twice).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .boundaries import Boundaries, classify_boundaries
from .config import SliceConfig
from .critical import CriticalPoints, find_critical_points
from .curves import Curve, SegmentExtractor, SurfaceProjector, finish_polylines, length_weighted_gradient, level_polylines
from .field import ScalarField, build_field
from .geodesics import make_solver
from .levels import LevelPlan, effective_gradient, face_gradient_norm, tagas_levels
from .mesh import Mesh

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Layer:
    """One iso-level: its index (print order), field level tau and its curves."""

    index: int
    level: float
    curves: tuple[Curve, ...]

    @property
    def closed(self) -> bool:
        return all(c.closed for c in self.curves)


@dataclass(frozen=True)
class SliceResult:
    """Everything the pipeline produced; metrics and exports need no recomputation."""

    mesh: Mesh
    config: SliceConfig
    boundaries: Boundaries
    critical: CriticalPoints
    field: ScalarField
    plan: LevelPlan
    layers: tuple[Layer, ...]
    face_gradient: np.ndarray  #: (m,) |grad F| per face, 1/mesh units
    timings: dict = field(default_factory=dict)

    @property
    def curves(self) -> list[Curve]:
        return [c for layer in self.layers for c in layer.curves]

    def summary(self) -> dict:
        curves = self.curves
        n_closed = sum(c.closed for c in curves)
        return {
            "layers": len(self.layers),
            "curves": len(curves),
            "closed_curves": n_closed,
            "open_curves": len(curves) - n_closed,
            "closed_fraction": n_closed / len(curves) if curves else 1.0,
            "saddles": int(len(self.critical.saddles)),
            "path_length": float(sum(c.length for c in curves)),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }


class _MemoSolver:
    """A solver wrapper that answers a repeated source set from memory."""

    def __init__(self, solver):
        self._solver = solver
        self.name = solver.name
        self.mesh = solver.mesh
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


def slice_mesh(
    mesh: Mesh,
    config: SliceConfig = SliceConfig(),
    *,
    solver=None,
    on_level: Callable[[int, float], None] | None = None,
) -> SliceResult:
    """Slice ``mesh`` into non-planar layers.

    Parameters
    ----------
    mesh : Mesh
        A validated open surface (:func:`igl_slicer.intake.load_mesh`).
    config : SliceConfig
        The layer height is in mm whatever ``mesh.units``.
    solver : GeodesicSolver, optional
        Reuse a solver built for this mesh (e.g. across methods); built from ``config.geodesic``
        otherwise.
    on_level : callable, optional
        ``on_level(index, tau)`` after each level is extracted (the CLI's progress bar).

    Returns
    -------
    SliceResult
    """
    timings: dict[str, float] = {}
    t = time.perf_counter()
    solver = _MemoSolver(solver if solver is not None else make_solver(mesh, config.geodesic.value))
    timings["geodesic_setup"] = time.perf_counter() - t

    t = time.perf_counter()
    boundaries = classify_boundaries(mesh, config.axis, config.boundaries.delta, solver=solver,
                                     middle=config.boundaries.middle)
    timings["boundaries"] = time.perf_counter() - t

    t = time.perf_counter()
    critical = find_critical_points(mesh, axis=config.axis, config=config.critical, solver=solver)
    timings["critical_points"] = time.perf_counter() - t

    t = time.perf_counter()
    fld = build_field(mesh, boundaries, critical.saddles, solver, config.field, axis=boundaries.axis)
    timings["field"] = time.perf_counter() - t

    t = time.perf_counter()
    grad = face_gradient_norm(mesh.V, mesh.F, fld.values)
    projector = SurfaceProjector(mesh)
    extractor = SegmentExtractor(mesh, fld.values)
    h = mesh.to_units(config.levels.layer_height_mm)
    extracted: list = []  # (tau, polylines) per level, finished together below

    def measure(tau: float) -> float:
        segments, polys = level_polylines(mesh, fld.values, tau, config.curves, extractor)
        extracted.append((float(segments.tau), polys))
        if on_level is not None:
            on_level(len(extracted) - 1, tau)
        return length_weighted_gradient(segments, grad)

    plan = tagas_levels(measure, h, effective_gradient(grad), config.levels)
    # phases 5-6 for every level at once: the surface queries go to the AABB tree in two calls
    curves = finish_polylines(mesh, [p for _, polys in extracted for p in polys], config.curves, projector)
    layers, start = [], 0
    for i, (tau, polys) in enumerate(extracted):
        layers.append(Layer(i, tau, tuple(curves[start : start + len(polys)])))
        start += len(polys)
    layers = tuple(layers)
    timings["levels_and_curves"] = time.perf_counter() - t
    timings["total"] = sum(timings.values())
    log.info("sliced %s: %d layers, %d curves", mesh.name, len(layers), sum(len(l.curves) for l in layers))
    return SliceResult(mesh, config, boundaries, critical, fld, plan, layers, grad, timings)

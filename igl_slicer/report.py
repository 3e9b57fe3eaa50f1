"""Pictures of a layer set: a self-contained interactive HTML report and a static PNG.

:func:`html_report` / :func:`write_html_report` make ONE HTML file that opens offline (plotly's
JavaScript is inlined): the mesh (translucent), the layers as lines coloured by print order or by
h_eff / h (buttons switch), partial layers set apart, seams and travels of the planned toolpath
(:func:`igl_slicer.toolpath.organize.organize`: closed paths start at their seam, travels lift
from the end of one path over what is printed and descend to the start of the next), the lower and upper interface loops, the
saddles, the numbers of :meth:`igl_slicer.metrics.Evaluation.summary` as a table and a histogram
of h_eff / h with the on-target band. :func:`figure` and :func:`histogram_figure` return the two
plotly figures themselves (for notebooks).

:func:`plot` / :func:`write_png` draw the static picture with matplotlib (a 3D view of the layers
and interfaces beside the h_eff / h histogram) without touching pyplot's global state (no
``plt.show()``, no backend switch): the figure renders with Agg.

Display budget. A big part is decimated for display and the page says so: the mesh above
``max_mesh_faces`` faces by pymeshlab's quadric edge collapse (after a numpy vertex clustering
when it has more than 3x the budget), the layers above ``max_points``
points by keeping every k-th point of each curve (its first and last kept, so closed curves stay
closed). Coordinates are stored as float32 (plotly's base64 typed arrays). The output is
deterministic: fixed div ids, no random ids, no time stamps.

plotly and matplotlib are optional (the ``viz`` extra). They are imported inside the functions
that draw, because they are optional dependencies, not to dodge an import cycle: the slicer
imports this module for :meth:`~igl_slicer.slicer.SliceResult.report` and must stay importable
without them. A missing one raises :class:`~igl_slicer.errors.MissingDependencyError`, whose
message says what to install.
"""

from __future__ import annotations

import html
import io
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .boundaries import Boundaries, classify_as_configured, recorded_settings
from .errors import ConfigError, MissingDependencyError, SlicesFileError
from .toolpath.organize import Toolpath, organize
from .files import atomic_write_bytes, atomic_write_text
from .mesh import Mesh, axis_vector
from .meshlab import load_pymeshlab
from .metrics import H_BAND, Evaluation, effective_layer_height, with_surface_normals
from .model import Layer, Slices

log = logging.getLogger(__name__)

__all__ = [
    "figure",
    "histogram_figure",
    "html_report",
    "plot",
    "require_matplotlib",
    "require_plotly",
    "write_html_report",
    "write_png",
]

#: Mesh faces shown in the HTML report before the mesh is decimated for display.
MAX_MESH_FACES = 40_000
#: Layer points shown in the HTML report (and the PNG) before the curves are subsampled.
MAX_POINTS = 150_000
#: h_eff / h shown on the colour scale and histogram (larger values are drawn at the top).
REL_RANGE = (0.0, 2.0)
#: The div ids of the report's two plots.
DIV_3D, DIV_HIST = "igl-slicer-layers", "igl-slicer-h-eff"
#: Colour of points without h_eff (the first layer, and points with no layer below).
NO_VALUE = "#b0b0b0"
#: h_eff / h colours: thin (blue) .. on target (green) .. thick (red); positions in REL_RANGE.
REL_COLORS = ((0.0, "#313695"), (0.25, "#4575b4"), (0.5, "#1a9850"), (0.75, "#f46d43"), (1.0, "#a50026"))
LOWER_COLOR, UPPER_COLOR, SADDLE_COLOR, SEAM_COLOR, TRAVEL_COLOR = "#111111", "#8e44ad", "#ffc400", "#ff7f0e", "#7f7f7f"
PARTIAL_COLOR = "#e377c2"
#: Legend swatch of the layer traces per colouring (their own colours are per point, which a legend
#: cannot draw): the middle of the print order scale (Viridis), on target for h_eff / h.
SWATCH_COLORS = {"order": "#21918c", "h": "#1a9850"}
_INSTALL = 'pip install "igl_slicer[viz]"'


# ============================================================================ optional dependencies
def require_plotly():
    """``plotly.graph_objects``, or :class:`MissingDependencyError` saying what to install."""
    try:
        import plotly.graph_objects as go
    except ImportError:
        raise MissingDependencyError(f"the HTML report needs plotly, which is not installed; {_INSTALL}") from None
    return go


def require_matplotlib():
    """``matplotlib.figure.Figure`` (3D axes registered), or :class:`MissingDependencyError`."""
    try:
        import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingDependencyError(f"the PNG plot needs matplotlib, which is not installed; {_INSTALL}") from None
    return Figure


# ============================================================================ what is drawn
@dataclass(frozen=True)
class _Scene:
    """Everything both renderers draw, in mesh units, already subsampled for display."""

    name: str
    units: str
    axis: np.ndarray
    layer_height_mm: float
    layers: tuple[Layer, ...]  # print order, as given
    points: tuple[tuple[np.ndarray, ...], ...]  # per layer, per curve: displayed points
    rel: tuple[tuple[np.ndarray, ...], ...]  # per layer, per curve: h_eff / h at the displayed points
    rel_all: np.ndarray  # h_eff / h at every unique point of layers 1.. (histogram), NaN kept
    seams: np.ndarray  # (s, 3) first point of every closed curve of the planned toolpath
    travels: tuple  # (k, 3) waypoints from the end of one path to the start of the next, in print order
    lower: tuple[np.ndarray, ...]  # closed polylines of the lower interface loops
    upper: tuple[np.ndarray, ...]
    saddles: np.ndarray  # (k, 3)
    n_points: int  # layer points before subsampling
    n_shown: int  # after
    step: int  # every step-th point kept
    summary: dict | None


def _as_layers(slices) -> tuple[tuple[Layer, ...], Slices | None]:
    if isinstance(slices, Slices):
        return slices.layers, slices
    layers = tuple(slices)
    if not all(isinstance(layer, Layer) for layer in layers):
        raise SlicesFileError("the report takes a Slices or a sequence of Layer (in print order)")
    return layers, None


def _loop_polylines(mesh: Mesh, boundaries, axis, config=None) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Closed (k+1, 3) polylines of the lower and upper loops.

    ``boundaries`` is a :class:`Boundaries`, a pair ``(lower, upper)`` of vertex indices (one
    array each or a list of loops; unordered sets are matched to the mesh's ordered boundary
    loops), or None (classified here along ``axis``, with the ``[boundaries]`` settings of the
    slices' ``config`` if they have one: the loops as their slice run classified them).
    """
    if boundaries is None:
        boundaries = classify_as_configured(mesh, recorded_settings(config), axis)
    if isinstance(boundaries, Boundaries):
        sides = [[loop.vertices for loop in boundaries.loops_on(s)] for s in ("lower", "upper")]
    else:
        try:
            lower, upper = boundaries
        except (TypeError, ValueError):
            raise ConfigError("boundaries must be a Boundaries, a pair (lower, upper) of vertex indices, or None") from None
        sides = []
        for given in (lower, upper):
            flat = (np.concatenate([np.asarray(g).reshape(-1) for g in given]) if isinstance(given, (list, tuple))
                    and given and np.ndim(given[0]) == 1 else np.asarray(given).reshape(-1)).astype(np.int64)
            if flat.size and (flat.min() < 0 or flat.max() >= mesh.n_vertices):
                raise ConfigError(f"interface vertex indices must lie in [0, {mesh.n_vertices})")
            member = np.zeros(mesh.n_vertices, dtype=bool)
            member[flat] = True
            sides.append([loop for loop in mesh.boundary_loops if member[loop].mean() > 0.5])
    out = []
    for loops in sides:
        out.append(tuple(mesh.V[np.append(v, v[:1])] for v in loops if len(v) > 1))
    return out[0], out[1]


def _rel_heights(layers, mesh: Mesh, h_mm: float, evaluation: Evaluation | None):
    """h_eff / h per layer, per curve, aligned with the points (from the evaluation if it fits)."""
    if evaluation is not None and len(evaluation.h_eff) == len(layers) and all(
        len(hs) == len(layer.curves) and all(len(a) == c.n_points for a, c in zip(hs, layer.curves))
        for hs, layer in zip(evaluation.h_eff, layers)
    ):
        h = float(evaluation.layer_height_mm)
        return tuple(tuple(np.asarray(a) / h for a in hs) for hs in evaluation.h_eff)
    h = mesh.to_units(h_mm)
    heights = effective_layer_height(with_surface_normals(layers, mesh), h)
    return tuple(tuple(a / h for a in hs) for hs in heights)


def _keep(n: int, step: int) -> np.ndarray:
    """Every ``step``-th index of ``n`` points, the last always kept."""
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _scene(slices, mesh: Mesh, boundaries, saddles, evaluation, max_points: int, layer_height_mm,
           toolpath: Toolpath | None = None) -> _Scene:
    layers, meta = _as_layers(slices)
    if not layers or not any(layer.curves for layer in layers):
        raise SlicesFileError("the layer set has no curves; nothing to draw")
    if meta is not None and meta.units != mesh.units:
        raise ConfigError(f"the slices are in {meta.units!r} but the mesh is declared in {mesh.units!r}; "
                          f"load the mesh with units={meta.units!r}")
    if not (isinstance(max_points, int) and max_points >= 100):
        raise ConfigError(f"max_points={max_points!r} must be an integer >= 100")
    h_mm = layer_height_mm if layer_height_mm is not None else (
        meta.layer_height_mm if meta is not None else evaluation.layer_height_mm if evaluation is not None else None)
    if h_mm is None:
        raise ConfigError("pass layer_height_mm (or a Slices, or an evaluation) so h_eff / h can be drawn")
    axis = axis_vector(meta.axis if meta is not None else "z")
    rel = _rel_heights(layers, mesh, float(h_mm), evaluation)
    n_points = sum(c.n_points for layer in layers for c in layer.curves)
    step = max(1, int(np.ceil(n_points / max_points)))
    pts, vals = [], []
    for layer, rs in zip(layers, rel):
        keep = [_keep(c.n_points, step) for c in layer.curves]
        pts.append(tuple(c.points[k] for c, k in zip(layer.curves, keep)))
        vals.append(tuple(r[k] for r, k in zip(rs, keep)))
    n_shown = sum(len(p) for ps in pts for p in ps)
    rel_all = np.concatenate([r[:-1] if c.closed else r for layer, rs in zip(layers[1:], rel[1:])
                              for c, r in zip(layer.curves, rs)] or [np.zeros(0)])
    planned = Slices(layers, units=mesh.units, layer_height_mm=float(h_mm), axis=axis)  # h given or the file's
    if toolpath is None:  # the caller's (the one it exports) draws what it prints; else the default one
        toolpath = organize(planned, mesh)
    elif toolpath.units != mesh.units:
        raise ConfigError(f"the toolpath is in {toolpath.units!r} but the mesh in {mesh.units!r}; organise it on this mesh")
    seams = toolpath.points[toolpath.seams]
    travels = tuple(np.asarray(w, dtype=np.float64).reshape(-1, 3) for w in toolpath.travels[1:])
    lower, upper = _loop_polylines(mesh, boundaries, axis, meta.config if meta is not None else None)
    s = np.zeros(0, dtype=np.int64) if saddles is None else np.asarray(saddles, dtype=np.int64).reshape(-1)
    if s.size and (s.min() < 0 or s.max() >= mesh.n_vertices):
        raise ConfigError(f"saddle vertex indices must lie in [0, {mesh.n_vertices})")
    name = (meta.mesh or {}).get("name") if meta is not None and meta.mesh else None
    return _Scene(
        name=str(name or mesh.name), units=mesh.units, axis=axis, layer_height_mm=float(h_mm), layers=layers,
        points=tuple(pts), rel=tuple(vals), rel_all=rel_all, seams=seams, travels=travels, lower=lower,
        upper=upper, saddles=mesh.V[s], n_points=n_points, n_shown=n_shown, step=step,
        summary=evaluation.summary() if evaluation is not None else None,
    )


def _cluster(V: np.ndarray, F: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: one vertex (the mean) per occupied grid cell of side ``cell``; faces that
    collapse are dropped, duplicates kept once (first orientation)."""
    key = np.floor((V - V.min(axis=0)) / cell).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = int(inv.max()) + 1
    count = np.bincount(inv, minlength=n).astype(np.float64)
    C = np.stack([np.bincount(inv, weights=V[:, d], minlength=n) for d in range(3)], axis=1) / count[:, None]
    G = inv[F]
    G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 2] != G[:, 0])]
    _, first = np.unique(np.sort(G, axis=1), axis=0, return_index=True)
    G = G[np.sort(first)]
    used, G = np.unique(G, return_inverse=True)
    return C[used], G.reshape(-1, 3)


def _decimate(mesh: Mesh, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's (V, F) reduced to about ``max_faces`` faces for display (unchanged if smaller).

    pymeshlab's quadric edge collapse does it; on a mesh with more than 3x the budget a vertex
    clustering (:func:`_cluster`, numpy) first brings it to about 2x, since the collapse alone
    takes ~30 s on 600k faces and the clustering + collapse ~5 s.
    """
    if mesh.n_faces <= max_faces:
        return mesh.V, mesh.F
    pymeshlab = load_pymeshlab()  # deferred: start-up time; on a long-lived thread (see igl_slicer.meshlab)

    V, F = mesh.V, mesh.F
    if len(F) > 3 * max_faces:
        cell = float(np.sqrt(2.0 * mesh.face_areas.sum() / (2 * max_faces)))
        V, F = _cluster(V, F, cell)
        if len(F) > 3 * max_faces:  # the estimate assumes about two faces per occupied cell
            V, F = _cluster(V, F, cell * float(np.sqrt(len(F) / (2 * max_faces))))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.ascontiguousarray(V), face_matrix=F.astype(np.int32)))
    if ms.current_mesh().face_number() > max_faces:
        ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(max_faces), preserveboundary=True,
                                                    preservenormal=True, optimalplacement=True)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)


def _ordinal(k: int) -> str:
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _display_note(scene: _Scene, mesh: Mesh, shown_faces: int) -> str:
    parts = []
    if shown_faces < mesh.n_faces:
        how = "vertex clustering, then quadric edge collapse" if mesh.n_faces > 3 * shown_faces else "quadric edge collapse"
        parts.append(f"mesh decimated for display: {shown_faces:,} of {mesh.n_faces:,} faces shown ({how})")
    if scene.step > 1:
        parts.append(f"layers subsampled for display: {scene.n_shown:,} of {scene.n_points:,} points shown "
                     f"(every {_ordinal(scene.step)} point of each curve)")
    return "; ".join(parts)


# ============================================================================ plotly
def _polylines(arrays: Sequence[np.ndarray], values: Sequence[np.ndarray] | None = None):
    """Polylines joined with NaN rows (plotly's line breaks); values get a 0 at each break."""
    if not arrays:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.float32)
    gap = np.full((1, 3), np.nan)
    P = np.concatenate([x for a in arrays for x in (a, gap)])[:-1].astype(np.float32)
    if values is None:
        return P, None
    C = np.concatenate([x for v in values for x in (v, np.zeros(1))])[:-1].astype(np.float32)
    return P, C


def _rel_colorscale():
    """Colour scale over [-pad, REL_RANGE[1]]: grey below 0 (no h_eff), REL_COLORS over REL_RANGE."""
    lo, hi = REL_RANGE
    pad = 0.04 * (hi - lo)
    span = hi - (lo - pad)
    g = pad / span
    stops = [[0.0, NO_VALUE], [g * 0.999, NO_VALUE]]
    stops += [[g + (1 - g) * t, c] for t, c in REL_COLORS]
    return stops, lo - pad, hi


def _color_values(scene: _Scene, mode: str, layer_ids: Sequence[int]) -> np.ndarray:
    """Colour values of the displayed points of ``layer_ids``, NaN-break rows included."""
    if mode == "order":
        vals = [np.full(len(p), float(k)) for k in layer_ids for p in scene.points[k]]
    else:
        lo, hi = REL_RANGE
        pad = 0.04 * (hi - lo)
        vals = [np.where(np.isfinite(r), np.clip(r, lo, hi), lo - pad) for k in layer_ids for r in scene.rel[k]]
    return _polylines([p for k in layer_ids for p in scene.points[k]], vals)[1]


def _typed(a: np.ndarray) -> dict:
    """A plotly typed-array spec (base64 float32), for arrays inside button arguments."""
    import base64

    return {"dtype": "f4", "bdata": base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")}


def figure(
    slices,
    mesh: Mesh,
    *,
    boundaries=None,
    saddles=None,
    evaluation: Evaluation | None = None,
    color_by: str = "order",
    max_mesh_faces: int = MAX_MESH_FACES,
    max_points: int = MAX_POINTS,
    layer_height_mm: float | None = None,
    toolpath: Toolpath | None = None,
):
    """The interactive 3D view (a plotly ``Figure``); see :func:`html_report` for the parameters.

    Traces, in order: ``mesh``; ``layers`` (full layers); ``partial layers`` (if any); ``seams``;
    ``travels``; ``lower interface`` and ``upper interface`` (if any loop); ``saddles`` (if any).
    Two buttons recolour the layer traces by print order or by h_eff / h. The display note (see
    the module docstring) is in ``fig.layout.meta["note"]``.
    """
    go = require_plotly()
    if color_by not in ("order", "h"):
        raise ConfigError(f"color_by={color_by!r} must be 'order' or 'h'")
    scene = _scene(slices, mesh, boundaries, saddles, evaluation, max_points, layer_height_mm, toolpath)
    return _figure(go, scene, mesh, color_by, max_mesh_faces)


def _figure(go, scene: _Scene, mesh: Mesh, color_by: str, max_mesh_faces: int):
    if not (isinstance(max_mesh_faces, int) and max_mesh_faces >= 100):
        raise ConfigError(f"max_mesh_faces={max_mesh_faces!r} must be an integer >= 100")
    V, F = _decimate(mesh, max_mesh_faces)
    u = scene.units
    traces = [go.Mesh3d(
        x=V[:, 0].astype(np.float32), y=V[:, 1].astype(np.float32), z=V[:, 2].astype(np.float32),
        i=F[:, 0].astype(np.int32), j=F[:, 1].astype(np.int32), k=F[:, 2].astype(np.int32),
        color="#c8c8c8", opacity=0.18, name="mesh", showlegend=True, hoverinfo="skip", flatshading=False,
        lighting={"ambient": 0.7, "diffuse": 0.5, "specular": 0.05},
    )]
    n_layers = len(scene.layers)
    groups = [("layers", [k for k, layer in enumerate(scene.layers) if not layer.partial], "solid", 4),
              ("partial layers", [k for k, layer in enumerate(scene.layers) if layer.partial], "dash", 6)]
    rel_scale, rel_min, rel_max = _rel_colorscale()
    modes = {
        "order": {"colorscale": "Viridis", "cmin": 0.0, "cmax": float(max(n_layers - 1, 1)),
                  "title": "print order (layer)"},
        "h": {"colorscale": rel_scale, "cmin": rel_min, "cmax": rel_max,
              "title": "h_eff / h (grey: none)"},
    }
    line_traces, colors = [], {"order": [], "h": []}
    for name, ids, dash, width in groups:
        if not ids:
            continue
        P, _ = _polylines([p for k in ids for p in scene.points[k]])
        for mode in colors:
            colors[mode].append(_color_values(scene, mode, ids))
        m = modes[color_by]
        first = not line_traces
        line_traces.append(len(traces))
        traces.append(go.Scatter3d(
            x=P[:, 0], y=P[:, 1], z=P[:, 2], mode="lines", name=name, legendgroup=name, showlegend=False,
            line={"color": colors[color_by][-1], "colorscale": m["colorscale"], "cmin": m["cmin"], "cmax": m["cmax"],
                  "width": width, "dash": dash, "showscale": first,
                  **({"colorbar": {"title": {"text": m["title"], "side": "right"}, "len": 0.6, "x": 1.0,
                                   "thickness": 16}} if first else {})},
            hovertemplate=f"%{{x:.1f}}, %{{y:.1f}}, %{{z:.1f}} {u}<extra>{name}</extra>",
        ))
    S = scene.seams.astype(np.float32)
    traces.append(go.Scatter3d(x=S[:, 0], y=S[:, 1], z=S[:, 2], mode="markers", name="seams",
                               marker={"size": 3, "color": SEAM_COLOR, "symbol": "circle"},
                               hovertemplate="seam<extra></extra>"))
    T, _ = _polylines(list(scene.travels))
    traces.append(go.Scatter3d(x=T[:, 0], y=T[:, 1], z=T[:, 2], mode="lines", name="travels",
                               line={"color": TRAVEL_COLOR, "width": 2, "dash": "dash"}, opacity=0.8,
                               hoverinfo="skip", visible="legendonly"))
    for name, loops, color in (("lower interface", scene.lower, LOWER_COLOR), ("upper interface", scene.upper, UPPER_COLOR)):
        if loops:
            P, _ = _polylines(list(loops))
            traces.append(go.Scatter3d(x=P[:, 0], y=P[:, 1], z=P[:, 2], mode="lines", name=name,
                                       line={"color": color, "width": 7}, hoverinfo="name"))
    if len(scene.saddles):
        Q = scene.saddles.astype(np.float32)
        traces.append(go.Scatter3d(x=Q[:, 0], y=Q[:, 1], z=Q[:, 2], mode="markers", name="saddles",
                                   marker={"size": 6, "color": SADDLE_COLOR, "symbol": "diamond",
                                           "line": {"color": "#111111", "width": 1}},
                                   hovertemplate="saddle<extra></extra>"))
    # the layer traces' legend entries: a plotly legend draws a line coloured per point black (and
    # logs "Invalid color specifier"), so each group's entry is an empty trace of one colour, ranked
    # where its layers stand in the legend; clicking it toggles the group
    for rank, k in enumerate(traces):
        k.legendrank = 10 * (rank + 1)
    swatches = []
    for k in line_traces:
        t = traces[k]
        swatches.append(len(traces))
        traces.append(go.Scatter3d(
            x=[None], y=[None], z=[None], mode="lines", name=t.name, legendgroup=t.name, legendrank=t.legendrank,
            line={"color": SWATCH_COLORS[color_by], "width": t.line.width, "dash": t.line.dash}, hoverinfo="skip",
        ))
    fig = go.Figure(traces)
    buttons = []
    for mode, label in (("order", "colour: print order"), ("h", "colour: h_eff / h")):
        m = modes[mode]
        n = 2 * len(line_traces)  # a value per trace: the layers', then their swatches'
        buttons.append({"label": label, "method": "restyle", "args": [{
            "line.color": [_typed(c) for c in colors[mode]] + [SWATCH_COLORS[mode]] * len(swatches),
            "line.colorscale": [m["colorscale"]] * n,
            "line.cmin": [m["cmin"]] * n, "line.cmax": [m["cmax"]] * n,
            "line.colorbar.title.text": [m["title"]] * n,
        }, line_traces + swatches]})
    a = scene.axis
    side = np.array([0.75, -1.0, 0.0]) if abs(a[2]) > 0.9 else np.cross(a, [0.0, 0.0, 1.0])
    eye = 1.3 * side / np.linalg.norm(side) + 0.45 * a
    span = np.ptp(V, axis=0)
    aspect = span / span.max() if span.max() > 0 else np.ones(3)
    fig.update_layout(
        template="plotly_white", height=760, margin={"l": 0, "r": 0, "t": 40, "b": 0},
        title={"text": f"{html.escape(scene.name)}: {n_layers} layers (h = {scene.layer_height_mm:g} mm)", "x": 0.01},
        scene={"aspectmode": "manual", "aspectratio": dict(zip("xyz", map(float, np.maximum(aspect, 0.02)))),
               "camera": {"up": dict(zip("xyz", map(float, a))),
                                                 "eye": dict(zip("xyz", map(float, eye)))},
               "xaxis": {"title": {"text": f"x ({u})"}, "nticks": 5}, "yaxis": {"title": {"text": f"y ({u})"}, "nticks": 5},
               "zaxis": {"title": {"text": f"z ({u})"}, "nticks": 6}},
        legend={"x": 0.0, "y": 0.92, "bgcolor": "rgba(255,255,255,0.7)"},
        updatemenus=[{"type": "buttons", "direction": "right", "x": 0.0, "y": 1.0, "xanchor": "left",
                      "yanchor": "top", "buttons": buttons, "active": 0 if color_by == "order" else 1,
                      "showactive": True, "pad": {"r": 4, "t": 4}}],
        meta={"note": _display_note(scene, mesh, int(len(F)))},
    )
    return fig


def _histogram(scene: _Scene):
    """(left edges, counts, width, n finite, n above range) of h_eff / h in 0.05-wide bins."""
    lo, hi = 0.0, 2.5
    edges = np.linspace(lo, hi, 51)
    r = scene.rel_all[np.isfinite(scene.rel_all)]
    counts, _ = np.histogram(np.clip(r, lo, hi - 1e-9), bins=edges)
    return edges, counts, int(r.size), int((r >= hi).sum())


def histogram_figure(slices, mesh: Mesh, *, evaluation: Evaluation | None = None, layer_height_mm=None):
    """The h_eff / h histogram with the [0.5, 1.5] band (a plotly ``Figure``, one trace)."""
    go = require_plotly()
    scene = _scene(slices, mesh, ((), ()), None, evaluation, MAX_POINTS, layer_height_mm)
    return _histogram_figure(go, scene)


def _histogram_figure(go, scene: _Scene):
    edges, counts, n, above = _histogram(scene)
    centres = 0.5 * (edges[:-1] + edges[1:])
    fig = go.Figure(go.Bar(x=centres.astype(np.float32), y=counts.astype(np.int32), width=float(edges[1] - edges[0]),
                           marker={"color": "#4c72b0", "line": {"width": 0}}, name="points",
                           hovertemplate="h_eff / h %{x:.3f}: %{y} points<extra></extra>"))
    lo, hi = H_BAND
    fig.add_vrect(x0=lo, x1=hi, fillcolor="#1a9850", opacity=0.12, line_width=0, layer="below")
    for x in (lo, hi):
        fig.add_vline(x=x, line={"color": "#1a9850", "width": 1.5, "dash": "dash"})
    fig.add_vline(x=1.0, line={"color": "#333333", "width": 1})
    inside = float(np.mean((scene.rel_all[np.isfinite(scene.rel_all)] >= lo)
                           & (scene.rel_all[np.isfinite(scene.rel_all)] <= hi))) if n else float("nan")
    fig.update_layout(
        template="plotly_white", height=420, margin={"l": 60, "r": 20, "t": 70, "b": 50}, bargap=0.0,
        title={"text": f"h_eff / h at {n:,} points (layers 1..): {inside:.1%} in [{lo}, {hi}]"
                       + (f"<br><sup>{above} points at >= 2.5 drawn in the last bin</sup>" if above else ""),
               "font": {"size": 14}, "x": 0.01},
        xaxis={"title": {"text": "effective layer height / target h"}, "range": [0, 2.5]},
        yaxis={"title": {"text": "points"}}, showlegend=False,
    )
    return fig


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.2em; color: #222; }
h1 { font-size: 1.35em; margin: 0 0 0.2em 0; }
p.facts { margin: 0.2em 0; color: #444; }
p.note { background: #fff6d9; border-left: 4px solid #e0b000; padding: 0.4em 0.7em; margin: 0.5em 0; }
div.row { display: grid; grid-template-columns: minmax(0, 3fr) minmax(0, 2fr); gap: 1.5em; align-items: start; }
@media (max-width: 900px) { div.row { grid-template-columns: minmax(0, 1fr); } }
table { border-collapse: collapse; font-size: 0.86em; }
td, th { padding: 0.15em 0.7em; border-bottom: 1px solid #e4e4e4; text-align: left; }
td.v { text-align: right; font-variant-numeric: tabular-nums; }
"""


def _format_value(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        head = ", ".join(_format_value(x) if not isinstance(x, (list, tuple)) else "(" + ", ".join(map(str, x)) + ")"
                         for x in v[:8])
        return f"[{head}{', ...' if len(v) > 8 else ''}] ({len(v)})" if v else "none"
    return str(v)


def _table(summary: dict | None) -> str:
    if summary is None:
        return "<p>No evaluation was given: no metrics table.</p>"
    rows = "\n".join(f"<tr><td>{html.escape(str(k))}</td><td class=\"v\">{html.escape(_format_value(v))}</td></tr>"
                     for k, v in summary.items())
    return f"<table><thead><tr><th>metric</th><th>value</th></tr></thead><tbody>\n{rows}\n</tbody></table>"


def html_report(
    slices,
    mesh: Mesh,
    *,
    boundaries=None,
    saddles=None,
    evaluation: Evaluation | None = None,
    color_by: str = "order",
    max_mesh_faces: int = MAX_MESH_FACES,
    max_points: int = MAX_POINTS,
    layer_height_mm: float | None = None,
    toolpath: Toolpath | None = None,
) -> str:
    """One self-contained HTML page (plotly inlined, opens offline) showing a layer set on its mesh.

    Parameters
    ----------
    slices : Slices or sequence of Layer
        The layers in print order (points in ``mesh.units``).
    mesh : Mesh
        The sliced mesh.
    boundaries : Boundaries or (lower, upper) vertex indices, optional
        The interface loops; default: classified along the slices' axis. ``((), ())`` draws none.
    saddles : (k,) int, optional
        Saddle vertices to mark.
    evaluation : Evaluation, optional
        Its summary becomes the table and its h_eff the colours and histogram; without it h_eff
        is computed here (no table).
    color_by : {"order", "h"}
        The initial colouring of the layers (buttons switch).
    max_mesh_faces, max_points : int
        Display budget (see the module docstring).
    layer_height_mm : float, optional
        Target h when ``slices`` is a plain sequence of layers.
    toolpath : Toolpath, optional
        The organised toolpath whose seams and travels are drawn (the one exported, so the picture
        shows what is printed); default: :func:`~igl_slicer.toolpath.organize` with its defaults.

    Returns
    -------
    str
        The page. The same input gives the same bytes.
    """
    go = require_plotly()
    if color_by not in ("order", "h"):
        raise ConfigError(f"color_by={color_by!r} must be 'order' or 'h'")
    scene = _scene(slices, mesh, boundaries, saddles, evaluation, max_points, layer_height_mm, toolpath)
    fig3d = _figure(go, scene, mesh, color_by, max_mesh_faces)
    hist = _histogram_figure(go, scene)
    note = fig3d.layout.meta["note"]
    config = {"displaylogo": False, "responsive": True}
    div3d = fig3d.to_html(full_html=False, include_plotlyjs=True, div_id=DIV_3D, config=config)
    divh = hist.to_html(full_html=False, include_plotlyjs=False, div_id=DIV_HIST, config=config)
    n_partial = sum(layer.partial for layer in scene.layers)
    n_curves = sum(len(layer.curves) for layer in scene.layers)
    facts = (f"{len(scene.layers) - n_partial} full and {n_partial} partial layers, {n_curves:,} curves, "
             f"{len(scene.seams):,} seams, {len(scene.saddles)} saddles; mesh {mesh.n_vertices:,} vertices, "
             f"{mesh.n_faces:,} faces ({html.escape(scene.units)}); target layer height h = "
             f"{scene.layer_height_mm:g} mm. Travels are hidden at first: click them in the legend.")
    title = html.escape(f"igl_slicer report: {scene.name}")
    return "\n".join([
        "<!DOCTYPE html>", "<html lang=\"en\">", "<head>", "<meta charset=\"utf-8\">",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
        f"<title>{title}</title>", f"<style>{_CSS}</style>", "</head>", "<body>",
        f"<h1>{title}</h1>", f"<p class=\"facts\">{facts}</p>",
        f"<p class=\"note\" id=\"display-note\">{html.escape(note)}</p>" if note else "",
        div3d, "<div class=\"row\">", f"<div>{divh}</div>", f"<div><h2 style=\"font-size:1.1em\">Evaluation</h2>"
        f"{_table(scene.summary)}</div>", "</div>", "</body>", "</html>", "",
    ])


def write_html_report(slices, mesh: Mesh, path: str | Path, **options) -> Path:
    """Write :func:`html_report` to ``path`` atomically; options as :func:`html_report`."""
    return atomic_write_text(path, html_report(slices, mesh, **options))


# ============================================================================ matplotlib
def _frame(axis: np.ndarray) -> np.ndarray:
    """Rows: a right-handed basis whose third row is the build axis (identity for +z)."""
    if np.allclose(axis, [0.0, 0.0, 1.0]):
        return np.eye(3)
    e1 = np.cross([0.0, 1.0, 0.0] if abs(axis[1]) < 0.9 else [1.0, 0.0, 0.0], axis)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(axis, e1), axis])


def plot(
    slices,
    mesh: Mesh,
    *,
    boundaries=None,
    saddles=None,
    evaluation: Evaluation | None = None,
    color_by: str = "order",
    size_px: tuple[int, int] = (1400, 620),
    dpi: int = 100,
    max_points: int = MAX_POINTS,
    layer_height_mm: float | None = None,
    toolpath: Toolpath | None = None,
    path: str | Path | None = None,
):
    """A static picture: the layers in 3D (coloured by print order or h_eff / h) with the interface
    loops and saddles, and the h_eff / h histogram with the [0.5, 1.5] band beside it.

    Parameters are those of :func:`html_report`, and ``size_px`` (width, height in pixels of the
    PNG), ``dpi`` and ``path`` (also write the PNG there, atomically).

    Returns
    -------
    matplotlib.figure.Figure
        Not registered with pyplot (rendered by Agg; nothing is shown).
    """
    Figure = require_matplotlib()
    from matplotlib import colormaps
    from matplotlib.colors import LinearSegmentedColormap, Normalize
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    if color_by not in ("order", "h"):
        raise ConfigError(f"color_by={color_by!r} must be 'order' or 'h'")
    w, h = (int(v) for v in size_px)
    if w < 200 or h < 150 or dpi <= 0:
        raise ConfigError(f"size_px={size_px!r} must be at least (200, 150) pixels and dpi positive")
    scene = _scene(slices, mesh, boundaries, saddles, evaluation, max_points, layer_height_mm, toolpath)
    R = _frame(scene.axis)
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    # the 3D view gets a width that suits the part's shape (a tall part leaves room for the histogram)
    span = np.ptp(np.concatenate([p for ps in scene.points for p in ps]) @ R.T, axis=0)
    across = float(np.hypot(span[0], span[1])) / max(float(span[2]), 1e-12)
    wf = float(np.clip(1.3 * across * h / w, 0.34, 0.55))
    ax = fig.add_axes((0.0, 0.025, wf, 0.95), projection="3d", computed_zorder=False)
    cax = fig.add_axes((wf + 0.005, 0.2, 0.011, 0.6))
    hx = fig.add_axes((wf + 0.115, 0.14, 0.955 - wf - 0.115, 0.72))

    segs, vals = [], []
    for k, (ps, rs) in enumerate(zip(scene.points, scene.rel)):
        for p, r in zip(ps, rs):
            q = p @ R.T
            segs.append(np.stack([q[:-1], q[1:]], axis=1))
            vals.append(np.full(len(p) - 1, float(k)) if color_by == "order" else 0.5 * (r[:-1] + r[1:]))
    S, C = np.concatenate(segs), np.concatenate(vals)
    if color_by == "order":
        cmap, norm, label = colormaps["viridis"], Normalize(0, max(len(scene.layers) - 1, 1)), "print order (layer)"
    else:
        cmap = LinearSegmentedColormap.from_list("h_rel", [(t, c) for t, c in REL_COLORS]).with_extremes(bad=NO_VALUE)
        norm, label = Normalize(*REL_RANGE), "h_eff / h (grey: none)"
    lines = Line3DCollection(S, cmap=cmap, norm=norm, linewidths=0.9, zorder=1)
    lines.set_array(np.ma.masked_invalid(C))
    ax.add_collection3d(lines)
    for loops, color, name in ((scene.lower, LOWER_COLOR, "lower interface"), (scene.upper, UPPER_COLOR, "upper interface")):
        for i, P in enumerate(loops):
            q = P @ R.T
            ax.plot(q[:, 0], q[:, 1], q[:, 2], color=color, lw=2.2, label=name if i == 0 else None, zorder=3)
    if len(scene.saddles):
        q = scene.saddles @ R.T
        ax.scatter(q[:, 0], q[:, 1], q[:, 2], color=SADDLE_COLOR, edgecolors="#111111", linewidths=0.6, marker="D", s=22,
                   label="saddles", depthshade=False, zorder=4)
    partial = [k for k, layer in enumerate(scene.layers) if layer.partial]
    if partial:
        P, _ = _polylines([p for k in partial for p in scene.points[k]])
        q = P.astype(np.float64) @ R.T
        ax.plot(q[:, 0], q[:, 1], q[:, 2], color=PARTIAL_COLOR, lw=1.4, ls="--", label="partial layers", zorder=2)
    every = np.concatenate([S.reshape(-1, 3)] + [P @ R.T for P in (*scene.lower, *scene.upper)])
    lo, hi = every.min(axis=0), every.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * 1.02
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(np.maximum(half, 1e-9 * half.max()), zoom=1.05)
    ax.view_init(elev=18, azim=-58)
    names = ("x", "y", "z") if np.allclose(R, np.eye(3)) else ("u", "v", "build axis")
    for setter, n in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), names):
        setter(f"{n} ({scene.units})", fontsize=8, labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    for a in (ax.xaxis, ax.yaxis, ax.zaxis):
        a.pane.set_alpha(0.0)
    for a in (ax.xaxis, ax.yaxis, ax.zaxis):
        a.set_major_locator(MaxNLocator(nbins=4, min_n_ticks=2))
    fig.text(0.01, 0.965, f"{scene.name}: {len(scene.layers)} layers, h = {scene.layer_height_mm:g} mm",
             fontsize=11, va="top")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.93), fontsize=8, frameon=False)
    cb = fig.colorbar(lines, cax=cax)
    cb.set_label(label, fontsize=9)
    cb.ax.tick_params(labelsize=8)

    edges, counts, n, above = _histogram(scene)
    band = H_BAND
    hx.axvspan(*band, color="#1a9850", alpha=0.12, lw=0, label=f"band [{band[0]}, {band[1]}]")
    hx.bar(edges[:-1], counts, width=np.diff(edges), align="edge", color="#4c72b0", lw=0)
    for x in band:
        hx.axvline(x, color="#1a9850", ls="--", lw=1)
    hx.axvline(1.0, color="#333333", lw=0.8)
    r = scene.rel_all[np.isfinite(scene.rel_all)]
    inside = float(np.mean((r >= band[0]) & (r <= band[1]))) if r.size else float("nan")
    hx.set_xlim(edges[0], edges[-1])
    hx.set_xlabel("effective layer height / target h", fontsize=9)
    hx.set_ylabel("points", fontsize=9)
    hx.set_title(f"h_eff / h at {n:,} points: {inside:.1%} in band", fontsize=10)
    hx.tick_params(labelsize=8)
    hx.legend(fontsize=8, frameon=False, loc="upper right")
    for side in ("top", "right"):
        hx.spines[side].set_visible(False)
    if path is not None:
        _save_png(fig, path)
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, metadata={"Software": None})
    return buf.getvalue()


def _save_png(fig, path) -> Path:
    return atomic_write_bytes(path, _png(fig))


def png_bytes(slices, mesh: Mesh, **options) -> bytes:
    """:func:`plot` as PNG bytes (for a set of outputs written together); options as :func:`plot`."""
    return _png(plot(slices, mesh, **options))


def write_png(slices, mesh: Mesh, path: str | Path, **options) -> Path:
    """Draw :func:`plot` and write it as PNG to ``path`` atomically; options as :func:`plot`."""
    return _save_png(plot(slices, mesh, **options), path)

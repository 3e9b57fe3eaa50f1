"""The pictures: the HTML report (opened in headless Chromium), the PNG, the CLI and the optional deps."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from igl_slicer.cli import main
from igl_slicer.errors import MissingDependencyError, SlicerInputError
from igl_slicer.examples import branch
from igl_slicer.intake import load_mesh
from igl_slicer.model import Layer, Slices
from igl_slicer.slicer import Slicer

plotly = pytest.importorskip("plotly", reason="the report needs the viz extra (plotly)")
pytest.importorskip("matplotlib", reason="the plot needs the viz extra (matplotlib)")

from igl_slicer import report  # noqa: E402

BASE_TRACES = ["mesh", "layers", "seams", "travels", "lower interface", "upper interface", "saddles"]


@pytest.fixture(scope="module")
def part(tmp_path_factory):
    """A small Y (one saddle, one lower and two upper loops) sliced coarsely, and its evaluation."""
    s = branch(target_vertices=2500)
    path = tmp_path_factory.mktemp("part") / "branch.npz"
    np.savez(path, V=s.V, F=s.F)
    mesh = load_mesh(path)
    slicer = Slicer(mesh)
    result = slicer.slice(slicer.config.replace(**{"curves.samples": 40}), layer_height_mm=25)
    return path, result, result.evaluate()


@pytest.fixture(scope="module")
def with_partial(part):
    """The same layers with one layer in the middle flagged partial."""
    _, result, _ = part
    layers = list(result.slices.layers)
    k = len(layers) // 2
    layers[k] = Layer(layers[k].index, layers[k].level, layers[k].curves, partial=True)
    s = result.slices
    return Slices(tuple(layers), s.units, s.layer_height_mm, s.axis, s.method, s.geodesic, s.config, s.mesh)


def _options(result, evaluation):
    return dict(boundaries=result.boundaries, saddles=result.critical.saddles, evaluation=evaluation)


# ============================================================================ the page
def test_trace_list_and_partial_layers_set_apart(part, with_partial):
    _, result, ev = part
    fig = report.figure(result.slices, result.mesh, **_options(result, ev))
    assert [t.name for t in fig.data] == BASE_TRACES + ["layers"]  # + its legend swatch
    fig = report.figure(with_partial, result.mesh, **_options(result, None))
    names = [t.name for t in fig.data]
    assert names == BASE_TRACES[:2] + ["partial layers"] + BASE_TRACES[2:] + ["layers", "partial layers"]
    partial = fig.data[2]
    assert partial.legendgroup == "partial layers" and partial.line.dash == "dash"
    # the toggle recolours both layer traces and their swatches: print order <-> h_eff / h
    labels = [b.label for b in fig.layout.updatemenus[0].buttons]
    assert labels == ["colour: print order", "colour: h_eff / h"]
    for b in fig.layout.updatemenus[0].buttons:
        assert list(b.args[1]) == [1, 2, 8, 9] and len(b.args[0]["line.color"]) == 4
        assert all(isinstance(c, str) for c in b.args[0]["line.color"][2:])


def test_every_legend_entry_has_one_colour_and_its_place(part, with_partial):
    # a legend cannot draw a line coloured per point: plotly draws such an entry black, like the
    # lower interface. The layer traces stay out of the legend; their swatches stand in for them,
    # ranked where the layers are, in the same legend group (a click toggles the layers)
    _, result, ev = part
    fig = report.figure(with_partial, result.mesh, **_options(result, ev))
    shown = sorted((t for t in fig.data if t.showlegend is not False), key=lambda t: t.legendrank)
    assert [t.name for t in shown] == BASE_TRACES[:2] + ["partial layers"] + BASE_TRACES[2:]
    for t in shown:
        colour = (t.line.color if t.mode == "lines" else t.marker.color) if t.type == "scatter3d" else t.color
        assert isinstance(colour, str), (t.name, type(colour))
    for k in (1, 2):
        assert fig.data[k].showlegend is False
        swatch = next(t for t in shown if t.name == fig.data[k].name)
        assert swatch.legendgroup == fig.data[k].legendgroup and swatch.line.dash == fig.data[k].line.dash
        assert np.asarray(swatch.x, dtype=float).size == 1 and np.isnan(np.asarray(swatch.x, dtype=float)).all()
    # seams: one per closed curve, each the first point of its planned curve
    n_closed = sum(c.closed for c in result.slices.curves)
    assert len(fig.data[3].x) == n_closed
    # travels: one dashed lift-move-descend polyline (4 waypoints) between consecutive curves,
    # NaN breaks between them
    n_curves = len(result.slices.curves)
    assert len(fig.data[4].x) == 5 * (n_curves - 1) - 1 and fig.data[4].line.dash == "dash"


def test_page_is_self_contained_and_deterministic(part):
    _, result, ev = part
    a = report.html_report(result.slices, result.mesh, **_options(result, ev))
    b = report.html_report(result.slices, result.mesh, **_options(result, ev))
    assert a == b
    assert a.startswith("<!DOCTYPE html>") and "</html>" in a
    assert not re.search(r"<script[^>]+src=", a), "every script is inlined (the page opens offline)"
    assert "Plotly.newPlot" in a and f'id="{report.DIV_3D}"' in a and f'id="{report.DIV_HIST}"' in a
    assert not re.search(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-", a), "no random ids"
    for key in ("conformance", "h_eff_rel_median", "coverage_max_mm"):
        assert f"<td>{key}</td>" in a
    assert 'id="display-note"' not in a  # nothing decimated on a small part


def test_big_parts_are_decimated_and_the_page_says_so(part):
    _, result, ev = part
    page = report.html_report(result.slices, result.mesh, max_mesh_faces=1000, max_points=1000, **_options(result, ev))
    note = re.search(r'<p class="note" id="display-note">([^<]*)</p>', page).group(1)
    assert f"of {result.mesh.n_faces:,} faces shown" in note and "points shown" in note
    fig = report.figure(result.slices, result.mesh, max_mesh_faces=1000, max_points=1000, **_options(result, ev))
    assert len(fig.data[0].i) <= 1100
    shown = np.isfinite(np.asarray(fig.data[1].x, dtype=float)).sum()
    assert shown <= 1000 + 2 * len(result.slices.curves)  # first and last of every curve are kept
    assert f"{shown:,} of" in note


def test_loops_as_vertex_lists_match_the_boundaries(part):
    _, result, _ = part
    b = result.boundaries
    by_object = report.figure(result.slices, result.mesh, boundaries=b, saddles=[])
    by_lists = report.figure(result.slices, result.mesh, boundaries=(b.lower, b.upper), saddles=[])
    for k in (4, 5):
        A = np.asarray(by_object.data[k].x, dtype=float)
        B = np.asarray(by_lists.data[k].x, dtype=float)
        assert by_object.data[k].name == by_lists.data[k].name and np.isfinite(A).sum() == np.isfinite(B).sum()
    with pytest.raises(SlicerInputError):
        report.figure(result.slices, result.mesh, boundaries=([10**9], []))
    bare = report.figure(result.slices, result.mesh, boundaries=((), ()))
    assert [t.name for t in bare.data] == ["mesh", "layers", "seams", "travels", "layers"]


def test_histogram_counts_every_point_with_h_eff(part):
    _, result, ev = part
    fig = report.histogram_figure(result.slices, result.mesh, evaluation=ev)
    assert len(fig.data) == 1
    he = ev.h_eff_points()
    assert int(np.sum(fig.data[0].y)) == int(np.isfinite(he).sum()) > 0
    assert any(s.type == "rect" and (s.x0, s.x1) == (0.5, 1.5) for s in fig.layout.shapes)  # the band


# ============================================================================ headless Chromium
_PROBE = """<script>
window.__errors = [];
window.__restyled = undefined;
function __fail(text) { window.__errors.push(text); if (window.__restyled !== undefined) __write(); }
window.addEventListener('error', function (e) { __fail('error: ' + (e.message || e)); });
window.addEventListener('unhandledrejection', function (e) { __fail('rejection: ' + e.reason); });
(function () {
  var orig = console.error;
  console.error = function () { __fail('console.error: ' + Array.prototype.join.call(arguments, ' '));
                                return orig.apply(console, arguments); };
  // plotly warns through console.trace (or console.log), e.g. "WARN: Invalid color specifier" when
  // it draws a colour it cannot read in black
  ['trace', 'log', 'warn'].forEach(function (name) {
    var orig = console[name];
    console[name] = function () { var text = Array.prototype.join.call(arguments, ' ');
                                  if (/^WARN:|invalid/i.test(text)) __fail('console.' + name + ': ' + text);
                                  return orig.apply(console, arguments); };
  });
})();
// written a second after the plots and the restyles are done (and again on any later error)
function __done(restyled) { setTimeout(function () { window.__restyled = restyled; __write(); }, 1000); }
function __write() {
  var out = {divs: [], errors: window.__errors, restyled: window.__restyled};
  document.querySelectorAll('.plotly-graph-div').forEach(function (d) {
    var sc = d._fullLayout && d._fullLayout.scene && d._fullLayout.scene._scene;
    out.divs.push({id: d.id, traces: d._fullData ? d._fullData.length : -1, webgl: !!(sc && sc.glplot)});
  });
  document.title = 'PROBE:' + JSON.stringify(out);
}
window.addEventListener('load', function () {
  var divs = Array.prototype.slice.call(document.querySelectorAll('.plotly-graph-div'));
  Promise.all(divs.map(function (d) {
    return new Promise(function (ok) { if (d._fullLayout && d._fullData) ok(); else d.on('plotly_afterplot', ok); });
  })).then(function () {
    var gd = divs[0], seen = [], chain = Promise.resolve();
    gd.layout.updatemenus[0].buttons.slice().reverse().forEach(function (b) {
      chain = chain.then(function () { return Plotly.restyle(gd, b.args[0], b.args[1]); }).then(function () {
        var t = gd._fullData[b.args[1][0]]; seen.push([b.label, t.line.color.length, t.line.cmax]); });
    });
    return chain.then(function () { __done(seen); });
  }).catch(function (e) { __fail('probe: ' + e); __done(null); });
});
</script>"""


def _browser() -> str | None:
    given = os.environ.get("IGL_SLICER_BROWSER")
    if given:
        return given
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def test_report_draws_in_headless_chromium_without_errors(part, with_partial, tmp_path):
    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium found (install Debian's chromium, as .ci/run does, or set IGL_SLICER_BROWSER)")
    _, result, ev = part
    page = report.html_report(with_partial, result.mesh, max_mesh_faces=2000, **_options(result, ev))
    html_path = tmp_path / "probe.html"
    html_path.write_text(page.replace("<head>", "<head>\n" + _PROBE, 1), encoding="utf-8")
    shot = tmp_path / "shot.png"
    cmd = [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
           "--use-angle=swiftshader", "--no-first-run", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,1100", "--virtual-time-budget=20000",
           f"--screenshot={shot}", "--dump-dom", html_path.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r"<title>PROBE:(.*?)</title>", proc.stdout, re.S)
    assert m, f"the page never finished drawing; chromium exit {proc.returncode}: {proc.stderr[-1500:]}"
    probe = json.loads(m.group(1).replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">").replace("&quot;", '"'))
    assert probe["errors"] == [], probe["errors"][:3]
    divs = {d["id"]: d for d in probe["divs"]}
    assert divs[report.DIV_3D]["traces"] == len(BASE_TRACES) + 3  # + partial layers, two legend swatches
    assert divs[report.DIV_3D]["webgl"], "the 3D scene has no WebGL context"
    assert divs[report.DIV_HIST]["traces"] == 1
    n_line_points = [label_len[1] for label_len in probe["restyled"]]
    assert [r[0] for r in probe["restyled"]] == ["colour: h_eff / h", "colour: print order"]
    assert min(n_line_points) > 0
    img = _image(shot)
    assert img.shape[:2] == (1100, 1200)
    top = img[150:800]  # the 3D view
    assert top.std() > 0.05 and (top < 0.9).mean() > 0.02, "the screenshot is blank"


def _image(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    a = imread(path)
    return a[..., :3].mean(axis=-1) if a.ndim == 3 else a


# ============================================================================ the PNG
@pytest.mark.parametrize("color_by", ["order", "h"])
def test_png_has_its_size_and_is_not_blank(part, tmp_path, color_by):
    _, result, ev = part
    out = report.write_png(result.slices, result.mesh, tmp_path / "p.png", size_px=(900, 400), dpi=100,
                           color_by=color_by, **_options(result, ev))
    img = _image(out)
    assert img.shape == (400, 900)
    assert img.std() > 0.05 and (img < 0.8).mean() > 0.01
    left, right = img[:, :300], img[:, 600:]
    assert left.std() > 0.03 and right.std() > 0.03  # the 3D view and the histogram both drew
    assert not list(tmp_path.glob(".*.tmp"))


def test_plot_returns_a_figure_without_pyplot(part):
    _, result, ev = part
    fig = report.plot(result.slices, result.mesh, **_options(result, ev))
    from matplotlib.figure import Figure

    assert isinstance(fig, Figure) and len(fig.axes) == 3
    assert "matplotlib.pyplot" not in sys.modules or not __import__("matplotlib.pyplot").pyplot.get_fignums()
    with pytest.raises(SlicerInputError):
        report.plot(result.slices, result.mesh, color_by="rainbow")


def test_slice_result_methods(part, tmp_path):
    _, result, ev = part
    out = result.report(tmp_path / "r.html", evaluation=ev)
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    fig = result.plot(tmp_path / "r.png", evaluation=ev)
    assert fig is not None and (tmp_path / "r.png").stat().st_size > 10_000


# ============================================================================ CLI
def test_report_command(part, tmp_path, capsys):
    mesh_path, result, _ = part
    slices = result.save(tmp_path / "s.json")
    html, png = tmp_path / "s.html", tmp_path / "s.png"
    assert main(["report", str(slices), str(mesh_path), "--out", str(html), "--plot", str(png), "--color-by", "h"]) == 0
    assert html.stat().st_size > 1_000_000 and png.stat().st_size > 10_000  # plotly.js is inlined
    assert "wrote" in capsys.readouterr().out


def test_slice_with_report_and_plot(part, tmp_path):
    mesh_path, _, _ = part
    html, png = tmp_path / "b.html", tmp_path / "b.png"
    argv = ["slice", str(mesh_path), "--layer-height", "30", "--samples", "30", "-q", "--out", str(tmp_path / "b.json"),
            "--report", str(html), "--plot", str(png)]
    assert main(argv) == 0
    assert html.is_file() and png.is_file()


def test_slice_organises_once_for_its_exports_and_pictures(part, tmp_path, monkeypatch):
    """The pictures draw the exported toolpath: one organisation per run, so its warnings come once."""
    import igl_slicer.toolpath as tp_pkg

    calls = []

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    real = tp_pkg.organize
    monkeypatch.setattr(tp_pkg, "organize", counted)
    monkeypatch.setattr(report, "organize", counted)
    mesh_path, _, _ = part
    argv = ["slice", str(mesh_path), "--layer-height", "30", "--samples", "30", "-q", "--out", str(tmp_path / "c.json"),
            "--gcode", str(tmp_path / "c.gcode"), "--report", str(tmp_path / "c.html"), "--plot", str(tmp_path / "c.png")]
    assert main(argv) == 0 and len(calls) == 1
    calls.clear()
    argv = argv[:9] + argv[11:]  # pictures only: the result's default toolpath, organised once
    assert "--gcode" not in argv and main(argv) == 0 and len(calls) == 1


# ============================================================================ optional dependencies
def _hide(monkeypatch, *names):
    for name in list(sys.modules):
        if name.split(".")[0] in names:
            monkeypatch.delitem(sys.modules, name)
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError


def test_missing_plotly_is_a_named_error_saying_what_to_install(part, tmp_path, capsys, monkeypatch):
    mesh_path, result, ev = part
    _hide(monkeypatch, "plotly")
    with pytest.raises(MissingDependencyError, match=re.escape('pip install "igl_slicer[viz]"')):
        report.html_report(result.slices, result.mesh, evaluation=ev)
    out = tmp_path / "never.json"
    assert main(["slice", str(mesh_path), "-q", "--out", str(out), "--report", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "plotly" in err and 'pip install "igl_slicer[viz]"' in err
    assert not out.exists(), "the missing dependency is reported before slicing"


def test_missing_matplotlib_is_a_named_error(part, monkeypatch):
    _, result, ev = part
    _hide(monkeypatch, "matplotlib", "mpl_toolkits")
    with pytest.raises(MissingDependencyError, match="matplotlib"):
        report.plot(result.slices, result.mesh, evaluation=ev)


def test_the_core_imports_without_the_viz_extra():
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('plotly', 'matplotlib', 'mpl_toolkits'):\n"
            "            raise ImportError('blocked: ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import igl_slicer.slicer, igl_slicer.report, igl_slicer.cli\n"
            "from igl_slicer.cli import build_parser\n"
            "build_parser()\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('plotly', 'matplotlib')))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"


def test_a_file_without_a_layer_height_draws_with_the_one_given(part, tmp_path):
    """Other slicers' files carry no layer height: the one passed is used for h_eff / h and the toolpath."""
    from igl_slicer.slices import read_slices

    _, result, _ = part
    path = tmp_path / "minimal.json"
    path.write_text(json.dumps({"layers": [{"curves": [{"points": c.points.tolist()} for c in layer.curves]}
                                           for layer in result.slices.full_layers]}))
    theirs = read_slices(path)
    assert np.isnan(theirs.layer_height_mm)
    fig = report.figure(theirs, result.mesh, layer_height_mm=result.config.levels.layer_height_mm)
    seams = next(t for t in fig.data if t.name == "seams")
    assert len(seams.x) == sum(c.closed for c in theirs.curves)  # a seam per closed curve

"""The exploration notebooks: each runs without error, and each committed .ipynb is its .py source.

``notebooks/NN_name.py`` (jupytext percent format) is the source of truth; ``notebooks/NN_name.ipynb``
is generated from it and executed by ``tools/run_notebooks.py``, and committed *with* its outputs
(PNG figures, small) so that it reads without running. The pairing test compares the .ipynb with
its .py ignoring outputs, execution counts, cell ids and run metadata. The execution tests run
each notebook from scratch (what jupytext makes of the .py, no outputs) in a fresh temporary
folder with a ``python3`` kernel of this interpreter, so the run cannot write into the checkout,
and check that it left no file behind.
"""

from __future__ import annotations

from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext", reason="notebook tests need the test extra: pip install '.[test]'")
nbformat = pytest.importorskip("nbformat", reason="notebook tests need the test extra: pip install '.[test]'")
nbclient = pytest.importorskip("nbclient", reason="notebook tests need the test extra: pip install '.[test]'")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
SOURCES = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
#: Seconds any single cell may take (the notebooks are sized to run in well under a minute each).
CELL_TIMEOUT = 180


#: Largest committed .ipynb (bytes): the outputs are PNG figures at a modest dpi, never plotly's JS.
MAX_IPYNB_BYTES = 1_000_000
#: Cell metadata that records one run (tools/run_notebooks.py strips it; ignored here anyway).
RUN_CELL_KEYS = ("execution", "ExecuteTime", "collapsed", "scrolled")


def _regenerate_hint(name: str) -> str:
    return f"regenerate it with: python tools/run_notebooks.py {name[:2]}"


def _source_notebook(source: Path):
    """What jupytext makes of ``source`` (no outputs)."""
    return nbformat.reads(jupytext.writes(jupytext.read(source), fmt="ipynb"), as_version=4)


def _content(nb):
    """The part of ``nb`` the .py determines: cell types, sources and metadata, and the notebook
    metadata, without cell ids, outputs, execution counts or what the kernel adds on a run."""
    cells = []
    for cell in nb.cells:
        meta = {k: v for k, v in cell.metadata.items() if k not in RUN_CELL_KEYS}
        cells.append((cell.cell_type, cell.source, meta))
    meta = {k: v for k, v in nb.metadata.items() if k not in ("language_info", "widgets")}
    return cells, meta


def test_notebooks_exist():
    assert len(SOURCES) >= 7, f"expected the seven exploration notebooks in {NOTEBOOKS}, found {SOURCES}"


def test_every_ipynb_has_a_source():
    orphans = [p.name for p in NOTEBOOKS.glob("*.ipynb") if not p.with_suffix(".py").exists()]
    assert not orphans, f"{orphans} have no .py source in notebooks/; write the .py and generate the .ipynb from it"


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_ipynb_matches_its_source(source):
    ipynb = source.with_suffix(".ipynb")
    assert ipynb.exists(), f"{ipynb.name} is missing; {_regenerate_hint(source.stem)}"
    expected = _source_notebook(source)
    committed = nbformat.read(ipynb, as_version=4)
    assert _content(committed) == _content(expected), (
        f"{ipynb.name} differs from what jupytext makes of {source.name}; {_regenerate_hint(source.stem)}"
    )


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_ipynb_carries_small_outputs(source):
    """The committed notebook was executed (every code cell ran, in order, without error), shows
    at least one PNG figure, embeds no interactive plotly output and stays small."""
    ipynb = source.with_suffix(".ipynb")
    nb = nbformat.read(ipynb, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    counts = [c.get("execution_count") for c in code]
    assert counts == list(range(1, len(code) + 1)), f"{ipynb.name} was not executed top to bottom; {_regenerate_hint(source.stem)}"
    outputs = [o for c in code for o in c.get("outputs", ())]
    errors = [o for o in outputs if o.output_type == "error"]
    assert not errors, f"{ipynb.name} carries an error output ({errors[0].ename}); {_regenerate_hint(source.stem)}"
    kinds = {k for o in outputs for k in o.get("data", {})}
    assert "image/png" in kinds, f"{ipynb.name} shows no PNG figure; {_regenerate_hint(source.stem)}"
    heavy = sorted(k for k in kinds if "plotly" in k or "javascript" in k or "widget" in k)
    assert not heavy, f"{ipynb.name} embeds {heavy}: keep interactive figures behind a flag, commit PNG outputs"
    size = ipynb.stat().st_size
    assert size < MAX_IPYNB_BYTES, f"{ipynb.name} is {size / 1e6:.2f} MB; keep it under {MAX_IPYNB_BYTES / 1e6:.0f} MB"
    assert [c.cell_type for c in nb.cells].count("markdown") >= 3, f"{source.stem}: explain the notebook in markdown cells"


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_notebook_runs(source, tmp_path):
    ipynb = source.with_suffix(".ipynb")
    copy_path = tmp_path / ipynb.name
    nbformat.write(_source_notebook(source), copy_path)  # from scratch: the source, no outputs
    nb = nbformat.read(copy_path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()  # raises CellExecutionError (with the cell and its traceback) on any error
    errors = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs if o.output_type == "error"]
    assert not errors, f"{ipynb.name}: {errors[0].ename}: {errors[0].evalue}"
    n_code = sum(c.cell_type == "code" for c in nb.cells)
    ran = sum(1 for c in nb.cells if c.cell_type == "code" and c.execution_count is not None)
    assert ran == n_code, f"{ipynb.name}: only {ran} of {n_code} code cells ran"
    left = sorted(p.name for p in tmp_path.iterdir() if p != copy_path)
    assert not left, f"{ipynb.name} left files in its working folder: {left}; write into tempfile.mkdtemp() and remove it"

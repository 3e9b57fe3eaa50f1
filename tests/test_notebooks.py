"""The exploration notebooks: each runs without error, and each committed .ipynb is its .py source.

``notebooks/NN_name.py`` (jupytext percent format) is the source of truth; ``notebooks/NN_name.ipynb``
is generated from it and committed without outputs. The execution tests run a copy of each
.ipynb in a fresh temporary folder with a ``python3`` kernel of this interpreter, so the run
cannot write into the checkout, and check that it left no file behind.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext", reason="notebook tests need the test extra: pip install '.[test]'")
nbformat = pytest.importorskip("nbformat", reason="notebook tests need the test extra: pip install '.[test]'")
nbclient = pytest.importorskip("nbclient", reason="notebook tests need the test extra: pip install '.[test]'")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
SOURCES = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
#: Seconds any single cell may take (the notebooks are sized to run in well under a minute each).
CELL_TIMEOUT = 180


def _regenerate_hint(name: str) -> str:
    return f"regenerate it with: jupytext --update --to ipynb notebooks/{name}.py"


def _without_ids(nb):
    """A copy of ``nb`` without cell ids (jupytext draws fresh random ids on every conversion)."""
    nb = copy.deepcopy(nb)
    for cell in nb.cells:
        cell.pop("id", None)
    return nb


def test_notebooks_exist():
    assert len(SOURCES) >= 5, f"expected the five exploration notebooks in {NOTEBOOKS}, found {SOURCES}"


def test_every_ipynb_has_a_source():
    orphans = [p.name for p in NOTEBOOKS.glob("*.ipynb") if not p.with_suffix(".py").exists()]
    assert not orphans, f"{orphans} have no .py source in notebooks/; write the .py and generate the .ipynb from it"


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_ipynb_matches_its_source(source):
    ipynb = source.with_suffix(".ipynb")
    assert ipynb.exists(), f"{ipynb.name} is missing; {_regenerate_hint(source.stem)}"
    expected = nbformat.reads(jupytext.writes(jupytext.read(source), fmt="ipynb"), as_version=4)
    committed = nbformat.read(ipynb, as_version=4)
    assert _without_ids(committed) == _without_ids(expected), (
        f"{ipynb.name} differs from what jupytext makes of {source.name}; {_regenerate_hint(source.stem)}"
    )


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_ipynb_has_no_outputs(source):
    nb = nbformat.read(source.with_suffix(".ipynb"), as_version=4)
    dirty = [i for i, cell in enumerate(nb.cells)
             if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count") is not None)]
    assert not dirty, f"{source.stem}.ipynb cells {dirty} carry outputs; {_regenerate_hint(source.stem)}"
    assert [c.cell_type for c in nb.cells].count("markdown") >= 3, f"{source.stem}: explain the notebook in markdown cells"


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_notebook_runs(source, tmp_path):
    ipynb = source.with_suffix(".ipynb")
    copy_path = tmp_path / ipynb.name
    shutil.copyfile(ipynb, copy_path)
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

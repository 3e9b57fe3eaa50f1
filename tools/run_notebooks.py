"""Regenerate the notebooks' .ipynb from their .py sources and execute them in place, with outputs.

    python tools/run_notebooks.py                 # every notebooks/NN_*.py
    python tools/run_notebooks.py 06 07           # only the notebooks whose name starts so
    python tools/run_notebooks.py --no-execute    # convert only (the cells are left without outputs)

The ``.py`` (jupytext percent format) is the source of truth. For each one this script

1. converts it with jupytext (cell ids are derived from the cell's position and source, so a
   cell that did not change keeps its id and the diff stays small),
2. executes the notebook with nbclient and a ``python3`` kernel in a fresh temporary folder (the
   notebooks write into ``tempfile.mkdtemp()`` folders and clean up; nothing lands in the
   checkout), with figures rendered as PNG only at a modest resolution,
3. strips what changes on every run (cell timing metadata, the kernel's language_info patch
   version, how stream output happened to be chunked) and writes ``NN_name.ipynb`` next to the source.

It prints the run time and output size per notebook. ``tests/test_notebooks.py`` checks that each
committed .ipynb, outputs aside, is what jupytext makes of its .py.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from pathlib import Path

import jupytext
import nbclient
import nbformat

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
CELL_TIMEOUT = 180
#: Run before the notebook's first cell (and removed again): PNG figures only, at a modest dpi, so
#: the committed outputs stay small. Notebooks show plotly figures only behind a flag.
SETUP = (
    "%config InlineBackend.figure_formats = ['png']\n"
    "%config InlineBackend.print_figure_kwargs = {'bbox_inches': 'tight', 'dpi': 72, 'metadata': {'Software': None}}\n"
)
#: Cell metadata keys that record a particular run.
VOLATILE_CELL_KEYS = ("execution", "ExecuteTime", "collapsed", "scrolled")


def _cell_id(index: int, source: str) -> str:
    return hashlib.sha1(f"{index}\0{source}".encode()).hexdigest()[:12]


def convert(source: Path):
    """The notebook jupytext makes of ``source``, with deterministic cell ids."""
    nb = nbformat.reads(jupytext.writes(jupytext.read(source), fmt="ipynb"), as_version=4)
    for i, cell in enumerate(nb.cells):
        cell["id"] = _cell_id(i, cell.source)
    return nb


def execute(nb, timeout: int = CELL_TIMEOUT):
    """Execute ``nb`` in place in a fresh temporary folder; returns the seconds it took."""
    setup = nbformat.v4.new_code_cell(SETUP)
    setup["id"] = "run-notebooks-setup"
    nb.cells.insert(0, setup)
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="igl_slicer_nb_") as work:
            client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                                             resources={"metadata": {"path": work}})
            client.execute()
            left = sorted(p.name for p in Path(work).iterdir())
            if left:
                raise RuntimeError(f"the notebook left files in its working folder: {left}")
    finally:
        nb.cells.pop(0)
    seconds = time.perf_counter() - t0
    for n, cell in enumerate((c for c in nb.cells if c.cell_type == "code"), start=1):
        cell.execution_count = n  # the setup cell took count 1; number the notebook's own cells from 1
        for output in cell.get("outputs", ()):
            if "execution_count" in output:
                output["execution_count"] = n
    return seconds


def _coalesce_streams(outputs):
    """Join consecutive stream outputs of one stream (how a kernel chunks them varies by run)."""
    joined = []
    for output in outputs:
        if (output.get("output_type") == "stream" and joined and joined[-1].get("output_type") == "stream"
                and joined[-1].get("name") == output.get("name")):
            joined[-1]["text"] += output["text"]
        else:
            joined.append(output)
    return joined


def strip_volatile(nb):
    for cell in nb.cells:
        for key in VOLATILE_CELL_KEYS:
            cell.metadata.pop(key, None)
        if cell.cell_type == "code":
            cell.outputs = _coalesce_streams(cell.outputs)
    info = nb.metadata.get("language_info")
    if info:
        nb.metadata["language_info"] = {k: info[k] for k in ("name", "file_extension", "mimetype") if k in info}
    nb.metadata.pop("widgets", None)
    return nb


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="notebook name prefixes (default: all)")
    parser.add_argument("--no-execute", action="store_true", help="convert only, without outputs")
    parser.add_argument("--timeout", type=int, default=CELL_TIMEOUT, help="seconds per cell")
    args = parser.parse_args(argv)
    sources = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
    if args.names:
        sources = [s for s in sources if any(s.stem.startswith(n) for n in args.names)]
    if not sources:
        print("no notebook matches", args.names, file=sys.stderr)
        return 2
    for source in sources:
        nb = convert(source)
        seconds = 0.0 if args.no_execute else execute(nb, args.timeout)
        strip_volatile(nb)
        target = source.with_suffix(".ipynb")
        nbformat.write(nb, target)
        print(f"{target.name:45s} {seconds:6.1f} s  {target.stat().st_size / 1e3:8.1f} kB", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""pymeshlab is first imported on a thread that lives until exit (igl_slicer.meshlab; sweep C F1).

Importing pymeshlab on a thread that then ends leaves MeshLab's plugin objects pointing at Qt data
freed with that thread; their destructors at process exit write into it, and glibc aborts with
``malloc_consolidate(): unaligned fastbin chunk detected`` (rc 134) in about 1 run in 3 of the
sweep's reproducer. The abort itself depends on heap layout, so the deterministic check is the
mechanism: an import hook records which thread imports pymeshlab, and that thread must still be
alive (or be the main thread) when the process is about to exit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from igl_slicer import meshlab

ROOT = Path(meshlab.__file__).resolve().parents[1]

# In a fresh interpreter: an import hook notes the thread that imports pymeshlab; a worker thread
# (as a dask worker's executor runs tasks) cleans a mesh whose unreferenced vertex makes intake
# run MeshLab's filters; after the worker has ended, the importing thread must still be alive.
SCRIPT = textwrap.dedent("""
    import sys, threading
    import numpy as np

    importers = []

    class Spy:
        def find_spec(self, name, path=None, target=None):
            if name == "pymeshlab":
                importers.append(threading.current_thread())
            return None

    sys.meta_path.insert(0, Spy())
    import igl_slicer as isl

    n, m = 24, 8  # an open cylinder built with numpy (the examples would import pymeshlab here)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = np.array([(10 * np.cos(t), 10 * np.sin(t), 5.0 * k) for k in range(m) for t in a])
    i, k = np.meshgrid(np.arange(n), np.arange(m - 1))
    p, q = (k * n + i).ravel(), (k * n + (i + 1) % n).ravel()
    F = np.vstack([np.c_[p, q, q + n], np.c_[p, q + n, p + n]])
    V = np.vstack([V, [[0.0, 0.0, 100.0]]])
    reports = []

    def work():
        reports.append(isl.load_mesh((V, F)).report)

    worker = threading.Thread(target=work)
    worker.start()
    worker.join()
    assert reports and reports[0]["unreferenced_vertices"] == 1, reports  # MeshLab did run
    assert "pymeshlab" in sys.modules and importers, importers
    loader = importers[0]
    assert loader is not worker, "pymeshlab was imported on the worker thread, which has ended"
    assert loader.is_alive() and loader.daemon, (loader, loader.is_alive(), loader.daemon)
    print("ok", loader.name, flush=True)
""")


def _run() -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize("run", range(3))
def test_pymeshlab_loaded_on_a_thread_that_outlives_the_worker(run):
    proc = _run()
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-2000:])  # -6/134: the abort
    assert proc.stdout.split() == ["ok", meshlab.LOADER_THREAD_NAME]
    assert "malloc" not in proc.stderr


def test_load_error_is_raised_on_the_calling_thread(monkeypatch):
    def broken():
        raise ImportError("no pymeshlab here")

    monkeypatch.setattr(meshlab, "_import", broken)
    with pytest.raises(ImportError, match="no pymeshlab here"):
        meshlab._load_on_parked_thread()


def test_already_imported_module_is_returned():
    import pymeshlab

    assert meshlab.load_pymeshlab() is pymeshlab

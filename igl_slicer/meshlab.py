"""Import pymeshlab on a thread that lives until the process exits (:func:`load_pymeshlab`).

Why: ``import pymeshlab`` loads MeshLab's plugins through a process-wide ``PluginManager`` (a C++
static in ``libmeshlab-common.so``) whose ``QPluginLoader`` and plugin objects are Qt ``QObject``\\s.
Each one holds a reference to the Qt data of the thread that created it (``QThreadData``; for a
thread Qt did not start, Qt "adopts" it on first use). When that thread ends, Qt frees that data
on the thread's exit, yet the plugin objects still point at it. They are destroyed only at process
exit, by the ``PluginManager`` destructor (an ``atexit``-level C++ destructor that runs after Python
has finalised), and ``QObjectPrivate::~QObjectPrivate`` then decrements a reference count inside
the freed block. valgrind shows the invalid read/write (block of 120 bytes alloc'd in
``QThreadData::current`` under ``PluginManager::loadPlugins``, freed in ``~QObjectPrivate`` during
``QPluginLoader::unload``, read again by ``~QPluginLoader``). A write into a freed fastbin chunk is
what glibc later reports as ``malloc_consolidate(): unaligned fastbin chunk detected`` (SIGABRT,
rc 134), or, when the chunk has been reused, silently corrupts whatever lives there.

So the first import of pymeshlab must not happen on a thread that ends before the process does,
as a ``threading.Thread``, a ``concurrent.futures`` pool thread or a dask worker's executor thread
all do. Measured (pymeshlab 2025.7.post1, Python 3.11.7, glibc 2.36):

- ``import pymeshlab`` alone, in a thread, then exit: 20 of 20 runs abort.
- the same import on the main thread, MeshSet filters then run in a thread: 0 of 20 (valgrind clean).

:func:`load_pymeshlab` therefore imports pymeshlab directly on the main thread, and from any other
thread hands the import to one parked daemon thread (``igl_slicer-pymeshlab``) that then waits
forever on an event nobody sets. That thread never takes the GIL again, so it is still blocked when
the process exits, its Qt data is never freed and the plugin destructors find it intact. Once the
plugins are loaded, using pymeshlab (MeshSet, filters) from any thread is safe: only the loading
thread's lifetime matters. If pymeshlab was already imported (by the caller, on whatever thread),
that import stands.

Every import of pymeshlab in the package goes through here. This module imports nothing from
the package.
"""

from __future__ import annotations

import sys
import threading
from types import ModuleType

__all__ = ["LOADER_THREAD_NAME", "load_pymeshlab"]

#: name of the parked thread that imports pymeshlab when the first caller is not the main thread
LOADER_THREAD_NAME = "igl_slicer-pymeshlab"

_lock = threading.Lock()
_park = threading.Event()  # never set: the loader thread waits on it until the process exits


def _import() -> ModuleType:
    import pymeshlab  # the one import of pymeshlab in the package (see the module docstring)

    return pymeshlab


def _load_on_parked_thread() -> ModuleType:
    done = threading.Event()
    result: dict[str, object] = {}

    def loader() -> None:
        try:
            result["module"] = _import()
        except BaseException as err:  # handed to the caller, raised on its thread
            result["error"] = err
        finally:
            done.set()
        _park.wait()  # keep this thread (and Qt's data for it) alive until the process exits

    threading.Thread(target=loader, name=LOADER_THREAD_NAME, daemon=True).start()
    done.wait()
    if "error" in result:
        raise result["error"]  # type: ignore[misc]
    return result["module"]  # type: ignore[return-value]


def load_pymeshlab() -> ModuleType:
    """The ``pymeshlab`` module, first imported on a thread that outlives the process's last exit handler.

    Use ``ml = load_pymeshlab()`` instead of ``import pymeshlab as ml`` anywhere in the package
    (inside functions: the import stays deferred for start-up time).
    """
    module = sys.modules.get("pymeshlab")
    if module is not None and getattr(module, "MeshSet", None) is not None:
        return module  # already imported (possibly by the caller); nothing to decide
    with _lock:
        module = sys.modules.get("pymeshlab")
        if module is not None and getattr(module, "MeshSet", None) is not None:
            return module
        if threading.current_thread() is threading.main_thread():
            return _import()
        return _load_on_parked_thread()

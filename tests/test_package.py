"""The package's shape: the front door, one direction of imports, no printing outside the CLI."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import igl_slicer as isl

PACKAGE = Path(isl.__file__).resolve().parent


def test_front_door_names_resolve():
    for name in isl.__all__:
        assert getattr(isl, name) is not None, name
    assert issubclass(isl.ConfigError, isl.SlicerInputError) and issubclass(isl.SlicerInputError, ValueError)
    assert isl.examples.example_path().is_file()
    with pytest.raises(AttributeError):
        isl.no_such_name  # noqa: B018


def test_import_is_lazy():
    code = "import sys, igl_slicer; print(sorted(m for m in ('igl', 'scipy', 'pymeshlab') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _calls_print(path: Path) -> list[int]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return [n.lineno for n in ast.walk(tree)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "print"]


@pytest.mark.parametrize("path", sorted(p for p in PACKAGE.rglob("*.py") if "cli" not in p.relative_to(PACKAGE).parts),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_only_the_cli_prints(path):
    assert _calls_print(path) == [], f"{path.name} calls print(); use logging (the CLI owns the terminal)"


def test_import_contracts_hold():
    pytest.importorskip("importlinter.cli", reason="import-linter comes with the test extra")
    root = PACKAGE.parent
    if not (root / "pyproject.toml").is_file():
        pytest.skip("the contracts live in the checkout's pyproject.toml")
    proc = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command;"
                           "sys.exit(lint_imports_command())"], cwd=root, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def _igl_slicer_imports(path: Path):
    """(line, module, name or None) of every ``igl_slicer`` import in a script, at any depth."""
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "igl_slicer":
            yield from ((node.lineno, node.module, alias.name) for alias in node.names)
        elif isinstance(node, ast.Import):
            yield from ((node.lineno, a.name, None) for a in node.names if a.name.split(".")[0] == "igl_slicer")


BENCHMARKS = PACKAGE.parent / "benchmarks"


@pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="the benchmarks live in the checkout")
@pytest.mark.parametrize("path", sorted(BENCHMARKS.glob("*.py")) if BENCHMARKS.is_dir() else [], ids=lambda p: p.name)
def test_benchmarks_import_what_the_package_has(path):
    import importlib

    missing = []
    for line, module, name in _igl_slicer_imports(path):
        mod = importlib.import_module(module)
        if name is not None and not hasattr(mod, name):
            try:  # a submodule imported by name (from igl_slicer import examples)
                importlib.import_module(f"{module}.{name}")
            except ModuleNotFoundError:
                missing.append(f"line {line}: {module}.{name}")
    assert not missing, f"{path.name} imports names igl_slicer does not have: {missing}"


def test_front_door_functions_stay_functions_after_their_modules_load():
    """``isl.export`` once shared its name with the subpackage that defines it: importing the
    subpackage (``result.toolpath()`` does) made ``isl.export`` the module."""
    code = ("import igl_slicer as isl, igl_slicer.toolpath, igl_slicer.slicer, igl_slicer.metrics; "
            "print(all(callable(getattr(isl, n)) for n in ('export', 'organize', 'evaluate', 'slice_mesh')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"


@pytest.mark.parametrize("path", sorted(p for p in PACKAGE.rglob("*.py") if p.name != "meshlab.py"),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_only_igl_slicer_meshlab_imports_pymeshlab(path):
    """pymeshlab must be imported on a thread that lives until exit (see igl_slicer.meshlab)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = [n.lineno for n in ast.walk(tree)
             if (isinstance(n, ast.Import) and any(a.name.split(".")[0] == "pymeshlab" for a in n.names))
             or (isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "pymeshlab")]
    assert found == [], f"{path.name} imports pymeshlab at lines {found}; use igl_slicer.meshlab.load_pymeshlab()"

"""DESIGN.md's import layering, checked on the source text (import-linter checks it again in CI).

The math layers never import mujoco, h5py, typer, rich or pydantic; no library layer imports the CLI.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "varisk_cli"
MATH = ["models", "criteria.py", "optim.py", "scaling.py", "algorithms", "policies", "selection.py", "evaluation.py"]
FORBIDDEN_IN_MATH = {"mujoco", "numba", "h5py", "typer", "rich", "pydantic"}
NOT_CLI = ["models", "criteria.py", "optim.py", "algorithms", "tasks", "sim", "store", "report", "policies",
           "runner.py", "config.py", "offline.py", "executors.py"]


def _files(parts: list[str]) -> list[Path]:
    out: list[Path] = []
    for p in parts:
        path = PKG / p
        out += sorted(path.rglob("*.py")) if path.is_dir() else [path] if path.exists() else []
    return out


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", _files(MATH), ids=lambda p: str(p.relative_to(PKG)))
def test_math_layers_import_no_io_or_ui_library(path: Path) -> None:
    bad = {n for n in _imports(path) if n.split(".")[0] in FORBIDDEN_IN_MATH}
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize("path", _files(NOT_CLI), ids=lambda p: str(p.relative_to(PKG)))
def test_library_never_imports_the_cli(path: Path) -> None:
    assert not {n for n in _imports(path) if n.startswith("varisk_cli.cli")}


def test_only_store_hdf5_imports_h5py_and_only_optim_imports_nlopt() -> None:
    for path in PKG.rglob("*.py"):
        imps = {n.split(".")[0] for n in _imports(path)}
        if "h5py" in imps:
            assert path == PKG / "store" / "hdf5.py", path
        if "nlopt" in imps:
            assert path == PKG / "optim.py", path

"""No import circles inside varisk_cli (issue 27, point 10), checked on the source with `ast`.

The graph has an arrow A → B for every import of B in A's source: at module level and inside
functions alike (a lazy import is a dependency all the same, and moving an import into a
function for start-up speed keeps its arrow, so it never adds a circle), but not imports under
``if TYPE_CHECKING:``, which never run. A circle whose arrows are all module-level ones breaks
``import`` itself; the message says which kind each circle is.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "varisk_cli"


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for p in root.rglob("*.py"):
        parts = list(p.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def import_arrows(name: str, path: Path, mods: dict[str, Path]) -> dict[str, bool]:
    """Modules of ``mods`` that ``name`` imports -> whether one such import is at module level."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    arrows: dict[str, bool] = {}

    def add(target: str, top: bool) -> None:
        if target in mods and target != name:
            arrows[target] = arrows.get(target, False) or top

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            inner = top and not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            if isinstance(child, ast.Import):
                for a in child.names:
                    add(a.name, inner)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parts = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    base = ".".join(parts + ([child.module] if child.module else []))
                for a in child.names:  # `from pkg import sub` imports the submodule pkg.sub
                    add(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base, inner)
            visit(child, inner)

    visit(ast.parse(path.read_text()), True)
    return arrows


def circles(graph: dict[str, dict[str, bool]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def _graph(root: Path) -> dict[str, dict[str, bool]]:
    mods = _modules(root)
    return {n: import_arrows(n, p, mods) for n, p in mods.items()}


def test_no_import_circle_inside_varisk_cli() -> None:
    graph = _graph(PKG)
    found = circles(graph)
    at_import = circles({n: {m: top for m, top in a.items() if top} for n, a in graph.items()})
    assert not found, "import circles (each must point one way): " + "; ".join(
        " ↔ ".join(c) + (" (at import time)" if c in at_import else " (through imports inside functions)") for c in found)


def test_the_checker_sees_lazy_and_relative_circles(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from .. import a\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.d\n")
    (pkg / "d.py").write_text("import pkg.c\n")
    graph = _graph(pkg)
    assert circles(graph) == [["pkg.a", "pkg.sub.b"]]
    assert graph["pkg.sub.b"] == {"pkg.a": False} and graph["pkg.a"] == {"pkg.sub.b": True}

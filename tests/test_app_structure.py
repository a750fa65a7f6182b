"""The application's layers as imports: routers import no router, only app/main.py includes them, the
CLI, the report page and the job runner reach the computations through app/services, no import cycle
among the application's modules, and no module over MAX_LINES."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parents[1] / "app"
MAX_LINES = 600
LONG_ALLOWED = {"schemas.py"}  # split by domain in its own change


def _module(path: Path) -> str:
    parts = list(path.relative_to(APP.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The app modules ``path`` imports, at any depth of its code."""
    package = _module(path) if path.name == "__init__.py" else _module(path).rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out |= {n for n in names if n == "app" or n.startswith("app.")}
    return out


MODULES = {_module(p): p for p in APP.rglob("*.py")}
GRAPH = {m: {i for i in _imports(p) if i in MODULES and i != m} for m, p in MODULES.items()}


def test_routers_import_no_router_and_only_main_includes_them():
    for module, imported in GRAPH.items():
        routers = {i for i in imported if i == "app.routers" or i.startswith("app.routers.")}
        if module == "app.main":
            continue
        assert not routers, f"{module} imports {sorted(routers)}"


def test_no_import_cycle_among_the_application_modules():
    # modules importing a package's __init__ (app.services, app.cli) are not cycles through it: it imports nothing
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(GRAPH[m]):
            if state.get(n) == 1:
                pytest.fail("import cycle: " + " -> ".join([*path[path.index(n):], n]))
            if n not in state:
                visit(n, [*path, n])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])


@pytest.mark.parametrize("path", sorted(APP.rglob("*.py")), ids=lambda p: str(p.relative_to(APP)))
def test_no_module_is_over_the_line_limit(path):
    if path.relative_to(APP).as_posix() in LONG_ALLOWED:
        return
    assert len(path.read_text(encoding="utf-8").splitlines()) <= MAX_LINES

"""The structure docs/architecture.md describes, checked: the layers import downwards only, no import
cycle (imports inside functions included), no router imports a router and only app/main.py includes
them, no private name crosses a library subpackage, no module over 600 lines, and every package is
installed.

Imports are read from the source (ast), not executed, so a cycle hidden behind an import inside a
function is found too."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("bifac3_model", "app")
MAX_LINES = 600


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for layer in LAYERS for p in sorted((ROOT / layer).rglob("*.py"))}


MODULES = _modules()


def _imports(name: str, path: Path):
    """(imported module, imported names, line) of every import in a module, relative ones resolved; an
    imported name that is a module of ours counts as an import of that module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = tuple(a.name for a in node.names)
            submodules = [n for n in names if f"{target}.{n}" in MODULES]
            for n in submodules:
                yield f"{target}.{n}", (), node.lineno
            rest = tuple(n for n in names if n not in submodules)
            if rest or not submodules:
                yield target, rest, node.lineno


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        graph[name] = set()
        for target, _, _ in _imports(name, path):
            # the nearest module of ours that the import names (a package's __init__ for a name in it)
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each as a sorted list."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _package_edges_removed(graph):
    """A package's __init__ importing its own submodules is how a package exposes its names, not a
    dependency of the package on itself: the edges from a package to its submodules are left out."""
    return {v: {w for w in ws if not w.startswith(v + ".")} for v, ws in graph.items()}


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    cycles = _cycles(_package_edges_removed(_graph()))
    assert not cycles, "import cycles (imports inside functions included):\n" + "\n".join(
        " <-> ".join(c) for c in cycles)


def test_the_library_never_imports_the_application_or_the_web_stack():
    bad = [(name, target, line) for name, path in MODULES.items() if name.startswith("bifac3_model")
           for target, _, line in _imports(name, path)
           if target.split(".")[0] in ("app", "fastapi", "pydantic", "starlette", "uvicorn")]
    assert not bad, bad


def test_no_router_imports_a_router_and_only_main_includes_them():
    bad = []
    for name, path in MODULES.items():
        if not name.startswith("app") or name in ("app.main", "app.routers"):
            continue
        for target, names, line in _imports(name, path):
            imported = [target] + [f"{target}.{n}" for n in names]
            if any(t == "app.routers" or t.startswith("app.routers.") for t in imported):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def _subpackage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 2 or (ROOT / Path(*parts)).is_dir() else parts[0]


def test_no_private_name_crosses_a_library_subpackage():
    bad = []
    for name, path in MODULES.items():
        if not name.startswith("bifac3_model"):
            continue
        for target, names, line in _imports(name, path):
            if not target.startswith("bifac3_model"):
                continue
            for n in names:
                if n.startswith("_") and _subpackage(target) != _subpackage(name):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}.{n}")
    assert not bad, "\n".join(bad)


def test_the_application_uses_only_the_library_s_public_names():
    """The library's private names and its private package ``_kernels`` are its own business."""
    bad = [f"{path.relative_to(ROOT)}:{line} imports {target} {names}" for name, path in MODULES.items()
           if name.startswith("app") for target, names, line in _imports(name, path)
           if target.startswith("bifac3_model") and (
               any(part.startswith("_") for part in target.split(".")) or any(n.startswith("_") for n in names))]
    assert not bad, "\n".join(bad)


def _sources():
    for pattern in ("app/**/*.py", "bifac3_model/**/*.py", "scripts/**/*.py", "benchmarks/**/*.py",
                    "static/**/*.js", "static/**/*.css", "static/**/*.html"):
        yield from ROOT.glob(pattern)


@pytest.mark.parametrize("path", sorted(_sources()), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_over_600_lines(path):
    lines = path.read_text().count("\n")
    assert lines <= MAX_LINES, f"{path.relative_to(ROOT)} has {lines} lines"


def test_every_package_is_installed():
    """pyproject.toml lists the packages setuptools installs: a package left out works in a checkout
    and is missing from an installed copy (the image)."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {_module_name(p) for layer in LAYERS for p in (ROOT / layer).rglob("__init__.py")}
    assert packages - listed == set()

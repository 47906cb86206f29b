"""The map of the code, checked: layers, no import cycles, module size.

The import graph is built from the source with ``ast`` (every ``import`` counts, lazy ones
inside functions included) over the folders that pyproject.toml maps into the ``artuga``
package.
"""

from __future__ import annotations

import ast
import functools
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMAND_LAYER = ("artuga.app", "artuga.commands", "artuga.pipeline", "artuga.stage_process", "artuga.report",
                 "artuga.options", "artuga.__main__")
MAX_LINES = 400


def package_dirs() -> dict[str, Path]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {pkg: ROOT / folder for pkg, folder in cfg["package-dir"].items()}


def modules() -> dict[str, Path]:
    """Module name -> source file, for every .py the package maps (nested mappings win)."""
    out: dict[str, Path] = {}
    for pkg, folder in sorted(package_dirs().items(), key=lambda kv: kv[0].count(".")):
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([pkg, *parts])] = path
    return out


def imports_of(path: Path, name: str, known: set[str]) -> set[str]:
    """artuga modules imported by one source file (the most specific known module of each import)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()

    def resolve(target: str) -> str | None:
        while target and target not in known:
            target = target.rpartition(".")[0]
        return target or None

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" for a in node.names] + [mod]
        else:
            continue
        for t in targets:
            if t == "artuga" or t.startswith("artuga."):
                r = resolve(t)
                if r and r != name and r != "artuga":
                    found.add(r)
    return found


@functools.cache
def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {name: imports_of(path, name, known) for name, path in mods.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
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
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def is_command_layer(mod: str) -> bool:
    return any(mod == c or mod.startswith(c + ".") for c in COMMAND_LAYER)


def test_graph_sees_the_package():
    g = graph()
    assert "artuga.app" in g and "artuga.core.errors" in g and "artuga.fusion.fuse" in g
    assert "artuga.core.errors" in g["artuga.app"]


def test_no_import_cycles():
    found = cycles(graph())
    assert not found, f"import cycles: {found}"


def test_library_never_imports_the_command_layer():
    bad = [(m, t) for m, ts in graph().items() if not is_command_layer(m) and m != "artuga"
           for t in ts if is_command_layer(t)]
    assert not bad, f"library modules importing the command layer: {bad}"


def test_core_imports_no_other_folder():
    bad = [(m, t) for m, ts in graph().items() if m.startswith("artuga.core")
           for t in ts if not t.startswith("artuga.core")]
    assert not bad, bad


def test_metrics_is_pure_numpy():
    heavy = ("torch", "cv2", "open3d")
    bad = []
    for name, path in modules().items():
        if not name.startswith("artuga.metrics"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            bad += [(name, m) for m in mods if m.split(".")[0] in heavy]
    assert not bad, bad


def test_no_module_over_400_lines():
    big = {str(p.relative_to(ROOT)): n for p in modules().values()
           if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not big, f"modules over {MAX_LINES} lines: {big}"


@pytest.mark.parametrize("folder", sorted({str(p.relative_to(ROOT)) for p in package_dirs().values()}))
def test_each_folder_says_what_it_owns(folder):
    init = ROOT / folder / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text())) if init.exists() else None
    assert doc and len(doc.split()) >= 8, f"{folder}/__init__.py needs a docstring: what it owns, what it may import"

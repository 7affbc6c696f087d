"""No import cycle in ``polycheck/``, ``server/`` or ``batch/``, imports inside functions included.

A cycle hidden by a function-level import still means two modules that cannot be read apart; the
checking package and the service depend in one direction only.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {
    "polycheck": ROOT / "polycheck",
    "polycheck_server": ROOT / "server",
    "polycheck_batch": ROOT / "batch",
}


def _modules() -> dict[str, Path]:
    out = {}
    for name, root in PACKAGES.items():
        for path in root.rglob("*.py"):
            parts = [p for p in path.relative_to(root).with_suffix("").parts if p != "__init__"]
            out[".".join([name, *parts])] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """``{module: the package modules it imports}``, at any depth of its code."""
    modules = _modules()

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                # ``from pkg import name``: the submodule pkg.name if there is one, else pkg itself
                targets = [
                    f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                    for alias in node.names
                ]
            for target in targets:
                found = resolve(target)
                if found is not None and found != module:
                    graph[module].add(found)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            advanced = False
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    advanced = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == v:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_no_import_cycles() -> None:
    graph = import_graph()
    assert "polycheck.checking.api" in graph and "polycheck_server.codec" in graph
    assert cycles(graph) == []


def test_the_detector_finds_a_cycle_hidden_in_a_function() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    # the graph reads imports inside functions: checking -> fcl, fcl -> checking would be one
    source = "def f():\n    from polycheck.checking import api\n"
    tree = ast.parse(source)
    assert any(isinstance(n, ast.ImportFrom) for n in ast.walk(tree))


@pytest.mark.parametrize("module", ["polycheck.checking.result", "polycheck.checking.request"])
def test_the_bottom_of_the_checking_package_imports_no_engine(module: str) -> None:
    engines = {"polycheck.checking.api", "polycheck.checking.numba_run", "polycheck.checking.fcl"}
    assert not import_graph()[module] & (engines | {"polycheck.checking.native", "polycheck.kernels"})


def test_check_defaults_are_its_signature() -> None:
    import inspect

    from polycheck.checking import check
    from polycheck.checking.request import CHECK_DEFAULTS

    signature = inspect.signature(check).parameters
    assert list(signature)[2:] == list(CHECK_DEFAULTS)
    assert {k: signature[k].default for k in CHECK_DEFAULTS} == CHECK_DEFAULTS

"""The code's shape: imports run one way (server -> trainer, never back; no cycles), and no module or class grows
past what one reads in a sitting."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("trainer", "server", "labeling_ui")
MAX_FILE_LINES = 400
MAX_CLASS_LINES = 200


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(path: Path, name: str, modules: dict[str, Path]) -> set[str]:
    """Project modules that ``path`` imports at module level or in functions (TYPE_CHECKING blocks too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, name, modules) for name, path in modules.items()}


def test_the_trainer_never_imports_the_server():
    offenders = {m: sorted(d for d in deps if d.startswith("server")) for m, deps in _graph().items()}
    assert {m: d for m, d in offenders.items() if m.startswith("trainer") and d} == {}


def test_no_module_imports_itself_through_others():
    graph = _graph()
    # A package's __init__ may re-export its own modules; a cycle through a parent package is not a real cycle.
    edges = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append([*path[path.index(nxt) :], nxt] if nxt in path else [node, nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for start in sorted(edges):
        if start not in state:
            visit(start, [start])
    assert cycles == []


def test_no_file_or_class_outgrows_a_reading():
    long_files, long_classes = {}, {}
    for name, path in _modules().items():
        text = path.read_text()
        if len(text.splitlines()) > MAX_FILE_LINES:
            long_files[name] = len(text.splitlines())
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > MAX_CLASS_LINES:
                long_classes[f"{name}.{node.name}"] = node.end_lineno - node.lineno + 1
    assert (long_files, long_classes) == ({}, {})


def test_the_graph_sees_real_imports():
    """The checks above are only as good as the import graph: it must see what the code imports."""
    graph = _graph()
    assert "trainer.loop.queries" in graph["trainer.loop.parts"]
    assert "trainer.features.extractor" in graph["trainer.sim.env"]
    assert any(d.startswith("trainer") for d in graph["server.main"])

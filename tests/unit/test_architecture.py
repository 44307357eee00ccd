"""The layout's promises, checked on the source: no import cycles, and the dependency
directions of docs/architecture.md (the simulator never imports the companion; the shared
helpers import neither; the companion never imports the tools)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("companion", "sim_bridge", "swarm_tools", "swarm_common")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(path: Path, known: set[str]) -> set[str]:
    """Modules of ours that ``path`` imports when it is loaded (not inside functions, not
    for type checking only)."""
    found: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            continue
        for n in ast.walk(node):
            if isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                found |= {f"{n.module}.{a.name}" for a in n.names} | {n.module}
            elif isinstance(n, ast.Import):
                found |= {a.name for a in n.names}
    return found & known


GRAPH = {m: _imports(p, set(_modules())) - {m} for m, p in _modules().items()}


def _cycle_from(start: str) -> list[str] | None:
    stack, seen = [(start, [start])], set()
    while stack:
        node, trail = stack.pop()
        for nxt in GRAPH[node]:
            if nxt == start:
                return [*trail, start]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, [*trail, nxt]))
    return None


def test_no_import_cycles() -> None:
    cycles = [c for m in GRAPH if (c := _cycle_from(m))]
    assert not cycles, cycles[0]


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        ("sim_bridge", ("companion", "swarm_tools")),
        ("swarm_common", ("companion", "sim_bridge", "swarm_tools")),
        ("companion", ("sim_bridge", "swarm_tools")),
    ],
)
def test_dependency_directions(package: str, forbidden: tuple[str, ...]) -> None:
    bad = [
        (m, t)
        for m, targets in GRAPH.items()
        if m.split(".")[0] == package
        for t in targets
        if t.split(".")[0] in forbidden
    ]
    assert not bad, bad

"""The layers of the developer guide: nothing imports anything above it, and no cycles."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Each package may import only from the packages listed (and itself).
ALLOWED = {
    "msgs_py": set(),
    "craft_ros": {"msgs_py"},
    "sim_bridge": {"msgs_py", "craft_ros"},
    "policies": {"msgs_py", "craft_ros"},
    "nodes": {"msgs_py", "craft_ros", "sim_bridge", "policies"},
    "launch_py": {"msgs_py", "craft_ros"},
    "runs": {"msgs_py", "craft_ros", "sim_bridge", "policies", "nodes", "launch_py"},
    "craft_cli": {"msgs_py", "craft_ros", "sim_bridge", "policies", "nodes", "launch_py", "runs"},
}
# Imports made at call time only, each with the reason it still exists.
TRANSITIONAL: set[tuple[str, str]] = set()


def imports_of(path: Path) -> list[tuple[str, bool]]:
    """(top-level package, at module level) of every import in a file."""
    tree = ast.parse(path.read_text())
    top_level = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module]
        out += [(n.split(".")[0], id(node) in top_level) for n in names]
    return out


def test_no_package_imports_one_above_it():
    bad = []
    for package, allowed in ALLOWED.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            for imported, module_level in imports_of(path):
                above = imported in ALLOWED and imported != package and imported not in allowed
                if above and (module_level or (rel, imported) not in TRANSITIONAL):
                    bad.append(f"{rel} imports {imported}")
    assert not bad, bad


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_only(tree: ast.Module) -> set[int]:
    """ids of the imports under `if TYPE_CHECKING:` (annotations only, never executed)."""
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            ids |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return ids


def module_graph() -> dict[str, set[str]]:
    """Every project module and the project modules it imports (at import or at call time)."""
    files = {_module_name(p): p for package in ALLOWED for p in (ROOT / package).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_only(tree)
        edges: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                # `from a.b import c` imports module a.b.c if there is one, else names in a.b
                targets = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in files
                           else node.module for a in node.names]
            edges |= {t for t in targets if t in files and t != name}
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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


def test_cycles_are_found_in_a_made_up_graph():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_a_module_that_imports_it_back():
    graph = module_graph()
    assert "runs.pool" in graph["runs.collection"]  # the graph is read, not empty
    assert not cycles(graph), cycles(graph)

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
    "craft_cli": {"msgs_py", "craft_ros", "sim_bridge", "policies", "nodes", "launch_py"},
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

"""The layers import one way and no module imports itself back: a walk over every import statement of the
packages (those inside functions too, not those only for type checkers)."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

REPO = Path(__file__).resolve().parents[2]
#: Each package may import the lower ranks only; packages of one rank are independent of each other.
RANKS = {"recon": 0, "sim": 1, "protocol": 1, "deploy": 2, "services": 3}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_only(tree: ast.AST) -> set[int]:
    """Ids of import nodes under ``if TYPE_CHECKING:``."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return skip


def import_graph() -> nx.DiGraph:
    files = {_module_name(p): p for pkg in RANKS for p in (REPO / pkg).rglob("*.py")}
    graph = nx.DiGraph()
    graph.add_nodes_from(files)
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_only(tree)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for target in targets:
                while target and target not in files:            # an attribute of a module: the module
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph.add_edge(name, target)
    return graph


def test_the_walk_sees_the_imports():
    graph = import_graph()
    assert graph.has_edge("services.planner.node", "recon.planner")
    assert graph.has_edge("protocol.codec", "protocol.messages")
    assert graph.number_of_edges() > 200


def test_no_package_imports_one_above_or_beside_it():
    upward = [(a, b) for a, b in import_graph().edges
              if a.split(".")[0] != b.split(".")[0] and RANKS[b.split(".")[0]] >= RANKS[a.split(".")[0]]]
    assert upward == []


def test_no_import_cycle():
    cycles = [sorted(c) for c in nx.strongly_connected_components(import_graph()) if len(c) > 1]
    assert cycles == []

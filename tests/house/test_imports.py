"""The layers import one way and no module imports itself back: a walk over every import statement of the
packages (those inside functions too, not those only for type checkers)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import networkx as nx

REPO = Path(__file__).resolve().parents[2]
#: The folders of the checkout and the packages they install as (pyproject.toml's package-dir).
FOLDERS = {folder: package for package, folder in
           tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"].items()}
#: Each layer may import the lower ranks only; layers of one rank are independent of each other. The tools (the
#: CLI, launcher, benchmarks, budgets, figures: the rest of ``scoutworker``) are the top layer.
RANKS = {"recon": 0, "sim": 1, "protocol": 1, "deploy": 2, "services": 3, "tools": 4}


def _module_name(path: Path) -> str:
    folder, *parts = path.relative_to(REPO).with_suffix("").parts
    parts = parts[:-1] if parts[-1] == "__init__" else parts
    return ".".join([FOLDERS[folder], *parts])


def layer(module: str) -> str:
    """The layer of a module: the folder it comes from, or ``tools`` for the rest of the package."""
    for folder, package in FOLDERS.items():
        if folder != "scoutworker" and (module == package or module.startswith(package + ".")):
            return folder
    return "tools"


def _type_checking_only(tree: ast.AST) -> set[int]:
    """Ids of import nodes under ``if TYPE_CHECKING:``."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return skip


def import_graph() -> nx.DiGraph:
    files = {_module_name(p): p for folder in FOLDERS for p in (REPO / folder).rglob("*.py")}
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
    assert graph.has_edge("scoutworker.services.planner.node", "scoutworker.recon.planner")
    assert graph.has_edge("scoutworker.protocol.codec", "scoutworker.protocol.messages")
    assert graph.number_of_edges() > 200


def test_no_package_imports_one_above_or_beside_it():
    upward = [(a, b) for a, b in import_graph().edges
              if layer(a) != layer(b) and RANKS[layer(b)] >= RANKS[layer(a)]]
    assert upward == []


def test_no_import_cycle():
    cycles = [sorted(c) for c in nx.strongly_connected_components(import_graph()) if len(c) > 1]
    assert cycles == []


def test_no_import_names_a_folder_instead_of_its_package():
    """``import recon`` works from a checkout (the folder is on sys.path there) and fails where the wheel is
    installed: every import of ours names ``scoutworker``, and so does every module named in a string (``-m``
    arguments, ``import_module``, patch targets, ``python -c`` scripts)."""
    bare_top = {folder for folder in FOLDERS if folder != "scoutworker"}
    dotted = re.compile(rf"^({'|'.join(sorted(bare_top))})(\.\w+)+$")
    script = re.compile(rf"(^|\n)\s*(from|import) ({'|'.join(sorted(bare_top))})\b")
    # the modules of ours as a folder-relative name would spell them (``sim.world``)
    modules = {_module_name(p).removeprefix("scoutworker.")
               for folder in bare_top for p in (REPO / folder).rglob("*.py")}
    bare = []
    for path in [p for folder in [*FOLDERS, "tests"] for p in (REPO / folder).rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            bare += [f"{path.relative_to(REPO)}: {n}" for n in names if n.split(".")[0] in bare_top]
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and (
                    (dotted.match(node.value) and _names_a_module(node.value, modules)) or script.search(node.value)):
                bare.append(f"{path.relative_to(REPO)}: {node.value[:60]!r}")
    assert bare == []


def _names_a_module(text: str, modules: set[str]) -> bool:
    """Whether a dotted string starts with a module of ours (``sim.world.SimpleSim``), not a file name."""
    parts = text.split(".")
    return any(".".join(parts[:k]) in modules for k in range(len(parts), 1, -1))


def test_the_package_root_imports_nothing_of_ours():
    """Every import of the core runs ``scoutworker/__init__.py`` first: it must not pull the tools in."""
    tree = ast.parse((REPO / "scoutworker" / "__init__.py").read_text())
    ours = [n for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
            for n in ([a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""])
            if n.split(".")[0] == "scoutworker" or (isinstance(node, ast.ImportFrom) and node.level)]
    assert ours == []


def test_the_command_line_starts_without_the_planner_or_scipy():
    """``scoutworker --help``, ``run``, ``launch`` and the like parse their flags before any mission: the command
    line's modules import the planner, the simulator's oracle and SciPy (a second of start-up) only in the
    commands that run them."""
    heavy = ("scipy", "networkx", "matplotlib", "scoutworker.recon.planner", "scoutworker.mission",
             "scoutworker.services.nodes", "scoutworker.sim.oracle")
    probe = f"import sys, scoutworker.cli; print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.split() == []

"""The import graph of mmctrl: acyclic, and a stage imports only from stages below it.

The graph is read from the source (``ast``): every ``import`` and ``from ... import`` of a
module of mmctrl, at module level and inside functions alike (a function-level import
closes a cycle as surely as a module-level one, only later). :data:`STAGES` lists the stages
from the bottom up, each as the dotted names (modules or packages) it holds; a module may
import from its own stage and the stages below it, never from one above.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "mmctrl"

#: the stages, bottom first: (name, the modules and packages it holds); a module belongs to
#: the stage of the longest name that is it or a package holding it (a stage listed twice
#: is one stage whose lines are in the order its modules import each other)
STAGES: tuple[tuple[str, tuple[str, ...]], ...] = (
    # LAYOUT-STAGES-BEGIN (rewritten by the folder move)
    ("leaves", ("mmctrl.errors", "mmctrl._ranges", "mmctrl.limits", "mmctrl.outputs")),
    ("kernels", ("mmctrl.kernels",)),
    ("model", ("mmctrl.model",)),
    ("signals", ("mmctrl.signals",)),
    ("controllers", ("mmctrl.controllers",)),
    ("plants", ("mmctrl.plants",)),
    ("sim", ("mmctrl.sim",)),
    ("reports", ("mmctrl.reports",)),
    ("viz", ("mmctrl.viz",)),
    ("studies", ("mmctrl.studies",)),
    ("cli", ("mmctrl.cli", "mmctrl.__main__", "mmctrl.old_paths", "mmctrl")),
    # LAYOUT-STAGES-END
)

#: stages neither of which imports the other, whatever their order in :data:`STAGES`: the
#: controllers see only the nominal model, never a plant, and a plant never a controller
SIBLINGS: tuple[tuple[str, str], ...] = (("controllers", "plants"),)


def module_name(path: Path, root: Path = ROOT) -> str:
    """The dotted name of the module at ``path`` under the package folder ``root``."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of the package at ``root`` it imports, anywhere in its body."""
    paths = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    stem = ".".join([*base, node.module] if node.module else base)
                else:
                    stem = node.module or ""
                # ``from pkg import sub``: the submodule; ``from mod import name``: mod
                targets = [
                    f"{stem}.{a.name}" if f"{stem}.{a.name}" in paths else stem for a in node.names
                ]
            for target in targets:
                while target and target not in paths:  # a name inside a module
                    target = target.rpartition(".")[0]
                if target and target != name:
                    found.add(target)
        graph[name] = found
    return graph


def find_cycle(graph: Mapping[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (its modules, the first repeated at the end), or
    ``[]`` if there is none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return []

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return []


def stage_of(module: str, stages: Sequence[tuple[str, Sequence[str]]] = STAGES) -> int:
    """The index in ``stages`` of ``module``'s stage (the longest name holding it)."""
    best, index = "", -1
    for i, (_, names) in enumerate(stages):
        for name in names:
            holds = module == name or module.startswith(name + ".")
            if holds and len(name) > len(best):
                best, index = name, i
    return index


def upward_imports(
    graph: Mapping[str, set[str]], stages: Sequence[tuple[str, Sequence[str]]] = STAGES
) -> list[str]:
    """``importer -> imported`` for every import of a module from a stage above its own."""
    found = []
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if stage_of(target, stages) > stage_of(module, stages):
                found.append(
                    f"{module} ({stages[stage_of(module, stages)][0]}) -> "
                    f"{target} ({stages[stage_of(target, stages)][0]})"
                )
    return found


def _package(tmp: Path, files: Mapping[str, str]) -> Path:
    root = tmp / "pkg"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")
    return root


def test_the_graph_sees_function_level_imports_and_their_cycles(tmp_path: Path) -> None:
    root = _package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": "from .b import f\n",
            "b.py": "def f():\n    from .sub.c import g\n    return g\n",
            "sub/__init__.py": "",
            "sub/c.py": "import pkg.a\nfrom .. import b\ndef g(): ...\n",
        },
    )
    graph = import_graph(root)
    assert graph["pkg.a"] == {"pkg.b"}
    assert graph["pkg.b"] == {"pkg.sub.c"}  # inside a function
    assert graph["pkg.sub.c"] == {"pkg.a", "pkg.b"}  # ``import pkg.a``, ``from .. import b``
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.sub.c", "pkg.a"]
    assert find_cycle({"x": {"y"}, "y": set()}) == []


def test_the_stage_rule_sees_an_upward_import() -> None:
    stages = (("low", ("pkg.low",)), ("high", ("pkg.high", "pkg")))
    graph = {"pkg.low.a": {"pkg.high"}, "pkg.high": {"pkg.low.a"}, "pkg": {"pkg.high"}}
    assert upward_imports(graph, stages) == ["pkg.low.a (low) -> pkg.high (high)"]


GRAPH = import_graph()


def test_mmctrl_has_no_import_cycle() -> None:
    graph = GRAPH
    assert len(graph) > 60 and "mmctrl.studies.assembly" in graph
    assert find_cycle(graph) == [], " -> ".join(find_cycle(graph))


def test_sibling_stages_do_not_import_each_other() -> None:
    names = [name for name, _ in STAGES]
    found = [
        f"{module} -> {target}"
        for module, targets in sorted(GRAPH.items())
        for target in sorted(targets)
        for a, b in SIBLINGS
        for x, y in ((a, b), (b, a))
        if names[stage_of(module)] == x and names[stage_of(target)] == y
    ]
    assert found == []


def test_every_module_has_a_stage() -> None:
    assert [m for m in GRAPH if stage_of(m) < 0] == []


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_a_stage_imports_only_from_stages_below_it(module: str) -> None:
    assert upward_imports({module: GRAPH[module]}) == []

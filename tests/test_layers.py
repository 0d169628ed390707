"""The layers of the README's Architecture section: each folder imports only the ones it may."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "youbot_env"

ALLOWED: dict[str, set[str]] = {
    "core": {"core"},
    "sim": {"core", "sim"},
    "envs": {"core", "sim", "envs"},
    "capstone": {"core", "capstone"},
}
"""Layer -> the youbot_env layers its modules may import (the README's table)."""

ALSO_ALLOWED: dict[str, tuple[str, ...]] = {"capstone": ("youbot_env.envs.render",)}
"""Layer -> single modules of other layers it may import: ``capstone/video.py`` draws its frames
with the env's off-screen ``Renderer`` (pygame), lazily, when ``--video`` asks for them."""

THIRD_PARTY_BANNED: dict[str, set[str]] = {
    "core": {"gymnasium", "stable_baselines3", "torch", "agents", "train"},
    "sim": {"gymnasium", "stable_baselines3", "torch", "agents", "train"},
    "envs": {"torch", "agents", "train"},
    "capstone": {"gymnasium", "stable_baselines3", "torch", "agents"},  # train: see the test
}
"""Layer -> top-level packages its modules never import (capstone finds ``train`` lazily, as a plugin)."""


def _names(nodes: list[ast.stmt]) -> set[str]:
    names: set[str] = set()
    for node in (n for top in nodes for n in ast.walk(top)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """(every import of the module, the imports run when the module itself is imported)."""
    tree = ast.parse(path.read_text())
    top = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    return _names(tree.body), _names(top)


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_each_layer_imports_only_the_layers_below_it(layer: str) -> None:
    wrong = []
    for path in sorted((PACKAGE / layer).glob("*.py")):
        every, at_import = _imports(path)
        for name in every:
            parts = name.split(".")
            if parts[0] == "youbot_env" and len(parts) > 1 and parts[1] in ALLOWED:
                extra = ALSO_ALLOWED.get(layer, ())
                if parts[1] not in ALLOWED[layer] and not any(name.startswith(m) for m in extra):
                    wrong.append(f"{path.name} imports {name}")
            elif parts[0] in THIRD_PARTY_BANNED[layer]:
                wrong.append(f"{path.name} imports {name}")
        if layer == "capstone":  # train is a plugin: found when a command needs it, never at import
            wrong += [f"{path.name} imports {n} at import" for n in at_import if n.split(".")[0] == "train"]
    assert wrong == []


TRAIN = PACKAGE.parent / "train"
TRAIN_MAX_LINES = 500
"""No module of ``train`` is longer (issue 20: each reads top to bottom)."""


def _train_imports(path: Path) -> set[str]:
    """The ``train`` modules that ``path`` imports, at import or lazily inside functions."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = "train" if node.level else (node.module or "")
            module = f"{base}.{node.module}" if node.level and node.module else base
            found.add(module)
            found.update(f"{module}.{a.name}" for a in node.names)  # `from train import sweep`
    modules = {f"train.{p.stem}" for p in TRAIN.glob("*.py") if p.stem != "__init__"}
    return {name for name in found if name in modules} - {f"train.{path.stem}"}


def test_train_modules_import_without_cycles() -> None:
    graph = {f"train.{p.stem}": _train_imports(p) for p in sorted(TRAIN.glob("*.py")) if p.stem != "__init__"}

    def reachable(module: str) -> set[str]:
        seen, todo = set(), list(graph[module])
        while todo:
            dep = todo.pop()
            if dep not in seen:
                seen.add(dep)
                todo += graph[dep]
        return seen

    # an import m -> d closes a cycle when d leads back to m
    assert sorted(f"{m} -> {d}" for m in graph for d in graph[m] if m in reachable(d) | {d}) == []


def test_train_modules_are_short() -> None:
    lengths = {p.name: len(p.read_text().splitlines()) for p in TRAIN.glob("*.py")}
    assert {name: n for name, n in lengths.items() if n > TRAIN_MAX_LINES} == {}

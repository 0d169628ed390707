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

THIRD_PARTY_BANNED: dict[str, set[str]] = {
    "core": {"gymnasium", "stable_baselines3", "torch", "agents", "train"},
    "sim": {"gymnasium", "stable_baselines3", "torch", "agents", "train"},
    "envs": {"torch", "agents", "train"},
    "capstone": {"gymnasium", "stable_baselines3", "torch", "agents"},
}
"""Layer -> top-level packages its modules never import (capstone/cli finds ``train`` as a plugin)."""


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_each_layer_imports_only_the_layers_below_it(layer: str) -> None:
    wrong = []
    for path in sorted((PACKAGE / layer).glob("*.py")):
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] == "youbot_env" and len(parts) > 1 and parts[1] in ALLOWED:
                if parts[1] not in ALLOWED[layer]:
                    wrong.append(f"{path.name} imports {name}")
            elif parts[0] in THIRD_PARTY_BANNED[layer] and not (layer == "capstone" and parts[0] == "train"):
                wrong.append(f"{path.name} imports {name}")
    assert wrong == []


def test_capstone_finds_train_only_as_a_plugin() -> None:
    text = (PACKAGE / "capstone" / "cli.py").read_text()
    assert "import train" not in text.replace("find_spec", "")

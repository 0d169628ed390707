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


# --- public seams: no private name crosses a module boundary ------------------------------

ROOT = PACKAGE.parent
LIBRARY = ("youbot_env", "agents", "train")
"""Top-level packages whose modules must import only public names of other modules."""

KERNEL_LAYERS = ("youbot_env/sim/", "youbot_env/core/")
"""The only folders whose modules may import a ``_kernels`` module (the engine's use of core's
lane functions is the one planned seam between them)."""

KNOWN_PRIVATE: frozenset[str] = frozenset()
"""``path: name`` uses still to be made public (none: the test is strict)."""


def _module_of(rel: str) -> str:
    """``youbot_env/core/se3.py`` -> ``youbot_env.core.se3`` (a package's ``__init__`` -> the package)."""
    parts = rel.removesuffix(".py").split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _absolute(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    """The absolute module name an ``ImportFrom`` reads from (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    base = base[: len(base) - node.level + (1 if is_package else 0)]
    return ".".join(base + ([node.module] if node.module else []))


def _private(name: str) -> bool:
    """A ``_name`` (not a dunder such as ``__version__``)."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(rel: str, source: str) -> list[str]:
    """``rel: name`` for each private name the module at ``rel`` (its source) takes from another.

    Covers ``from m import _x``, ``import m._x`` / ``from p import _m`` (a private module), and
    ``m._x`` on a name bound to an imported module. A ``_kernels`` module counts as public inside
    ``youbot_env/sim`` and ``youbot_env/core``; its own ``_x`` names do not.
    """
    kernels_ok = rel.startswith(KERNEL_LAYERS)
    module, tree = _module_of(rel), ast.parse(source)
    is_package = rel.endswith("/__init__.py")
    modules: set[str] = set()  # local names bound to imported modules
    found: list[str] = []

    def private_path(dotted: str) -> str | None:
        parts = dotted.split(".")
        bad = [p for p in parts if _private(p) and not (p == "_kernels" and kernels_ok)]
        return dotted if bad else None

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if (bad := private_path(a.name)) is not None:
                    found.append(f"{rel}: {bad}")
                modules.add(a.asname or a.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            source = _absolute(node, module, is_package)
            if source == module or source.split(".")[0] == "__future__":
                continue
            if (bad := private_path(source)) is not None:
                found.append(f"{rel}: {bad}")
            for a in node.names:
                if _private(a.name) and not (a.name == "_kernels" and kernels_ok):
                    found.append(f"{rel}: {source}.{a.name}")
                modules.add(a.asname or a.name)  # a module or not: attribute checks below decide
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
            and _private(node.attr)
        ):
            found.append(f"{rel}: {node.value.id}.{node.attr}")
    return sorted(set(found))


def _library_files() -> list[Path]:
    return sorted(p for top in LIBRARY for p in (ROOT / top).rglob("*.py"))


def test_no_module_takes_a_private_name_of_another() -> None:
    uses = set()
    for path in _library_files():
        uses.update(_private_uses(path.relative_to(ROOT).as_posix(), path.read_text()))
    assert sorted(uses - KNOWN_PRIVATE) == [], "make these public in their own module"
    assert sorted(KNOWN_PRIVATE - uses) == [], "fixed: remove them from KNOWN_PRIVATE"


def test_the_private_name_check_can_fail() -> None:
    """Each kind of private use is reported; public names, dunders and the module's own are not."""
    source = (
        "from youbot_env.core.se3 import log6, _log6\n"
        "from youbot_env.core import _kernels\n"
        "from .feedforward_pi import _batch\n"
        "from youbot_env import __version__\n"
        "from youbot_env.core import kinematics\n"
        "x = kinematics._geo(None) + kinematics.ee_pose + _own()\n"
    )
    assert _private_uses("agents/probe.py", source) == [
        "agents/probe.py: agents.feedforward_pi._batch",
        "agents/probe.py: kinematics._geo",
        "agents/probe.py: youbot_env.core._kernels",
        "agents/probe.py: youbot_env.core.se3._log6",
    ]
    inside = "from youbot_env.core import _kernels as K\ny = K.lanes + K._mul44\n"
    assert _private_uses("youbot_env/sim/probe.py", inside) == ["youbot_env/sim/probe.py: K._mul44"]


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

"""youbot-env: the Modern Robotics mobile-manipulation capstone as tested software.

A kinematic KUKA youBot (mecanum chassis, 5R arm, gripper) picks a cube and places it
elsewhere by tracking an 8-segment end-effector reference with feedforward + PI control.

Importing the package registers the Gymnasium ids (string entry points, so the env modules
are imported only by ``gym.make``):

- ``YoubotPickAndPlace-v0``: nominal kinematics, random cube poses and initial error.
- ``YoubotPickAndPlacePerturbed-v0``: the same with ``perturb.PERTURBED`` (wheel slip,
  actuator lag, speed noise, a wrong believed cube pose).
- ``YoubotPickAndPlaceGoal-v0``: the nominal task with a goal-conditioned Dict observation
  and a batched ``compute_reward``, for HER.

``gym.make("youbot_env:YoubotPickAndPlace-v0")`` imports the package in a fresh process.

Importing the package does not import Gymnasium (about 0.1 s that ``youbot run`` and ``youbot
check`` do not need): if Gymnasium is already imported the ids are registered at once, else
they are registered the moment Gymnasium's own import finishes (a one-shot import hook,
``_RegisterOnGymnasiumImport``). Either way ``import youbot_env`` then ``gym.make(id)`` works, in
any order of the two imports.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from importlib.abc import Loader
    from importlib.machinery import ModuleSpec
    from types import ModuleType

__version__ = "0.1.0"

ENV_IDS: tuple[str, ...] = (
    "YoubotPickAndPlace-v0",
    "YoubotPickAndPlacePerturbed-v0",
    "YoubotPickAndPlaceGoal-v0",
)
"""Every id this package registers."""


VECTOR_ENTRY_POINT: str = "youbot_env.vector_env:YoubotPickAndPlaceVectorEnv"
VECTOR_ENTRY_POINTS: dict[str, str] = {
    "YoubotPickAndPlace-v0": VECTOR_ENTRY_POINT,
    "YoubotPickAndPlacePerturbed-v0": VECTOR_ENTRY_POINT,
}
"""The ids with a native vector env (the goal env's Dict observation has none yet)."""


def _register() -> None:
    from dataclasses import asdict

    from gymnasium.envs.registration import register, registry

    from .perturb import PERTURBED

    specs: dict[str, tuple[str, dict[str, Any]]] = {
        "YoubotPickAndPlace-v0": ("youbot_env.env:YoubotPickAndPlaceEnv", {}),
        "YoubotPickAndPlacePerturbed-v0": ("youbot_env.env:YoubotPickAndPlaceEnv", asdict(PERTURBED)),
        "YoubotPickAndPlaceGoal-v0": ("youbot_env.env:YoubotPickAndPlaceGoalEnv", {}),
    }
    for env_id, (entry_point, kwargs) in specs.items():
        if env_id in registry:  # importlib.reload, or a second import path
            continue
        # The episode limit is the env's own (its reference length plus a margin), so no
        # max_episode_steps here; gym.make(..., max_episode_steps=n) still adds a TimeLimit.
        # vector_entry_point: gym.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point")
        # builds the batched engine's vector env (one Engine, n lanes) for the flat-observation ids.
        register(
            id=env_id,
            entry_point=entry_point,
            kwargs=kwargs,
            vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
        )


class _RegisterOnGymnasiumImport:
    """One-shot import hook: registers the ids right after the ``gymnasium`` package is executed.

    It sits first on ``sys.meta_path`` until Gymnasium is imported. It finds ``gymnasium``'s real
    spec with the other finders and wraps only its loader's ``exec_module``. When the import runs,
    the hook leaves ``sys.meta_path``, the module gets the real loader back (``__loader__`` and
    ``__spec__.loader``) and is executed, then the ids are registered. A mere
    ``importlib.util.find_spec("gymnasium")`` executes nothing, so the hook stays for the import.
    (A meta-path finder and a loader by protocol: ``importlib.abc`` costs 6 ms to import.)
    """

    youbot_env_hook = True  # recognised across importlib.reload, which makes a new class

    def find_spec(self, fullname: str, path: Any, target: ModuleType | None = None) -> ModuleSpec | None:
        """The real spec of ``gymnasium`` with a registering loader; None for any other module."""
        if fullname != "gymnasium":
            return None
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None) if finder is not self else None
            spec = find(fullname, path, target) if find is not None else None
            if spec is not None:
                break
        else:
            return None
        if spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = _RegisteringLoader(spec.loader, self)
        return spec

    def remove(self) -> None:
        """Take this hook off ``sys.meta_path`` (no-op if it is not there)."""
        sys.meta_path[:] = [f for f in sys.meta_path if f is not self]


class _RegisteringLoader:
    """Runs the real loader, restores it on the module, then calls ``_register``."""

    def __init__(self, loader: Loader, hook: _RegisterOnGymnasiumImport) -> None:
        self.loader = loader
        self.hook = hook

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        """The real loader's module (None: the default)."""
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        """Execute ``gymnasium``, then register this package's ids."""
        self.hook.remove()
        module.__loader__ = self.loader
        if module.__spec__ is not None:
            module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        _register()


if "gymnasium" in sys.modules:
    _register()
elif not any(getattr(f, "youbot_env_hook", False) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnGymnasiumImport())

__all__ = ["ENV_IDS", "__version__"]

"""The Gymnasium ids of this package, registered in one place."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from youbot_env.sim.config import HARD, PERTURBED

ENTRY_POINT = "youbot_env.envs.env:YoubotPickAndPlaceEnv"
GOAL_ENTRY_POINT = "youbot_env.envs.env:YoubotPickAndPlaceGoalEnv"
VECTOR_ENTRY_POINT = "youbot_env.envs.vector_env:YoubotPickAndPlaceVectorEnv"

NOMINAL_ID = "YoubotPickAndPlace-v0"
"""The nominal task (the capstone's robot and cube, unperturbed)."""
PERTURBED_ID = "YoubotPickAndPlacePerturbed-v0"
"""The task with ``perturb.PERTURBED``: wheel slip, noise, actuator lag, a misplaced cube."""
HARD_ID = "YoubotPickAndPlaceHard-v0"
"""The perturbed task plus a limited wrist camera and hidden state-dependent dynamics (``perturb.HARD``)."""
GOAL_ID = "YoubotPickAndPlaceGoal-v0"
"""The nominal task with a Dict goal observation (``GoalEnv``)."""
DEFAULT_ID = PERTURBED_ID
"""The id of training, evaluation, sweeps and the residual agents when none is given: the task
the residual agent learns to correct the PI controller on."""

SPECS: dict[str, dict[str, object]] = {
    NOMINAL_ID: {"entry_point": ENTRY_POINT, "kwargs": {}, "vector": True},
    PERTURBED_ID: {"entry_point": ENTRY_POINT, "kwargs": PERTURBED.overrides(), "vector": True},
    HARD_ID: {"entry_point": ENTRY_POINT, "kwargs": HARD.overrides(), "vector": True},
    GOAL_ID: {"entry_point": GOAL_ENTRY_POINT, "kwargs": {}, "vector": False},
}
"""id -> entry point, kwargs and whether it has a native vector env (the Dict goal id has none)."""

ENV_IDS: tuple[str, ...] = tuple(SPECS)
"""Every id this package registers."""


def register_envs() -> None:
    """Register every id (skips ids already registered, e.g. after ``importlib.reload``)."""
    for env_id, spec in SPECS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point=spec["entry_point"],
            kwargs=spec["kwargs"],
            vector_entry_point=VECTOR_ENTRY_POINT if spec["vector"] else None,
        )

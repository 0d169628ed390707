"""The envs of training and evaluation, built from an env id, its kwargs and a residual setting.

``residual`` below is the ``ResidualPI`` argument mapping a model's sidecar names
(``model_files.residual_of``); None for the PI controller.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from youbot_env import DEFAULT_ID as DEFAULT_ID  # re-exported: the default id of train's commands
from youbot_env import ENV_IDS
from youbot_env.sim.config import EnvConfig


def check_env_id(env_id: str, flag: str = "env_id") -> None:
    """Raise ``ValueError`` unless ``env_id`` is a Gymnasium id of one of this package's envs.

    ``"module:id"`` is accepted for ``module`` ``youbot_env`` (or one of its modules) only: an id
    read from a file must not make this process import a module it names. The id's entry point
    must be a ``youbot_env`` class (the evaluation and the residual wrapper drive its engine).

    Args:
        env_id: the id to check.
        flag: the argument's name in the message (``--env`` on the command line).

    Raises:
        TypeError: ``env_id`` is not a string.
        ValueError: Gymnasium does not know the id, or its env is not a youbot env; the message
            lists the youbot ids.
    """
    allowed = ", ".join(ENV_IDS)
    bad = f"{flag} must be a youbot env id ({allowed}), got {env_id!r}"
    if not isinstance(env_id, str):
        raise TypeError(f"{bad} ({type(env_id).__name__})")
    module, _, name = env_id.rpartition(":")
    if module and module.split(".")[0] != "youbot_env":
        raise ValueError(f"{bad}: a 'module:' prefix other than youbot_env is refused (it would import it)")
    try:
        spec = gym.spec(name)
    except (gym.error.Error, ImportError) as exc:
        raise ValueError(f"{flag}: unknown env id {env_id!r} ({exc}); youbot ids: {allowed}") from None
    entry = spec.entry_point
    where = entry.split(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
    if where.split(".")[0] != "youbot_env":
        raise ValueError(f"{bad} (an env of {where})")


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any], where: str = "env_kwargs") -> None:
    """Check ``env_kwargs`` over the id's registered kwargs as the env will, building no env.

    Raises:
        TypeError, ValueError: an unknown argument or a bad value, the message prefixed by ``where``.
    """
    try:
        EnvConfig.from_mapping({**gym.spec(env_id.rpartition(":")[2]).kwargs, **env_kwargs})
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{where}: {exc}") from None


def is_native(env_id: str) -> bool:
    """True when ``env_id`` has the batched engine's vector env (a ``vector_entry_point``)."""
    return gym.spec(env_id.rpartition(":")[2]).vector_entry_point is not None


def make_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    residual: dict[str, Any] | None = None,
    render_mode: str | None = None,
    record_dir: Path | None = None,
) -> Any:
    """One env: ``gym.make`` (+ ``RecordRollout`` into ``record_dir``) (+ ``ResidualPI`` of ``residual``)."""
    from youbot_env.envs.wrappers import RecordRollout

    check_env_id(env_id)
    kwargs = dict(env_kwargs)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    env = gym.make(env_id, **kwargs)
    if record_dir is not None:
        env = RecordRollout(env, record_dir)
    if residual is not None:
        from agents.residual import ResidualPI

        env = ResidualPI(env, **residual)
    return env


def make_lanes(env_id: str, env_kwargs: dict[str, Any], n: int) -> Any:
    """N envs of one batched engine: ``gym.make_vec(..., vectorization_mode="vector_entry_point")``."""
    check_env_id(env_id)
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)


def make_sb3_vec_env(
    env_id: str, env_kwargs: dict[str, Any], residual: dict[str, Any], n: int, seed: int
) -> Any:
    """N seeded training envs with SB3's VecEnv API (lane i gets seed + i at the first ``reset``).

    ``ResidualVecEnv`` lanes of one engine under a ``VecMonitor`` when the id has them, else a
    ``DummyVecEnv`` of N ``make_env`` envs (SB3's ``make_vec_env``).
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    check_env_id(env_id)
    if not is_native(env_id):
        return make_vec_env(
            lambda: make_env(env_id, env_kwargs, residual), n_envs=n, seed=seed, vec_env_cls=DummyVecEnv
        )
    from agents.residual_vec import ResidualVecEnv

    venv = VecMonitor(ResidualVecEnv(n, env_id.rpartition(":")[2], **residual, **env_kwargs))
    venv.seed(seed)
    return venv

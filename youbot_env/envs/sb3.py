"""``YoubotSB3VecEnv``: the batched engine as a Stable-Baselines3 ``VecEnv``, no per-env Python envs.

SB3's semantics: a finished env is reset within the step that ended it (the vector env with
``autoreset_mode="same_step"``), ``dones = terminated | truncated``, and ``infos`` holds one dict
per env, a finished env's with ``terminal_observation`` and ``TimeLimit.truncated``. Episode
returns come from SB3's ``VecMonitor``. Needs the ``rl`` extra (``pip install youbot-env[rl]``).

Example:
    >>> from stable_baselines3.common.vec_env import VecMonitor
    >>> venv = VecMonitor(YoubotSB3VecEnv(num_envs=4))
    >>> venv.seed(0)
    [0, 1, 2, 3]
    >>> obs = venv.reset()
    >>> obs.shape
    (4, 86)
    >>> venv.close()
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from youbot_env.envs.registration import NOMINAL_ID
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim.config import EnvConfig
from youbot_env.sim.engine import PolicySettings

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "youbot_env.envs.sb3 needs stable-baselines3; install it with `pip install youbot-env[rl]`"
    ) from exc

_VECTOR_ONLY = ("final_obs", "final_info")


def _per_env(info: dict[str, Any], n: int, *, every: bool = False) -> list[dict[str, Any]]:
    """One dict per env of a vector info's arrays: each key where its ``_key`` mask (or ``every``) is set."""
    keys = [k for k in info if not k.startswith("_") and k not in _VECTOR_ONLY]
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key in keys:
        val, mask = info[key], info[f"_{key}"]
        col = val.tolist() if val.ndim == 1 else list(val)
        for i in range(n) if every or mask.all() else np.flatnonzero(mask):
            out[i][key] = col[i]
    return out


class YoubotSB3VecEnv(PolicySettings, VecEnv):
    """``num_envs`` pick-and-place envs of one batched engine, with SB3's VecEnv semantics.

    Args:
        num_envs: N >= 1.
        env_id: the registered id whose kwargs are the starting point (``YoubotPickAndPlace-v0``
            or ``YoubotPickAndPlacePerturbed-v0``).
        config: settings replacing the id's kwargs (``EnvConfig``).
        **kwargs: ``EnvConfig`` fields overriding those, as in the vector env.

    Raises:
        TypeError: ``env_id`` is not a str, or a bad setting (as the vector env).
        ValueError: ``env_id`` is not registered or has no vector env, or a bad setting; at
            ``step_wait``, bad actions.

    ``seed(s)`` then ``reset()`` seeds env i with s + i: env i is ``gym.make(env_id)`` reset with s + i.
    """

    def __init__(
        self,
        num_envs: int = 1,
        env_id: str = NOMINAL_ID,
        *,
        config: EnvConfig | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(env_id, str):
            raise TypeError(f"env_id must be a registered id (str), got {env_id!r} ({type(env_id).__name__})")
        try:
            spec = gym.spec(env_id)
        except gym.error.Error as exc:
            raise ValueError(f"env_id must be a registered id, got {env_id!r} ({exc})") from None
        if spec.vector_entry_point is None:
            raise ValueError(f"{env_id} has no native vector env; use DummyVecEnv instead")
        base = EnvConfig.from_mapping(spec.kwargs) if config is None else config
        self.venv = YoubotPickAndPlaceVectorEnv(num_envs, autoreset_mode="same_step", config=base, **kwargs)
        self.config = self.venv.config  # the PI policy's settings (``PolicySettings``), as the vector env's
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: NDArray[np.floating] | None = None

    def reset(self) -> NDArray[np.floating]:
        """Reset every env with the seeds and options set by ``seed`` / ``set_options``.

        Raises:
            ValueError: different options for different envs (the engine takes one mapping).
        """
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        first = self._options[0]
        if any(o != first for o in self._options):
            raise ValueError("YoubotSB3VecEnv takes the same reset options for every env")
        obs, info = self.venv.reset(seed=seeds, options=dict(first) or None)
        self.reset_infos = _per_env(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[np.floating]) -> None:
        """Store the (N, action_dim) actions for ``step_wait``."""
        self._actions = actions

    def step_wait(self) -> tuple[NDArray[np.floating], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        """Step every env; finished envs are reset in the same call (SB3 semantics).

        Returns:
            (obs (N, OBS_DIM), rewards (N,) float32, dones (N,), infos: one dict per env).
        """
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        # The step's own info: for finished envs it is in final_info (info holds their reset's).
        final = "final_info" in info
        infos = _per_env(info["final_info"] if final else info, self.num_envs, every=final)
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def _indices_list(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return list(indices)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the (shared) vector env, once per index."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices_list(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute of the vector env (shared by every env, so ``indices`` must be all)."""
        if len(self._indices_list(indices)) != self.num_envs:
            raise ValueError("YoubotSB3VecEnv's envs share one engine: set_attr applies to all envs")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a vector-env method once per index (all envs share the engine)."""
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices_list(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        """No env is wrapped: there are no per-env Gymnasium envs."""
        return [False for _ in self._indices_list(indices)]

    def get_images(self) -> Sequence[NDArray[np.uint8] | None]:
        """No frames: the native vector env does not render."""
        return [None for _ in range(self.num_envs)]


__all__ = ["YoubotSB3VecEnv"]

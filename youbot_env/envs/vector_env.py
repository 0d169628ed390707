"""``YoubotPickAndPlaceVectorEnv``: N pick-and-place envs stepped as arrays by one batched engine.

A Gymnasium 1.x ``VectorEnv`` over :class:`youbot_env.sim.engine.Engine` with N lanes: ``step``
is one ``Engine.step`` (one fused numba kernel), no Python loop over envs. Lane i seeded with s
behaves exactly like ``gym.make(id)`` reset with seed s: its generator is built as
``gymnasium.Env.reset`` builds it and used only when that lane resets, and the per-step noise
is counter-based (:mod:`youbot_env.sim.perturb`), so a lane does not depend on N or the others.

Example:
    >>> import gymnasium as gym
    >>> envs = gym.make_vec("youbot_env:YoubotPickAndPlace-v0", num_envs=3,
    ...                     vectorization_mode="vector_entry_point")
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape, envs.action_space.shape, bool(info["_Xerr"].all())
    ((3, 86), (3, 9), True)
    >>> envs.close()
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.envs.env import as_actions, check_seed, observation_box
from youbot_env.sim.config import EnvConfig
from youbot_env.sim.engine import OBS_DIM, Engine, PolicySettings

Array = NDArray[np.float64]

_AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(value: str | AutoresetMode) -> AutoresetMode:
    """NEXT_STEP or SAME_STEP, from the enum, its value ("NextStep") or its name ("next_step")."""
    if isinstance(value, AutoresetMode):
        if value not in _AUTORESET_MODES:
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {value!r}")
        return value
    by_name = {m.name.lower(): m for m in _AUTORESET_MODES} | {m.value: m for m in _AUTORESET_MODES}
    return by_name[checks.choice(value, "autoreset_mode", by_name)]


def lane_seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    """The per-lane seeds of ``reset(seed=...)``: s + i for an int s, a list as given, or None.

    Raises:
        TypeError: not None, an int or a sequence of ints / None (a float, a string...).
        ValueError: a negative seed, or a list whose length is not ``n``.
    """
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        first = check_seed(seed)
        return [first + i for i in range(n)]  # type: ignore[operator]
    allowed = f"seed must be None, an integer >= 0 or a list of {n} of them"
    if isinstance(seed, (str, bytes)) or not isinstance(seed, (Sequence, np.ndarray)):
        raise TypeError(f"{allowed}, got {seed!r} ({type(seed).__name__})")
    seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
    if len(seeds) != n:
        raise ValueError(f"{allowed}, got {len(seeds)}")
    return seeds


class YoubotPickAndPlaceVectorEnv(
    PolicySettings, VectorEnv[NDArray[np.floating], NDArray[np.floating], NDArray[Any]]
):
    """``num_envs`` copies of ``YoubotPickAndPlaceEnv`` stepped together by one ``Engine``.

    The task, spaces, rewards and episode ends are those of ``YoubotPickAndPlaceEnv`` (see its
    docstring); each batched array holds one row per env.

    - Autoreset ``NEXT_STEP`` (default): the step after an env ends resets it (its reset
      observation, reward 0, not terminated or truncated; its action ignored). ``"same_step"``:
      the step that ends it resets it, ``info["final_obs"]`` / ``info["final_info"]`` holding
      the last observation and info (the SB3 adapter's mode).
    - ``info`` is Gymnasium's vector format: each key an (N, ...) array with an ``_key`` bool
      mask; reset-only keys (``cube_initial`` as (N, 3) arrays, ...) are masked to the envs that reset.
    - Rendering is not supported (``render_mode`` must be None).
    - The settings, ``env_config`` and ``config``, are the single env's; ``max_episode_steps=n``
      (how ``gym.make_vec`` hands on its limit) truncates env i where
      ``gym.make(id, max_episode_steps=n)`` does.

    Args:
        num_envs: N >= 1.
        render_mode: must be None.
        autoreset_mode: ``"next_step"`` (default) or ``"same_step"``.
        config: the settings; None: the defaults.
        **kwargs: ``EnvConfig`` fields overriding ``config``'s (``gym.make_vec`` passes the
            registered id's kwargs and its own).

    Raises:
        TypeError: a ``num_envs`` that is not an int, or a bad setting (as the single env).
        ValueError: ``num_envs`` < 1, a bad setting value, a render mode or an unknown autoreset mode.
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        *,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        config: EnvConfig | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"YoubotPickAndPlaceVectorEnv does not render: render_mode must be None, got {render_mode!r}"
            )
        checks.integer(num_envs, "num_envs", low=1)
        mode = _autoreset_mode(autoreset_mode)
        self.env_config = EnvConfig.from_mapping(kwargs, base=config)
        self.config = self.env_config.engine_config()
        self.obs_dtype = np.dtype(self.env_config.obs_dtype)
        self.engine = Engine(num_envs, self.config, obs_dtype=self.obs_dtype)
        self.num_envs = self.engine.n
        self.render_mode = None
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.single_observation_space = observation_box(self.obs_dtype)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.config.action_dim,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.floating], dict[str, Any]]:
        """Start new episodes in every env (or those of ``options["reset_mask"]``).

        Args:
            seed: None (keep each env's generator; a fresh random one on the first reset), an int
                s (env i gets s + i) or a list of ``num_envs`` seeds.
            options: the single env's reset options, applied to every reset env, plus an
                optional ``reset_mask`` (N,) bool.

        Returns:
            (obs (N, OBS_DIM), info in the vector format).

        Raises:
            TypeError: a seed that is not None, an int or a list of them; options not a dict.
            ValueError: a negative seed, a seed list of the wrong length, a bad mask or bad options.
        """
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict or None, got {options!r} ({type(options).__name__})")
        opts = dict(options) if options is not None else {}
        mask = np.asarray(opts.pop("reset_mask", np.ones(self.num_envs, dtype=bool)))
        if mask.dtype != bool or mask.shape != (self.num_envs,):
            raise ValueError(
                f"reset_mask must be a bool array of shape ({self.num_envs},), "
                f"got dtype {mask.dtype} shape {mask.shape}"
            )
        if not self._started and not mask.all():
            raise ResetNeeded("the first reset() must reset every env (no reset_mask)")
        if not mask.any():
            raise ValueError("reset_mask selects no env to reset")
        seeds = lane_seeds(seed, self.num_envs)
        if isinstance(seed, int) and not isinstance(seed, bool):
            self._np_random, self._np_random_seed = seeding.np_random(seed)  # VectorEnv.np_random
        idx = np.flatnonzero(mask)
        for i in idx:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        obs_k, info_k = self.engine.reset_lanes(idx, [self._rngs[i] for i in idx], opts or None)
        self._started = True
        self._autoreset[idx] = False
        obs = np.zeros((self.num_envs, OBS_DIM), dtype=self.obs_dtype)
        obs[idx] = obs_k
        if not mask.all():  # the others keep their last observation: that of their current state
            obs[~mask] = self.engine.observe(~mask)
        return obs, _masked(info_k, idx, self.num_envs)

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.floating], Array, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step every env by 0.01 s; envs that ended on the previous call reset instead (NEXT_STEP).

        Args:
            actions: (N, action_dim) normalised actions; clipped to [-1, 1].

        Returns:
            (obs (N, OBS_DIM), reward (N,), terminated (N,), truncated (N,), info).

        Raises:
            gymnasium.error.ResetNeeded: before the first ``reset``.
            TypeError, ValueError: bad actions, as ``YoubotPickAndPlaceEnv.step``.
        """
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        a = as_actions(actions, (self.num_envs, self.config.action_dim))
        res = self.engine.step(a)
        obs = res.obs  # a new array every step, of obs_dtype
        reward, terminated, truncated = res.reward, res.terminated, res.truncated
        info: dict[str, Any] = dict(res.info)
        valid = np.ones((len(res.info), self.num_envs), dtype=bool)  # every step key is valid for every env
        info.update({f"_{k}": m for k, m in zip(res.info, valid, strict=True)})
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._autoreset
            if resetting.any():
                idx = np.flatnonzero(resetting)
                obs_k, info_k = self.engine.reset_lanes(idx, [self._rngs[i] for i in idx])
                obs[idx] = obs_k
                reward, terminated, truncated = reward.copy(), terminated.copy(), truncated.copy()
                reward[idx], terminated[idx], truncated[idx] = 0.0, False, False
                info = _overlay(info, info_k, idx, self.num_envs)
            self._autoreset = terminated | truncated
        else:
            done = terminated | truncated
            if done.any():
                idx = np.flatnonzero(done)
                info["final_obs"], info["_final_obs"] = _final_obs(obs, idx), done.copy()
                final = {**info, **{f"_{k}": done.copy() for k in res.info}}
                info["final_info"], info["_final_info"] = final, done.copy()
                obs_k, info_k = self.engine.reset_lanes(idx, [self._rngs[i] for i in idx])
                obs[idx] = obs_k
                info = _overlay(info, info_k, idx, self.num_envs)
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the engine holds only arrays."""


def _final_obs(obs: NDArray[np.floating], idx: NDArray[np.int64]) -> NDArray[Any]:
    """Object array of the last observations of the envs in ``idx`` (None elsewhere), as Gymnasium."""
    out = np.full(obs.shape[0], None, dtype=object)
    for i in idx:
        out[i] = obs[i].copy()
    return out


def _masked(info_k: Mapping[str, NDArray[Any]], idx: NDArray[np.int64], n: int) -> dict[str, Any]:
    """Vector info of per-lane arrays ``info_k`` (k, ...) valid for lanes ``idx`` only."""
    out: dict[str, Any] = {}
    for key, val in info_k.items():
        arr = np.zeros((n, *val.shape[1:]), dtype=val.dtype)
        arr[idx] = val
        mask = np.zeros(n, dtype=bool)
        mask[idx] = True
        out[key], out[f"_{key}"] = arr, mask
    return out


def _overlay(
    info: dict[str, Any], info_k: Mapping[str, NDArray[Any]], idx: NDArray[np.int64], n: int
) -> dict[str, Any]:
    """``info`` with lanes ``idx`` replaced by their reset info ``info_k``.

    Step keys a reset does not return (the reward terms) are masked out for those lanes.
    """
    out = dict(info)
    for key, val in info_k.items():
        if key in info:
            arr = info[key].copy()
            arr[idx] = val
            out[key] = arr
        else:
            out.update(_masked({key: val}, idx, n))
    for key in set(info) - set(info_k):
        if not key.startswith("_") and key not in ("final_obs", "final_info"):
            mask = info[f"_{key}"].copy()
            mask[idx] = False
            out[f"_{key}"] = mask
    return out


__all__ = ["YoubotPickAndPlaceVectorEnv", "as_actions", "lane_seeds"]

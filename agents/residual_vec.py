"""The residual agent on N lanes of one batched engine: ``ResidualVecEnv`` and ``ResidualAgent``.

Both run ``agents.residual.lane_features`` on all N lanes at once.
``ResidualVecEnv`` is ``ResidualPI`` for SB3's ``VecEnv`` over
:class:`youbot_env.envs.sb3.YoubotSB3VecEnv` (training); ``ResidualAgent`` is a trained residual
model as a policy of the env's own observations (evaluation). Lane i of either matches
``ResidualPI(gym.make(env_id))`` (``tests/test_residual.py``, ``tests/test_evaluate.py``).
Requires the ``rl`` extra (stable-baselines3).

Example:
    >>> venv = ResidualVecEnv(num_envs=2)
    >>> venv.seed(0)
    [0, 1]
    >>> venv.reset().shape
    (2, 107)
    >>> venv.close()
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnvWrapper

from youbot_env.core import validate as checks
from youbot_env.envs.registration import DEFAULT_ID
from youbot_env.envs.sb3 import YoubotSB3VecEnv
from youbot_env.sim.engine import Engine

from .feedforward_pi import FeedforwardPIPolicy
from .residual import (
    DEFAULT_RESIDUAL_SCALE,
    Mixer,
    ResidualReward,
    ResidualSpace,
    agent_space,
    believed_frames,
    check_residual_args,
    lane_features,
    make_base,
    task_reward,
    task_weight_of,
)

Array = NDArray[np.float64]


class ResidualVecEnv(VecEnvWrapper):
    """``ResidualPI`` on N lanes of one batched engine, an SB3 ``VecEnv``.

    SB3 resets a finished env within the step: its ``terminal_observation`` becomes an agent
    observation with the believed cube and goal of the episode that ended, not of the new one.

    Args:
        num_envs: N >= 1.
        env_id: a flat-observation id with a vector env; default ``registration.DEFAULT_ID``.
        residual_scale, space, reward, task_weight, task_features: see ``agents.ResidualPI`` (space
            None: the env's ``control_mode``).
        base: see ``agents.ResidualPI``; the base policy is called once per step on all lanes, and
            a copy of its memory (``CameraPIPolicy.snapshot``) gives the terminal observations'.
        **kwargs: env arguments overriding the id's (``control_mode``, ``max_episode_steps``...).

    Raises:
        TypeError: a non-int ``num_envs``, a non-string ``env_id``; see ``check_residual_args``.
        ValueError: ``num_envs`` < 1; see ``check_residual_args``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        env_id: str = DEFAULT_ID,
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        space: ResidualSpace | None = None,
        reward: ResidualReward = "task",
        task_weight: float | None = None,
        task_features: bool = True,
        base: str | None = None,
        **kwargs: Any,
    ) -> None:
        checks.integer(num_envs, "num_envs", low=1)
        checks.instance(env_id, "env_id", str)
        lanes = YoubotSB3VecEnv(num_envs, env_id, **kwargs)
        mode = lanes.control_mode
        space = mode if space is None else space
        self.residual_scale = check_residual_args(residual_scale, space, mode, reward)
        self.space = space
        self.reward_mode = reward
        engine = lanes.venv.engine
        self.pi = FeedforwardPIPolicy(lanes)
        base_policy = make_base(base, engine)
        self.mixer = Mixer(self.pi, self.residual_scale, space, engine.config.twist_scale, base_policy)
        self.term_mixer = Mixer(self.pi, self.residual_scale, space, engine.config.twist_scale, base_policy)
        self.task_features = checks.boolean(task_features, "task_features")
        obs_space, act_space = agent_space(
            lanes.observation_space, lanes.action_space, self.mixer, self.task_features
        )
        super().__init__(lanes, observation_space=obs_space, action_space=act_space)
        self.engine = engine
        self.pi_action = np.zeros((num_envs, self.mixer.pi_dim))
        self._tracking_weight = task_weight_of(self.engine.config, task_weight)
        self._frames = believed_frames(self.engine)

    def reset(self) -> NDArray[np.float32]:
        """Reset every env (seeds from ``seed``); agent observations (N, D + d + 12)."""
        obs = self.venv.reset()
        self.reset_infos = self.venv.reset_infos
        self._frames = believed_frames(self.engine)
        out, self.pi_action, _ = lane_features(obs, self._frames, self.mixer, self.task_features)
        return out

    def step_async(self, actions: NDArray[Any]) -> None:
        """Send the env actions of the residuals (``agents.residual.Mixer``) to the engine.

        Raises:
            TypeError, ValueError: actions that are not (num_envs, d_agent) finite real numbers.
        """
        d = int(np.prod(self.action_space.shape))
        a = np.asarray(actions)
        if a.size != self.num_envs * d:
            raise ValueError(f"actions must have shape ({self.num_envs}, {d}), got {a.shape}")
        a = checks.rows(a.reshape(self.num_envs, d), "actions", d).astype(np.float64, copy=False)
        self.venv.step_async(self.mixer.env_action(self.pi_action, a))

    def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        """Step; finished envs' terminal observations get their own episode's features."""
        old = self._frames
        obs, rewards, dones, infos = self.venv.step_wait()
        done_idx = np.flatnonzero(dones)
        if done_idx.size:  # only the lanes that reset planned a new episode
            if self.mixer.base is not None:  # the base's memory as it was, for the old episodes
                self.term_mixer.base = self.mixer.base.snapshot()
            T_sc, T_sg = old[0].copy(), old[1].copy()
            T_sc[done_idx], T_sg[done_idx] = believed_frames(self.engine, done_idx)
            self._frames = (T_sc, T_sg)
        out, self.pi_action, err = lane_features(obs, self._frames, self.mixer, self.task_features)
        if done_idx.size:  # every lane (a base's memory is per lane) on its old episode, row by row
            full = np.array(obs, copy=True)
            full[done_idx] = np.stack([infos[i]["terminal_observation"] for i in done_idx])
            start = np.zeros(self.num_envs, dtype=bool)
            t_out, _, t_err = lane_features(full, old, self.term_mixer, self.task_features, start)
            err = err.copy()
            err[done_idx] = t_err[done_idx]  # the reward of a finished step is about its own last state
            for i in done_idx:
                infos[i]["terminal_observation"] = t_out[i]
        if self.reward_mode == "task":
            tracking = np.array([inf.get("reward_tracking", np.nan) for inf in infos], dtype=np.float64)
            if not np.isnan(tracking).any():
                rewards = task_reward(rewards.astype(np.float64), tracking, err, self._tracking_weight)
        for i, inf in enumerate(infos):
            inf["task_error"] = err[i]
        return out, np.asarray(rewards, dtype=np.float32), dones, infos


class ResidualAgent:
    """A trained residual model as a policy of N engine lanes' own observations.

    ``predict`` returns the env actions ``ResidualVecEnv`` sends to the engine for the same model,
    the model's residuals of the lanes' ``lane_features`` asked for in one batched forward pass.

    Args:
        model: has SB3's ``predict(observation, deterministic=...)`` on (N, D + pi_dim + 12) batches.
        engine: the ``youbot_env.sim.engine.Engine`` whose lanes make the observations (its
            believed cube starts and goals anchor the task error; its settings give the PI).
        residual_scale, space, task_features, base: the model's, as ``agents.ResidualPI``'s (space
            None: the engine's ``control_mode``).

    Raises:
        TypeError: a model without ``predict``, an engine that is not an ``Engine``; as ``ResidualPI``.
        ValueError: as ``ResidualPI``.
    """

    def __init__(
        self,
        model: Any,
        engine: Any,
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        space: ResidualSpace | None = None,
        task_features: bool = True,
        base: str | None = None,
    ) -> None:
        if not callable(getattr(model, "predict", None)):
            kind = type(model).__name__
            raise TypeError(f"model must have a predict(observation, deterministic=...), got {kind}")
        checks.instance(engine, "engine", Engine)
        space = engine.control_mode if space is None else space
        scale = check_residual_args(residual_scale, space, engine.control_mode, "task")
        self.model, self.engine = model, engine
        self.task_features = checks.boolean(task_features, "task_features")
        pi, twist_scale = FeedforwardPIPolicy(engine), engine.config.twist_scale
        self.mixer = Mixer(pi, scale, space, twist_scale, make_base(base, engine))
        self._frames = (np.tile(np.eye(4), (engine.n, 1, 1)), np.tile(np.eye(4), (engine.n, 1, 1)))
        self._planned = np.zeros(engine.n, dtype=bool)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[Array, Any]:
        """(N, d) env actions (float64, in [-1, 1]) of the lanes' (N, D) observations.

        Args:
            observation: (N, D) env observations, row i from engine lane i.
            state: passed through (the model is not recurrent).
            episode_start: (N,) bool, the lanes whose observation is the first of an episode
                (their believed frames are re-read from the engine); None: every lane.
            deterministic: passed to the model's ``predict``.

        Raises:
            TypeError: observations that are not real numbers, episode starts that are not bools.
            ValueError: observations that are not (N, D) finite numbers for the engine's N lanes,
                episode starts that are not (N,).
        """
        obs = np.asarray(observation)
        n = self.engine.n
        if obs.ndim != 2 or obs.shape[0] != n:
            raise ValueError(f"observation must have shape ({n}, D), one row per lane, got {obs.shape}")
        checks.rows(obs, "observation", obs.shape[1])
        start = np.ones(n, dtype=bool)
        if episode_start is not None:
            start = checks.flags(episode_start, "episode_start", ())
        if start.shape != (n,):
            raise ValueError(f"episode_start must have shape ({n},), got {start.shape}")
        lanes = np.flatnonzero(start | ~self._planned)
        if lanes.size:
            self._frames[0][lanes], self._frames[1][lanes] = believed_frames(self.engine, lanes)
            self._planned[lanes] = True
        agent_obs, pi_command, _ = lane_features(obs, self._frames, self.mixer, self.task_features)
        residual, _ = self.model.predict(agent_obs, deterministic=deterministic)
        a = np.asarray(residual, dtype=np.float64).reshape(n, -1)
        return self.mixer.env_action(pi_command, a), state


__all__ = ["ResidualAgent", "ResidualVecEnv"]

"""The capstone's feedforward + PI controller as a policy of the pick-and-place envs.

``FeedforwardPIPolicy`` is a pure function of the observation: from the believed gripper pose
X, the references X_d and X_d,next, the integral and the arm joints of the flat observation
(``youbot_env.sim.engine.OBS_INDEX``) it computes ``control.feedback_control``
(V = [Ad(X^-1 X_d)] V_d + Kp X_err + Ki integral), then ``control.twist_to_speeds`` on
``kinematics.jacobian`` with the env's joint-limit method: ``simulate.control_step`` on the
observed X (the observation carries cos phi and sin phi, not the heading phi ``control_step``
takes). A batch is one call of ``youbot_env.sim.policy.pi_commands``. With
``obs_dtype="float64"`` the env's rollout under this policy is ``simulate.run_capstone``'s from
the same start (bit for bit when the speed limit is a power of two, ``tests/test_agents_pi.py``).

Example:
    >>> import gymnasium as gym
    >>> from agents import FeedforwardPIPolicy
    >>> env = gym.make("youbot_env:YoubotPickAndPlace-v0")
    >>> obs, _ = env.reset(seed=0)
    >>> policy = FeedforwardPIPolicy(env)
    >>> action, _ = policy.predict(obs)
    >>> action.shape, action.dtype
    ((9,), dtype('float32'))
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.control import Controller
from youbot_env.core.params import N_CONTROLS
from youbot_env.sim.engine import OBS_DIM, Engine, EngineConfig
from youbot_env.sim.policy import pi_commands, policy_settings, previous_integral

Array = NDArray[np.float64]


def _settings(env: Any) -> Any:
    """The env object holding ``controller``, ``dt``, ``control_mode``, ``action_scale``."""
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "controller"):
        return base
    if hasattr(env, "get_attr"):  # a vector env: every sub-env has the same settings
        values = {name: env.get_attr(name) for name in ("controller", "dt", "control_mode", "action_scale")}
        return SimpleNamespace(**{k: v[0] if isinstance(v, (list, tuple)) else v for k, v in values.items()})
    raise TypeError(f"FeedforwardPIPolicy needs a youbot_env pick-and-place env, got {type(env).__name__}")


class HandPolicy(ABC):
    """SB3's ``PolicyPredictor`` ``predict`` of a deterministic hand policy of flat observations.

    A subclass computes the (n, d) float64 actions of (n, D) observations in ``actions``.
    """

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.floating], tuple[NDArray[Any], ...] | None]:
        """The action of one observation (D,) or a batch (N, D).

        Args:
            observation: flat observation(s) (``engine.OBS_FIELDS``), or the goal env's dict (its
                ``"observation"``).
            state: returned unchanged (a memory the policy needs lives in the policy or the engine).
            episode_start: unused.
            deterministic: unused (the policy is deterministic).

        Returns:
            (action, state): the normalised action(s) in [-1, 1], shape (d,) or (N, d), float32 for
            float32 observations and float64 for float64 ones (no rounding added); ``state``.

        Raises:
            TypeError: observations that are not real numbers (strings, bools, objects).
            ValueError: an observation of the wrong shape, or with NaN / inf entries.
        """
        if isinstance(observation, dict):
            observation = observation["observation"]
        obs = observation if type(observation) is np.ndarray else np.asarray(observation)
        action = self.actions(obs)
        if obs.dtype != np.float64:
            action = action.astype(np.float32)
        return (action[0] if obs.ndim == 1 else action), state

    @abstractmethod
    def actions(self, obs: NDArray[Any]) -> Array:
        """(n, d) float64 actions of the observations ``predict`` got, (D,) or (n, D), after checking them."""


class FeedforwardPIPolicy(HandPolicy):
    """Feedforward + PI control (capstone Milestone 3) as an SB3-style policy (``HandPolicy``).

    Args:
        env: a youbot_env pick-and-place env (wrapped or not, or a vector env of them); the
            gains, dt, speed limit, joint-limit method and limits and the control mode are read
            from ``env.unwrapped`` once, here.

    Raises:
        TypeError: ``env`` is not a youbot_env env, vector env or engine.

    Attributes:
        controller: the env's PI settings.
        dt: control period, s.
        control_mode: ``"speeds"`` or ``"twist"``.
        action_scale: (d,) physical value of action +1.
    """

    def __init__(self, env: Any) -> None:
        s = _settings(env)
        self.controller: Controller = s.controller
        self.dt = float(s.dt)
        self.control_mode = str(s.control_mode)
        self.action_scale = np.asarray(s.action_scale, dtype=np.float64)
        self._pcfg = policy_settings(self.controller, self.dt, self.control_mode, self.action_scale)

    def actions(self, obs: NDArray[Any]) -> Array:
        """(n, d) the PI actions, ``predict``'s (the memoryless policy's integral is in the observation)."""
        if obs.shape[-1:] != (OBS_DIM,) or obs.ndim not in (1, 2):
            raise ValueError(f"observation must have shape ({OBS_DIM},) or (N, {OBS_DIM}), got {obs.shape}")
        if obs.dtype.kind not in "fiu":
            raise TypeError(f"observation must be real numbers, got {obs.dtype} entries")
        if not np.isfinite(obs).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(obs))[0])
            raise ValueError(f"observation must be finite, got {obs[bad]} at index {bad}")
        return pi_commands(obs.reshape(-1, OBS_DIM), self._pcfg, "action", len(self.action_scale))

    def twist(self, o: Array) -> Array:
        """(n, 6) the feedforward + PI twist V of {e} (rad/s, m/s) of observations (n, D), float64.

        Raises:
            TypeError, ValueError: observations that are not (n, D) finite real numbers.
        """
        return pi_commands(checks.rows(o, "o", OBS_DIM), self._pcfg, "twist", 6)

    def speeds_of_twist(self, o: Array, V: Array) -> Array:
        """(n, 9) wheel and joint speeds (rad/s) of twists V (n, 6): the PI's J_e solve and joint limits.

        Raises:
            TypeError, ValueError: ``o`` not (n, D) or ``V`` not (n, 6) finite real numbers.
        """
        o = checks.rows(o, "o", OBS_DIM)
        V = checks.rows(V, "V", 6)
        if len(V) != len(o):
            raise ValueError(f"V must have one row per observation, got {len(V)} rows for {len(o)}")
        return pi_commands(o, self._pcfg, "speeds", N_CONTROLS, V)


def success_rate(config: EngineConfig, seeds: Sequence[int]) -> tuple[float, list[int]]:
    """PI success over seeded episodes, run as the lanes of one batched engine.

    Lane i is exactly the single env reset with ``seeds[i]`` (tests/test_engine.py), so this is
    what ``gym.make(id)`` + ``FeedforwardPIPolicy`` scores, in one vectorised run.

    Args:
        config: the engine configuration (the perturbed id's: ``sim.config.PERTURBED.engine_config()``).
        seeds: one episode per seed.

    Returns:
        (fraction of episodes that succeeded, the seeds that failed).

    Raises:
        TypeError: ``config`` is not an ``EngineConfig``, seeds that are not integers.
        ValueError: no seeds, or a negative one.
    """
    checks.instance(config, "config", EngineConfig)
    s = np.asarray(seeds)
    if s.dtype.kind not in "iu" or s.ndim != 1:
        raise TypeError(f"seeds must be a sequence of integers, got {s.dtype} entries of shape {s.shape}")
    if s.size == 0 or (s < 0).any():
        raise ValueError(f"seeds must be one or more integers >= 0, got {list(seeds)}")
    n = len(seeds)
    engine = Engine(n, config)
    policy = FeedforwardPIPolicy(engine)
    obs, _ = engine.reset_lanes(np.arange(n), [np.random.default_rng(s) for s in seeds])
    done, success = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    while not done.all():
        res = engine.step(policy.predict(obs)[0])
        obs = res.obs
        new = (res.terminated | res.truncated) & ~done
        success[new] = res.info["is_success"][new]
        done |= new
    return float(success.mean()), [s for s, ok in zip(seeds, success, strict=True) if not ok]


__all__ = ["FeedforwardPIPolicy", "HandPolicy", "previous_integral", "success_rate"]

"""The capstone's feedforward + PI controller as a policy of the pick-and-place envs.

``FeedforwardPIPolicy`` is a pure function of the observation: it reads the believed gripper
pose X, the references X_d and X_d,next, the integral and the arm joints from the flat
observation (``youbot_env.engine.OBS_INDEX``), and computes what ``simulate.control_step``
computes: ``control.feedback_control`` (V = [Ad(X^-1 X_d)] V_d + Kp X_err + Ki integral),
then ``control.twist_to_speeds`` on ``kinematics.jacobian`` with the env's joint-limit
method. ``control_step`` itself takes a configuration with the raw heading phi, which the
observation does not carry (only cos phi, sin phi), so the policy calls its parts with the
observed X; J_e and the joint-limit handling need only the arm joints.

``predict`` follows Stable-Baselines3's ``PolicyPredictor``, so ``evaluate_policy`` scores it
like a learned agent, and takes one observation or a batch (N, D) in one vectorised call.
With ``obs_dtype="float64"`` the env's rollout under this policy is the rollout of
``simulate.run_capstone`` from the same start (bit for bit when the speed limit is a power of
two, see ``tests/test_agents_pi.py``).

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

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.control import feedback_control, twist_to_speeds
from youbot_env.engine import OBS_DIM, OBS_INDEX, Engine, EngineConfig
from youbot_env.kinematics import jacobian
from youbot_env.params import ARM, N_CONFIG
from youbot_env.simulate import Controller

Array = NDArray[np.float64]

_ULP_STEPS = 8
"""Most one-ulp corrections tried when recovering the previous integral."""


def _pose(o: Array, rot: slice, pos: slice) -> Array:
    """(n, 4, 4) poses from row-major rotation and position blocks of observations (n, D)."""
    n = o.shape[0]
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = o[:, rot].reshape(n, 3, 3)
    T[:, :3, 3] = o[:, pos]
    T[:, 3, 3] = 1.0
    return T


def previous_integral(integral: Array, X_err: Array, dt: float) -> Array:
    """The integral p before this step, such that ``p + X_err * dt == integral`` in floating point.

    The observation holds ``integral_t = integral_{t-1} + X_err_t dt``; ``feedback_control``
    takes ``integral_{t-1}`` and forms that sum itself. ``integral - X_err * dt`` may miss the
    sum by an ulp, so p is nudged an ulp at a time until the sum reproduces ``integral``
    exactly (such a p exists: ``integral_{t-1}`` itself). Any p that does gives the same twist.

    Args:
        integral: (..., 6) integral_t.
        X_err: (..., 6) X_err_t.
        dt: time step, s.

    Returns:
        (..., 6) p.

    Example:
        >>> p = previous_integral(np.array([0.3]), np.array([0.1]), 0.01)
        >>> bool(p + 0.1 * 0.01 == 0.3)
        True
    """
    e = X_err * dt
    p = integral - e
    for _ in range(_ULP_STEPS):
        s = p + e
        bad = s != integral
        if not np.any(bad):
            break
        p = np.where(bad, np.nextafter(p, np.where(s < integral, np.inf, -np.inf)), p)
    return p


def _settings(env: Any) -> Any:
    """The env object holding ``controller``, ``dt``, ``control_mode``, ``action_scale``."""
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "controller"):
        return base
    if hasattr(env, "get_attr"):  # a vector env: every sub-env has the same settings

        class _View:
            pass

        view = _View()
        for name in ("controller", "dt", "control_mode", "action_scale"):
            value = env.get_attr(name)
            setattr(view, name, value[0] if isinstance(value, (list, tuple)) else value)
        return view
    raise ValueError(f"FeedforwardPIPolicy needs a youbot_env pick-and-place env, got {type(env).__name__}")


class FeedforwardPIPolicy:
    """Feedforward + PI control (capstone Milestone 3) as an SB3-style policy.

    Args:
        env: a youbot_env pick-and-place env (wrapped or not, or a vector env of them); the
            gains, dt, speed limit, joint-limit method and limits and the control mode are read
            from ``env.unwrapped`` once, here.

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

    def _speeds_or_twist(self, o: Array) -> Array:
        """(n, d) unclipped physical command of observations (n, D), float64."""
        V = self.twist(o)
        return V if self.control_mode == "twist" else self.speeds_of_twist(o, V)

    def twist(self, o: Array) -> Array:
        """(n, 6) the feedforward + PI twist V of {e} (rad/s, m/s) of observations (n, D), float64."""
        c, ix = self.controller, OBS_INDEX
        X = _pose(o, ix["X_R"], ix["X_p"])
        X_d = _pose(o, ix["X_d_R"], ix["X_d_p"])
        X_d_next = _pose(o, ix["X_d_next_R"], ix["X_d_next_p"])
        integral = np.concatenate([o[:, ix["integral_w"]], o[:, ix["integral_v"]]], axis=1)
        X_err = np.concatenate([o[:, ix["X_err_w"]], o[:, ix["X_err_v"]]], axis=1)
        out = feedback_control(
            X,
            X_d,
            X_d_next,
            c.Kp,
            c.Ki,
            previous_integral(integral, X_err, self.dt),
            self.dt,
            c.integral_limit,
        )
        return out.V

    def speeds_of_twist(self, o: Array, V: Array) -> Array:
        """(n, 9) wheel and joint speeds (rad/s) of twists V (n, 6): J_e solve with joint limits.

        The env's joint-limit method and solver at the observed arm joints, as for the PI twist.
        """
        c, ix = self.controller, OBS_INDEX
        config = np.zeros((o.shape[0], N_CONFIG))  # chassis and wheels enter neither J_e nor the limits
        config[:, ARM] = o[:, ix["arm"]]
        res = twist_to_speeds(
            config,
            V,
            jacobian(config),
            self.dt,
            limits=c.limits,
            method=c.method,
            speed_limit=c.speed_limit,
            rcond=c.rcond,
            solver=c.solver,
        )
        return res.speeds

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.floating], tuple[NDArray[Any], ...] | None]:
        """The PI action of one observation (D,) or a batch (N, D).

        Args:
            observation: flat observation(s), or the goal env's dict (its ``"observation"``).
            state: unused (the policy is memoryless: the integral is in the observation).
            episode_start: unused.
            deterministic: unused (the policy is deterministic).

        Returns:
            (action, state): the normalised action(s) in [-1, 1], shape (d,) or (N, d), float32 for
            float32 observations and float64 for float64 ones (so no rounding is added); and
            ``state`` unchanged.

        Raises:
            ValueError: an observation of the wrong shape.
        """
        if isinstance(observation, dict):
            observation = observation["observation"]
        obs = np.asarray(observation)
        if obs.shape[-1:] != (OBS_DIM,) or obs.ndim not in (1, 2):
            raise ValueError(f"observation must have shape ({OBS_DIM},) or (N, {OBS_DIM}), got {obs.shape}")
        o = np.atleast_2d(obs).astype(np.float64)
        action = np.clip(self._speeds_or_twist(o) / self.action_scale, -1.0, 1.0)
        dtype = np.float64 if obs.dtype == np.float64 else np.float32
        action = action.astype(dtype, copy=False)
        return (action[0] if obs.ndim == 1 else action), state


def success_rate(config: EngineConfig, seeds: Sequence[int]) -> tuple[float, list[int]]:
    """PI success over seeded episodes, run as the lanes of one batched engine.

    Lane i is exactly the single env reset with ``seeds[i]`` (tests/test_engine.py), so this is
    what ``gym.make(id)`` + ``FeedforwardPIPolicy`` scores, in one vectorised run.

    Args:
        config: the engine configuration (``EngineConfig(perturbation=perturb.PERTURBED)`` for
            the perturbed id).
        seeds: one episode per seed.

    Returns:
        (fraction of episodes that succeeded, the seeds that failed).
    """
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


__all__ = ["FeedforwardPIPolicy", "previous_integral", "success_rate"]

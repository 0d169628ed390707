"""The hand baseline: the feedforward + PI twist plus a fixed correction from the wrist camera.

``CameraPIPolicy`` commands the twist of {e} (rad/s, m/s)

    V = V_PI + K (task_error - X_err),    K = diag(gain_w, gain_w, gain_w, gain_v, gain_v, gain_v)

where ``V_PI`` is ``FeedforwardPIPolicy``'s twist and ``task_error - X_err`` (``agents.residual``)
the offset between the reference re-anchored on what the wrist camera sees and the one planned
for the believed cube (a perturbed cube start, drift, where the cube sits in the fingers). It is
what a residual agent would have to learn, written by hand with one gain for rotation and one
for translation (1/s): a classical baseline on the same camera. With
``V_PI = [Ad] V_d + Kp X_err + Ki integral`` the sum is
``[Ad] V_d + (Kp - K) X_err + K task_error + Ki integral``: at K = Kp (the env's 4) the
proportional term acts on the camera's error alone, so the gripper settles where it is zero.
A frame that did not arrive (entries all zero) gives no correction;
``agents.CameraMemoryPIPolicy`` carries the last arrived frame forward instead.

On a ``"speeds"`` env the twist goes through the PI's own J_e solve and joint-limit handling
(``FeedforwardPIPolicy.speeds_of_twist``); on a ``"twist"`` env the correction over the twist
scale is added to the PI action (the ``Mixer`` of a twist residual with scale 1). With both
gains 0 the action is the PI action bit for bit (tests/test_camera_pi.py).

The believed cube start and goal of each lane's episode come from the env's engine (the
observation does not carry them; a lane's frame is re-computed when its believed cube changes,
at a reset), so ``predict`` takes the observations of all the engine's lanes, in lane order.

Example:
    >>> import gymnasium as gym
    >>> env = gym.make("youbot_env:YoubotPickAndPlacePerturbed-v0")
    >>> obs, _ = env.reset(seed=0)
    >>> action, _ = CameraPIPolicy(env).predict(obs)
    >>> action.shape, action.dtype
    ((9,), dtype('float32'))
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.task import cube_pose
from youbot_env.sim.engine import OBS_DIM, Engine

from .feedforward_pi import FeedforwardPIPolicy, HandPolicy
from .residual import Mixer, task_error, x_err

Array = NDArray[np.float64]

DEFAULT_GAINS: tuple[float, float] = (0.0, 4.0)
"""(gain_w, gain_v), 1/s, of rotation and translation, chosen on the perturbed id's training seeds 0-199
(never the held-out 1000+) by ``python benchmarks/camera_gains.py --markdown`` (docs/benchmarks.md):
gain_v = 4 places the most cubes with the smallest grasp error, and every gain_w ties with 0."""


def engines_of(env: Any) -> list[Engine]:
    """The engines whose lanes make ``env``'s observations, in lane order.

    Args:
        env: an ``Engine``; a youbot env or native vector env (wrapped or not, ``.unwrapped.engine``);
            or a vector env of youbot envs (``get_attr("engine")``, SB3's or Gymnasium's).

    Raises:
        TypeError: none of these.
    """
    engine = env if isinstance(env, Engine) else getattr(getattr(env, "unwrapped", env), "engine", None)
    if isinstance(engine, Engine):
        return [engine]
    if hasattr(env, "get_attr"):
        engines = list({id(e): e for e in env.get_attr("engine")}.values())  # SB3's lanes share one
        if engines and all(isinstance(e, Engine) for e in engines):
            return engines
    raise TypeError(f"CameraPIPolicy needs a youbot_env env, vector env or engine, got {type(env).__name__}")


class CameraPIPolicy(HandPolicy):
    """The PI twist plus ``K (task_error - X_err)`` (module docstring), an SB3-style ``HandPolicy``.

    Args:
        env: as ``engines_of``; its PI settings are read as ``FeedforwardPIPolicy`` reads them.
        gain_w: rotation gain, 1/s, >= 0.
        gain_v: translation gain, 1/s, >= 0.

    Raises:
        TypeError: ``env`` is not a youbot_env env, vector env or engine; gains that are not numbers.
        ValueError: a negative or non-finite gain.

    Attributes:
        pi: the env's ``FeedforwardPIPolicy``.
        gain: (6,) the diagonal of K, 1/s.
    """

    def __init__(self, env: Any, gain_w: float = DEFAULT_GAINS[0], gain_v: float = DEFAULT_GAINS[1]) -> None:
        self.engines = engines_of(env)
        gains = [checks.number(g, name, low=0.0) for g, name in ((gain_w, "gain_w"), (gain_v, "gain_v"))]
        self.gain = np.repeat(gains, 3)
        self.pi = FeedforwardPIPolicy(env)
        self.mixer = Mixer(self.pi, 1.0, "twist", self.engines[0].config.twist_scale)
        self.n = sum(e.n for e in self.engines)
        self._believed = np.full((self.n, 3), np.nan)
        self._T_sc = np.tile(np.eye(4), (self.n, 1, 1))

    def frames(self) -> tuple[Array, Array]:
        """((n, 4, 4) believed cube starts, (n, 4, 4) goals) of the lanes' current episodes, {s}."""
        believed = np.concatenate([np.asarray(e.cube_believed, dtype=np.float64) for e in self.engines])
        for i in np.flatnonzero((believed != self._believed).any(axis=1)):
            self._T_sc[i] = cube_pose(*believed[i])
        self._believed = believed
        return self._T_sc, np.concatenate([np.asarray(e.T_sg, dtype=np.float64) for e in self.engines])

    def seen(
        self, obs: NDArray[Any], T_sc: Array, T_sg: Array, start: NDArray[np.bool_] | None = None
    ) -> Array:
        """(n, D) float64 observations of the correction: here the camera's frames as they arrived.

        ``T_sc``, ``T_sg``: (n, 4, 4) the lanes' believed cube starts and goals, {s}; ``start``: (n,)
        the lanes that begin an episode (None: those whose engine counts 0 steps). Overridden to fill
        (``CameraMemoryPIPolicy``) or replace (``OraclePIPolicy``) the frames.
        """
        return np.asarray(obs, dtype=np.float64)

    def correction(self, obs: NDArray[Any]) -> Array:
        """(n, 6) ``K (task_error - X_err)`` of the lanes' (n, D) observations, rad/s and m/s."""
        return self.seen_correction(obs)[0]

    def seen_correction(
        self,
        obs: NDArray[Any],
        frames: tuple[Array, Array] | None = None,
        start: NDArray[np.bool_] | None = None,
    ) -> tuple[Array, Array]:
        """((n, 6) the correction, rad/s and m/s, (n, D) the ``seen`` observations it is computed on).

        ``frames`` and ``start`` replace ``frames()`` and the engines' episode starts (None: theirs).
        """
        T_sc, T_sg = self.frames() if frames is None else frames
        o = self.seen(obs, T_sc, T_sg, start)
        return self.gain * (task_error(o, T_sc, T_sg) - x_err(o)), o

    def command(
        self,
        obs: NDArray[Any],
        frames: tuple[Array, Array] | None = None,
        start: NDArray[np.bool_] | None = None,
    ) -> tuple[Array, Array]:
        """((n, 6) the twist V_PI + correction of {e}, rad/s and m/s, (n, D) the ``seen`` observations).

        What ``predict`` sends through the PI's J_e solve on a ``"speeds"`` env, bit for bit, and
        the base a residual is added to (``Mixer``). Updates the memory as ``predict`` does (once
        per step); ``frames`` and ``start`` as ``seen_correction``.
        """
        corr, o = self.seen_correction(obs, frames, start)
        self.mixer.observe(obs)
        return self.mixer.twist(corr / self.mixer.twist_scale), o

    def snapshot(self) -> CameraPIPolicy:
        """A copy whose memory (every array attribute) is its own; engines, PI and mixer are shared."""
        copy = object.__new__(type(self))
        for k, v in vars(self).items():
            if isinstance(v, dict):
                v = {b: np.copy(x) for b, x in v.items()}
            setattr(copy, k, np.copy(v) if isinstance(v, np.ndarray) else v)
        return copy

    def actions(self, obs: NDArray[Any]) -> Array:
        """(n, d) the actions of the lanes' observations, ``predict``'s; updates the memory."""
        if obs.shape[-1:] != (OBS_DIM,) or obs.ndim not in (1, 2) or obs.size != self.n * OBS_DIM:
            want = f"({OBS_DIM},)" if self.n == 1 else f"({self.n}, {OBS_DIM})"
            raise ValueError(f"observation must have shape {want}, one row per lane, got {obs.shape}")
        o = obs.reshape(-1, OBS_DIM)
        command = self.mixer.observe(o)  # checks the observations (the PI's predict or twist)
        return self.mixer.env_action(command, self.correction(o) / self.mixer.twist_scale)


__all__ = ["DEFAULT_GAINS", "CameraPIPolicy", "engines_of"]

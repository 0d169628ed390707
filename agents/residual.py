"""Residual RL on the feedforward + PI controller: the agent learns a correction to the PI action.

The action. ``ResidualPI`` wraps a pick-and-place env and passes it
``clip(a_PI + residual_scale * a, -1, 1)``, where ``a_PI = FeedforwardPIPolicy(env).predict(obs)``
and ``a`` in [-1, 1]^d is the agent's action in the env's own action space (d = 9 wheel and joint
speeds, or 6 twist components on a ``"twist"`` env, which solves J_e with the PI's joint-limit
handling and speed limits). A twist residual on a ``"speeds"`` env is added to the PI twist
before the PI's own J_e solve (``Mixer``), or with a ``base`` (``RESIDUAL_BASES``) to the twist
of a camera hand policy (``CameraPIPolicy.command``): residual policy learning on the best
baseline. Either way ``a == 0`` is the base policy's rollout bit for bit
(``tests/test_residual.py``, ``tests/test_residual_base.py``).

The task error. The PI controller tracks the reference planned for the *believed* cube start,
from odometry; on ``YoubotPickAndPlacePerturbed-v0`` both are off by millimetres
(``youbot_env.sim.perturb``) and the grasp misses. The wrist camera (the observation's ``cube_*``
and ``goal_*`` entries, relative to the true gripper) shows where the cube and the goal really
are. ``task_error = log(E)`` is the gripper's error against the reference re-anchored on what
the camera sees, a twist in {e} (rad, m):

- before the grasp (gripper open, segments 1-2): the reference moved rigidly from the believed
  cube onto the seen cube, ``E = T_ec inv(T_sc,believed) X_d``;
- while the cube is held (gripper closed): the reference of the place, corrected for the seen
  goal (odometry drift) and for where the cube sits in the fingers (PI grasps it ~4 mm off
  centre), ``E = T_eg inv(T_sg) X_d inv(T_ec T_ce,grasp)``;
- after the release (segments 7-8): nothing to re-anchor, ``X_err`` itself.

A frame the camera did not deliver reads all zero (``YoubotPickAndPlaceHard-v0``): without the
cube's frame before the grasp, or the goal's while held, ``task_error`` is ``X_err``; a held
cube out of view is taken where the grasp plans it (``T_ec T_ce,grasp = I``). With a base, it is
computed on what the base sees (``lane_features``). The hand baseline ``agents.CameraPIPolicy``
adds the fixed correction ``K (task_error - X_err)`` to the PI twist; the agent is not given that
gain, it learns what to add, and when.

The agent observes ``lane_features``: the env's observation, the base command and the task
error (a float32 ``Box``, ``agent_space``). The reward (``reward="task"``) is the env's dense
reward with its tracking term (against the believed reference) replaced by
``-task_weight (|task_error_w| + |task_error_v|)``: tracking the re-anchored reference is what
wins the grasp and the place. ``reward="env"``, and a sparse env, pass the env's reward through.
``x_err``, ``lane_features`` and ``task_reward`` are the wrappers' per-step building blocks (here
and in ``agents.residual_vec``) and take what those checked.

Example:
    >>> env = make_residual_env("youbot_env:YoubotPickAndPlace-v0")
    >>> obs, _ = env.reset(seed=0)
    >>> obs.shape, env.action_space
    ((107,), Box(-1.0, 1.0, (9,), float32))
    >>> env.close()
"""

from __future__ import annotations

from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.se3 import log6, trans_inv
from youbot_env.core.task import Task, cube_pose
from youbot_env.sim.engine import OBS_DIM, OBS_INDEX

from .feedforward_pi import FeedforwardPIPolicy

Array = NDArray[np.float64]
ResidualSpace = Literal["speeds", "twist"]
ResidualReward = Literal["task", "env"]

DEFAULT_RESIDUAL_SCALE: float = 0.2
"""Largest residual, as a fraction of the action range: |a_env - a_PI| is at most this per entry."""
TASK_ERROR_SCALE: float = 0.01
"""Unit of the task-error features: 1.0 means 0.01 rad or 0.01 m."""
N_FEATURES: int = 12
"""Entries after the observation and the PI action: task_error and task_error - X_err, scaled."""
RELEASED_SEGMENT: int = 6
"""Index (0-based) of the first segment after the cube is placed ("open")."""

_T_CE_GRASP = Task().T_ce_grasp
T_EC_GRASP = trans_inv(_T_CE_GRASP)
"""(4, 4) the cube in {e} at the planned grasp: where a held cube is believed to sit."""
_IX = OBS_INDEX


def frame_of(obs: Array, block: str) -> Array:
    """(n, 4, 4) a frame of (n, D) float64 observations.

    ``block``: ``"X"`` (believed T_se) or ``"X_d"`` (the reference), whose rotation the observation
    holds whole, or ``"cube"`` or ``"goal"`` (the camera's T_ec, T_eg), x and y axes only (z = x cross y).
    """
    T = np.zeros((len(obs), 4, 4))
    if block in ("X", "X_d"):
        T[:, :3, :3] = obs[:, _IX[f"{block}_R"]].reshape(-1, 3, 3)
    else:
        xy = obs[:, _IX[f"{block}_R"]].reshape(-1, 2, 3)
        x, y = xy[:, 0], xy[:, 1]
        T[:, :3, 0], T[:, :3, 1] = x, y
        # x cross y, written out: the products and differences of np.cross, without its overhead.
        T[:, 0, 2] = x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1]
        T[:, 1, 2] = x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2]
        T[:, 2, 2] = x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]
    T[:, :3, 3] = obs[:, _IX[f"{block}_p"]]
    T[:, 3, 3] = 1.0
    return T


def x_err(obs: NDArray[Any]) -> Array:
    """(n, 6) the observation's X_err = log(X^-1 X_d) (omega; v), rad and m, float64."""
    o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    return np.concatenate([o[:, _IX["X_err_w"]], o[:, _IX["X_err_v"]]], axis=1)


def task_error(obs: NDArray[Any], T_sc_believed: Array, T_sg: Array, *, check: bool = True) -> Array:
    """The gripper's error twist against the reference re-anchored on the camera's view (module docstring).

    Args:
        obs: (n, 86) flat observations (``engine.OBS_FIELDS``).
        T_sc_believed: (n, 4, 4) the believed cube start the reference was planned for, {s}.
        T_sg: (n, 4, 4) the cube goal, {s}.
        check: validate the inputs; False on the wrappers' per-step path, whose observations
            come from the engine and frames from ``believed_frames``.

    Returns:
        (n, 6) twist (omega; v) in the true gripper frame {e}, rad and m, float64.

    Raises:
        TypeError: inputs that are not real numbers.
        ValueError: observations that are not (n, 86) finite numbers, frames that are not
            (n, 4, 4) (or (4, 4)) elements of SE(3) within 1e-6.
    """
    if check:
        o = checks.rows(np.atleast_2d(obs), "obs", OBS_DIM)
        T_sc_believed, T_sg = checks.transforms(T_sc_believed=T_sc_believed, T_sg=T_sg)
        for name, T in (("T_sc_believed", T_sc_believed), ("T_sg", T_sg)):
            if T.ndim > 3 or (T.ndim == 3 and len(T) not in (1, len(o))):
                raise ValueError(f"{name} must have shape ({len(o)}, 4, 4) or (4, 4), got {T.shape}")
    o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    n = o.shape[0]
    T_sc_believed, T_sg = np.broadcast_to(T_sc_believed, (n, 4, 4)), np.broadcast_to(T_sg, (n, 4, 4))
    err = x_err(o)  # the released lanes keep it
    released = np.argmax(o[:, _IX["segment"]], axis=1) >= RELEASED_SEGMENT
    held = o[:, _IX["gripper"]][:, 0] > 0.5
    E = np.empty((n, 4, 4))
    seen_cube, seen_goal = frame_arrived(o, "cube"), frame_arrived(o, "goal")
    pick, place = ~held & ~released & seen_cube, held & ~released & seen_goal
    # E of the module docstring, each phase's lanes alone (row subsets of stacked matmuls: the same bits)
    if pick.any():
        T_ec, X_d = frame_of(o[pick], "cube"), frame_of(o[pick], "X_d")
        E[pick] = T_ec @ trans_inv(T_sc_believed[pick], check=False) @ X_d
    if place.any():
        T_ec, X_d, T_eg = (frame_of(o[place], block) for block in ("cube", "X_d", "goal"))
        T_ec[~seen_cube[place]] = T_EC_GRASP  # a hidden cube sits as planned
        T_held = trans_inv(T_ec @ _T_CE_GRASP, check=False)
        E[place] = T_eg @ trans_inv(T_sg[place], check=False) @ X_d @ T_held
    active = pick | place
    if active.any():
        err[active] = log6(E[active], check=False)
    return err


def frame_arrived(o: Array, block: str) -> NDArray[np.bool_]:
    """(n,) the camera delivered ``block``'s frame (``"cube"`` or ``"goal"``): not all zero."""
    return o[:, _IX[f"{block}_p"]].any(axis=1) | o[:, _IX[f"{block}_R"]].any(axis=1)


def lane_features(
    obs: NDArray[Any],
    frames: tuple[Array, Array],
    mixer: Mixer,
    task_features: bool = True,
    start: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.float32], Array, Array]:
    """The agent's view of N lanes: (features (N, D + pi_dim + 12) float32, base command, task error (N, 6)).

    The features are the observations, the base command (``Mixer.observe``), then ``task_error``
    and ``task_error - X_err`` over ``TASK_ERROR_SCALE``; the task error is computed on what the
    mixer's base sees (``Mixer.seen``: its memory's frames).

    Args:
        obs: (N, D) env observations.
        frames: ((N, 4, 4) believed cube starts, (N, 4, 4) goals) of the lanes' episodes, {s}.
        mixer: the ``Mixer`` whose ``env_action`` follows (it keeps the observations for it).
        task_features: False: the ablation without the task-error entries, (N, D + pi_dim) features.
        start: None, or (N,) bool the lanes that begin an episode, given with ``frames`` to the
            mixer's base instead of its engine's (the terminal observations of episodes that ended).
    """
    a = mixer.observe(obs) if start is None else mixer.observe(obs, frames, start)
    err = task_error(mixer.seen, *frames, check=False)
    o = np.asarray(obs, dtype=np.float64)
    parts = [o, a]
    if task_features:
        parts += [err / TASK_ERROR_SCALE, (err - x_err(o)) / TASK_ERROR_SCALE]
    return np.concatenate(parts, axis=1).astype(np.float32), a, err


def task_reward(reward: Array, tracking_term: Array, task_err: Array, weight: float) -> Array:
    """(n,) the env reward with its tracking term replaced by ``-weight (|task_err_w| + |task_err_v|)``."""
    norm = np.linalg.norm(task_err[:, :3], axis=1) + np.linalg.norm(task_err[:, 3:], axis=1)
    return reward - tracking_term - weight * norm


def agent_space(
    base: spaces.Space[Any], action: spaces.Space[Any], mixer: Mixer, task_features: bool = True
) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of ``mixer``'s agent on an env of spaces ``base``, ``action``.

    The observation is ``lane_features``' (its command entries in [-1, 1]); the action has 6 entries
    for a twist residual, else the env's.

    Raises:
        ValueError: ``base`` is not a flat (86,) Box.
    """
    if not isinstance(base, spaces.Box) or base.shape != (OBS_DIM,):
        kind = type(base).__name__
        raise ValueError(
            f"the residual agent needs a flat Box observation of shape ({OBS_DIM},), got a {kind}"
        )
    inf, d = np.full(N_FEATURES if task_features else 0, np.inf), mixer.pi_dim
    low = np.concatenate([base.low, -np.ones(d), -inf]).astype(np.float32)
    high = np.concatenate([base.high, np.ones(d), inf]).astype(np.float32)
    d_agent = 6 if mixer.space == "twist" else int(np.prod(action.shape))
    return spaces.Box(low, high, low.shape, np.float32), spaces.Box(-1.0, 1.0, (d_agent,), np.float32)


def check_residual_args(scale: Any, space: Any, control_mode: Any, reward: Any) -> float:
    """Validate the wrapper's arguments; returns the scale as a float.

    Raises:
        TypeError: a scale that is not a real number, a space or reward that is not a string.
        ValueError: a scale <= 0, an unknown space or reward, a speeds residual on a twist env.
    """
    s = checks.number(scale, "residual_scale", low=0.0, open_low=True)
    checks.choice(space, "space", ("speeds", "twist"))
    if space == "speeds" and control_mode != "speeds":
        raise ValueError(
            f"space='speeds' needs an env with control_mode='speeds', got control_mode={control_mode!r}"
        )
    checks.choice(reward, "reward", ("task", "env"))
    return s


def task_weight_of(config: Any, task_weight: float | None) -> float:
    """The task tracking weight: ``task_weight``, or the env's tracking weight when None.

    Raises:
        TypeError: a weight that is not a real number.
        ValueError: a negative or non-finite weight.
    """
    if task_weight is None:
        return float(config.reward_weights.tracking)
    return checks.number(task_weight, "task_weight", low=0.0)


RESIDUAL_BASES: tuple[str, ...] = ("camera", "camera_memory", "camera_identify")
"""The hand policies (``agents.HAND_POLICIES`` names) a twist residual can be added to instead of PI."""


def make_base(base: str | None, env: Any) -> Any:
    """The hand policy ``base`` (a ``RESIDUAL_BASES`` name) built on ``env``, or None for None (PI).

    Raises:
        TypeError: a base that is not a string.
        ValueError: a name not in ``RESIDUAL_BASES``.
    """
    if base is None:
        return None
    checks.choice(base, "base", RESIDUAL_BASES)
    from agents import HAND_POLICIES  # the camera policies build on this module

    return HAND_POLICIES[base](env)


def believed_frames(engine: Any, lanes: NDArray[np.integer] | None = None) -> tuple[Array, Array]:
    """((n, 4, 4) believed cube starts, (n, 4, 4) goals) of an engine's lanes (all: None), {s}."""
    idx = np.arange(engine.n) if lanes is None else np.asarray(lanes)
    believed = np.asarray(engine.cube_believed, dtype=np.float64)[idx]
    T_sc = np.stack([cube_pose(*c) for c in believed]) if len(idx) else np.zeros((0, 4, 4))
    return T_sc, np.array(engine.T_sg[idx], dtype=np.float64)


class Mixer:
    """The base command, and the env action of a residual, for batches of observations.

    See the module's "The action". Through the solve, ``twist`` (the base twist plus ``scale * a *
    twist_scale``) goes to ``FeedforwardPIPolicy.speeds_of_twist``, and the speeds are normalised and
    rounded like the PI action, so ``a == 0`` gives the base action bit for bit.

    Args:
        pi: the env's PI policy.
        scale: the residual scale, > 0.
        space: the residual's space, ``"speeds"`` or ``"twist"``.
        twist_scale: (6,) the env's twist of action 1 (``EngineConfig.twist_scale``), each > 0.
        base: None (PI) or a camera hand policy whose ``command`` twist the residual is added to.

    Raises:
        TypeError: ``pi`` is not a ``FeedforwardPIPolicy``, non-numeric scales, a non-string space.
        ValueError: a scale <= 0, an unknown space, a twist_scale that is not 6 finite values > 0.
    """

    def __init__(
        self, pi: FeedforwardPIPolicy, scale: float, space: str, twist_scale: Array, base: Any = None
    ) -> None:
        checks.instance(pi, "pi", FeedforwardPIPolicy)
        scale = checks.number(scale, "scale", low=0.0, open_low=True)
        checks.choice(space, "space", ("speeds", "twist"))
        twist_scale = checks.array(twist_scale, "twist_scale", (6,), batch=False)
        if not (twist_scale > 0).all():
            raise ValueError(f"twist_scale entries must be > 0, got {twist_scale}")
        self.pi, self.scale, self.space, self.base = pi, scale, space, base
        self.through_solve = space == "twist" and pi.control_mode == "speeds"
        if base is not None and not self.through_solve:
            raise ValueError(
                "a residual base needs space='twist' on a control_mode='speeds' env, "
                f"got space={space!r} on control_mode={pi.control_mode!r}"
            )
        self.twist_scale = np.asarray(twist_scale, dtype=np.float64)
        self._obs = np.zeros((1, OBS_DIM))
        self._V = np.zeros((1, 6))
        self._dtype: type = np.float32
        self.seen = self._obs

    @property
    def pi_dim(self) -> int:
        """Entries of ``observe``'s PI command: 6 (the PI twist) through the solve, else d."""
        return 6 if self.through_solve else int(self.pi.action_scale.shape[0])

    def observe(
        self,
        obs: NDArray[Any],
        frames: tuple[Array, Array] | None = None,
        start: NDArray[np.bool_] | None = None,
    ) -> Array:
        """(n, pi_dim) the base command of (n, D) observations, float64, normalised to [-1, 1].

        The PI action, or through the solve the PI (or ``base``) twist over ``twist_scale``, clipped
        (``frames`` and ``start`` go to ``base.command``). ``seen`` becomes the (n, D) observations
        the base acts on (``obs`` without a base).
        """
        o = np.asarray(obs)
        self.seen = o
        self._dtype = np.float64 if o.dtype == np.float64 else np.float32
        if not self.through_solve:
            return np.asarray(self.pi.predict(o)[0], dtype=np.float64)
        self._obs = o.astype(np.float64)
        if self.base is None:
            self._V = self.pi.twist(self._obs)
        else:
            self._V, self.seen = self.base.command(o, frames, start)
        return np.clip(self._V / self.twist_scale, -1.0, 1.0)

    def twist(self, action: NDArray[Any]) -> Array:
        """(n, 6) the last observed base twist plus ``scale * action * twist_scale``, rad/s and m/s."""
        return self._V + self.scale * np.asarray(action, dtype=np.float64) * self.twist_scale

    def env_action(self, pi_command: Array, action: NDArray[Any]) -> Array:
        """(n, d) the env action of the agent's (n, d_agent) actions for the last observed batch.

        Args:
            pi_command: (n, pi_dim) what ``observe`` returned.
            action: (n, d_agent) the agent's actions in [-1, 1].
        """
        a = np.asarray(action, dtype=np.float64)
        if not self.through_solve:
            return np.clip(pi_command + self.scale * a, -1.0, 1.0)
        a = np.clip(self.pi.speeds_of_twist(self._obs, self.twist(a)) / self.pi.action_scale, -1.0, 1.0)
        return a.astype(self._dtype).astype(np.float64)  # the PI action's float32 rounding


class ResidualPI(
    gym.Wrapper[NDArray[np.float32], NDArray[np.float32], Any, Any], gym.utils.RecordConstructorArgs
):
    """Add ``residual_scale * a`` to the feedforward + PI action (see the module docstring).

    Args:
        env: a youbot_env pick-and-place env with a flat observation (not the Goal id).
        residual_scale: weight of the agent's action, > 0; the residual per entry is at most
            this, in units of the normalised action (``speed_limit`` or the twist scale).
        space: ``"speeds"`` (needs a ``"speeds"`` env) or ``"twist"`` (module docstring).
        reward: ``"task"`` or ``"env"`` (module docstring).
        task_weight: weight of the task tracking term, per rad + m and step, >= 0; None: the
            env's ``reward_weights.tracking``.
        task_features: give the agent the task-error features (False: the ablation without
            them; the reward still uses the task error).
        base: None (the residual corrects PI) or a ``RESIDUAL_BASES`` hand policy whose twist
            the residual corrects (``space="twist"`` on a ``"speeds"`` env; module docstring).

    Attributes:
        pi: the ``FeedforwardPIPolicy`` of the env.
        pi_action: (pi_dim,) the PI command of the latest observation (``Mixer.observe``).
        task_error: (6,) ``task_error`` of the latest observation.

    Raises:
        TypeError: ``env`` is not a Gymnasium env of this package; as ``check_residual_args``.
        ValueError: a Dict observation; as ``check_residual_args``.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        space: ResidualSpace = "speeds",
        reward: ResidualReward = "task",
        task_weight: float | None = None,
        task_features: bool = True,
        base: str | None = None,
    ) -> None:
        checks.instance(env, "env", gym.Env)
        args = {"residual_scale": residual_scale, "space": space, "reward": reward}
        gym.utils.RecordConstructorArgs.__init__(
            self, **args, task_weight=task_weight, task_features=task_features, base=base
        )
        gym.Wrapper.__init__(self, env)
        mode = getattr(env.unwrapped, "control_mode", None)
        self.residual_scale = check_residual_args(residual_scale, space, mode, reward)
        self.space = space
        self.reward_mode = reward
        self.pi = FeedforwardPIPolicy(env)
        config = env.unwrapped.config  # type: ignore[attr-defined]
        self.mixer = Mixer(self.pi, self.residual_scale, space, config.twist_scale, make_base(base, env))
        self.task_features = checks.boolean(task_features, "task_features")
        self.observation_space, self.action_space = agent_space(
            env.observation_space, env.action_space, self.mixer, self.task_features
        )
        self.pi_action = np.zeros(self.mixer.pi_dim)
        self.task_error = np.zeros(6)
        self._frames = (np.eye(4)[None], np.eye(4)[None])
        self._tracking_weight = task_weight_of(env.unwrapped.config, task_weight)

    def _observe(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        # The PI action of the env's own observation (float64 when the env's is), so the
        # zero-residual rollout is the PI policy's rollout on the unwrapped env.
        out, pi_action, err = lane_features(obs[None], self._frames, self.mixer, self.task_features)
        self.pi_action, self.task_error = pi_action[0], err[0]
        return out[0]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset the env; the observation carries the PI action and task error of the first state."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._frames = believed_frames(self.env.unwrapped.engine)
        return self._observe(obs), info

    def env_action(self, action: Any) -> NDArray[np.float64]:
        """(d,) the action passed to the env (``Mixer.env_action``).

        Raises:
            TypeError, ValueError: an action that is not ``action_space.shape`` finite real numbers.
        """
        shape = self.action_space.shape
        a = checks.array(action, "action", ())
        if a.size != int(np.prod(shape)):
            raise ValueError(f"action must have shape {shape}, got {a.shape}")
        return self.mixer.env_action(self.pi_action[None], a.reshape(1, -1))[0]

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env with the PI action plus the scaled residual."""
        obs, reward, terminated, truncated, info = self.env.step(self.env_action(action))
        out = self._observe(obs)
        info["task_error"] = self.task_error.copy()
        if self.reward_mode == "task" and "reward_tracking" in info:
            r, tracking = np.array([float(reward)]), np.array([float(info["reward_tracking"])])
            reward = float(task_reward(r, tracking, self.task_error[None], self._tracking_weight)[0])
        return out, reward, terminated, truncated, info


def make_residual_env(
    env_id: str,
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    space: ResidualSpace | None = None,
    reward: ResidualReward = "task",
    task_weight: float | None = None,
    task_features: bool = True,
    base: str | None = None,
    **kwargs: Any,
) -> ResidualPI:
    """``ResidualPI(gym.make(env_id, **kwargs))``.

    Args:
        env_id: a youbot_env id with a flat observation, e.g. ``"YoubotPickAndPlacePerturbed-v0"``.
        space: the residual's space; None: the env's ``control_mode`` (``kwargs`` may set it).
        residual_scale: see ``ResidualPI``.
        reward: see ``ResidualPI``.
        task_weight: see ``ResidualPI``.
        task_features: see ``ResidualPI``.
        base: see ``ResidualPI``.
        **kwargs: ``gym.make`` keyword arguments (env arguments, ``render_mode``...).

    Returns:
        The wrapped env.
    """
    env = gym.make(env_id, **kwargs)
    mode = space if space is not None else getattr(env.unwrapped, "control_mode", "speeds")
    return ResidualPI(env, residual_scale, mode, reward, task_weight, task_features, base)

"""The Gymnasium envs: ``YoubotPickAndPlaceEnv`` (flat observation) and its goal-conditioned variant.

Both wrap one lane of :class:`youbot_env.sim.engine.Engine`. The class docstring's tables are
generated from ``engine.OBS_FIELDS`` and the ``EnvConfig`` fields, so the docs cannot drift.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.params import CONTROL_COLUMNS, DT
from youbot_env.core.trajectory import SEGMENT_NAMES
from youbot_env.sim import config as settings
from youbot_env.sim import rewards
from youbot_env.sim.config import EngineConfig, EnvConfig, argument_row, markdown_table
from youbot_env.sim.engine import OBS_DIM, OBS_FIELDS, OBS_HIGH, OBS_LOW, Engine, PolicySettings

Array = NDArray[np.float64]

RENDER_FPS: int = round(1.0 / DT)
"""Frames per simulated second: one frame per env step of 0.01 s, so videos play in real time."""

CONSTRUCTOR_ROWS: tuple[tuple[str, ...], ...] = (
    argument_row(
        "render_mode",
        "str | None",
        None,
        "-",
        '``None``, ``"rgb_array"`` (HxWx3 uint8 frames) or ``"human"`` (a window; without a display, '
        "drawn off-screen with one warning)",
    ),
    argument_row(
        "config", "EnvConfig | None", None, "-", "whole settings; the keyword arguments override its fields"
    ),
)
"""The Arguments table's rows of the two named parameters; the ``EnvConfig`` fields follow them."""


def _fmt_bound(v: float) -> str:
    if np.isinf(v):
        return "-Inf" if v < 0 else "Inf"
    return f"{v:.4g}"


def observation_table() -> str:
    """The Observation Space table, one row per index, from ``OBS_FIELDS``."""
    entries = [(label, f) for f in OBS_FIELDS for label in f.labels]  # OBS_LOW / OBS_HIGH are in this order
    rows = [
        (str(i), f"{label}: {f.description}", f.frame, f.unit, _fmt_bound(lo), _fmt_bound(hi))
        for i, ((label, f), lo, hi) in enumerate(zip(entries, OBS_LOW, OBS_HIGH, strict=True))
    ]
    return markdown_table(("Num", "Observation", "Frame", "Unit", "Min", "Max"), rows)


def action_table() -> str:
    """The Action Space tables of both control modes."""
    speeds = [(str(i), f"{name} / speed_limit", "rad/s", "-1", "1") for i, name in enumerate(CONTROL_COLUMNS)]
    rows = [(f"omega_{a}", "angular", "rad/s") for a in "xyz"] + [(f"v_{a}", "linear", "m/s") for a in "xyz"]
    twist = [
        (str(i), f"{n} of V_e / max_{kind}_speed", unit, "-1", "1") for i, (n, kind, unit) in enumerate(rows)
    ]
    head = ("Num", "Action", "Unit", "Min", "Max")
    return (
        '    ``control_mode="speeds"``, (9,):\n\n'
        + markdown_table(head, speeds)
        + '\n\n    ``control_mode="twist"``, (6,), in {e}:\n\n'
        + markdown_table(head, twist)
    )


def arguments_table() -> str:
    """The Arguments table: ``render_mode``, ``config``, then every ``EnvConfig`` field."""
    return settings.arguments_table(CONSTRUCTOR_ROWS)


def as_actions(actions: Any, shape: tuple[int, ...], name: str = "actions") -> Array:
    """Validate an action (``shape`` (d,)) or a batch of them ((N, d)); returned as float64 (not rounded).

    Args:
        actions: array-like of real numbers (float or int dtype).
        shape: the required shape.
        name: the argument's name in the messages (``"action"`` for the single env).

    Raises:
        TypeError: not real numbers (strings, bools, complex numbers, objects, None entries).
        ValueError: the wrong shape (ragged lists included), or a NaN / inf entry (its env and
            index named).
    """
    try:
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
    except ValueError as exc:  # a ragged nesting
        raise ValueError(f"{name} must have shape {shape}, got a ragged {type(actions).__name__}") from exc
    if a.dtype.kind not in "fiu":
        raise TypeError(
            f"{name} must be a real (float or int) array of shape {shape}, "
            f"got dtype {a.dtype} ({type(actions).__name__})"
        )
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    a = np.asarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        bad = tuple(int(v[0]) for v in np.nonzero(~np.isfinite(a)))
        where = f"at index {bad[-1]}" if len(bad) == 1 else f"in env {bad[0]} at index {bad[-1]}"
        raise ValueError(f"{name} must be finite, got {a[bad]} {where}")
    return a


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as a Python int for ``gymnasium.utils.seeding.np_random``, or None.

    Raises:
        TypeError: not None and not an integer (a float, a string, a bool...).
        ValueError: a negative integer.
    """
    return None if seed is None else checks.integer(seed, name, low=0)


def observation_box(dtype: np.dtype[Any]) -> spaces.Box:
    """The flat observation space, (OBS_DIM,) of ``dtype``, bounds from ``OBS_FIELDS``."""
    return spaces.Box(OBS_LOW.astype(dtype), OBS_HIGH.astype(dtype), (OBS_DIM,), dtype)


def _py(value: NDArray[Any]) -> Any:
    """One lane's info entry as a Python value: bool / int / float for scalars, else an array copy."""
    return value.item(0) if value.ndim == 1 else value[0].copy()


class YoubotPickAndPlaceEnv(PolicySettings, gym.Env[NDArray[np.floating], NDArray[np.floating]]):
    """Pick a 5 cm cube and place it elsewhere with a kinematic KUKA youBot (MR capstone).

    ## Description

    The Modern Robotics mobile-manipulation capstone (Lynch & Park, Course 6) as an RL task: a
    youBot (mecanum chassis, 5R arm, gripper) tracks the 8-segment end-effector reference
    (``trajectory.reference_trajectory``) planned for each episode's cube poses. The policy
    commands wheel and joint speeds (or a body twist); the gripper follows the reference's
    flag; the kinematic cube model (``cube.step_cube``) captures, carries and drops the cube.
    The feedforward + PI controller (``agents.FeedforwardPIPolicy``) is a pure function of the
    observation and solves the nominal task.

    ``YoubotPickAndPlacePerturbed-v0``: the wheels slip, the actuators lag and are noisy, and the
    believed cube start is wrong (``sim.perturb``), so odometry drifts and the reference is
    planned for the wrong cube; the TRUE cube and goal poses relative to the gripper (a wrist
    camera's view) let a learner correct it. ``YoubotPickAndPlaceHard-v0`` adds a real camera's
    field of view, latency, dropped frames and occlusion (the ``camera_*`` arguments), slip that
    grows with speed (``slip_gain``) and a cube that slides in the fingers (``grasp_friction``):
    ``cube_p``, ``cube_R``, ``goal_p``, ``goal_R`` then hold the frame delivered at t, all zero
    when it was dropped or the object not seen (``engine.camera_truth()``: the unmasked ones).

    ## Action Space

    ``Box(-1, 1, (9,), float32)``, scaled inside the env and clipped to +-1 (see ``step`` for
    bad actions). An arm joint that reaches a bound stops there and the contact is counted.

    <<ACTION_TABLE>>

    ## Observation Space

    ``Box(low, high, (<<OBS_DIM>>,), float32)`` (``obs_dtype`` sets the dtype): all the PI policy
    needs. "Believed" entries come from odometry; joint angles are exact. {s} is the space frame,
    {e} the end-effector's; X = T_se; ``integral_t = integral_{t-1} + X_err_t dt``.

    <<OBS_TABLE>>

    ## Rewards

    ``reward_type="dense"`` (``rewards.dense_terms``; each term in ``info["reward_<name>"]``)::

        r = - w_tracking (|omega_err| + |v_err|)    true gripper pose vs the reference  (tracking)
            + w_grasp    [cube captured this step]                                     (grasp)
            + w_place    [success]                                                     (place)
            - w_failure  [closed on nothing, or dropped from height]                   (failure)
            - w_joint_limit (joints stopped at a bound this step)                      (joint_limit)
            - w_action   mean(a^2)                                                     (action)

    with ``rewards.RewardWeights`` (1, 10, 100, 50, 0.1, 0.01) by default.
    ``reward_type="sparse"``: 1 on the step that succeeds, else 0 (``info["reward_success"]``).

    ## Starting State

    Per episode, from the seeded ``np_random``: the true cube start uniform in
    ``cube_initial_range``, the goal in ``cube_goal_range``, and a robot whose gripper is
    ``initial_error_angle`` and ``initial_error_distance`` away from the reference's first pose.
    ``reset(options=...)`` sets ``cube_initial``, ``cube_goal`` ((x, y, theta)) or
    ``initial_config`` ((12,) phi, x, y, J1..J5, W1..W4). ``info`` at reset holds
    ``cube_initial``, ``cube_goal`` (true) and ``cube_initial_believed``, (x, y, theta) tuples.

    ## Episode End

    ``terminated`` on success (the cube rests within ``cube.PlaceTolerance`` of its goal, let
    go from no higher than its ``max_drop_height``, and the reference is done) or on an
    unrecoverable failure (the gripper closed on nothing, or dropped the cube from height).
    ``info``: ``is_success``, ``Xerr`` (believed X_err, (6,)), ``Xerr_true``, ``grasped``,
    ``joint_limit_contacts`` (this step), ``joint_limit_contacts_total``, ``cube_event``
    (``cube.CubeEvent``), ``failure`` and the reward terms. Call ``reset`` after an episode ends.

    ``truncated`` at the step limit: the reference's rows - 1 + ``episode_margin``, capped by
    ``max_episode_steps=n`` as Gymnasium's ``TimeLimit(n)`` caps it, on every path (``gym.make``
    adds the wrapper; this class, the vector env, the SB3 adapter and ``youbot eval`` cap it in
    the engine, ``EngineConfig.episode_limit``). ``info["max_episode_steps"]`` at reset is the
    env's own limit. A step that both ends the task and reaches the limit is ``terminated`` only
    (``TimeLimit``: both flags).

    ## Arguments

    >>> import gymnasium as gym
    >>> env = gym.make("youbot_env:YoubotPickAndPlace-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space
    ((86,), Box(-1.0, 1.0, (9,), float32))
    >>> env.close()

    <<ARGS_TABLE>>

    A bad value raises ValueError naming it, an unknown name TypeError (``EnvConfig``);
    ``config=EnvConfig(...)`` passes them at once, the keyword arguments override its fields.
    ``env.env_config`` keeps them, ``env.config`` the engine's settings derived from them.

    The registered ids: ``YoubotPickAndPlace-v0`` (these defaults, ``config.NOMINAL``),
    ``YoubotPickAndPlacePerturbed-v0`` (``config.PERTURBED``: <<PERTURBED>>),
    ``YoubotPickAndPlaceHard-v0`` (``config.HARD``: the perturbed settings and <<HARD>>) and
    ``YoubotPickAndPlaceGoal-v0`` (``YoubotPickAndPlaceGoalEnv``: these defaults, a Dict
    observation, a sparse reward).

    ## Version History

    - v0: nominal, perturbed, hard and goal-conditioned ids.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}  # noqa: RUF012

    def __init__(
        self, render_mode: str | None = None, *, config: EnvConfig | None = None, **kwargs: Any
    ) -> None:
        if render_mode is not None:
            checks.choice(render_mode, "render_mode", self.metadata["render_modes"])
        self.env_config = EnvConfig.from_mapping(kwargs, base=config)
        self.render_mode = render_mode
        self.config = self._engine_config()
        self.reward_type = self.env_config.reward_type
        self.obs_dtype = np.dtype(self.env_config.obs_dtype)
        self.engine = Engine(1, self.config, obs_dtype=self.obs_dtype)
        self.action_space = spaces.Box(-1.0, 1.0, (self.config.action_dim,), np.float32)
        self._action_shape = (self.config.action_dim,)
        self.observation_space = self._make_observation_space()
        self.render_width, self.render_height = self.env_config.render_width, self.env_config.render_height
        self._renderer: Any = None
        self._window: Any = None
        self._needs_reset = True
        self._started = False

    def _engine_config(self) -> EngineConfig:
        return self.env_config.engine_config()

    def _make_observation_space(self) -> spaces.Space[Any]:
        return observation_box(self.obs_dtype)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode; ``options`` may set ``cube_initial``, ``cube_goal``, ``initial_config``.

        Raises:
            TypeError: a seed that is not None or an int, options that are not a dict, or option
                values that are not numbers.
            ValueError: a negative seed, unknown options, wrong shapes, non-finite values,
                overlapping cubes, a cube or the chassis out of reach, or joints outside their limits.
        """
        super().reset(seed=check_seed(seed))
        obs, info = self.engine.reset_lanes([0], [self.np_random], [options])
        self._needs_reset = False
        self._started = True
        out = {k: _py(v) for k, v in info.items()}
        for key in ("cube_initial", "cube_goal", "cube_initial_believed"):
            out[key] = tuple(float(v) for v in info[key][0])
        if self.render_mode is not None:
            self._set_view()
            if self.render_mode == "human":
                self.render()
        return self._obs(obs[0]), out

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one normalised action for 0.01 s (see the class docstring).

        Raises:
            gymnasium.error.ResetNeeded: before ``reset`` or after the episode ended.
            TypeError: an action that is not real numbers (strings, objects, bools, complex).
            ValueError: an action of the wrong shape, or with NaN / inf entries.
        """
        if self._needs_reset:
            raise ResetNeeded("call reset() before step(): no episode is running (not started, or ended)")
        a = as_actions(action, self._action_shape, "action")
        res = self.engine.step(a[None], reuse_outputs=True)  # converted to new Python values here
        terminated, truncated = bool(res.terminated.item(0)), bool(res.truncated.item(0))
        self._needs_reset = terminated or truncated
        info = {k: _py(v) for k, v in res.info.items()}
        reward = self._reward(res.reward.item(0), info)
        if self.render_mode == "human":
            self.render()
            self._window.warn_unseen()  # headless: one warning, at the first step someone watches
        return self._obs(res.obs[0]), reward, terminated, truncated, info

    def _obs(self, o: Array) -> Any:
        return o.astype(self.obs_dtype)  # always a copy: no memory shared with the engine

    def _reward(self, reward: float, info: dict[str, Any]) -> float:
        return reward

    def scene6_row(self) -> Array:
        """(13,) the TRUE configuration and the gripper flag of the current row (a Scene 6 row)."""
        return np.append(self.engine.q_true[0], self.engine.gripper_now()[0])

    def _set_view(self) -> None:
        e = self.engine
        self._get_renderer().set_view(np.array([e.q_true[0, 1:3], e.cube_initial[0, :2], e.cube_goal[0, :2]]))

    def _get_renderer(self) -> Any:
        if self._renderer is None:
            from youbot_env.envs.render import Renderer

            self._renderer = Renderer(self.render_width, self.render_height)
        return self._renderer

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """Draw the true scene: a (height, width, 3) uint8 frame for ``"rgb_array"``; ``"human"`` shows it.

        Returns None when ``render_mode`` is None (with a warning, as Gymnasium envs do).
        """
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode; pass render_mode="rgb_array" or "human"')
            return None
        if not self._started:
            raise ResetNeeded("call reset() before render()")
        e = self.engine
        seg = int(e.segment_now()[0])
        frame = self._get_renderer().frame(
            e.q_true[0],
            float(e.gripper_now()[0]),
            e.cube.T_sc[0],
            tuple(float(v) for v in e.cube_goal[0]),
            T_se_ref=e.reference_now()[0],
            text=f"t = {e.steps[0] * DT:5.2f} s   segment {seg + 1} ({SEGMENT_NAMES[seg]})",
        )
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            from youbot_env.envs.render import HumanWindow

            self._window = HumanWindow(self.render_width, self.render_height, RENDER_FPS)
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Release the renderer and close the window, if any."""
        if self._window is not None:
            self._window.close()
            self._window = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # pygame surfaces do not pickle; rebuilt on the next render
        state["_window"] = None
        return state


GOAL_DEFAULTS: EnvConfig = EnvConfig(reward_type="sparse")
"""The settings of ``YoubotPickAndPlaceGoalEnv`` without ``config``: a sparse ``compute_reward``."""


class YoubotPickAndPlaceGoalEnv(YoubotPickAndPlaceEnv):
    """The pick-and-place task with a goal-conditioned Dict observation, for HER.

    Like Fetch and panda-gym: ``observation`` is ``YoubotPickAndPlaceEnv``'s, ``achieved_goal``
    the true cube pose and ``desired_goal`` its goal, each a (5,) goal vector (``rewards.GOAL_DIM``).
    ``compute_reward`` (``rewards.goal_reward``): ``"sparse"`` gives 0 when the cube is within
    ``PlaceTolerance.position`` and ``.yaw`` of the goal, else -1; ``"dense"`` gives
    ``-(position error + 0.025 m/rad * yaw error)``. Everything else is ``YoubotPickAndPlaceEnv``'s.

    >>> import gymnasium as gym
    >>> env = gym.make("youbot_env:YoubotPickAndPlaceGoal-v0")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs), obs["desired_goal"].shape
    (['achieved_goal', 'desired_goal', 'observation'], (5,))
    >>> env.close()

    Args:
        render_mode: see ``YoubotPickAndPlaceEnv``.
        config: the settings; None: ``GOAL_DEFAULTS`` (``reward_type="sparse"``, else the defaults).
        **kwargs: ``EnvConfig`` fields overriding ``config``'s; ``reward_type``: ``"sparse"``
            (the default here) or ``"dense"``, of ``compute_reward``.
    """

    def __init__(
        self, render_mode: str | None = None, *, config: EnvConfig | None = None, **kwargs: Any
    ) -> None:
        super().__init__(render_mode, config=GOAL_DEFAULTS if config is None else config, **kwargs)

    def _engine_config(self) -> EngineConfig:
        # The engine's own reward is not used; sparse is the cheaper one.
        return replace(self.env_config, reward_type="sparse").engine_config()

    def _make_observation_space(self) -> spaces.Space[Any]:
        dt = self.obs_dtype
        g_high = np.array([np.inf, np.inf, np.inf, 1.0, 1.0], dtype=dt)
        g_low = -g_high
        return spaces.Dict(
            {
                "observation": super()._make_observation_space(),
                "achieved_goal": spaces.Box(g_low, g_high, (rewards.GOAL_DIM,), dt),
                "desired_goal": spaces.Box(g_low, g_high, (rewards.GOAL_DIM,), dt),
            }
        )

    def _obs(self, o: Array) -> Any:
        return {
            "observation": o.astype(self.obs_dtype),
            "achieved_goal": self.engine.achieved_goal()[0].astype(self.obs_dtype),
            "desired_goal": self.engine.goal_vec[0].astype(self.obs_dtype),
        }

    def _reward(self, reward: float, info: dict[str, Any]) -> float:
        ag = self.engine.achieved_goal()[0].astype(self.obs_dtype)
        dg = self.engine.goal_vec[0].astype(self.obs_dtype)
        r = float(self.compute_reward(ag, dg, info))
        info["reward_goal"] = r
        return r

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> NDArray[np.float64]:
        """Reward of goal vectors (..., 5), batched like the goals; ``info`` is not used.

        Returns:
            (...) float64: a 0-d array for single goals, (B,) for a batch.
        """
        return rewards.goal_reward(achieved_goal, desired_goal, self.reward_type, self.config.place_tolerance)  # type: ignore[arg-type]


def _fill_docs() -> None:
    doc = YoubotPickAndPlaceEnv.__doc__ or ""
    doc = doc.replace("    <<ACTION_TABLE>>", action_table())
    doc = doc.replace("    <<OBS_TABLE>>", observation_table())
    doc = doc.replace("    <<ARGS_TABLE>>", arguments_table())
    doc = doc.replace("<<OBS_DIM>>", str(OBS_DIM))
    doc = doc.replace(
        "<<PERTURBED>>", ", ".join(f"``{k}={v!r}``" for k, v in settings.PERTURBED.overrides().items())
    )
    hard = {k: v for k, v in settings.HARD.overrides().items() if k not in settings.PERTURBED.overrides()}
    doc = doc.replace("<<HARD>>", ", ".join(f"``{k}={v!r}``" for k, v in hard.items()))
    YoubotPickAndPlaceEnv.__doc__ = doc


_fill_docs()

__all__ = [
    "CONSTRUCTOR_ROWS",
    "GOAL_DEFAULTS",
    "RENDER_FPS",
    "YoubotPickAndPlaceEnv",
    "YoubotPickAndPlaceGoalEnv",
    "action_table",
    "arguments_table",
    "as_actions",
    "check_seed",
    "observation_box",
    "observation_table",
]

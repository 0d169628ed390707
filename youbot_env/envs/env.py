"""The Gymnasium envs: ``YoubotPickAndPlaceEnv`` (flat observation) and its goal-conditioned variant.

Both are thin wrappers over one lane of :class:`youbot_env.sim.engine.Engine`: ``step`` validates
the action, calls ``Engine.step`` (one fused kernel call) and converts the lane's arrays to
Python values. The class
docstring's tables are generated from ``engine.OBS_FIELDS`` and ``ARGUMENTS`` (the tests hold
``ARGUMENTS`` to ``inspect.signature``), so the docs cannot drift from the code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numpy.typing import NDArray

from youbot_env.core.control import JOINT_LIMIT_METHODS, Controller
from youbot_env.core.params import CONTROL_COLUMNS, DT, SPEED_LIMIT
from youbot_env.core.trajectory import SEGMENT_NAMES
from youbot_env.sim import perturb, rewards
from youbot_env.sim.engine import (
    CONTROL_MODES,
    DEFAULT_KI,
    DEFAULT_KP,
    OBS_DIM,
    OBS_FIELDS,
    OBS_HIGH,
    OBS_LOW,
    Engine,
    EngineConfig,
    EpisodeRanges,
    PolicySettings,
)

Array = NDArray[np.float64]

FRAME_SKIP: int = 1
"""Simulation steps of 0.01 s per env step (one reference row per step)."""
RENDER_FPS: int = round(1.0 / (DT * FRAME_SKIP))
"""Frames per simulated second: one frame per env step, so videos play in real time."""

_RANGES = EpisodeRanges()


class ArgDoc(NamedTuple):
    """One row of the Arguments table: name, type, default, description."""

    name: str
    type: str
    default: Any
    description: str


ARGUMENTS: tuple[ArgDoc, ...] = (
    ArgDoc(
        "render_mode",
        "str or None",
        None,
        '``None``, ``"rgb_array"`` (HxWx3 uint8 frames) or ``"human"`` (a window)',
    ),
    ArgDoc(
        "control_mode",
        "str",
        "speeds",
        '``"speeds"``: 9 wheel and joint speeds; ``"twist"``: a 6-D body twist of {e}',
    ),
    ArgDoc("reward_type", "str", "dense", '``"dense"`` (weighted terms) or ``"sparse"`` (1 on success)'),
    ArgDoc(
        "reward_weights",
        "Mapping or None",
        None,
        "dense weights by term name; None: ``rewards.RewardWeights()``",
    ),
    ArgDoc(
        "kp",
        "float or (6,)",
        DEFAULT_KP,
        "PI proportional gain read by the PI policy, 1/s (capstone ``best``)",
    ),
    ArgDoc("ki", "float or (6,)", DEFAULT_KI, "PI integral gain read by the PI policy, 1/s^2"),
    ArgDoc(
        "speed_limit",
        "float or (9,)",
        SPEED_LIMIT,
        "wheel and joint speed bound; action 1 in speeds mode, rad/s",
    ),
    ArgDoc(
        "joint_limit_method",
        "str",
        "directional",
        "J_e solve of the twist mode and the PI policy: " + ", ".join(JOINT_LIMIT_METHODS),
    ),
    ArgDoc("max_angular_speed", "float", 1.0, "twist mode: angular speed of action 1, rad/s"),
    ArgDoc("max_linear_speed", "float", 0.5, "twist mode: linear speed of action 1, m/s"),
    ArgDoc(
        "cube_initial_range",
        "((3,), (3,))",
        _RANGES.cube_initial,
        "low and high (x, y, theta) of the random true cube start, m, m, rad",
    ),
    ArgDoc(
        "cube_goal_range",
        "((3,), (3,))",
        _RANGES.cube_goal,
        "low and high (x, y, theta) of the random cube goal",
    ),
    ArgDoc(
        "initial_error_angle",
        "(2,)",
        _RANGES.initial_error_angle,
        "min, max angle of the first gripper pose from the reference's, rad",
    ),
    ArgDoc(
        "initial_error_distance",
        "(2,)",
        _RANGES.initial_error_distance,
        "min, max distance of the first gripper pose from the reference's, m",
    ),
    ArgDoc("wheel_slip", "float", 0.0, "largest per-wheel slip fraction (``perturb``)"),
    ArgDoc("chassis_noise", "float", 0.0, "std of the per-step chassis twist noise, m/s"),
    ArgDoc("actuator_lag", "float", 0.0, "largest first-order speed-loop time constant, s"),
    ArgDoc("speed_noise", "float", 0.0, "std of the per-step multiplicative speed noise"),
    ArgDoc("cube_position_error", "float", 0.0, "std of the believed-vs-true cube start x and y, m"),
    ArgDoc("cube_yaw_error", "float", 0.0, "std of the believed-vs-true cube start yaw, rad"),
    ArgDoc(
        "max_episode_steps", "int or None", None, "step limit; None: reference rows - 1 + ``episode_margin``"
    ),
    ArgDoc(
        "episode_margin",
        "int",
        100,
        "steps allowed after the reference ends (when ``max_episode_steps`` is None)",
    ),
    ArgDoc(
        "obs_dtype",
        "str",
        "float32",
        '``"float32"``, or ``"float64"`` (the PI policy then reproduces ``run_capstone`` bit for bit)',
    ),
    ArgDoc("render_width", "int", 480, "frame width, px"),
    ArgDoc("render_height", "int", 480, "frame height, px"),
)
"""The constructor's keyword arguments: the docstring's Arguments table, tested against the signature."""


# --- docstring tables ---------------------------------------------------------------------


def _fmt_bound(v: float) -> str:
    if np.isinf(v):
        return "-Inf" if v < 0 else "Inf"
    return f"{v:.4g}"


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join("    " + line for line in lines)


def observation_table() -> str:
    """The Observation Space table, one row per index, from ``OBS_FIELDS``."""
    rows, i = [], 0
    for f in OBS_FIELDS:
        lows = np.broadcast_to(np.asarray(f.low, dtype=np.float64), len(f.labels))
        highs = np.broadcast_to(np.asarray(f.high, dtype=np.float64), len(f.labels))
        for label, lo, hi in zip(f.labels, lows, highs, strict=True):
            rows.append(
                (str(i), f"{label}: {f.description}", f.frame, f.unit, _fmt_bound(lo), _fmt_bound(hi))
            )
            i += 1
    return _table(("Num", "Observation", "Frame", "Unit", "Min", "Max"), rows)


def action_table() -> str:
    """The Action Space tables of both control modes."""
    speeds = [(str(i), f"{name} / speed_limit", "rad/s", "-1", "1") for i, name in enumerate(CONTROL_COLUMNS)]
    twist_names = ("omega_x", "omega_y", "omega_z", "v_x", "v_y", "v_z")
    twist = [
        (
            str(i),
            f"{n} of V_e / max_{'angular' if i < 3 else 'linear'}_speed",
            "rad/s" if i < 3 else "m/s",
            "-1",
            "1",
        )
        for i, n in enumerate(twist_names)
    ]
    head = ("Num", "Action", "Unit", "Min", "Max")
    return (
        '    ``control_mode="speeds"``, (9,):\n\n'
        + _table(head, speeds)
        + '\n\n    ``control_mode="twist"``, (6,), in {e}:\n\n'
        + _table(head, twist)
    )


def arguments_table() -> str:
    """The Arguments table from ``ARGUMENTS``."""
    return _table(
        ("Parameter", "Type", "Default", "Description"),
        [(f"``{a.name}``", a.type, f"``{a.default!r}``", a.description) for a in ARGUMENTS],
    )


# --- helpers ------------------------------------------------------------------------------


def _as_action(action: Any, shape: tuple[int, ...]) -> Array:
    """Validate an action: numeric, of the space's shape, finite; returned as float64 (not rounded)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be a numeric array of shape {shape}, got {action!r}") from exc
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"action must be finite, got {a[bad]} at index {bad}")
    return a


def check_arguments(obs_dtype: str, control_mode: str, render_width: int, render_height: int) -> None:
    """Validate the constructor arguments that are not engine settings (shared with the vector env).

    Raises:
        ValueError: an unknown ``obs_dtype`` or ``control_mode``, or a frame smaller than 16 px.
    """
    if obs_dtype not in ("float32", "float64"):
        raise ValueError(f'obs_dtype must be "float32" or "float64", got {obs_dtype!r}')
    if control_mode not in CONTROL_MODES:
        raise ValueError(f"control_mode must be one of {CONTROL_MODES}, got {control_mode!r}")
    if int(render_width) < 16 or int(render_height) < 16:
        raise ValueError(
            f"render_width and render_height must be >= 16 px, got {render_width} x {render_height}"
        )


def check_reward_type(reward_type: str) -> rewards.RewardType:
    """``reward_type`` itself, once checked to be one of ``rewards.REWARD_TYPES``.

    Raises:
        ValueError: an unknown reward type.
    """
    if reward_type not in rewards.REWARD_TYPES:
        raise ValueError(f"reward_type must be one of {rewards.REWARD_TYPES}, got {reward_type!r}")
    return reward_type  # type: ignore[return-value]


def engine_config(
    *,
    control_mode: str,
    reward_type: rewards.RewardType,
    reward_weights: Mapping[str, float] | None,
    kp: Any,
    ki: Any,
    speed_limit: Any,
    joint_limit_method: str,
    max_angular_speed: float,
    max_linear_speed: float,
    cube_initial_range: Any,
    cube_goal_range: Any,
    initial_error_angle: Any,
    initial_error_distance: Any,
    wheel_slip: float,
    chassis_noise: float,
    actuator_lag: float,
    speed_noise: float,
    cube_position_error: float,
    cube_yaw_error: float,
    max_episode_steps: int | None,
    episode_margin: int,
) -> EngineConfig:
    """The ``EngineConfig`` of the env arguments of the same names (see ``ARGUMENTS``).

    The one place constructor arguments become engine settings, for the single env and the
    vector env alike (``reward_type`` here is the engine's, already checked).

    Raises:
        ValueError: from the settings' own validation (gains, ranges, perturbations, weights).
    """
    return EngineConfig(
        controller=Controller.from_gains(kp, ki, method=joint_limit_method, speed_limit=speed_limit),
        control_mode=control_mode,  # type: ignore[arg-type]
        max_angular_speed=max_angular_speed,
        max_linear_speed=max_linear_speed,
        perturbation=perturb.Perturbation(
            wheel_slip=wheel_slip,
            chassis_noise=chassis_noise,
            actuator_lag=actuator_lag,
            speed_noise=speed_noise,
            cube_position_error=cube_position_error,
            cube_yaw_error=cube_yaw_error,
        ),
        ranges=EpisodeRanges(
            cube_initial_range, cube_goal_range, initial_error_angle, initial_error_distance
        ),
        reward_type=reward_type,
        reward_weights=rewards.RewardWeights.from_mapping(reward_weights),
        max_episode_steps=max_episode_steps,
        episode_margin=episode_margin,
    )


def _py(value: NDArray[Any]) -> Any:
    """One lane's info entry as a Python value: bool / int / float for scalars, else an array copy."""
    return value.item(0) if value.ndim == 1 else value[0].copy()


class YoubotPickAndPlaceEnv(PolicySettings, gym.Env[NDArray[np.floating], NDArray[np.floating]]):
    """Pick a 5 cm cube and place it elsewhere with a kinematic KUKA youBot (MR capstone).

    ## Description

    The Modern Robotics mobile-manipulation capstone (Lynch & Park, Course 6) as an RL task.
    A youBot (mecanum chassis, 5R arm, gripper) tracks an 8-segment end-effector reference
    (``trajectory.reference_trajectory``: standoff, down, close, up, carry, down, open, up)
    planned for each episode's cube poses. The policy commands wheel and joint speeds (or a
    body twist); the gripper follows the reference's flag. The kinematic cube model
    (``cube.step_cube``) captures the cube when the gripper closes around it, carries it, and
    lets it fall to the floor when the gripper opens. The feedforward + PI controller of
    capstone Milestone 3 (``agents.FeedforwardPIPolicy``) is a pure function of the
    observation and solves the nominal task.

    With the perturbation arguments (``YoubotPickAndPlacePerturbed-v0``) the wheels slip, the
    actuators lag and are noisy, and the believed cube start is wrong: the odometry the
    observation reports drifts from the true chassis pose, and the reference is planned for
    the wrong cube. The observation also holds the TRUE cube and goal poses relative to the
    gripper (a wrist camera's view), so a learner can correct what odometry cannot see.
    See ``youbot_env.sim.perturb`` for the models and their magnitudes.

    ## Action Space

    ``Box(-1, 1, (9,), float32)``, scaled inside the env (values beyond +-1 are clipped; NaN,
    inf or a wrong shape raise ``ValueError``). Whatever the action, an arm joint that reaches
    a bound stops there (``control.clamp_to_limits``) and the contact is counted.

    <<ACTION_TABLE>>

    ## Observation Space

    ``Box(low, high, (<<OBS_DIM>>,), float32)``: everything the PI policy needs, so it is a pure function
    of the observation (``"float64"`` with ``obs_dtype="float64"``). "Believed" entries come from
    odometry (wheel encoders); joint angles are exact. {s} is the space frame, {e} the
    end-effector frame; X = T_se. The integral holds X_err of this observation:
    ``integral_t = integral_{t-1} + X_err_t dt``, so the PI twist is
    ``V = [Ad(X^-1 X_d)] V_d + Kp X_err_t + Ki integral_t`` (``control.feedback_control``).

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
    ``cube_initial_range`` (around the capstone's (1, 0, 0)), the goal in ``cube_goal_range``
    (around (0, -1, -pi/2)), and a robot configuration whose gripper is
    ``initial_error_angle`` (>= 30 deg) and ``initial_error_distance`` (>= 0.2 m) away from the
    reference's first pose. ``reset(options=...)`` overrides them: ``cube_initial`` and
    ``cube_goal`` as (x, y, theta), ``initial_config`` as (12,) (phi, x, y, J1..J5, W1..W4).
    ``info`` at reset holds ``cube_initial``, ``cube_goal`` (true, (x, y, theta) tuples) and
    ``cube_initial_believed``.

    ## Episode End

    ``terminated`` on success (the cube rests within ``cube.PlaceTolerance`` of its goal, let
    go from no higher than its ``max_drop_height``, and the reference is done) or on an
    unrecoverable failure (the gripper closed on nothing, or dropped the cube from height).
    ``truncated`` when the episode reaches ``max_episode_steps`` (default: the episode's
    reference rows - 1 + ``episode_margin``). ``info``: ``is_success``, ``Xerr`` (believed
    X_err, (6,)), ``Xerr_true``, ``grasped``, ``joint_limit_contacts`` (this step),
    ``joint_limit_contacts_total``, ``cube_event`` (``cube.CubeEvent``), ``failure`` and the
    reward terms. Call ``reset`` after an episode ends.

    ## Arguments

    >>> import gymnasium as gym
    >>> env = gym.make("youbot_env:YoubotPickAndPlace-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space
    ((86,), Box(-1.0, 1.0, (9,), float32))
    >>> env.close()

    <<ARGS_TABLE>>

    The registered ids: ``YoubotPickAndPlace-v0`` (these defaults),
    ``YoubotPickAndPlacePerturbed-v0`` (<<PERTURBED>>) and ``YoubotPickAndPlaceGoal-v0``
    (``YoubotPickAndPlaceGoalEnv``: these defaults, a Dict observation, a sparse reward).

    ## Version History

    - v0: initial release (nominal, perturbed and goal-conditioned ids).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}  # noqa: RUF012

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        control_mode: str = "speeds",
        reward_type: str = "dense",
        reward_weights: Mapping[str, float] | None = None,
        kp: Any = DEFAULT_KP,
        ki: Any = DEFAULT_KI,
        speed_limit: Any = SPEED_LIMIT,
        joint_limit_method: str = "directional",
        max_angular_speed: float = 1.0,
        max_linear_speed: float = 0.5,
        cube_initial_range: Any = _RANGES.cube_initial,
        cube_goal_range: Any = _RANGES.cube_goal,
        initial_error_angle: Any = _RANGES.initial_error_angle,
        initial_error_distance: Any = _RANGES.initial_error_distance,
        wheel_slip: float = 0.0,
        chassis_noise: float = 0.0,
        actuator_lag: float = 0.0,
        speed_noise: float = 0.0,
        cube_position_error: float = 0.0,
        cube_yaw_error: float = 0.0,
        max_episode_steps: int | None = None,
        episode_margin: int = 100,
        obs_dtype: str = "float32",
        render_width: int = 480,
        render_height: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        check_arguments(obs_dtype, control_mode, render_width, render_height)
        self.render_mode = render_mode
        self.config = engine_config(
            control_mode=control_mode,
            reward_type=self._engine_reward_type(reward_type),
            reward_weights=reward_weights,
            kp=kp,
            ki=ki,
            speed_limit=speed_limit,
            joint_limit_method=joint_limit_method,
            max_angular_speed=max_angular_speed,
            max_linear_speed=max_linear_speed,
            cube_initial_range=cube_initial_range,
            cube_goal_range=cube_goal_range,
            initial_error_angle=initial_error_angle,
            initial_error_distance=initial_error_distance,
            wheel_slip=wheel_slip,
            chassis_noise=chassis_noise,
            actuator_lag=actuator_lag,
            speed_noise=speed_noise,
            cube_position_error=cube_position_error,
            cube_yaw_error=cube_yaw_error,
            max_episode_steps=max_episode_steps,
            episode_margin=episode_margin,
        )
        self.reward_type = reward_type
        self.obs_dtype = np.dtype(obs_dtype)
        self.engine = Engine(1, self.config, obs_dtype=self.obs_dtype)
        self.action_space = spaces.Box(-1.0, 1.0, (self.config.action_dim,), np.float32)
        self._action_shape = (self.config.action_dim,)
        self.observation_space = self._make_observation_space()
        self.render_width, self.render_height = int(render_width), int(render_height)
        self._renderer: Any = None
        self._window: Any = None
        self._needs_reset = True
        self._started = False

    def _engine_reward_type(self, reward_type: str) -> rewards.RewardType:
        return check_reward_type(reward_type)

    def _make_observation_space(self) -> spaces.Space[Any]:
        return spaces.Box(
            OBS_LOW.astype(self.obs_dtype), OBS_HIGH.astype(self.obs_dtype), (OBS_DIM,), self.obs_dtype
        )

    # ---- the settings the PI policy reads ---------------------------------------------

    # ---- Gymnasium API ------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode; ``options`` may set ``cube_initial``, ``cube_goal``, ``initial_config``.

        Raises:
            ValueError: unknown options, wrong shapes, non-finite values, overlapping cubes, a cube
                out of reach or joints outside their limits.
        """
        super().reset(seed=seed)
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
            ValueError: an action of the wrong shape, or with NaN / inf entries.
        """
        if self._needs_reset:
            raise ResetNeeded("call reset() before step(): no episode is running (not started, or ended)")
        a = _as_action(action, self._action_shape)
        res = self.engine.step(a[None], reuse_outputs=True)  # converted to new Python values here
        terminated, truncated = bool(res.terminated.item(0)), bool(res.truncated.item(0))
        self._needs_reset = terminated or truncated
        info = {k: _py(v) for k, v in res.info.items()}
        reward = self._reward(res.reward.item(0), info)
        if self.render_mode == "human":
            self.render()
        return self._obs(res.obs[0]), reward, terminated, truncated, info

    def _obs(self, o: Array) -> Any:
        return o.astype(self.obs_dtype)  # always a copy: no memory shared with the engine

    def _reward(self, reward: float, info: dict[str, Any]) -> float:
        return reward

    # ---- views for wrappers and tools ---------------------------------------------------

    def scene6_row(self) -> Array:
        """(13,) the TRUE configuration and the gripper flag of the current row (a Scene 6 row)."""
        return np.append(self.engine.q_true[0], self.engine.gripper_now()[0])

    # ---- rendering ---------------------------------------------------------------------

    def _set_view(self) -> None:
        e = self.engine
        pts = np.array([e.q_true[0, 1:3], e.cube_initial[0, :2], e.cube_goal[0, :2]])
        self._get_renderer().set_view(pts)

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


class YoubotPickAndPlaceGoalEnv(YoubotPickAndPlaceEnv):
    """The pick-and-place task with a goal-conditioned Dict observation, for HER.

    Like Fetch and panda-gym: ``observation`` is the flat observation of
    ``YoubotPickAndPlaceEnv`` (same table), ``achieved_goal`` the true cube pose and
    ``desired_goal`` its goal, each a (5,) goal vector: centre (x, y, z) in {s}, m, then
    (cos 4 theta, sin 4 theta) (the cube looks the same every 90 deg).
    ``compute_reward(achieved_goal, desired_goal, info)`` works on single goals or batches and
    ignores ``info``: ``reward_type="sparse"`` (the default here) gives 0 when the cube centre
    is within ``PlaceTolerance.position`` and its yaw within ``PlaceTolerance.yaw`` of the
    goal, else -1; ``"dense"`` gives ``-(position error + 0.025 m/rad * yaw error)``
    (``rewards.goal_reward``). Termination, truncation, ``info`` and every other argument are
    those of ``YoubotPickAndPlaceEnv``.

    >>> import gymnasium as gym
    >>> env = gym.make("youbot_env:YoubotPickAndPlaceGoal-v0")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs), obs["desired_goal"].shape
    (['achieved_goal', 'desired_goal', 'observation'], (5,))
    >>> env.close()

    Args:
        render_mode: see ``YoubotPickAndPlaceEnv``.
        reward_type: ``"sparse"`` (default) or ``"dense"``, of ``compute_reward``.
        **kwargs: every other ``YoubotPickAndPlaceEnv`` argument.
    """

    def __init__(self, render_mode: str | None = None, *, reward_type: str = "sparse", **kwargs: Any) -> None:
        super().__init__(render_mode, reward_type=reward_type, **kwargs)

    def _engine_reward_type(self, reward_type: str) -> rewards.RewardType:
        super()._engine_reward_type(reward_type)
        return "sparse"  # the engine's own reward is not used; sparse is the cheaper one

    def _make_observation_space(self) -> spaces.Space[Any]:
        dt = self.obs_dtype
        inf = np.inf
        g_low = np.array([-inf, -inf, -inf, -1.0, -1.0], dtype=dt)
        g_high = -g_low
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
        "<<PERTURBED>>", ", ".join(f"``{k}={v!r}``" for k, v in asdict(perturb.PERTURBED).items())
    )
    YoubotPickAndPlaceEnv.__doc__ = doc


_fill_docs()

__all__ = [
    "ARGUMENTS",
    "RENDER_FPS",
    "YoubotPickAndPlaceEnv",
    "YoubotPickAndPlaceGoalEnv",
    "action_table",
    "arguments_table",
    "check_arguments",
    "check_reward_type",
    "engine_config",
    "observation_table",
]

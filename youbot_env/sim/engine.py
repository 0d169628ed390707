"""The batched simulation engine behind the pick-and-place envs: N lanes stepped at once.

All state lives in arrays with a leading lane dimension N. :meth:`Engine.step` advances every
lane with one fused numba kernel (:mod:`youbot_env.sim._kernels`, split over threads for large
N); :meth:`Engine.reset_lanes` starts new episodes in some lanes, the only per-lane Python work
(the random draws; the planning is batched). The single Gymnasium env is this engine with
N = 1, a vector env the same engine with N > 1.

One step of lane i, from row t of its reference to row t + 1 (0.01 s):

1. The action a in [-1, 1]^d becomes commanded speeds: ``a * speed_limit`` (``"speeds"``), or
   the body twist ``a * (max_angular_speed x 3, max_linear_speed x 3)`` solved for speeds by
   ``control.twist_to_speeds`` at the believed configuration (``"twist"``).
2. The actuators lag and are noisy (``perturb.actuate``); speeds are clipped to the limit.
3. The believed configuration (odometry from the wheel encoders, exact joint encoders) takes
   ``kinematics.next_state``; the true chassis integrates the slipped, noisy wheel motion
   (``perturb.ground_increments``, ``kinematics.odometry``). Arm joints stop at their bounds
   (``control.clamp_to_limits``), whatever was commanded, and the contacts are counted.
4. The cube follows the TRUE end effector (the model of ``cube.step_cube``) with the reference's
   gripper flag of row t + 1, so a Scene 6 CSV of the true states replays to the same verdict.
5. The observation of row t + 1: X_err = log(X^-1 X_d) from the believed X, and the integral
   ``integral_t+1 = integral_t + X_err dt``, both from ``control.feedback_control``'s kernel (so
   that the PI policy ``V = [Ad(X^-1 X_d)] V_d + Kp X_err + Ki integral`` of the observation is
   exactly the capstone's ``simulate.control_step``).

References. A lane does not store its whole reference (2600+ rows of 4 x 4 poses, ~0.3 MB; 20 GB
for 65,536 lanes) but its plan (``trajectory.plan_references``: nine waypoints, eight segment
twists and row counts), and the step kernel evaluates each row it needs with the function
``reference_trajectory`` computes rows with (``core._kernels.reference_pose_lane``), so every
row equals ``reference_from_task(task).poses`` bit for bit.

Randomness (:mod:`youbot_env.sim.perturb`): lane i reset with generator G behaves bit for bit
like a single env reset with G, whatever N is.

First run. The first Engine of a fresh install logs one WARNING that it compiles the kernels
and, after its first step, writes the stamp that keeps later processes silent (``core.first_run``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import attrgetter
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import se3
from youbot_env.core import validate as checks
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.cube import CubeState, rest_yaw
from youbot_env.core.first_run import mark_compiled, notice_compile
from youbot_env.core.kinematics import ee_pose, geometry_vector
from youbot_env.core.params import (
    DT,
    GEOMETRY,
    N_CONFIG,
    N_CONTROLS,
    T_SE_INITIAL_REFERENCE,
)
from youbot_env.core.task import Task, check_tasks, grasp_frames
from youbot_env.core.trajectory import (
    SEGMENT_GRIPPER,
    ReferencePlan,
    Trajectory,
    plan_references,
    reference_from_task,
    reference_trajectory,
    segment_waypoints,
)
from youbot_env.sim import _kernels as EK
from youbot_env.sim import perturb, rewards
from youbot_env.sim.config import DEFAULT_KI, DEFAULT_KP, EngineConfig, EpisodeRanges, validate_options  # noqa: F401  (re-exported)
from youbot_env.sim.observation import OBS_DIM, OBS_FIELDS, OBS_HIGH, OBS_INDEX, OBS_LOW  # noqa: F401  (re-exported)

Array = NDArray[np.float64]

INITIAL_CONFIG_CENTRE: Array = np.array(INITIAL_CONFIG[:8], dtype=np.float64)
"""(8,) centre (phi, x, y, J1..J5) of the random initial configurations: the capstone cases' start."""
INITIAL_CONFIG_SPREAD: Array = np.array([0.6, 0.2, 0.2, 0.5, 0.4, 0.4, 0.4, 0.5])
"""(8,) half-widths of the uniform box about that centre, rad / m (J1..J5 stay in ``JOINT_LIMITS``)."""
JOINT_CONTACT_TOL: float = 1e-6
"""A joint stopped at a bound counts as a contact when its command overshot the bound by more, rad.

Float32 actions round a speed by up to ~1e-6 of the 12.3 rad/s limit, ~1e-7 rad over a step:
below this, so a command that aims at the bound exactly (the PI policy's directional method)
is not counted, while any real push against the bound is.
"""
_CANDIDATES = 64
"""Initial configurations tried per batch of the rejection sampler."""
_MAX_TRIES = 200
"""Batches of candidates before the initial-configuration sampler gives up with a ValueError."""
_CANDIDATE_STAGES = ((0, 8), (8, _CANDIDATES))  # see _initial_configs


_TRAJECTORY: dict[str, Any] = dict(reference_trajectory.__kwdefaults__ or {})
"""The keyword defaults of ``trajectory.reference_trajectory``: the reference every episode tracks."""
if _TRAJECTORY.get("method") != "screw" or _TRAJECTORY.get("k") != 1:  # pragma: no cover
    raise RuntimeError("the engine plans screw-motion references with k = 1 only")
_GRASP, _STANDOFF = grasp_frames()
_TERM_KEYS = tuple(f"reward_{name}" for name in rewards.TERM_NAMES)
COMPILE_JOB = "the youbot env"
"""The name of the engine's compile notice and stamp (``core.first_run``)."""
COMPILE_SECONDS = 16.0
"""What the notice quotes, s: a first gym.make, reset and step on a fresh numba cache, as a whole
process on a 2-core machine (a first PI prediction compiles ``pi_span`` on top)."""
_RESET_CHUNK = 2048
"""Lanes planned per batch in ``reset_lanes`` (the initial-configuration candidates take 6 kB a lane)."""


@dataclass(frozen=True, eq=False)
class Episode:
    """One lane's episode as drawn at reset.

    Attributes:
        cube_initial: true cube start (x, y, theta), m, m, rad.
        cube_goal: cube goal (x, y, theta).
        cube_believed: the start the reference was planned for (true start minus the draw's offset).
        config0: (12,) the robot's first configuration.
        draw: the perturbation parameters.
        max_steps: the episode's step limit.
    """

    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    cube_believed: tuple[float, float, float]
    config0: Array
    draw: perturb.EpisodeDraw
    max_steps: int


class _Plans(NamedTuple):
    """Episodes of k lanes as arrays (what ``Engine`` loads; ``Episode`` is one row of it)."""

    cube_initial: Array  # (k, 3) true starts
    cube_goal: Array  # (k, 3)
    cube_believed: Array  # (k, 3)
    config0: Array  # (k, 12)
    draws: list[perturb.EpisodeDraw]
    plan: ReferencePlan  # the k references' plans (trajectory.plan_references)
    max_steps: NDArray[np.int64]  # (k,)


def _uniform_pose(
    rng: np.random.Generator, box: tuple[tuple[float, ...], tuple[float, ...]]
) -> tuple[float, float, float]:
    """``rng.uniform(box[0], box[1])`` bit for bit (``low + (high - low) * random()``), ~10 times faster."""
    (l0, l1, l2), (h0, h1, h2) = box
    r0, r1, r2 = rng.random(3).tolist()
    return l0 + (h0 - l0) * r0, l1 + (h1 - l1) * r1, l2 + (h2 - l2) * r2


def initial_errors(configs: Array, T_ref: Array = T_SE_INITIAL_REFERENCE) -> tuple[Array, Array]:
    """Rotation angle (rad) and distance (m) of each configuration's gripper from a reference pose.

    Args:
        configs: (n, 12) configurations.
        T_ref: (4, 4) reference pose, the reference trajectory's first.

    Returns:
        ((n,) angles, (n,) distances).
    """
    T = ee_pose(configs)
    # the unchecked twins: T comes from ee_pose and T_ref from the planner, both in SE(3) already
    angle = np.linalg.norm(se3.log6(se3.trans_inv(T, check=False) @ T_ref, check=False)[:, :3], axis=1)
    return angle, np.linalg.norm(T[:, :3, 3] - T_ref[:3, 3], axis=1)


def _initial_configs(rngs: Sequence[np.random.Generator], ranges: EpisodeRanges) -> Array:
    """(k, 12) initial configurations, one per generator, whose gripper errors lie within ``ranges``.

    Each generator draws batches of ``_CANDIDATES`` uniform in ``INITIAL_CONFIG_CENTRE +-
    INITIAL_CONFIG_SPREAD`` (wheels at 0) and takes the first that meets both error ranges (of the
    reference's first pose); only the error checks are batched over the generators.
    """
    lo, hi = INITIAL_CONFIG_CENTRE - INITIAL_CONFIG_SPREAD, INITIAL_CONFIG_CENTRE + INITIAL_CONFIG_SPREAD
    span = hi - lo
    a_lo, a_hi = ranges.initial_error_angle
    d_lo, d_hi = ranges.initial_error_distance
    out = np.zeros((len(rngs), N_CONFIG))
    pending = np.arange(len(rngs))
    for _ in range(_MAX_TRIES):
        q = np.zeros((len(pending), _CANDIDATES, N_CONFIG))
        for j, i in enumerate(pending):  # rng.uniform(lo, hi, (64, 8)) bit for bit, see _uniform_pose
            q[j, :, :8] = lo + span * rngs[i].random((_CANDIDATES, 8))
        # errors of each batch's first few candidates, then of the rest where none fit (about a quarter
        # fit at the defaults): the first fitting candidate is the one a check of all 64 would take
        undecided = np.arange(len(pending))
        for c0, c1 in _CANDIDATE_STAGES:
            angle, dist = initial_errors(q[undecided, c0:c1].reshape(-1, N_CONFIG))
            fits = (angle >= a_lo) & (angle <= a_hi) & (dist >= d_lo) & (dist <= d_hi)
            ok = fits.reshape(len(undecided), c1 - c0)
            found = ok.any(axis=1)
            hit = undecided[found]
            out[pending[hit]] = q[hit, c0 + ok[found].argmax(axis=1)]
            undecided = undecided[~found]
            if not len(undecided):
                break
        pending = pending[undecided]
        if not len(pending):
            return out
    raise ValueError(
        f"no initial configuration within initial_error_angle={ranges.initial_error_angle} rad and "
        f"initial_error_distance={ranges.initial_error_distance} m was found; widen the ranges"
    )


def _cube_frames(poses: Array) -> Array:
    """(k, 4, 4) frames of cubes resting at (k, 3) floor poses (x, y, theta): ``CubeState.at_rest``'s."""
    return CubeState.at_rest(poses[:, 0], poses[:, 1], poses[:, 2]).T_sc


def _sample_plans(
    config: EngineConfig,
    rngs: Sequence[np.random.Generator],
    options: Sequence[Mapping[str, Any] | None],
) -> _Plans:
    """Draw k episodes (one per generator, all distinct) and plan their references, batched."""
    opts = [validate_options(o) for o in options]
    draws, starts, goals = [], [], []
    for rng in rngs:  # the draw order of sample_episode: perturbation, start, goal, then config
        draws.append(perturb.sample_episode(config.perturbation, rng))
        starts.append(_uniform_pose(rng, config.ranges.cube_initial))
        goals.append(_uniform_pose(rng, config.ranges.cube_goal))
    q0 = _initial_configs(rngs, config.ranges)
    for i, o in enumerate(opts):
        starts[i] = o.get("cube_initial", starts[i])
        goals[i] = o.get("cube_goal", goals[i])
        if "initial_config" in o:
            q0[i] = o["initial_config"]
    start = np.array(starts, dtype=np.float64)
    goal = np.array(goals, dtype=np.float64)
    believed = start - np.array([d.cube_offset for d in draws])
    check_tasks(believed, goal)  # the reference is planned for the believed start
    check_tasks(start, goal)
    W = segment_waypoints(
        T_SE_INITIAL_REFERENCE, _cube_frames(believed), _cube_frames(goal), _GRASP, _STANDOFF
    )
    plan = plan_references(W, **_TRAJECTORY)
    max_steps = config.episode_limit(1 + plan.ends[:, -1])
    return _Plans(start, goal, believed, q0, draws, plan, max_steps)


def sample_episode(
    config: EngineConfig, rng: np.random.Generator, options: Mapping[str, Any] | None = None
) -> Episode:
    """Draw one episode: perturbation, cube poses, initial configuration; plan its reference.

    Draw order (fixed, so an option replacing one draw leaves the others unchanged): the
    perturbation parameters, the cube start, the cube goal, then the initial configuration.

    Args:
        config: the engine settings.
        rng: the lane's generator (its only use during an episode).
        options: ``reset`` options (see ``validate_options``); they override the draws.

    Returns:
        The episode.

    Raises:
        ValueError: bad options, or ranges from which no valid episode can be drawn.
    """
    p = _sample_plans(config, [rng], [options])
    return Episode(
        cube_initial=tuple(map(float, p.cube_initial[0])),  # type: ignore[arg-type]
        cube_goal=tuple(map(float, p.cube_goal[0])),  # type: ignore[arg-type]
        cube_believed=tuple(map(float, p.cube_believed[0])),  # type: ignore[arg-type]
        config0=p.config0[0],
        draw=p.draws[0],
        max_steps=int(p.max_steps[0]),
    )


class StepResult(NamedTuple):
    """What ``Engine.step`` returns, one entry per lane.

    Attributes:
        obs: (N, OBS_DIM) observations, of the engine's ``obs_dtype`` (float64 by default).
        reward: (N,) float64.
        terminated: (N,) bool: success or unrecoverable failure.
        truncated: (N,) bool: the step limit, when not terminated.
        info: {name: (N, ...) array}: ``is_success``, ``Xerr``, ``Xerr_true``, ``grasped``,
            ``joint_limit_contacts``, ``joint_limit_contacts_total``, ``cube_event``,
            ``failure`` and ``reward_<term>`` for each reward term. Every array is new (none
            shares memory with the engine).
    """

    obs: Array
    reward: Array
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    info: dict[str, NDArray[Any]]


class PolicySettings:
    """What ``agents.FeedforwardPIPolicy`` reads from an env: shared by the engine and the envs.

    The class using it holds an ``EngineConfig`` as ``self.config``; ``controller`` (the PI
    settings: Kp, Ki (6, 6), joint-limit method and limits, speed_limit, rcond), ``control_mode``
    and ``action_scale`` are the config's, ``dt`` is the control period, s.
    """

    config: EngineConfig
    dt: float = DT
    controller = property(attrgetter("config.controller"))
    control_mode = property(attrgetter("config.control_mode"))
    action_scale = property(attrgetter("config.action_scale"))


def _pack_config(cfg: EngineConfig) -> Array:
    """The (``sim._kernels.CFG.size``,) settings vector of the step kernel (``SETTINGS``)."""
    c, p, g = cfg.controller, cfg.perturbation, GEOMETRY
    gt, pt = cfg.grasp_tolerance, cfg.place_tolerance
    return K.pack(
        EK.SETTINGS,
        geo=geometry_vector(g),
        settings=c.settings(DT),
        Kp=c.Kp,
        Ki=c.Ki,
        twist=cfg.twist_scale,
        H0=g.H0,
        inv_lw=1.0 / (g.half_length + g.half_width),
        speed_noise=p.speed_noise,
        chassis_noise=p.chassis_noise,
        exact=float(p.odometry_exact),
        noise=float(p.per_step_noise),
        twist_mode=float(cfg.control_mode == "twist"),
        dense=float(cfg.reward_type == "dense"),
        weights=[getattr(cfg.reward_weights, t) for t in rewards.TERM_NAMES],
        grasp=(gt.position, gt.centering, gt.approach_angle, gt.alignment),
        place=(pt.position, pt.yaw, pt.max_drop_height),
        contact_tol=JOINT_CONTACT_TOL,
        cartesian=float(_TRAJECTORY["method"] == "cartesian"),
        quintic=float(_TRAJECTORY["time_scaling"] == "quintic"),
        camera=float(p.camera),
        cam_cos=np.cos(p.camera_half_angle),
        cam_range=p.camera_range,
        occlusion=float(p.camera_occlusion),
        grasp_slip=float(p.grasp_friction > 0.0),
        grasp_alpha=-np.expm1(-DT / perturb.GRASP_FILTER),
    )


def _outputs(n: int, make: Any, obs_dtype: npt.DTypeLike = np.float64) -> tuple[NDArray[Any], ...]:
    """``step_span``'s output arrays for n lanes, made by ``make`` (``np.empty`` or ``np.zeros``).

    obs (n, OBS_DIM), xerr (2, n, 6), terms (7, n), flags (B_SIZE, n) bool, counts (2, n) int64,
    event (n,) int8.
    """
    return (
        make((n, OBS_DIM), dtype=obs_dtype),
        make((2, n, 6)),
        make((7, n)),
        make((EK.B_SIZE, n), dtype=np.bool_),
        make((2, n), dtype=np.int64),
        make(n, dtype=np.int8),
    )


def _step_info(xerr: Array, flags: NDArray[Any], counts: NDArray[Any], event: NDArray[Any]) -> dict[str, Any]:
    """The step info entries every step and reset returns (``StepResult.info`` but the reward terms)."""
    return {
        "is_success": flags[EK.B_SUCCESS],
        "Xerr": xerr[0],
        "Xerr_true": xerr[1],
        "grasped": flags[EK.B_GRASPED],
        "joint_limit_contacts": counts[0],
        "joint_limit_contacts_total": counts[1],
        "cube_event": event,
        "failure": flags[EK.B_FAILURE],
    }


def _view(state: str, name: str) -> Any:
    """A read-only ``Engine`` attribute: field ``name`` of the packed state ``_fs`` or ``_is``, a view."""
    return property(lambda self: getattr(self, state)[name])


class Engine(PolicySettings):
    """N lanes of the pick-and-place task, stepped together.

    Args:
        num_lanes: N >= 1.
        config: settings shared by every lane.
        obs_dtype: dtype of the observations the engine returns, float64 or float32 (the kernels
            write them directly; float32 rounds the float64 values as ``astype`` does).

    Attributes (views of the packed state, one row per lane; writes go through):
        q_true: (N, 12) true configurations.
        q_bel: (N, 12) believed configurations (odometry chassis; arm and wheels equal q_true).
        integral: (N, 6) PI integral of the last observation.
        X_err: (N, 6) error twist of the last observation.
        T_sg: (N, 4, 4) goal frames.
        steps: (N,) steps taken in the current episode.
        ref_len: (N,) reference rows.
        max_steps: (N,) step limit of each episode.
        contacts_total: (N,) joint-limit contacts in the current episode.
        cube: the cubes (a batched ``CubeState``; its arrays are views, except ``grasped`` and
            ``event``, which are copies).
        cube_initial, cube_goal, cube_believed: (N, 3) floor poses of each episode.
        goal_vec: (N, 5) goal vectors (``rewards.goal_vector``) of the goals.

    Raises:
        TypeError: ``num_lanes`` not an int, ``config`` not an ``EngineConfig``.
        ValueError: ``num_lanes`` < 1, or an ``obs_dtype`` other than float64 and float32.
    """

    def __init__(
        self,
        num_lanes: int,
        config: EngineConfig | None = None,
        obs_dtype: npt.DTypeLike = np.float64,
    ) -> None:
        self.n = checks.integer(num_lanes, "num_lanes", low=1)
        if config is not None and not isinstance(config, EngineConfig):
            raise TypeError(f"config must be an EngineConfig or None, got {type(config).__name__}")
        self.config = config if config is not None else EngineConfig()
        self.obs_dtype = np.dtype(obs_dtype)
        if self.obs_dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"obs_dtype must be float64 or float32, got {self.obs_dtype}")
        n = self.n
        self._cfg = _pack_config(self.config)
        self._f = np.zeros((n, EK.FS.size))
        self._i = np.zeros((n, EK.IS.size), dtype=np.int64)
        self._key = np.zeros(n, dtype=np.uint64)
        self._wp = np.broadcast_to(np.eye(4), (n, 9, 4, 4)).copy()  # plan: waypoints
        self._twists = np.zeros((n, 8, 6))  # plan: segment twists
        # each lane's ring of its last latency + 1 camera frames (cube, goal: 9 entries each); None
        # compiles step_span without the camera and grasp-slip passes (benchmarks/ab_cold.py)
        hard = self._cfg[EK.CFG.camera] > 0.0 or self._cfg[EK.CFG.grasp_slip] > 0.0  # the kernel's flags
        self._cam = np.zeros((n, self.config.perturbation.camera_latency + 1, 18)) if hard else None
        self._out: tuple[Any, ...] | None = None  # the buffers of step(reuse_outputs=True), made on first use
        self._action_dim = self.config.action_dim
        self._twist = self.config.control_mode == "twist"
        # step_span's twist-mode input (the speeds twist_span solves), made once; unused in speeds mode
        self._ucmd = np.zeros((n if self._twist else 1, N_CONTROLS))
        self._every_lane = np.arange(n, dtype=np.int64)  # step_span's lanes in STEP mode
        # step_span's step-only arguments in RESET / OBSERVE mode: unused, of the right dtype and ndim
        self._no_step = (np.zeros((0, self._action_dim)), self._ucmd[:0])
        self._no_step_out = _outputs(0, np.zeros)[2:]
        self._dense = self.config.reward_type == "dense"
        self.cube_initial = np.zeros((n, 3))
        self.cube_goal = np.zeros((n, 3))
        self.cube_believed = np.zeros((n, 3))
        self.goal_vec = np.zeros((n, rewards.GOAL_DIM))
        steps = np.ones((n, 8), dtype=np.int64)  # the idle plan: identity waypoints, 1-step segments
        idle = _Plans(
            np.tile([1.0, 0.0, 0.0], (n, 1)),
            np.tile([0.0, -1.0, 0.0], (n, 1)),
            np.tile([1.0, 0.0, 0.0], (n, 1)),
            np.zeros((n, N_CONFIG)),
            [perturb.EpisodeDraw(np.zeros(4), 0.0, np.zeros(3), 0)] * n,
            ReferencePlan(self._wp, self._twists, steps, np.cumsum(steps, axis=1)),
            np.ones(n, dtype=np.int64),
        )
        self._unmarked = True  # until the first step has run: then the compile stamp is written
        notice_compile(COMPILE_JOB, COMPILE_SECONDS)
        self._load(np.arange(n), idle)  # a valid state before the first reset (all at rest)
        self._observe(np.arange(n), measure=True)

    @property
    def _fs(self) -> NDArray[np.void]:
        """(N,) the float state as ``sim._kernels.FLOAT_STATE`` records (``_fs["u"]``: an (N, 9) view)."""
        return self._f.view(EK.FLOAT_STATE)[:, 0]

    @property
    def _is(self) -> NDArray[np.void]:
        """(N,) the int state as ``sim._kernels.INT_STATE`` records (views)."""
        return self._i.view(EK.INT_STATE)[:, 0]

    q_true = _view("_fs", "q_true")
    q_bel = _view("_fs", "q_bel")
    integral = _view("_fs", "integral")
    X_err = _view("_fs", "X_err")
    T_sg = _view("_fs", "T_sg")
    steps = _view("_is", "steps")
    ref_len = _view("_is", "rows")
    max_steps = _view("_is", "max_steps")
    contacts_total = _view("_is", "contacts")

    @property
    def cube(self) -> CubeState:
        """The cubes as a batched ``CubeState`` (T_sc, T_ec, drop_height views; grasped, event copies)."""
        return CubeState(
            T_sc=self._fs["T_sc"],
            grasped=self._is["grasped"] != 0,
            T_ec=self._fs["T_ec"],
            event=self._is["event"].astype(np.int8),
            drop_height=self._fs["drop"],
        )

    def reset_lanes(
        self,
        lanes: Sequence[int] | NDArray[np.integer] | NDArray[np.bool_],
        rngs: Sequence[np.random.Generator],
        options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    ) -> tuple[Array, dict[str, Any]]:
        """Start new episodes in some lanes.

        Args:
            lanes: lane indices, or an (N,) bool mask.
            rngs: one generator per reset lane, in order; each is used only here.
            options: None, one options mapping for every reset lane, or one per lane.

        Returns:
            (obs (k, OBS_DIM) of the reset lanes, info with ``cube_initial``, ``cube_goal``,
            ``cube_initial_believed`` (k, 3), ``initial_config`` (k, 12), ``reference_length``,
            ``max_episode_steps`` (k,), plus the step info keys at their reset values).

        Raises:
            TypeError: lanes that are not integers or a bool mask, rngs that are not Generators,
                or options of the wrong kind.
            ValueError: bad lanes, a generator count that does not match, or bad options.
        """
        idx = self._lane_indices(lanes)
        if not all(isinstance(r, np.random.Generator) for r in rngs):
            bad = next(r for r in rngs if not isinstance(r, np.random.Generator))
            raise TypeError(f"rngs must be numpy Generators, got {bad!r} ({type(bad).__name__})")
        if len(rngs) != len(idx):
            raise ValueError(f"need one generator per reset lane: {len(idx)} lanes, {len(rngs)} generators")
        per_lane = (
            options
            if isinstance(options, Sequence) and not isinstance(options, (str, bytes))
            else [options] * len(idx)
        )
        if len(per_lane) != len(idx):
            raise ValueError(
                f"need one options entry per reset lane: {len(idx)} lanes, {len(per_lane)} entries"
            )
        shared = len({id(r) for r in rngs}) < len(rngs)  # then draw lane after lane, in order
        step = 1 if shared else _RESET_CHUNK  # chunks bound the planning's temporaries
        for c in range(0, len(idx), step):
            self._load(
                idx[c : c + step], _sample_plans(self.config, rngs[c : c + step], per_lane[c : c + step])
            )
        obs, xerr = self._observe(idx, measure=True)
        info: dict[str, Any] = {
            "cube_initial": self.cube_initial[idx],
            "cube_goal": self.cube_goal[idx],
            "cube_initial_believed": self.cube_believed[idx],
            "initial_config": self._fs["q_true"][idx],
            "reference_length": self._is["rows"][idx],
            "max_episode_steps": self._is["max_steps"][idx],
        }
        return obs, info | _step_info(xerr, *_outputs(len(idx), np.zeros)[3:])

    def _lane_indices(self, lanes: Any) -> NDArray[np.int64]:
        a = np.asarray(lanes)
        if a.dtype == bool:
            if a.shape != (self.n,):
                raise ValueError(f"a lane mask must have shape ({self.n},), got {a.shape}")
            return np.flatnonzero(a)
        if a.size and a.dtype.kind not in "iu":
            raise TypeError(f"lanes must be integer indices or an ({self.n},) bool mask, got dtype {a.dtype}")
        a = a.astype(np.int64).reshape(-1)
        if a.size == 0 or np.any((a < 0) | (a >= self.n)) or len(np.unique(a)) != a.size:
            raise ValueError(f"lanes must be distinct indices in [0, {self.n}), got {a.tolist()}")
        return a

    def _load(self, idx: NDArray[np.int64], p: _Plans) -> None:
        """Write k lanes' episodes into the state (``_observe(..., measure=True)`` completes it)."""
        self._f[idx], self._i[idx] = 0.0, 0
        f, it = self._fs, self._is
        f["q_true"][idx] = f["q_bel"][idx] = p.config0
        f["T_sc"][idx] = _cube_frames(p.cube_initial)
        f["T_ec"][idx] = np.eye(4)
        T_sg = _cube_frames(p.cube_goal)
        f["T_sg"][idx] = T_sg
        f["goal"][idx] = p.cube_goal
        f["drop"][idx] = np.nan
        f["slip"][idx] = [d.slip for d in p.draws]
        f["beta"][idx] = [d.lag_beta for d in p.draws]
        f["dropout"][idx] = [d.dropout for d in p.draws]
        f["slip_gain"][idx] = [d.slip_gain for d in p.draws]
        f["friction"][idx] = [d.friction for d in p.draws]
        it["latency"][idx] = [d.latency for d in p.draws]
        it["rows"][idx] = 1 + p.plan.ends[:, -1]
        it["max_steps"][idx] = p.max_steps
        it["ends"][idx] = p.plan.ends
        self._key[idx] = np.array([d.noise_key for d in p.draws], dtype=np.uint64)
        self._wp[idx], self._twists[idx] = p.plan.waypoints, p.plan.twists
        self.cube_initial[idx] = p.cube_initial
        self.cube_goal[idx] = p.cube_goal
        self.cube_believed[idx] = p.cube_believed
        self.goal_vec[idx] = rewards.goal_vector(T_sg, p.cube_goal[:, 2])

    def reference(self, lane: int) -> Trajectory:
        """The whole reference lane ``lane`` tracks, ``trajectory.reference_from_task`` of its task."""
        believed = tuple(float(v) for v in self.cube_believed[lane])
        goal = tuple(float(v) for v in self.cube_goal[lane])
        return reference_from_task(Task(cube_initial=believed, cube_goal=goal))  # type: ignore[arg-type]

    def _current_rows(self) -> NDArray[np.int64]:
        return np.minimum(self.steps, self.ref_len - 1)

    def reference_now(self) -> Array:
        """(N, 4, 4) the reference pose X_d of each lane's current row."""
        out = np.empty((self.n, 4, 4))
        EK.reference_rows(
            self._wp, self._twists, self._i, self._cfg, np.arange(self.n), self._current_rows(), out
        )
        return out

    def segment_now(self) -> NDArray[np.int64]:
        """(N,) the 0-based reference segment of each lane's current row."""
        rows = self._current_rows()
        ends = self._is["ends"]
        return np.minimum((rows[:, None] > ends).sum(axis=1), 7)

    def gripper_now(self) -> Array:
        """(N,) the gripper flag of each lane's current row (0 open, 1 closed)."""
        return np.asarray(SEGMENT_GRIPPER)[self.segment_now()]

    def step(self, actions: Array, reuse_outputs: bool = False) -> StepResult:
        """Advance every lane by one 0.01 s step (see the module docstring).

        Args:
            actions: (N, action_dim) finite normalised actions; values are clipped to [-1, 1]
                (the envs check finiteness; the engine does not).
            reuse_outputs: write the result into buffers the engine keeps and reuses, valid
                until the next step (for a caller that converts them at once, as the single
                env does); by default every returned array is new.

        Returns:
            The StepResult of every lane.

        Raises:
            ValueError: ``actions`` has the wrong shape.
        """
        a = actions
        if not (type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous):
            a = np.ascontiguousarray(a, dtype=np.float64)
        n = self.n
        if a.shape != (n, self._action_dim):
            raise ValueError(f"actions must have shape ({n}, {self._action_dim}), got {a.shape}")
        if reuse_outputs and self._out is None:
            self._out = _outputs(n, np.empty, self.obs_dtype)
        out = self._out if reuse_outputs else _outputs(n, np.empty, self.obs_dtype)
        obs, xerr, terms, flags, counts, event = out
        ucmd = self._ucmd
        if self._twist:
            K.run_chunks(EK.twist_span, n, a, self._f, self._cfg, ucmd)
        state = (self._f, self._i, self._key, self._wp, self._twists, self._cfg, self._cam)
        K.run_chunks(EK.step_span, n, self._every_lane, EK.STEP, a, ucmd, *state, *out)
        if self._unmarked:
            self._unmarked = False
            mark_compiled(COMPILE_JOB)
        info = _step_info(xerr, flags, counts, event)
        if self._dense:
            for k, key in enumerate(_TERM_KEYS):
                info[key] = terms[1 + k]
        else:
            info["reward_success"] = terms[EK.T_REWARD]
        return StepResult(obs, terms[EK.T_REWARD], flags[EK.B_TERMINATED], flags[EK.B_TRUNCATED], info)

    def _observe(self, idx: NDArray[np.int64], measure: bool) -> tuple[Array, Array]:
        k = len(idx)
        obs = np.empty((k, OBS_DIM), dtype=self.obs_dtype)
        xerr = np.empty((2, k, 6))
        lanes = np.ascontiguousarray(idx, dtype=np.int64)
        state = (self._f, self._i, self._key, self._wp, self._twists, self._cfg, self._cam)
        mode = EK.RESET if measure else EK.OBSERVE
        K.run_chunks(EK.step_span, k, lanes, mode, *self._no_step, *state, obs, xerr, *self._no_step_out)
        return obs, xerr

    def observe(self, lanes: Sequence[int] | NDArray[np.integer] | NDArray[np.bool_]) -> Array:
        """(k, OBS_DIM) observations of the lanes' current state (what their last step returned).

        Raises:
            TypeError: lanes that are not integers or a bool mask.
            ValueError: lanes out of range or repeated, or a mask of the wrong shape.
        """
        return self._observe(self._lane_indices(lanes), measure=False)[0]

    def camera_truth(
        self, lanes: Sequence[int] | NDArray[np.integer] | NDArray[np.bool_] | None = None
    ) -> Array:
        """What an ideal wrist camera sees now: the observation's ``cube_p`` to ``goal_R`` entries.

        The true cube and goal relative to the TRUE gripper {e} at the current state, with no
        field of view, range, occlusion, latency or dropout (equal to rounding to the entries of
        an env without camera limits), for a privileged oracle policy.

        Args:
            lanes: lane indices or an (N,) bool mask; None: every lane.

        Returns:
            (k, 18): ``cube_p``, ``cube_R``, ``goal_p``, ``goal_R`` in {e} (m, then the x and y
            unit axes), the order of ``OBS_INDEX``.

        Raises:
            TypeError, ValueError: as ``observe``.
        """
        idx = np.arange(self.n) if lanes is None else self._lane_indices(lanes)
        T_es = se3.trans_inv(ee_pose(self._fs["q_true"][idx]), check=False)  # ee_pose is SE(3)
        out = []
        for T in (T_es @ self._fs["T_sc"][idx], T_es @ self._fs["T_sg"][idx]):
            out += [T[:, :3, 3], T[:, :3, 0], T[:, :3, 1]]
        return np.concatenate(out, axis=1)

    def achieved_goal(self) -> Array:
        """(N, 5) goal vectors of the true cube poses (``rewards.goal_vector``)."""
        T_sc = self._fs["T_sc"]
        yaw = np.asarray(rest_yaw(T_sc), dtype=np.float64).reshape(self.n)
        return rewards.goal_vector(T_sc, yaw)

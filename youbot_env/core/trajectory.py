"""Reference trajectory of the end effector for the pick-and-place task (capstone Milestone 2).

The reference is a list of poses T_se ({e} in {s}) plus a gripper flag, one row every
``dt = 0.01 / k`` seconds, built from eight segments between nine waypoints. They are numbered
1..8 below, as in the capstone; ``Trajectory.segment`` stores the 0-based index (number - 1) and
``SEGMENT_NAMES`` the names. After each: the motion, then the gripper flag of its rows.

1. ``standoff``: T_se_initial -> standoff above the cube's start, T_sc_initial T_ce_standoff; 0.
2. ``down``: -> grasp, T_sc_initial T_ce_grasp; 0.
3. ``close``: hold the grasp pose while the gripper closes; 1.
4. ``up``: -> back to the standoff above the cube's start; 1.
5. ``carry``: -> standoff above the goal, T_sc_final T_ce_standoff; 1.
6. ``down``: -> goal grasp, T_sc_final T_ce_grasp; 1.
7. ``open``: hold the goal grasp pose while the gripper opens; 0.
8. ``up``: -> back to the standoff above the goal; 0.

Duration rule (``segment_durations``). A motion segment from X_start to X_end has a path length
L (m) of the {e} origin and a rotation angle theta (rad): for a screw motion L = |v| and
theta = |omega| of the twist (omega; v) = log(X_start^-1 X_end), since the body twist is constant
along the screw; for a Cartesian motion L = |p_end - p_start| and theta is the angle of
R_start^T R_end. The time scaling s(t) peaks at ds/dt = c / T (c = 1.5 cubic, 1.875 quintic),
so the segment takes

    T = max(c * max(L / max_linear_speed, theta / max_angular_speed), min_duration),

which keeps the peak linear and angular speeds within the limits. A hold segment (3 and 7) lasts
``gripper_time``. Every duration is then rounded UP to a whole number of 0.01 s steps, so a
segment has exactly ``duration * k / 0.01`` rows.

Row layout. Row 0 is T_se_initial exactly (gripper 0, segment 0). Segment i then contributes its
rows at t = j * dt for j = 1..n_i after its start, so its last row is its end waypoint exactly and
no pose is repeated at a boundary: ``N = 1 + sum(n_i)``. The gripper column switches 0 -> 1 at the
first row of segment 3 and 1 -> 0 at the first row of segment 7, and nowhere else.

Plan and rows. ``plan_references``, batched over references, is the one planner: waypoints,
the segments' twists (``plan_twists``) and cumulative row counts. Any row is a function of that
plan, ``_kernels.reference_pose_lane``, which ``reference_trajectory`` evaluates for every row and
the engine's step kernel for the rows it needs, so both see the same poses bit for bit.

Example:
    >>> from youbot_env.core.task import Task
    >>> traj = reference_from_task(Task())
    >>> len(traj), traj.durations
    (2595, (8.37, 1.13, 0.63, 1.13, 11.79, 1.13, 0.63, 1.13))
    >>> traj.rows()[0]
    array([ 0. ,  0. ,  1. ,  0. ,  1. ,  0. , -1. ,  0. ,  0. ,  0. ,  0. ,
            0.5,  0. ])

Every public function checks its arguments once per call: poses and waypoints in SE(3) within
``validate.POSE_TOL`` = 1e-6 (``validate.transform``), arrays of real finite numbers with the
documented shapes, options as each function's Args say.

Raises (every function):
    TypeError: None, strings, bools, objects where numbers belong, a non-int ``k``, a non-string
        option, a ``task`` that is not a ``Task``.
    ValueError: the rest: a wrong shape, NaN or inf, a pose not in SE(3), an option out of range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.params import DT
from youbot_env.core.se3 import log3
from youbot_env.core.task import Task

Array = NDArray[np.float64]
Method = Literal["screw", "cartesian"]
TimeScaling = Literal["cubic", "quintic"]

SEGMENT_NAMES: tuple[str, ...] = ("standoff", "down", "close", "up", "carry", "down", "open", "up")
"""Names of the 8 segments, in order (0-based index = ``Trajectory.segment`` value)."""

HOLD_SEGMENTS: tuple[int, ...] = K.HOLD_SEGMENTS
"""0-based indices of the segments that hold the pose while the gripper closes / opens."""

SEGMENT_GRIPPER: tuple[float, ...] = (0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0)
"""Gripper flag (0 open, 1 closed) of every row of each segment."""

METHODS: tuple[str, ...] = ("screw", "cartesian")
"""Allowed ``method`` values."""

TIME_SCALING_PEAK_RATE: dict[str, float] = {"cubic": 1.5, "quintic": 1.875}
"""max ds/dt of each time scaling, times the duration T (dimensionless)."""

MIN_GRIPPER_TIME: float = 0.625
"""The gripper needs up to this long to open or close, s (capstone wiki)."""

_ROUND_DECIMALS = 6
"""Durations are rounded to this many decimals of a step before ceil, so 2.01 s is 201 steps."""


MAX_LINEAR_SPEED: float = 0.25
"""Default peak speed of the {e} origin that sizes each motion segment, m/s."""
MAX_ANGULAR_SPEED: float = 0.5
"""Default peak angular speed of {e} that sizes each motion segment, rad/s."""
MIN_DURATION: float = 1.0
"""Default shortest motion segment, s."""
GRIPPER_TIME: float = 0.63
"""Default duration of each gripper hold segment, s (the gripper needs 0.625 s)."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled end-effector reference, one row every ``dt`` seconds.

    Attributes:
        poses: (N, 4, 4) reference T_se, {e} in {s}; read-only.
        gripper: (N,) gripper flag, 0.0 open / 1.0 closed; read-only.
        segment: (N,) int, 0-based segment index (see ``SEGMENT_NAMES``) of each row; read-only.
        dt: seconds between consecutive rows, 0.01 / k.
        durations: the 8 segment durations, s, each a whole number of 0.01 s steps.
    """

    poses: Array
    gripper: Array
    segment: NDArray[np.int_]
    dt: float
    durations: tuple[float, ...]

    def __post_init__(self) -> None:
        # Own read-only copies: a caller's arrays stay writable and later edits cannot leak in.
        for name, dtype in (("poses", np.float64), ("gripper", np.float64), ("segment", np.int_)):
            a = np.array(checks.array(getattr(self, name), name, ()), dtype=dtype)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        n = self.poses.shape[0] if self.poses.ndim else 0
        if self.poses.shape != (n, 4, 4) or self.gripper.shape != (n,) or self.segment.shape != (n,):
            raise ValueError(
                "Trajectory needs poses (N, 4, 4), gripper (N,) and segment (N,), got "
                f"{self.poses.shape}, {self.gripper.shape}, {self.segment.shape}"
            )
        checks.transform(self.poses, "poses")
        checks.number(self.dt, "dt", low=0.0, open_low=True)
        for d in self.durations:
            checks.number(d, "durations", low=0.0)

    def __len__(self) -> int:
        """Number of rows N."""
        return len(self.poses)

    def rows(self) -> Array:
        """Scene 8 CSV rows: r11, r12, r13, r21, r22, r23, r31, r32, r33, px, py, pz, gripper.

        Returns:
            (N, 13) new array; the rotation row-major, then the position (m), then the gripper flag.
        """
        n = len(self)
        return np.hstack([self.poses[:, :3, :3].reshape(n, 9), self.poses[:, :3, 3], self.gripper[:, None]])


def time_scaling(t_over_T: Array, kind: TimeScaling) -> Array:
    """Rest-to-rest polynomial time scaling s(t / T) (MR ch. 9.2).

    Args:
        t_over_T: (...) normalized time t / T; values outside [0, 1] are clipped.
        kind: ``"cubic"`` (3 u^2 - 2 u^3) or ``"quintic"`` (10 u^3 - 15 u^4 + 6 u^5).

    Returns:
        (...) path parameter s in [0, 1], with s(0) = 0, s(1) = 1 and zero velocity at both ends.

    Example:
        >>> time_scaling(np.array([0.0, 0.25, 0.5, 1.0]), "cubic")
        array([0.     , 0.15625, 0.5    , 1.     ])
    """
    checks.choice(kind, "time_scaling", tuple(TIME_SCALING_PEAK_RATE))
    u = checks.array(t_over_T, "t_over_T", ())
    flat = np.array(u.reshape(-1), order="C")
    out = np.empty_like(flat)
    K.time_scaling_all(flat, int(kind == "quintic"), out)  # the reference rows' s(u)
    return out.reshape(u.shape)


def segment_waypoints(
    T_se_initial: Array, T_sc_initial: Array, T_sc_final: Array, T_ce_grasp: Array, T_ce_standoff: Array
) -> Array:
    """The nine waypoints bounding the eight segments, of one reference or a batch.

    Args:
        T_se_initial: (..., 4, 4) first pose of {e} in {s}.
        T_sc_initial: (..., 4, 4) cube start frame {c} in {s}.
        T_sc_final: (..., 4, 4) cube goal frame in {s}.
        T_ce_grasp: (..., 4, 4) {e} in {c} at the grasp.
        T_ce_standoff: (..., 4, 4) {e} in {c} at the standoff.
        The leading axes broadcast against each other.

    Returns:
        (..., 9, 4, 4) poses in {s}; segment i runs from waypoint i to waypoint i + 1.
    """
    batch = max(np.ndim(T) for T in (T_se_initial, T_sc_initial, T_sc_final, T_ce_grasp, T_ce_standoff)) > 2
    T_se0 = checks.transform(T_se_initial, "T_se_initial", batch=batch)
    T_sc0 = checks.transform(T_sc_initial, "T_sc_initial", batch=batch)
    T_sc1 = checks.transform(T_sc_final, "T_sc_final", batch=batch)
    grasp = checks.transform(T_ce_grasp, "T_ce_grasp", batch=batch)
    standoff = checks.transform(T_ce_standoff, "T_ce_standoff", batch=batch)
    start_standoff, start_grasp = T_sc0 @ standoff, T_sc0 @ grasp
    goal_standoff, goal_grasp = T_sc1 @ standoff, T_sc1 @ grasp
    chain = [T_se0, start_standoff, start_grasp, start_grasp, start_standoff]
    chain += [goal_standoff, goal_grasp, goal_grasp, goal_standoff]
    return np.stack(np.broadcast_arrays(*chain), axis=-3)


def _steps(duration: float) -> int:
    """Whole 0.01 s steps covering ``duration`` (s), rounding up."""
    return math.ceil(round(duration / DT, _ROUND_DECIMALS))


class ReferencePlan(NamedTuple):
    """The plans of L references: all ``_kernels.reference_pose_lane`` needs to evaluate any row.

    Attributes:
        waypoints: (L, 9, 4, 4) poses in {s} (``segment_waypoints``).
        twists: (L, 8, 6) the segments' twists (``plan_twists``).
        steps: (L, 8) int64, whole 0.01 s steps of each segment (the duration rule, rounded up).
        ends: (L, 8) int64, the row of each segment's last row: ``cumsum(steps * k)``; a reference
            has ``1 + ends[:, -1]`` rows.
    """

    waypoints: Array
    twists: Array
    steps: NDArray[np.int64]
    ends: NDArray[np.int64]


def plan_references(
    waypoints: Array,
    *,
    k: int = 1,
    method: Method = "screw",
    time_scaling: TimeScaling = "quintic",
    max_linear_speed: float = MAX_LINEAR_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
    gripper_time: float = GRIPPER_TIME,
) -> ReferencePlan:
    """Plan L references at once: their twists and segment row counts by the duration rule.

    Args:
        waypoints: (L, 9, 4, 4) poses of {e} in {s}, as ``segment_waypoints`` returns them.
        k: reference rows per 0.01 s, an int >= 1; rows are ``dt = 0.01 / k`` s apart.
        method: ``"screw"`` (MR ScrewTrajectory) or ``"cartesian"`` (MR CartesianTrajectory).
        time_scaling: ``"cubic"`` or ``"quintic"`` (``time_scaling``).
        max_linear_speed: peak speed of the {e} origin, m/s, > 0.
        max_angular_speed: peak angular speed of {e}, rad/s, > 0.
        min_duration: shortest motion segment, s, > 0.
        gripper_time: duration of each hold segment, s, >= MIN_GRIPPER_TIME = 0.625.

    Returns:
        The plans; lane i's is the one ``reference_trajectory`` computes of waypoints[i].
    """
    k = checks.integer(k, "k", low=1)
    checks.choice(method, "method", METHODS)
    checks.choice(time_scaling, "time_scaling", tuple(TIME_SCALING_PEAK_RATE))
    v_max = checks.number(max_linear_speed, "max_linear_speed", low=0.0, open_low=True)
    w_max = checks.number(max_angular_speed, "max_angular_speed", low=0.0, open_low=True)
    t_min = checks.number(min_duration, "min_duration", low=0.0, open_low=True)
    t_grip = checks.number(gripper_time, "gripper_time", low=0.0, open_low=True)
    if t_grip < MIN_GRIPPER_TIME:
        raise ValueError(
            f"gripper_time must be >= {MIN_GRIPPER_TIME} s (the gripper needs that long to open or "
            f"close), got {gripper_time!r}"
        )
    W = checks.transform(waypoints, "waypoints")
    if W.ndim != 4 or W.shape[1:] != (len(SEGMENT_NAMES) + 1, 4, 4):
        raise ValueError(f"waypoints must have shape (L, 9, 4, 4), got {W.shape}")
    V = _plan_twists(W, "screw")
    angle = np.linalg.norm(V[..., :3], axis=-1)
    if method == "screw":
        length = np.linalg.norm(V[..., 3:], axis=-1)  # |v_b| = speed of the {e} origin per unit s
    else:
        length = np.linalg.norm(W[:, 1:, :3, 3] - W[:, :-1, :3, 3], axis=-1)
    rate = TIME_SCALING_PEAK_RATE[time_scaling]
    T = np.maximum(rate * np.maximum(length / v_max, angle / w_max), t_min)
    steps = np.array([[_steps(t) for t in row] for row in T.tolist()], dtype=np.int64).reshape(T.shape)
    steps[:, list(HOLD_SEGMENTS)] = _steps(t_grip)
    twists = V if method == "screw" else _plan_twists(W, method)
    return ReferencePlan(W, twists, steps, np.cumsum(steps * k, axis=1))


def segment_durations(
    waypoints: Array,
    *,
    method: Method = "screw",
    time_scaling: TimeScaling = "quintic",
    max_linear_speed: float = MAX_LINEAR_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
    gripper_time: float = GRIPPER_TIME,
) -> tuple[float, ...]:
    """Durations of the eight segments by the module's duration rule.

    Args:
        waypoints: (9, 4, 4) poses of {e} in {s}, see ``segment_waypoints``.
        method: ``"screw"`` (MR ScrewTrajectory) or ``"cartesian"`` (MR CartesianTrajectory).
        time_scaling: ``"cubic"`` or ``"quintic"`` (``time_scaling``).
        max_linear_speed: peak speed of the {e} origin, m/s, > 0.
        max_angular_speed: peak angular speed of {e}, rad/s, > 0.
        min_duration: shortest motion segment, s, > 0.
        gripper_time: duration of each hold segment, s, >= MIN_GRIPPER_TIME = 0.625.

    Returns:
        Eight durations, s, each a multiple of 0.01 s.
    """
    W = checks.transform(waypoints, "waypoints")
    if W.shape != (len(SEGMENT_NAMES) + 1, 4, 4):
        raise ValueError(f"waypoints must have shape (9, 4, 4), got {W.shape}")
    plan = plan_references(
        W[None],
        method=method,
        time_scaling=time_scaling,
        max_linear_speed=max_linear_speed,
        max_angular_speed=max_angular_speed,
        min_duration=min_duration,
        gripper_time=gripper_time,
    )
    return tuple(round(int(n) * DT, 2) for n in plan.steps[0])


def screw_twists(waypoints: Array) -> Array:
    """Body twists of the screw motions between consecutive waypoints: log6(W_i^-1 W_(i+1)).

    Args:
        waypoints: (..., k, 4, 4) poses in {s} in SE(3) (within 1e-6), k >= 2 (9 for a reference).

    Returns:
        (..., k - 1, 6) twists (omega rad; v m) per unit path parameter s, in {e} at the segment
        start; ``se3.log6(se3.trans_inv(W_i) @ W_(i+1))`` bit for bit (``_kernels.screw_twists_all``).
    """
    return plan_twists(waypoints, "screw")


def plan_twists(waypoints: Array, method: str) -> Array:
    """The (8, 6) ``twists`` argument of ``_kernels.reference_pose_lane``, of one reference or a batch.

    Args:
        waypoints: (..., k, 4, 4) poses in {s} in SE(3) (within 1e-6), k >= 2 (9 for a reference).
        method: ``"screw"`` (body twists, ``screw_twists``) or ``"cartesian"`` (the rotation
            vectors log3(R_i^T R_(i+1)) in [:3], zeros in [3:]).

    Returns:
        (..., k - 1, 6) float64, C-contiguous.
    """
    checks.choice(method, "method", METHODS)
    W = checks.transform(waypoints, "waypoints")
    if W.ndim < 3 or W.shape[-3] < 2:
        raise ValueError(f"waypoints must have shape (..., k, 4, 4) with k >= 2, got {W.shape}")
    return _plan_twists(W, method)


def _plan_twists(W: Array, method: str) -> Array:
    """``plan_twists`` of checked (float64) waypoints ``W`` and method."""
    chains = np.array(W.reshape((-1, *W.shape[-3:])), order="C")
    out = np.zeros((len(chains), W.shape[-3] - 1, 6))
    if method == "screw":
        K.screw_twists_all(chains, out)
    else:
        for c, w in enumerate(chains):
            for i in range(len(w) - 1):
                out[c, i, :3] = log3(w[i, :3, :3].T @ w[i + 1, :3, :3], check=False)
    return out.reshape((*W.shape[:-3], W.shape[-3] - 1, 6))


def reference_trajectory(
    T_se_initial: Array,
    T_sc_initial: Array,
    T_sc_final: Array,
    T_ce_grasp: Array,
    T_ce_standoff: Array,
    *,
    k: int = 1,
    method: Method = "screw",
    time_scaling: TimeScaling = "quintic",
    max_linear_speed: float = MAX_LINEAR_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
    gripper_time: float = GRIPPER_TIME,
) -> Trajectory:
    """Generate the eight-segment pick-and-place reference (capstone Milestone 2).

    Args:
        T_se_initial: (4, 4) first reference pose, {e} in {s}; it is row 0 exactly.
        T_sc_initial: (4, 4) cube start frame {c} in {s}.
        T_sc_final: (4, 4) cube goal frame in {s}.
        T_ce_grasp: (4, 4) {e} in {c} at the grasp.
        T_ce_standoff: (4, 4) {e} in {c} at the standoff above the grasp.
        k: reference rows per 0.01 s, an int >= 1; rows are ``dt = 0.01 / k`` s apart.
        method: ``"screw"`` (MR ScrewTrajectory) or ``"cartesian"`` (MR CartesianTrajectory).
        time_scaling: ``"cubic"`` or ``"quintic"`` (``time_scaling``).
        max_linear_speed: peak speed of the {e} origin, m/s, > 0.
        max_angular_speed: peak angular speed of {e}, rad/s, > 0.
        min_duration: shortest motion segment, s, > 0.
        gripper_time: duration of each hold segment, s, >= MIN_GRIPPER_TIME = 0.625.

    Returns:
        The trajectory: ``N = 1 + sum(durations) * k / 0.01`` rows, the last one the standoff above
        the goal, exactly.
    """
    k = checks.integer(k, "k", low=1)
    W = segment_waypoints(T_se_initial, T_sc_initial, T_sc_final, T_ce_grasp, T_ce_standoff)
    if W.shape != (len(SEGMENT_NAMES) + 1, 4, 4):
        raise ValueError(
            f"reference_trajectory plans one reference: each pose must be (4, 4), got {W.shape[:-3]} of them"
        )
    plan = plan_references(
        W[None],
        k=k,
        method=method,
        time_scaling=time_scaling,
        max_linear_speed=max_linear_speed,
        max_angular_speed=max_angular_speed,
        min_duration=min_duration,
        gripper_time=gripper_time,
    )
    ends = plan.ends[0]
    poses = np.empty((1 + int(ends[-1]), 4, 4))
    K.reference_rows_all(
        W, plan.twists[0], ends, int(method == "cartesian"), int(time_scaling == "quintic"), poses
    )
    n = np.diff(ends, prepend=0)  # rows per segment
    segment = np.concatenate([np.zeros(1, dtype=np.int_), np.repeat(np.arange(len(n)), n)])
    return Trajectory(
        poses=poses,
        gripper=np.asarray(SEGMENT_GRIPPER)[segment],
        segment=segment,
        dt=DT / k,
        durations=tuple(round(int(n) * DT, 2) for n in plan.steps[0]),
    )


def reference_from_task(task: Task, **kwargs: Any) -> Trajectory:
    """``reference_trajectory`` for a ``Task``'s initial pose, cube poses and grasp frames.

    Args:
        task: the pick-and-place task.
        **kwargs: keyword options of ``reference_trajectory`` (k, method, time_scaling, ...).

    Returns:
        The reference trajectory.
    """
    checks.instance(task, "task", Task)
    poses = (task.T_se_initial, task.T_sc_initial, task.T_sc_final, task.T_ce_grasp, task.T_ce_standoff)
    return reference_trajectory(*poses, **kwargs)

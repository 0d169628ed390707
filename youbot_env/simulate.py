"""The capstone loop: reference trajectory, FF+PI control, NextState, cube verdict.

``control_step`` is the one place the PI policy is computed: the CLI's ``youbot run``, the
Gymnasium env's default policy and the agents all call it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _kernels as K
from . import checks
from .control import (
    IMPROVED,
    JOINT_LIMIT_METHODS,
    MAX_PASSES,
    PINV_RCOND,
    PLAIN,
    ControlOutput,
    JointLimitMethod,
    Solver,
    _gain,
    _settings,
    gain_matrix,
    pi_step,
)
from .cube import RolloutVerdict, replay
from .kinematics import _geo, ee_pose
from .params import DT, GEOMETRY, JOINT_LIMITS, N_CONFIG, SPEED_LIMIT, JointLimits
from .se3 import log6
from .task import Task
from .trajectory import Trajectory, reference_from_task

Array = NDArray[np.float64]

INTEGRAL_LIMIT: float = 0.1
"""Default anti-windup clip of each X_err integral component (rad s, m s).

While a joint sits blocked at a bound the error cannot be removed and a plain integral winds
up; once free, the stored integral then drives an overshoot that takes seconds to unwind. 0.1
caps Ki * integral at 0.02 for the ``best`` gains and still lets ``overshoot``'s Ki = 6 swing.
"""


@dataclass(frozen=True)
class Controller:
    """Feedforward + PI controller settings.

    Attributes:
        Kp: (6, 6) proportional gain, 1/s (build from scalars with ``Controller.from_gains``).
        Ki: (6, 6) integral gain, 1/s^2.
        method: joint-limit method, ``"directional"`` (default), ``"seed"`` or ``"none"``.
        limits: arm joint bounds used by ``method``, rad.
        speed_limit: elementwise wheel/joint speed bound applied by NextState, rad/s.
        rcond: relative pseudo-inverse cut-off for the J_e solve.
        solver: ``control.IMPROVED`` (weighted pinv, posture pull, speed scaling; the default) or
            ``control.PLAIN`` (the capstone's plain pinv).
        integral_limit: anti-windup clip of each integral component (rad s, m s); inf: off.
    """

    Kp: Array = field(default_factory=lambda: gain_matrix(2.0, "Kp"))
    Ki: Array = field(default_factory=lambda: gain_matrix(0.0, "Ki"))
    method: JointLimitMethod = "directional"
    limits: JointLimits = JOINT_LIMITS
    speed_limit: float | Array = SPEED_LIMIT
    rcond: float = PINV_RCOND
    solver: Solver = IMPROVED
    integral_limit: float = INTEGRAL_LIMIT

    def __post_init__(self) -> None:
        object.__setattr__(self, "Kp", gain_matrix(self.Kp, "Kp"))
        object.__setattr__(self, "Ki", gain_matrix(self.Ki, "Ki"))
        if self.method not in JOINT_LIMIT_METHODS:
            raise ValueError(f"method must be one of {JOINT_LIMIT_METHODS}, got {self.method!r}")
        object.__setattr__(self, "speed_limit", checks.speed_bound(self.speed_limit))
        rcond = checks.positive(self.rcond, "rcond")
        if rcond >= 1.0:
            raise ValueError(f"rcond must lie in (0, 1), got {rcond}")
        if not (self.integral_limit > 0):  # inf allowed
            raise ValueError(f"integral_limit must be > 0 (inf: off), got {self.integral_limit!r}")

    @classmethod
    def from_gains(cls, kp: Any, ki: Any, **kwargs: Any) -> Controller:
        """Build from scalar / 6-value / 6x6 gains (see ``control.gain_matrix``)."""
        return cls(Kp=gain_matrix(kp, "Kp"), Ki=gain_matrix(ki, "Ki"), **kwargs)

    @classmethod
    def capstone(cls, kp: Any, ki: Any, method: JointLimitMethod = "seed", **kwargs: Any) -> Controller:
        """The capstone report's controller in full: plain pinv, no posture term, no anti-windup.

        With ``method="seed"`` this is the method whose arm locks at high gains.
        """
        kwargs.setdefault("solver", PLAIN)
        kwargs.setdefault("integral_limit", np.inf)
        return cls.from_gains(kp, ki, method=method, **kwargs)

    def settings(self, dt: float) -> Array:
        """(``_kernels.S_SIZE``,) the kernels' packed settings for control period ``dt`` (s)."""
        return _settings(
            self.limits,
            self.speed_limit,
            dt,
            self.method,
            self.rcond,
            MAX_PASSES,
            self.solver,
            self.integral_limit,
        )


@dataclass(frozen=True)
class StepResult:
    """One control step.

    Attributes:
        controls: (..., 9) wheel then joint speeds, rad/s, before NextState's speed limit.
        control: the ControlOutput (V, X_err, integral, V_d).
        blocked: (..., 5) bool, joints whose J_e column was zeroed this step.
    """

    controls: Array
    control: ControlOutput
    blocked: NDArray[np.bool_]


def control_step(
    config: Array,
    integral: Array,
    X_d: Array,
    X_d_next: Array,
    dt: float,
    controller: Controller,
    locked: NDArray[np.bool_] | None = None,
) -> StepResult:
    """FF+PI control of one step: X and J_e from ``config``, twist, speeds with joint limits.

    Args:
        config: (..., 12) current configuration.
        integral: (..., 6) running integral of X_err.
        X_d: (..., 4, 4) reference pose now; X_d_next: the next one, ``dt`` later.
        X_d_next: (..., 4, 4) reference pose at t + dt.
        dt: control period, s.
        controller: gains and joint-limit settings.
        locked: (..., 5) the previous step's ``blocked`` (used by the seed method only, whose
            zeroed columns stay zeroed).

    Returns:
        StepResult with the speeds (..., 9), the ControlOutput and the blocked-joint mask.
    """
    step = pi_step(
        config,
        integral,
        X_d,
        X_d_next,
        dt,
        controller.Kp,
        controller.Ki,
        limits=controller.limits,
        method=controller.method,
        speed_limit=controller.speed_limit,
        rcond=controller.rcond,
        solver=controller.solver,
        integral_limit=controller.integral_limit,
        locked=locked,
    )
    out = ControlOutput(V=step.V, X_err=step.X_err, integral=step.integral, V_d=step.V_d)
    return StepResult(controls=step.speeds, control=out, blocked=step.blocked)


@dataclass(frozen=True)
class Rollout:
    """A whole capstone run, sampled every 0.01 s (every k-th control step).

    Attributes:
        configs: (M, 12) robot configurations; the first is the initial one, the last a real state.
        gripper: (M,) gripper command of each row (0 open, 1 closed).
        X_err: (M - 1, 6) error twist at each sampled control step.
        blocked: (M - 1, 5) bool, joints blocked by the joint-limit method at each sampled step.
        segment: (M,) reference segment index (0..7) of each row.
        reference: the reference trajectory the run tracked.
        verdict: the cube model's grasp / place verdict.
        wall_time: seconds spent in the control loop.
    """

    configs: Array
    gripper: Array
    X_err: Array
    blocked: NDArray[np.bool_]
    segment: NDArray[np.int_]
    reference: Trajectory
    verdict: RolloutVerdict
    wall_time: float

    def scene6_rows(self) -> Array:
        """(M, 13) CoppeliaSim Scene 6 rows: configuration then gripper."""
        return np.column_stack([self.configs, self.gripper])


def run_capstone(
    task: Task, config0: Array, controller: Controller, *, k: int = 1, **trajectory_kwargs: Any
) -> Rollout:
    """Track the 8-segment reference for ``task`` from ``config0`` and judge the result.

    The whole control loop is one kernel call (``_kernels.pi_rollout``): per step the same
    ``pi_step`` lane function ``control_step`` runs, then NextState, so the numbers equal a
    Python loop of ``control_step`` and ``next_state`` bit for bit (``tests/test_kernels.py``).

    Args:
        task: cube poses and grasp frames.
        config0: (12,) initial robot configuration.
        controller: gains and joint-limit settings.
        k: control steps per 0.01 s (the reference has k rows per 0.01 s).
        **trajectory_kwargs: passed on to ``reference_trajectory`` (method, time_scaling, speeds).

    Returns:
        The Rollout, sampled every 0.01 s.
    """
    config0 = checks.as_array(config0, "config0", (N_CONFIG,), batch=False)
    traj = reference_from_task(task, k=k, **trajectory_kwargs)
    n = len(traj)
    configs = np.empty((n, N_CONFIG))
    X_err = np.empty((n - 1, 6))
    blocked = np.zeros((n - 1, 5), dtype=bool)
    settings = controller.settings(traj.dt)
    poses = np.ascontiguousarray(traj.poses)
    q0 = np.array(config0, dtype=np.float64)
    Kp, Ki, geo = _gain(controller.Kp, "Kp"), _gain(controller.Ki, "Ki"), _geo(GEOMETRY)
    start = time.perf_counter()
    K.pi_rollout(q0, poses, Kp, Ki, settings, geo, configs, X_err, blocked)
    wall = time.perf_counter() - start
    configs, gripper = configs[::k], traj.gripper[::k]
    verdict = replay(configs, gripper, task.cube_initial, task.cube_goal)
    return Rollout(configs, gripper, X_err[::k], blocked[::k], traj.segment[::k], traj, verdict, wall)


def pose_offset(config: Array, T_ref: Array) -> tuple[float, float]:
    """Rotation angle (rad) and distance (m) between ee_pose(config) and a reference pose."""
    T = ee_pose(config)
    err = np.linalg.inv(T) @ T_ref
    return float(np.linalg.norm(log6(err)[:3])), float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3]))


__all__ = ["DT", "Controller", "Rollout", "StepResult", "control_step", "pose_offset", "run_capstone"]

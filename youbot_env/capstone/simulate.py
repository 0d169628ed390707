"""The capstone loop: reference trajectory, FF+PI control (``core.control``), NextState, cube verdict."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.control import Controller, pi_rollout
from youbot_env.core.cube import RolloutVerdict, replay
from youbot_env.core.kinematics import ee_pose
from youbot_env.core.params import DT, N_CONFIG
from youbot_env.core.se3 import log6
from youbot_env.core.task import Task
from youbot_env.core.trajectory import Trajectory, reference_from_task

Array = NDArray[np.float64]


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
        wall_time: seconds in the control loop (the kernel call, without numba's compile or load).
    """

    configs: Array
    gripper: Array
    X_err: Array
    blocked: NDArray[np.bool_]
    segment: NDArray[np.int_]
    reference: Trajectory
    verdict: RolloutVerdict
    wall_time: float


def run_capstone(
    task: Task, config0: Array, controller: Controller, *, k: int = 1, **trajectory_kwargs: Any
) -> Rollout:
    """Track the 8-segment reference for ``task`` from ``config0`` and judge the result.

    The control loop is one kernel call (``control.pi_rollout``), bit for bit a Python loop of
    ``control_step`` and ``next_state``.

    Args:
        task: cube poses and grasp frames.
        config0: (12,) initial robot configuration.
        controller: gains and joint-limit settings.
        k: control steps per 0.01 s (the reference has k rows per 0.01 s).
        **trajectory_kwargs: passed on to ``reference_trajectory`` (method, time_scaling, speeds).

    Returns:
        The Rollout, sampled every 0.01 s.

    Raises:
        TypeError: ``task`` is not a Task or ``controller`` not a Controller.
        ValueError: ``config0`` is not 12 finite numbers, a bad ``k`` or trajectory option, or the
            loop diverged (a configuration became inf or NaN: gains far too large).
    """
    if not isinstance(task, Task):
        raise TypeError(f"task must be a Task, got {task!r} ({type(task).__name__})")
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a Controller, got {type(controller).__name__}")
    config0 = checks.as_array(config0, "config0", (N_CONFIG,), batch=False)
    traj = reference_from_task(task, k=k, **trajectory_kwargs)
    # One step first, so the timed call below neither compiles nor loads the kernel (first call).
    pi_rollout(config0, traj.poses[:2], controller, traj.dt)
    start = time.perf_counter()
    configs, X_err, blocked, _ = pi_rollout(config0, traj.poses, controller, traj.dt)
    wall = time.perf_counter() - start
    bad = np.flatnonzero(~np.isfinite(configs).all(axis=1))
    if bad.size:
        raise ValueError(
            f"the control loop diverged: configuration {int(bad[0])} of {len(traj)} is not finite "
            "(Kp or Ki too large?)"
        )
    configs, gripper = configs[::k], traj.gripper[::k]
    verdict = replay(configs, gripper, task.cube_initial, task.cube_goal)
    return Rollout(configs, gripper, X_err[::k], blocked[::k], traj.segment[::k], traj, verdict, wall)


def pose_offset(config: Array, T_ref: Array) -> tuple[float, float]:
    """Rotation angle (rad) and distance (m) between ee_pose(config) and a reference pose.

    Args:
        config: (12,) robot configuration.
        T_ref: (4, 4) reference pose of {e} in {s}, in SE(3).

    Raises:
        ValueError: ``config`` is not 12 finite numbers or ``T_ref`` is not in SE(3).
    """
    T_ref = checks.transform(T_ref, "T_ref", batch=False)
    T = ee_pose(checks.as_array(config, "config", (N_CONFIG,), batch=False))
    err = np.linalg.inv(T) @ T_ref
    return float(np.linalg.norm(log6(err)[:3])), float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3]))


# Controller is re-exported: it lives in core.control.
__all__ = ["DT", "Controller", "Rollout", "pose_offset", "run_capstone"]

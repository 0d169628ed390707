"""A typical modern_robotics capstone solution of the ``best`` case, as one standalone script.

This is the baseline ``bench_capstone.py`` times as a whole process, the way public capstone
solutions are written: import numpy and modern_robotics, build the 8-segment reference segment by
segment with ``mr.ScrewTrajectory``, run the feedforward + PI loop one step at a time with
``FKinBody`` / ``JacobianBody`` / ``MatrixLog6`` / ``Adjoint`` / ``np.linalg.pinv`` / NextState
(``tests/oracle.py``, the package's mr-based test oracle), then write the Scene 8 reference,
the Scene 6 configurations and the X_err log with ``np.savetxt``.

It runs the same task as ``youbot run best``: the same initial configuration, cube poses, grasp
frames, gains (Kp = 4, Ki = 0.2), speed limit and segment durations (the duration rule of
``youbot_env.core.trajectory``, written out here with mr calls), so both runs have 2594 control steps.
Like most public solutions it applies no joint limits and solves with the plain pseudo-inverse.
It uses only numpy, modern_robotics, the package's constants (params, cases) and
``tests/oracle.py``. Importing those constants imports ``youbot_env``, which registers the
Gymnasium ids and so imports gymnasium and numba: 0.5-0.7 s of this baseline's start-up at load 2
(measured after numpy and modern_robotics), which its time includes.

Usage: ``python benchmarks/mr_solution.py [--out DIR]``; prints the steps, the final |X_err| and
the seconds spent.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import modern_robotics as mr
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the oracle lives with the tests
from oracle import mr_control_step

from youbot_env.core.cases import CASES, INITIAL_CONFIG
from youbot_env.core.params import (
    CUBE_SIDE,
    DT,
    GRASP_PITCH,
    SPEED_LIMIT,
    STANDOFF_HEIGHT,
    T_SE_INITIAL_REFERENCE,
)

MAX_LINEAR_SPEED = 0.25  # m/s, as the package's reference_trajectory default
MAX_ANGULAR_SPEED = 0.5  # rad/s
MIN_DURATION = 1.0  # s
GRIPPER_TIME = 0.63  # s
QUINTIC_PEAK = 1.875  # max ds/dt of the quintic time scaling, times T


def cube_frame(x: float, y: float, theta: float) -> np.ndarray:
    """(4, 4) T_sc of a cube resting on the floor at (x, y) with yaw theta."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, CUBE_SIDE / 2], [0, 0, 0, 1]], dtype=float)


def grasp_frames() -> tuple[np.ndarray, np.ndarray]:
    """(T_ce_grasp, T_ce_standoff), each (4, 4): {e} pitched GRASP_PITCH about the cube's y axis."""
    c, s = math.cos(GRASP_PITCH), math.sin(GRASP_PITCH)
    grasp = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]], dtype=float)
    standoff = grasp.copy()
    standoff[2, 3] = STANDOFF_HEIGHT
    return grasp, standoff


def segment_time(X_start: np.ndarray, X_end: np.ndarray) -> float:
    """Duration of a screw motion, s: peak speeds within the limits, whole 0.01 s steps."""
    V = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(X_start) @ X_end))
    T = max(QUINTIC_PEAK * max(np.linalg.norm(V[3:]) / MAX_LINEAR_SPEED,
                               np.linalg.norm(V[:3]) / MAX_ANGULAR_SPEED), MIN_DURATION)  # fmt: skip
    return math.ceil(round(T / DT, 6)) * DT


def trajectory_generator(
    T_se_initial: np.ndarray, T_sc_initial: np.ndarray, T_sc_final: np.ndarray,
    T_ce_grasp: np.ndarray, T_ce_standoff: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Milestone 2: the 8-segment reference as (N, 13) Scene 8 rows (r11..r33, p, gripper)."""
    start_standoff, start_grasp = T_sc_initial @ T_ce_standoff, T_sc_initial @ T_ce_grasp
    goal_standoff, goal_grasp = T_sc_final @ T_ce_standoff, T_sc_final @ T_ce_grasp
    segments = [  # (from, to, gripper, hold)
        (T_se_initial, start_standoff, 0, False),
        (start_standoff, start_grasp, 0, False),
        (start_grasp, start_grasp, 1, True),
        (start_grasp, start_standoff, 1, False),
        (start_standoff, goal_standoff, 1, False),
        (goal_standoff, goal_grasp, 1, False),
        (goal_grasp, goal_grasp, 0, True),
        (goal_grasp, goal_standoff, 0, False),
    ]
    rows = [np.r_[T_se_initial[:3, :3].ravel(), T_se_initial[:3, 3], 0.0]]
    for X_start, X_end, gripper, hold in segments:
        Tf = GRIPPER_TIME if hold else segment_time(X_start, X_end)
        n = round(Tf / DT)
        poses = mr.ScrewTrajectory(X_start, X_end, Tf, n + 1, 5)[1:]  # the first is the last row
        for T in poses:
            rows.append(np.r_[T[:3, :3].ravel(), T[:3, 3], gripper])
    return np.array(rows)


def row_to_pose(row: np.ndarray) -> np.ndarray:
    """(4, 4) T_se of a Scene 8 row."""
    T = np.eye(4)
    T[:3, :3] = row[:9].reshape(3, 3)
    T[:3, 3] = row[9:12]
    return T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs_mr"))
    args = parser.parse_args()
    start = time.perf_counter()
    case = CASES["best"]
    grasp, standoff = grasp_frames()
    reference = trajectory_generator(
        np.array(T_SE_INITIAL_REFERENCE), cube_frame(*case.cube_initial), cube_frame(*case.cube_goal),
        grasp, standoff,
    )  # fmt: skip
    Kp, Ki = case.kp * np.eye(6), case.ki * np.eye(6)
    config, integral = INITIAL_CONFIG.copy(), np.zeros(6)
    configs, xerrs = [np.r_[config, reference[0, 12]]], []
    for i in range(len(reference) - 1):
        X_d, X_d_next = row_to_pose(reference[i]), row_to_pose(reference[i + 1])
        config, X_err, integral = mr_control_step(config, X_d, X_d_next, Kp, Ki, integral, DT, SPEED_LIMIT)
        configs.append(np.r_[config, reference[i + 1, 12]])
        xerrs.append(X_err)
    args.out.mkdir(parents=True, exist_ok=True)
    np.savetxt(args.out / "reference_best.csv", reference, delimiter=",")
    np.savetxt(args.out / "robot_config_best.csv", np.array(configs), delimiter=",")
    np.savetxt(args.out / "xerr_best.csv", np.array(xerrs), delimiter=",")
    print(
        f"mr solution: {len(xerrs)} steps, final |Xerr| {np.linalg.norm(xerrs[-1]):.2e}, "
        f"{time.perf_counter() - start:.2f} s; files in {args.out}"
    )


if __name__ == "__main__":
    main()

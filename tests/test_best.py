"""The ``best`` case converges once and stays converged; why the screw reference could not.

Criterion (issue 13): after X_err first falls below 1 cm and 1 deg it stays below 2 cm and
2 deg to the end, from an initial error of at least 30 deg and 0.2 m, with the joint-limit table.
"""

from __future__ import annotations

import numpy as np
import pytest

from youbot_env.capstone.simulate import Rollout, pose_offset, run_capstone
from youbot_env.core.cases import CASES, INITIAL_CONFIG, Case
from youbot_env.core.control import Controller
from youbot_env.core.params import GEOMETRY, JOINT_LIMITS
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task

BEST = CASES["best"]
TASK = Task(cube_initial=BEST.cube_initial, cube_goal=BEST.cube_goal)


def _run(method: str, controller: Controller | None = None) -> Rollout:
    controller = Controller.from_gains(BEST.kp, BEST.ki) if controller is None else controller
    return run_capstone(TASK, INITIAL_CONFIG, controller, method=method)


def _errors(r: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """(angle in deg, distance in m) of every X_err row."""
    return np.degrees(np.linalg.norm(r.X_err[:, :3], axis=1)), np.linalg.norm(r.X_err[:, 3:], axis=1)


def _first_converged(deg: np.ndarray, m: np.ndarray) -> int:
    small = (deg < 1.0) & (m < 0.01)
    assert small.any()
    return int(np.argmax(small))


@pytest.fixture(scope="module")
def best() -> Rollout:
    return _run(BEST.trajectory_method)


def test_best_converges_once_and_stays_converged(best):
    angle, dist = pose_offset(INITIAL_CONFIG, best.reference.poses[0])
    assert np.degrees(angle) >= 30.0 and dist >= 0.2
    deg, m = _errors(best)
    i = _first_converged(deg, m)
    assert i * 0.01 <= 1.0  # 0.96 s
    assert deg[i:].max() < 2.0 and m[i:].max() < 2e-2  # 0.99 deg, 0.0043 m
    assert not best.blocked.any()  # no joint ever reaches a bound
    assert best.verdict.success, best.verdict.reason


def _ceiling(pitch: np.ndarray) -> np.ndarray:
    """Highest {e} origin (m) with the gripper ``pitch`` rad below horizontal, over the joint table.

    The arm stretched upright (J3 at its upper bound) from the J2 axis, then the gripper's
    0.2176 m from the J4 axis down along the pitch.
    """
    B = GEOMETRY.B_list
    j2 = GEOMETRY.chassis_height + GEOMETRY.T_b0[2, 3] + GEOMETRY.M_0e[2, 3] + B[1, 3]
    l1, l2, l3 = B[2, 3] - B[1, 3], B[3, 3] - B[2, 3], -B[3, 3]
    reach = np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(JOINT_LIMITS.upper[2]))
    return j2 + reach - l3 * np.sin(pitch)


def _deficit(method: str) -> np.ndarray:
    """How far (m) segment 1 of ``method``'s reference lies above the arm's ceiling (< 0: in reach)."""
    traj = reference_from_task(TASK, method=method)
    P = traj.poses[traj.segment == 0]
    z = P[:, :3, 2]
    return P[:, 2, 3] - _ceiling(np.arctan2(-z[:, 2], np.hypot(z[:, 0], z[:, 1])))


def test_the_screw_reference_leaves_the_arms_reach_and_the_error_rebounds():
    gap = _deficit("screw")
    assert 0.08 < gap.max() < 0.085  # 0.082 m at t = 3.77 s
    assert np.count_nonzero(gap > 0) * 0.01 > 3.5  # out of reach from 1.77 s to 5.36 s
    assert _deficit("cartesian").max() < -0.03  # the straight line stays 0.034 m inside
    r = _run("screw")
    deg, m = _errors(r)
    i = _first_converged(deg, m)
    assert m[i:].max() > 0.08  # 0.082 m: the rebound of the screw reference
    worst = i + int(np.argmax(m[i:]))
    j3, j4 = r.configs[worst, 5:7]  # J3 stretched to its upper bound, J4 folded to its lower one
    assert j3 == pytest.approx(JOINT_LIMITS.upper[2]) and j4 == pytest.approx(JOINT_LIMITS.lower[3])


def test_the_seed_method_still_locks_on_the_best_reference():
    r = _run(BEST.trajectory_method, Controller.capstone(2.0, 6.0, method="seed"))
    assert not r.verdict.grasped and "closed on nothing" in r.verdict.reason
    first = np.argmax(r.blocked, axis=0)
    locked = [j for j in range(5) if r.blocked[:, j].any() and r.blocked[first[j] :, j].all()]
    assert locked  # J2 (from 8.36 s) and J4 (from 0.55 s)
    assert all(np.ptp(r.configs[first[j] + 1 :, 3 + j]) < 1e-9 for j in locked)


def test_a_case_names_a_known_reference_method():
    with pytest.raises(
        ValueError, match=r"trajectory_method must be one of \['screw', 'cartesian'\], got 'line'"
    ):
        Case("c", (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), 1.0, 0.0, "", "line")

"""The capstone report's joint-limit lesson, reproduced and fixed.

The ``seed`` method (plain pinv, zero the column of any joint predicted outside its bounds,
re-solve, and never free a zeroed column) locks the arm and misses the grasp; the default
(directional limits with the improved solve) completes the same task with the same gains.
"""

from __future__ import annotations

import numpy as np
import pytest

from youbot_env.capstone.simulate import run_capstone
from youbot_env.core.cases import CASES, INITIAL_CONFIG
from youbot_env.core.control import IMPROVED, PLAIN, Controller, twist_to_speeds
from youbot_env.core.kinematics import jacobian
from youbot_env.core.params import JOINT_LIMITS
from youbot_env.core.task import Task

OVERSHOOT = CASES["overshoot"]


@pytest.fixture(scope="module")
def task() -> Task:
    return Task(cube_initial=OVERSHOOT.cube_initial, cube_goal=OVERSHOOT.cube_goal)


@pytest.mark.parametrize("gains", [(OVERSHOOT.kp, OVERSHOOT.ki), (20.0, 20.0)])
def test_seed_locks_a_joint_and_misses_the_grasp(task, gains):
    r = run_capstone(task, INITIAL_CONFIG, Controller.capstone(*gains, method="seed"))
    assert not r.verdict.grasped
    assert "closed on nothing" in r.verdict.reason
    # Some joint is locked from one row to the very end: its column stays zero forever.
    first = np.argmax(r.blocked, axis=0)
    locked_forever = [j for j in range(5) if r.blocked[:, j].any() and r.blocked[first[j] :, j].all()]
    assert locked_forever, r.blocked.sum(axis=0)
    j = locked_forever[0]
    theta = r.configs[first[j] + 1 :, 3 + j]
    assert np.ptp(theta) < 1e-9  # the locked joint never moves again


@pytest.mark.parametrize("gains", [(OVERSHOOT.kp, OVERSHOOT.ki), (20.0, 20.0)])
def test_default_completes_with_the_same_gains(task, gains):
    r = run_capstone(task, INITIAL_CONFIG, Controller.from_gains(*gains))
    assert r.verdict.success, r.verdict.reason
    theta = r.configs[:, 3:8]
    assert np.all(theta >= JOINT_LIMITS.lower - 1e-9) and np.all(theta <= JOINT_LIMITS.upper + 1e-9)


def _at_upper_j3() -> np.ndarray:
    q = np.zeros(12)
    q[3:8] = (0.0, -0.5, JOINT_LIMITS.upper[2], -1.0, 0.0)
    return q


def test_seed_keeps_a_locked_column_zero_even_when_the_command_points_inside():
    q = _at_upper_j3()
    J = jacobian(q)
    inward = np.zeros(9)
    inward[6] = -1.0  # J3 moving down, back inside its range
    V = J @ inward
    locked = np.array([False, False, True, False, False])
    seed = twist_to_speeds(q, V, J, 0.01, method="seed", locked=locked, speed_limit=12.3)
    assert seed.blocked[2] and seed.speeds[6] == 0.0
    free = twist_to_speeds(q, V, J, 0.01, method="directional", speed_limit=12.3)
    assert not free.blocked[2]
    assert free.speeds[6] < -0.5  # the directional method lets it move back inside
    np.testing.assert_allclose(J @ free.speeds, V, atol=1e-9)


def test_directional_lands_exactly_on_the_bound():
    q = _at_upper_j3()
    q[5] -= 0.01  # 0.01 rad inside
    J = jacobian(q)
    outward = np.zeros(9)
    outward[6] = 5.0  # would carry J3 0.05 rad past the bound in one step
    res = twist_to_speeds(q, J @ outward, J, 0.01, method="directional", speed_limit=12.3)
    assert res.blocked[2]
    assert q[5] + res.speeds[6] * 0.01 == pytest.approx(JOINT_LIMITS.upper[2], abs=1e-12)


def test_improved_solve_realises_the_twist_and_keeps_speeds_within_limit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = np.zeros(12)
        q[3:8] = rng.uniform(JOINT_LIMITS.lower + 0.3, JOINT_LIMITS.upper - 0.3)
        J = jacobian(q)
        V = rng.normal(size=6) * 0.05
        res = twist_to_speeds(q, V, J, 0.01, solver=IMPROVED, speed_limit=12.3)
        assert np.abs(res.speeds).max() <= 12.3 + 1e-9
        if not res.blocked.any() and np.abs(res.speeds).max() < 12.3 - 1e-6:
            np.testing.assert_allclose(J @ res.speeds, V, atol=1e-8)  # posture term is in the null space
        plain = twist_to_speeds(q, V, J, 0.01, solver=PLAIN, speed_limit=12.3)
        if not plain.blocked.any():
            np.testing.assert_allclose(J @ plain.speeds, V, atol=1e-8)

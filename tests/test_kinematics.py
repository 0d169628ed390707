"""Kinematics against known numbers (capstone public vectors) and the modern_robotics oracle."""

from __future__ import annotations

import modern_robotics as mr
import numpy as np
import pytest
from oracle import (
    mr_control_step,
    mr_ee_pose,
    mr_feedback_control,
    mr_jacobian,
    mr_next_state,
)

from youbot_env.core import kinematics, se3
from youbot_env.core import validate as checks
from youbot_env.core.params import GEOMETRY, YoubotGeometry

N_RANDOM = 250
TOL = 1e-9
BIG_LIMIT = 1e9
"""A speed limit that never binds."""

MILESTONE3_CONFIG = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2, -1.6, 0.0, 0.0, 0.0, 0.0, 0.0])
MILESTONE3_XD = np.array([[0.0, 0, 1, 0.5], [0, 1, 0, 0], [-1, 0, 0, 0.5], [0, 0, 0, 1]])
MILESTONE3_XD_NEXT = np.array([[0.0, 0, 1, 0.6], [0, 1, 0, 0], [-1, 0, 0, 0.3], [0, 0, 0, 1]])
# Je at MILESTONE3_CONFIG as printed in shared/capstone.md (3 decimals), columns u1..u4, J1..J5.
MILESTONE3_JE = np.array(
    [
        [0.030, -0.030, -0.030, 0.030, -0.985, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, -1, -1, -1, 0],
        [-0.005, 0.005, 0.005, -0.005, 0.170, 0, 0, 0, 1],
        [0.002, 0.002, 0.002, 0.002, 0, -0.240, -0.214, -0.218, 0],
        [-0.024, 0.024, 0, 0, 0.221, 0, 0, 0, 0],
        [0.012, 0.012, 0.012, 0.012, 0, -0.288, -0.135, 0, 0],
    ]
)


def random_configs(rng: np.random.Generator, n: int = N_RANDOM) -> np.ndarray:
    """Configurations with phi, arm angles in [-pi, pi], x, y in [-3, 3], wheels in [-20, 20]."""
    q = np.empty((n, 12))
    q[:, 0] = rng.uniform(-np.pi, np.pi, n)
    q[:, 1:3] = rng.uniform(-3.0, 3.0, (n, 2))
    q[:, 3:8] = rng.uniform(-np.pi, np.pi, (n, 5))
    q[:, 8:12] = rng.uniform(-20.0, 20.0, (n, 4))
    return q


def random_controls(rng: np.random.Generator, n: int = N_RANDOM, scale: float = 15.0) -> np.ndarray:
    return rng.uniform(-scale, scale, (n, 9))


def run(controls: np.ndarray, steps: int = 100, dt: float = 0.01, speed_limit: float = 12.3) -> np.ndarray:
    q = np.zeros(12)
    for _ in range(steps):
        q = kinematics.next_state(q, controls, dt, speed_limit)
    return q


def wheels(*u: float) -> np.ndarray:
    return np.r_[np.asarray(u, dtype=np.float64), np.zeros(5)]


# --- Milestone 1 public vectors ------------------------------------------------------------------


def test_milestone1_forward() -> None:
    q = run(wheels(10, 10, 10, 10))
    np.testing.assert_allclose(q[:3], [0.0, 0.475, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[8:], 10.0, rtol=0, atol=1e-12)  # 10 rad/s for 1 s
    np.testing.assert_array_equal(q[3:8], 0.0)


def test_milestone1_forward_speed_limit_5() -> None:
    q = run(wheels(10, 10, 10, 10), speed_limit=5.0)
    np.testing.assert_allclose(q[:3], [0.0, 0.2375, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[8:], 5.0, rtol=0, atol=1e-12)


def test_milestone1_sideways() -> None:
    q = run(wheels(-10, 10, -10, 10))
    np.testing.assert_allclose(q[:3], [0.0, 0.0, 0.475], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[8:], [-10, 10, -10, 10], rtol=0, atol=1e-12)


def test_milestone1_turn(geometry: YoubotGeometry) -> None:
    q = run(wheels(-10, 10, 10, -10))
    assert q[0] == pytest.approx(1.234, abs=1e-3)
    exact = geometry.wheel_radius * 10.0 / (geometry.half_length + geometry.half_width)
    assert exact == pytest.approx(1.2337662337662, abs=1e-12)
    assert q[0] == pytest.approx(exact, abs=1e-9)
    np.testing.assert_allclose(q[1:3], 0.0, rtol=0, atol=1e-12)  # turning in place


def test_milestone1_batched_equals_rows() -> None:
    controls = np.stack(
        [wheels(10, 10, 10, 10), wheels(-10, 10, -10, 10), wheels(-10, 10, 10, -10), wheels(3, -7, 11, 2)]
    )
    q_batch = np.zeros((4, 12))
    q_rows = [np.zeros(12) for _ in range(4)]
    for _ in range(100):
        q_batch = kinematics.next_state(q_batch, controls, 0.01, 12.3)
        q_rows = [kinematics.next_state(q, u, 0.01, 12.3) for q, u in zip(q_rows, controls, strict=True)]
    assert q_batch.shape == (4, 12)
    np.testing.assert_allclose(q_batch, np.stack(q_rows), rtol=0, atol=1e-14)
    np.testing.assert_allclose(q_batch[:3, :3], [[0, 0.475, 0], [0, 0, 0.475], [1.2337662, 0, 0]], atol=1e-7)


def test_batched_configs_share_one_control(rng: np.random.Generator) -> None:
    q = random_configs(rng, 20)
    u = random_controls(rng, 1)[0]
    got = kinematics.next_state(q, u, 0.01, 12.3)
    np.testing.assert_allclose(got, np.stack([kinematics.next_state(x, u, 0.01, 12.3) for x in q]), atol=0)


def test_chassis_twist_and_H0(geometry: YoubotGeometry) -> None:
    np.testing.assert_allclose(
        kinematics.chassis_twist(wheels(10, 10, 10, 10)[:4]), [0, 0.475, 0], atol=1e-15
    )
    np.testing.assert_allclose(geometry.H0 @ geometry.F, np.eye(4) - 0.25 * _null_projector(), atol=1e-12)
    np.testing.assert_allclose(geometry.F @ geometry.H0, np.eye(3), atol=1e-12)


def _null_projector() -> np.ndarray:
    """4 x the projector onto the wheel-speed direction (1, 1, -1, -1) that F maps to zero."""
    n = np.array([1.0, 1.0, -1.0, -1.0])
    return np.outer(n, n)


# --- Milestone 3 public vectors ------------------------------------------------------------------


def test_milestone3_jacobian_table() -> None:
    Je = kinematics.jacobian(MILESTONE3_CONFIG)
    assert Je.shape == (6, 9)
    np.testing.assert_allclose(Je, MILESTONE3_JE, rtol=0, atol=1e-3)
    np.testing.assert_allclose(Je, mr_jacobian(MILESTONE3_CONFIG), rtol=0, atol=1e-12)


def test_milestone3_ee_pose() -> None:
    # The capstone wiki prints X rounded to 3 decimals.
    X_wiki = np.array([[0.170, 0, 0.985, 0.387], [0, 1, 0, 0], [-0.985, 0, 0.170, 0.570], [0, 0, 0, 1]])
    X = kinematics.ee_pose(MILESTONE3_CONFIG)
    np.testing.assert_allclose(X, X_wiki, rtol=0, atol=1e-3)
    np.testing.assert_allclose(X, mr_ee_pose(MILESTONE3_CONFIG), rtol=0, atol=1e-12)


def test_oracle_reproduces_milestone3() -> None:
    zero = np.zeros((6, 6))
    X = mr_ee_pose(MILESTONE3_CONFIG)
    V, Xerr, integral = mr_feedback_control(
        X, MILESTONE3_XD, MILESTONE3_XD_NEXT, zero, zero, np.zeros(6), 0.01
    )
    Vd = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(MILESTONE3_XD) @ MILESTONE3_XD_NEXT)) / 0.01
    np.testing.assert_allclose(Vd, [0, 0, 0, 20, 0, 10], atol=1e-9)
    np.testing.assert_allclose(V, [0, 0, 0, 21.409, 0, 6.455], atol=1e-3)
    np.testing.assert_allclose(Xerr, [0, 0.171, 0, 0.080, 0, 0.107], atol=1e-3)
    np.testing.assert_allclose(integral, Xerr * 0.01, atol=1e-15)
    speeds = np.linalg.pinv(mr_jacobian(MILESTONE3_CONFIG), rcond=1e-3) @ V
    np.testing.assert_allclose(speeds, [157.2, 157.2, 157.2, 157.2, 0, -652.9, 1398.6, -745.7, 0], atol=0.1)
    q_next, Xerr2, integral2 = mr_control_step(
        MILESTONE3_CONFIG, MILESTONE3_XD, MILESTONE3_XD_NEXT, zero, zero, np.zeros(6), 0.01, BIG_LIMIT
    )
    np.testing.assert_allclose(Xerr2, Xerr, atol=0)
    np.testing.assert_allclose(integral2, integral, atol=0)
    np.testing.assert_allclose(
        q_next, kinematics.next_state(MILESTONE3_CONFIG, speeds, 0.01, BIG_LIMIT), atol=1e-12
    )
    # Ki acts on the updated integral, Kp on the error.
    eye = np.eye(6)
    V_pi, _, _ = mr_feedback_control(X, MILESTONE3_XD, MILESTONE3_XD_NEXT, eye, eye, np.ones(6), 0.01)
    np.testing.assert_allclose(V_pi, V + Xerr + (np.ones(6) + Xerr * 0.01), atol=1e-12)


def test_ee_pose_home_is_M(geometry: YoubotGeometry, home_config: np.ndarray) -> None:
    T_sb = np.eye(4)
    T_sb[2, 3] = geometry.chassis_height
    expected = T_sb @ geometry.T_b0 @ geometry.M_0e
    np.testing.assert_allclose(kinematics.ee_pose(home_config), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(expected[:3, 3], [0.1992, 0.0, 0.7535], atol=1e-12)
    np.testing.assert_allclose(kinematics.arm_pose(home_config[3:8]), geometry.M_0e, atol=1e-15)
    np.testing.assert_allclose(kinematics.ee_pose(home_config[:8]), expected, atol=1e-15)  # (8,) form


# --- next_state ----------------------------------------------------------------------------------


def test_clipping_scalar_limit() -> None:
    q0 = np.arange(12, dtype=np.float64) * 0.1
    u = np.array([20.0, -20.0, 3.0, -3.0, 12.3, -12.4, 100.0, 0.0, -1e6])
    q1 = kinematics.next_state(q0, u, 0.01, 12.3)
    clipped = np.array([12.3, -12.3, 3.0, -3.0, 12.3, -12.3, 12.3, 0.0, -12.3])
    np.testing.assert_allclose(q1[3:8] - q0[3:8], clipped[4:] * 0.01, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q1[8:] - q0[8:], clipped[:4] * 0.01, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q1, kinematics.next_state(q0, clipped, 0.01, 12.3), atol=0)


def test_clipping_per_control_limit() -> None:
    q0 = np.zeros(12)
    limit = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    u = np.array([10.0, -10.0, 10.0, -10.0, 10.0, -10.0, 6.5, -7.0, 0.5])
    q1 = kinematics.next_state(q0, u, 0.1, limit)
    np.testing.assert_allclose(q1[8:], [0.1, -0.2, 0.3, -0.4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(q1[3:8], [0.5, -0.6, 0.65, -0.7, 0.05], rtol=0, atol=1e-15)
    # A list works the same as an array.
    np.testing.assert_allclose(kinematics.next_state(q0, u, 0.1, list(limit)), q1, atol=0)


def test_clipped_increments_bounded(rng: np.random.Generator) -> None:
    q0 = random_configs(rng)
    u = random_controls(rng, scale=100.0)
    limit, dt = 7.5, 0.01
    q1 = kinematics.next_state(q0, u, dt, limit)
    dtheta = q1[:, 3:] - q0[:, 3:]
    assert np.all(np.abs(dtheta) <= limit * dt * (1 + 1e-12))
    assert np.any(np.abs(dtheta) > 0.99 * limit * dt)  # the bound is actually reached


def test_zero_controls_leave_state_unchanged(rng: np.random.Generator) -> None:
    q0 = random_configs(rng)
    q1 = kinematics.next_state(q0, np.zeros(9), 0.01, 12.3)
    np.testing.assert_array_equal(q1, q0)


def test_next_state_matches_oracle(rng: np.random.Generator) -> None:
    q0 = random_configs(rng)
    u = random_controls(rng)
    limit = rng.uniform(5.0, 15.0, 9)
    got = kinematics.next_state(q0, u, 0.01, limit)
    expected = np.stack([mr_next_state(q, c, 0.01, limit) for q, c in zip(q0, u, strict=True)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    # Large steps (whole radians of chassis turn) exercise the exact-odometry terms.
    got = kinematics.next_state(q0, u, 0.5, BIG_LIMIT)
    expected = np.stack([mr_next_state(q, c, 0.5, BIG_LIMIT) for q, c in zip(q0, u, strict=True)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)


def _zero_turn_controls(rng: np.random.Generator, n: int) -> np.ndarray:
    """Wheel speeds that are forward plus sideways motion with an exactly zero chassis turn rate."""
    a = np.round(rng.uniform(-10, 10, n) * 64) / 64  # dyadic: the F row sums exactly to zero
    b = np.round(rng.uniform(-10, 10, n) * 64) / 64
    u = np.zeros((n, 9))
    u[:, :4] = np.stack([a - b, a + b, a - b, a + b], -1)
    u[:, 4:] = rng.uniform(-5, 5, (n, 5))
    return u


def test_chassis_zero_turn_branch(rng: np.random.Generator, geometry: YoubotGeometry) -> None:
    q0 = random_configs(rng, 50)
    u = _zero_turn_controls(rng, 50)
    assert np.all(u[:, :4] * 0.01 @ geometry.F[0] == 0.0)  # the oracle really takes its wz == 0 branch
    got = kinematics.next_state(q0, u, 0.01, BIG_LIMIT)
    expected = np.stack([mr_next_state(q, c, 0.01, BIG_LIMIT) for q, c in zip(q0, u, strict=True)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    np.testing.assert_array_equal(got[:, 0], q0[:, 0])  # heading untouched


@pytest.mark.parametrize("wz", [1e-12, -1e-12, 1e-9, 1e-6])
def test_chassis_tiny_turn_is_continuous(
    rng: np.random.Generator, geometry: YoubotGeometry, wz: float
) -> None:
    q0 = random_configs(rng, 50)
    u0 = _zero_turn_controls(rng, 50)
    dt = 0.01
    # Add the wheel pattern (-1, 1, 1, -1) scaled to turn the chassis by exactly wz over dt.
    turn = np.array([-1.0, 1.0, 1.0, -1.0])
    u = u0.copy()
    u[:, :4] += turn * wz / (dt * (geometry.F[0] @ turn))
    assert np.allclose(u[:, :4] * dt @ geometry.F[0], wz, rtol=1e-3, atol=0)
    got = kinematics.next_state(q0, u, dt, BIG_LIMIT)
    expected = np.stack([mr_next_state(q, c, dt, BIG_LIMIT) for q, c in zip(q0, u, strict=True)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    # Continuity across the wz == 0 branch: the step differs from the zero-turn step by O(wz).
    base = kinematics.next_state(q0, u0, dt, BIG_LIMIT)
    assert np.abs(got[:, :3] - base[:, :3]).max() < 1e3 * abs(wz) + 1e-14


def test_exact_odometry_is_not_euler(geometry: YoubotGeometry) -> None:
    # Forward plus turning wheel speeds: the chassis drives along a circular arc.
    dt = 0.5
    u = wheels(2.0, 8.0, 8.0, 2.0)
    V = geometry.F @ (u[:4] * dt)  # (wz, vx, vy) over the step
    wz, vx = V[0], V[1]
    assert V[2] == pytest.approx(0.0, abs=1e-15)
    assert wz > 0.1
    phi0 = 0.3
    q0 = np.r_[phi0, 1.0, -2.0, np.zeros(9)]
    q1 = kinematics.next_state(q0, u, dt, BIG_LIMIT)
    # Exact arc of radius vx / wz, chord rotated by phi0.
    radius = vx / wz
    d_body = np.array([radius * np.sin(wz), radius * (1.0 - np.cos(wz))])
    c, s = np.cos(phi0), np.sin(phi0)
    expected = np.array([1.0, -2.0]) + np.array([[c, -s], [s, c]]) @ d_body
    np.testing.assert_allclose(q1[1:3], expected, rtol=0, atol=1e-12)
    assert q1[0] == pytest.approx(phi0 + wz, abs=1e-15)
    # A plain Euler step moves along the initial heading instead: measurably different.
    euler = np.array([1.0 + c * vx, -2.0 + s * vx])
    assert np.linalg.norm(q1[1:3] - euler) > 1e-3
    # The exact step equals the matrix exponential of the planar body twist.
    T1 = kinematics.base_pose(q0) @ se3.exp6(np.array([0, 0, wz, vx, 0, 0]))
    np.testing.assert_allclose(kinematics.base_pose(q1), T1, atol=1e-12)


# --- fast kernels vs modern_robotics ---------------------------------------------------------------


def test_arm_pose_matches_fkinbody(rng: np.random.Generator, geometry: YoubotGeometry) -> None:
    theta = random_configs(rng)[:, 3:8]
    expected = np.stack([mr.FKinBody(geometry.M_0e, geometry.B_list.T, t) for t in theta])
    np.testing.assert_allclose(kinematics.arm_pose(theta), expected, rtol=0, atol=TOL)


def test_arm_jacobian_matches_jacobianbody(rng: np.random.Generator, geometry: YoubotGeometry) -> None:
    theta = random_configs(rng)[:, 3:8]
    expected = np.stack([mr.JacobianBody(geometry.B_list.T, t) for t in theta])
    np.testing.assert_allclose(kinematics.arm_jacobian(theta), expected, rtol=0, atol=TOL)


def test_jacobian_matches_oracle(rng: np.random.Generator) -> None:
    q = random_configs(rng)
    expected = np.stack([mr_jacobian(x) for x in q])
    np.testing.assert_allclose(kinematics.jacobian(q), expected, rtol=0, atol=TOL)


def test_ee_pose_matches_oracle(rng: np.random.Generator) -> None:
    q = random_configs(rng)
    expected = np.stack([mr_ee_pose(x) for x in q])
    np.testing.assert_allclose(kinematics.ee_pose(q), expected, rtol=0, atol=TOL)


def test_base_jacobian_ignores_chassis_pose(rng: np.random.Generator) -> None:
    q = random_configs(rng, 10)
    q2 = q.copy()
    q2[:, :3] = random_configs(rng, 10)[:, :3]
    np.testing.assert_array_equal(kinematics.jacobian(q), kinematics.jacobian(q2))


def test_kernels_accept_two_batch_dims(rng: np.random.Generator) -> None:
    q = random_configs(rng, 12).reshape(3, 4, 12)
    np.testing.assert_allclose(kinematics.ee_pose(q).reshape(12, 4, 4), kinematics.ee_pose(q.reshape(12, 12)))
    np.testing.assert_allclose(
        kinematics.jacobian(q).reshape(12, 6, 9), kinematics.jacobian(q.reshape(12, 12))
    )


# --- Je against finite differences -----------------------------------------------------------------


def test_jacobian_matches_finite_difference(rng: np.random.Generator) -> None:
    h = 1e-6
    q = random_configs(rng, 200)
    qdot = random_controls(rng, 200, scale=5.0)
    V = np.einsum("nij,nj->ni", kinematics.jacobian(q), qdot)
    X = kinematics.ee_pose(q)
    X_next = kinematics.ee_pose(kinematics.next_state(q, qdot, h, BIG_LIMIT))
    V_fd = se3.log6(se3.trans_inv(X) @ X_next) / h
    err = np.linalg.norm(V_fd - V, axis=-1) / np.linalg.norm(V, axis=-1)
    assert err.max() < 1e-5
    # The same with modern_robotics doing the log, on a few rows.
    for i in range(5):
        Vi = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(X[i]) @ X_next[i])) / h
        np.testing.assert_allclose(Vi, V[i], rtol=0, atol=1e-5 * np.linalg.norm(V[i]))


@pytest.mark.parametrize("column", range(9))
def test_each_jacobian_column_matches_finite_difference(rng: np.random.Generator, column: int) -> None:
    # One control at a time, so a swapped or sign-flipped column cannot hide behind the others.
    h = 1e-6
    q = random_configs(rng, 20)
    qdot = np.zeros((20, 9))
    qdot[:, column] = 1.0
    X = kinematics.ee_pose(q)
    V_fd = se3.log6(se3.trans_inv(X) @ kinematics.ee_pose(kinematics.next_state(q, qdot, h, BIG_LIMIT))) / h
    np.testing.assert_allclose(V_fd, kinematics.jacobian(q)[:, :, column], rtol=0, atol=1e-5)


# --- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("config", "controls", "dt", "limit", "match"),
    [
        (np.zeros(11), np.zeros(9), 0.01, 12.3, "config"),
        (np.zeros((2, 13)), np.zeros(9), 0.01, 12.3, "config"),
        (np.zeros(12), np.zeros(8), 0.01, 12.3, "controls"),
        (np.zeros(12), np.r_[np.zeros(8), np.nan], 0.01, 12.3, "controls"),
        (np.zeros(12), np.r_[np.inf, np.zeros(8)], 0.01, 12.3, "controls"),
        (np.r_[np.nan, np.zeros(11)], np.zeros(9), 0.01, 12.3, "config"),
        (np.zeros(12), np.zeros(9), 0.0, 12.3, "dt"),
        (np.zeros(12), np.zeros(9), -0.01, 12.3, "dt"),
        (np.zeros(12), np.zeros(9), np.nan, 12.3, "dt"),
        (np.zeros(12), np.zeros(9), 0.01, 0.0, "speed_limit"),
        (np.zeros(12), np.zeros(9), 0.01, -1.0, "speed_limit"),
        (np.zeros(12), np.zeros(9), 0.01, np.ones(8), "speed_limit"),
        (np.zeros(12), np.zeros(9), 0.01, np.r_[np.ones(8), 0.0], "speed_limit"),
        (np.zeros(12), np.zeros(9), 0.01, np.r_[np.ones(8), np.nan], "speed_limit"),
    ],
)
def test_next_state_rejects_bad_input(config, controls, dt, limit, match) -> None:
    with pytest.raises(ValueError, match=match):
        kinematics.next_state(config, controls, dt, limit)


def test_next_state_rejects_non_numeric() -> None:
    with pytest.raises(TypeError, match=r"config must be real numbers with shape \(\.\.\., 12\), got a list"):
        kinematics.next_state(["a"] * 12, np.zeros(9))
    with pytest.raises(TypeError, match=r"dt must be a real number in \(0, inf\), got 'fast' \(str\)"):
        kinematics.next_state(np.zeros(12), np.zeros(9), "fast")


def test_transform_check_rejects_bad_matrices() -> None:
    with pytest.raises(ValueError, match=r"X.*shape"):
        checks.transform(np.eye(3), "X")
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match=r"X.*det"):
        checks.transform(reflection, "X")
    sheared = np.eye(4)
    sheared[0, 1] = 0.1
    with pytest.raises(ValueError, match=r"X.*orthonormal"):
        checks.transform(sheared, "X")
    bad_row = np.eye(4)
    bad_row[3, 0] = 1.0
    with pytest.raises(ValueError, match=r"X.*last row"):
        checks.transform(bad_row, "X")
    with pytest.raises(ValueError, match=r"X.*finite"):
        checks.transform(np.full((4, 4), np.nan), "X")


def test_transform_check_accepts_poses(rng: np.random.Generator) -> None:
    X = kinematics.ee_pose(random_configs(rng, 10))
    np.testing.assert_array_equal(checks.transform(X, "X"), X)
    with pytest.raises(ValueError, match="X"):
        checks.transform(X, "X", batch=False)
    checks.transform(X[0], "X", batch=False)


def test_oracle_uses_package_geometry() -> None:
    # The oracle and the package share one set of numbers: nothing retyped.
    assert GEOMETRY.M_0e[2, 3] == 0.6546
    np.testing.assert_allclose(
        mr_jacobian(np.zeros(12))[:, :4], kinematics.base_jacobian(np.zeros(5)), atol=1e-15
    )

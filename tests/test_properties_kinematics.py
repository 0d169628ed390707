"""Hypothesis properties of the kinematics and SE(3) kernels."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from youbot_env.core import kinematics, se3

ANGLE = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False, allow_infinity=False)
POSITION = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
SPEED = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
DT = st.floats(1e-4, 0.1, allow_nan=False, allow_infinity=False)
LIMIT = st.floats(0.1, 30.0, allow_nan=False, allow_infinity=False)


@st.composite
def configs(draw: st.DrawFn) -> np.ndarray:
    chassis = draw(st.tuples(ANGLE, POSITION, POSITION))
    joints = draw(arrays(np.float64, 9, elements=ANGLE))
    return np.r_[chassis, joints]


CONTROLS = arrays(np.float64, 9, elements=SPEED)
# |omega| <= 1.8 * sqrt(3) ~ 3.118 stays below pi, where the log's axis is unique.
TWISTS = st.tuples(
    arrays(np.float64, 3, elements=st.floats(-1.8, 1.8, allow_nan=False)),
    arrays(np.float64, 3, elements=st.floats(-5.0, 5.0, allow_nan=False)),
).map(np.concatenate)


@settings(deadline=None, max_examples=50)
@given(q=configs())
def test_ee_pose_in_se3(q: np.ndarray) -> None:
    X = kinematics.ee_pose(q)
    R = X[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-9)
    assert abs(np.linalg.det(R) - 1.0) < 1e-9
    np.testing.assert_array_equal(X[3], [0, 0, 0, 1])


@settings(deadline=None, max_examples=50)
@given(V=TWISTS)
def test_log6_exp6_round_trip(V: np.ndarray) -> None:
    T = se3.exp6(V)
    np.testing.assert_allclose(se3.log6(T), V, rtol=0, atol=1e-9)
    np.testing.assert_allclose(se3.exp6(se3.log6(T)), T, rtol=0, atol=1e-9)


@settings(deadline=None, max_examples=50)
@given(q=configs(), dt=DT, limit=LIMIT)
def test_zero_speed_is_identity(q: np.ndarray, dt: float, limit: float) -> None:
    np.testing.assert_array_equal(kinematics.next_state(q, np.zeros(9), dt, limit), q)


@settings(deadline=None, max_examples=50)
@given(q=configs(), u=CONTROLS, dt=DT, limit=LIMIT)
def test_increments_within_limit(q: np.ndarray, u: np.ndarray, dt: float, limit: float) -> None:
    q1 = kinematics.next_state(q, u, dt, limit)
    assert np.all(np.abs(q1[3:] - q[3:]) <= limit * dt * (1 + 1e-12) + 1e-12)


@settings(deadline=None, max_examples=50)
@given(
    q=arrays(np.float64, (4, 12), elements=st.floats(-6.0, 6.0, allow_nan=False)),
    u=arrays(np.float64, (4, 9), elements=SPEED),
    dt=DT,
    limit=LIMIT,
)
def test_batched_equals_looped(q: np.ndarray, u: np.ndarray, dt: float, limit: float) -> None:
    batched = kinematics.next_state(q, u, dt, limit)
    looped = np.stack([kinematics.next_state(a, b, dt, limit) for a, b in zip(q, u, strict=True)])
    np.testing.assert_allclose(batched, looped, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        kinematics.ee_pose(q), np.stack([kinematics.ee_pose(a) for a in q]), rtol=0, atol=1e-14
    )
    np.testing.assert_allclose(
        kinematics.jacobian(q), np.stack([kinematics.jacobian(a) for a in q]), rtol=0, atol=1e-14
    )


@settings(deadline=None, max_examples=50)
@given(q=configs(), u=arrays(np.float64, 9, elements=st.floats(-5.0, 5.0, allow_nan=False)))
def test_jacobian_matches_finite_difference(q: np.ndarray, u: np.ndarray) -> None:
    h = 1e-6
    V = kinematics.jacobian(q) @ u
    X0 = kinematics.ee_pose(q)
    X1 = kinematics.ee_pose(kinematics.next_state(q, u, h, 1e9))
    V_fd = se3.log6(se3.trans_inv(X0) @ X1) / h
    assert np.linalg.norm(V_fd - V) <= 1e-5 * max(np.linalg.norm(V), 1.0)

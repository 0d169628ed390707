"""The batched SE(3) helpers against modern_robotics, its docstring examples and exact values."""

from __future__ import annotations

import modern_robotics as mr
import numpy as np
import pytest

from youbot_env.core import se3

N_RANDOM = 250
TOL = 1e-9
TOL_PI = 1e-6


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_twists(rng: np.random.Generator, n: int = N_RANDOM, max_angle: float = 3.0) -> np.ndarray:
    """Twists (omega; v) with rotation angle uniform in [0, max_angle] and |v| up to ~2."""
    axes = _unit(rng.normal(size=(n, 3)))
    angles = rng.uniform(0.0, max_angle, size=n)
    v = rng.uniform(-2.0, 2.0, size=(n, 3))
    return np.hstack([axes * angles[:, None], v])


def _random_poses(rng: np.random.Generator, n: int = N_RANDOM) -> np.ndarray:
    return np.stack([mr.MatrixExp6(mr.VecTose3(V)) for V in _random_twists(rng, n)])


def _rotation_pi(axis: np.ndarray) -> np.ndarray:
    """The exact half-turn about a unit axis, R = 2 w w^T - I (no exp rounding)."""
    return 2.0 * np.outer(axis, axis) - np.eye(3)


# --- modern_robotics docstring examples -------------------------------------------------------


def test_docstring_example_trans_inv() -> None:
    T = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]])
    expected = np.array([[1.0, 0, 0, 0], [0, 0, 1, -3], [0, -1, 0, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(se3.trans_inv(T), expected, atol=1e-15)


def test_docstring_example_adjoint() -> None:
    T = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]])
    expected = np.array(
        [
            [1.0, 0, 0, 0, 0, 0],
            [0, 0, -1, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 3, 1, 0, 0],
            [3, 0, 0, 0, 0, -1],
            [0, 0, 0, 0, 1, 0],
        ]
    )
    np.testing.assert_allclose(se3.adjoint(T), expected, atol=1e-15)


def test_docstring_example_exp6() -> None:
    V = np.array([1.57079632, 0.0, 0.0, 0.0, 2.35619449, 2.35619449])
    expected = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]])
    np.testing.assert_allclose(se3.exp6(V), expected, atol=1e-7)


def test_docstring_example_log6() -> None:
    T = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]])
    expected = np.array([1.57079633, 0, 0, 0, 2.35619449, 2.35619449])
    np.testing.assert_allclose(se3.log6(T), expected, atol=1e-8)


def test_docstring_example_log3() -> None:
    R = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(se3.log3(R), [1.20919958, 1.20919958, 1.20919958], atol=1e-8)


def test_hat3_cross_product() -> None:
    w, v = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 4.0, 0.25])
    np.testing.assert_allclose(se3.hat3(w), [[0, -3, 2], [3, 0, -1], [-2, 1, 0]], atol=0)
    np.testing.assert_allclose(se3.hat3(w) @ v, np.cross(w, v), atol=1e-15)


# --- random inputs against modern_robotics -----------------------------------------------------


def test_hat3_matches_vec_to_so3(rng: np.random.Generator) -> None:
    w = rng.normal(size=(N_RANDOM, 3))
    expected = np.stack([mr.VecToso3(x) for x in w])
    np.testing.assert_allclose(se3.hat3(w), expected, rtol=0, atol=TOL)


def test_trans_inv_matches_mr(rng: np.random.Generator) -> None:
    T = _random_poses(rng)
    expected = np.stack([mr.TransInv(x) for x in T])
    got = se3.trans_inv(T)
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    np.testing.assert_allclose(got @ T, np.broadcast_to(np.eye(4), T.shape), rtol=0, atol=TOL)


def test_adjoint_matches_mr(rng: np.random.Generator) -> None:
    T = _random_poses(rng)
    expected = np.stack([mr.Adjoint(x) for x in T])
    np.testing.assert_allclose(se3.adjoint(T), expected, rtol=0, atol=TOL)


def test_exp6_matches_mr(rng: np.random.Generator) -> None:
    V = _random_twists(rng, max_angle=6.0)
    expected = np.stack([mr.MatrixExp6(mr.VecTose3(x)) for x in V])
    np.testing.assert_allclose(se3.exp6(V), expected, rtol=0, atol=TOL)


def test_log6_matches_mr(rng: np.random.Generator) -> None:
    T = _random_poses(rng)
    expected = np.stack([mr.se3ToVec(mr.MatrixLog6(x)) for x in T])
    np.testing.assert_allclose(se3.log6(T), expected, rtol=0, atol=TOL)


def test_log6_inverts_exp6(rng: np.random.Generator) -> None:
    V = _random_twists(rng, max_angle=3.1)
    np.testing.assert_allclose(se3.log6(se3.exp6(V)), V, rtol=0, atol=TOL)


def test_single_and_batched_agree(rng: np.random.Generator) -> None:
    V = _random_twists(rng, n=7).reshape(7, 6)
    T = se3.exp6(V)
    for i in range(7):
        np.testing.assert_array_equal(se3.exp6(V[i]), T[i])
        np.testing.assert_array_equal(se3.log6(T[i]), se3.log6(T)[i])
        np.testing.assert_array_equal(se3.adjoint(T[i]), se3.adjoint(T)[i])
        np.testing.assert_array_equal(se3.trans_inv(T[i]), se3.trans_inv(T)[i])
    # Two batch dimensions.
    np.testing.assert_array_equal(se3.exp6(V.reshape(1, 7, 6))[0], T)


# --- rotation angles near 0 ----------------------------------------------------------------------


def _small_angle_exp(V: np.ndarray) -> np.ndarray:
    """e^[V] by its Taylor series to third order: exact in double precision for |w| <= 1e-5."""
    W = mr.VecToso3(V[:3])
    W2 = W @ W
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + W + W2 / 2.0 + W2 @ W / 6.0
    T[:3, 3] = (np.eye(3) + W / 2.0 + W2 / 6.0 + W2 @ W / 24.0) @ V[3:]
    return T


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-6, 1e-5])
def test_exp6_log6_small_angles(rng: np.random.Generator, angle: float) -> None:
    for _ in range(20):
        axis = _unit(rng.normal(size=3))
        V = np.r_[axis * angle, rng.uniform(-2.0, 2.0, size=3)]
        T = se3.exp6(V)
        np.testing.assert_allclose(T, _small_angle_exp(V), rtol=0, atol=TOL)
        # log6 recovers the generating twist, including its tiny rotation (no snapping to zero).
        np.testing.assert_allclose(se3.log6(T), V, rtol=0, atol=TOL)
        np.testing.assert_allclose(se3.log6(_small_angle_exp(V)), V, rtol=0, atol=TOL)


@pytest.mark.parametrize("angle", [1e-5, 1e-3])
def test_exp6_log6_small_angles_match_mr(rng: np.random.Generator, angle: float) -> None:
    # modern_robotics treats |w| < 1e-6 as zero (NearZero) and so is only an oracle above that.
    for _ in range(20):
        axis = _unit(rng.normal(size=3))
        V = np.r_[axis * angle, rng.uniform(-2.0, 2.0, size=3)]
        T = mr.MatrixExp6(mr.VecTose3(V))
        np.testing.assert_allclose(se3.exp6(V), T, rtol=0, atol=TOL)
        np.testing.assert_allclose(se3.log6(T), mr.se3ToVec(mr.MatrixLog6(T)), rtol=0, atol=TOL)


def test_log6_identity_is_pure_translation() -> None:
    T = np.eye(4)
    T[:3, 3] = (0.3, -1.2, 2.5)
    np.testing.assert_array_equal(se3.log6(T), [0, 0, 0, 0.3, -1.2, 2.5])
    np.testing.assert_array_equal(se3.exp6(np.r_[0.0, 0, 0, 0.3, -1.2, 2.5]), T)


# --- rotation angles near pi -------------------------------------------------------------------


def test_log6_near_pi_matches_mr(rng: np.random.Generator) -> None:
    # modern_robotics's arccos formula loses accuracy as theta -> pi (about 3e-2 at pi - 1e-7), so
    # it is the oracle only a little away from pi; closer in, the generating twist is the truth.
    for _ in range(50):
        axis = _unit(rng.normal(size=3))
        V = np.r_[axis * (np.pi - 1e-3), rng.uniform(-2.0, 2.0, size=3)]
        T = mr.MatrixExp6(mr.VecTose3(V))
        np.testing.assert_allclose(se3.log6(T), mr.se3ToVec(mr.MatrixLog6(T)), rtol=0, atol=TOL_PI)


@pytest.mark.parametrize("gap", [1e-7, 1e-8])
def test_log6_near_pi_recovers_twist(rng: np.random.Generator, gap: float) -> None:
    for _ in range(50):
        axis = _unit(rng.normal(size=3))
        V = np.r_[axis * (np.pi - gap), rng.uniform(-2.0, 2.0, size=3)]
        T = mr.MatrixExp6(mr.VecTose3(V))
        got = se3.log6(T)
        np.testing.assert_allclose(got, V, rtol=0, atol=TOL_PI)
        np.testing.assert_allclose(se3.exp6(got), T, rtol=0, atol=TOL_PI)


@pytest.mark.parametrize("gap", [1e-6, 1e-5, 9.99e-5])
def test_log6_near_pi_band(rng: np.random.Generator, gap: float) -> None:
    for _ in range(20):
        axis = _unit(rng.normal(size=3))
        V = np.r_[axis * (np.pi - gap), rng.uniform(-2.0, 2.0, size=3)]
        T = mr.MatrixExp6(mr.VecTose3(V))
        got = se3.log6(T)
        np.testing.assert_allclose(got, V, rtol=0, atol=TOL_PI)
        np.testing.assert_allclose(se3.exp6(got), T, rtol=0, atol=TOL_PI)


@pytest.mark.parametrize(
    "axis",
    [
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
        (-1.0, 0.0, 0.0),
        (1.0, 1.0, 0.0),
        (1.0, -1.0, 1.0),
        (0.2, -0.3, 0.9),
    ],
)
def test_log6_exactly_pi(axis: tuple[float, float, float]) -> None:
    w = _unit(np.array(axis))
    T = np.eye(4)
    T[:3, :3] = _rotation_pi(w)
    T[:3, 3] = (0.4, -0.7, 1.1)
    V = se3.log6(T)
    assert np.linalg.norm(V[:3]) == pytest.approx(np.pi, abs=TOL_PI)
    # The axis sign is ambiguous at pi, so compare the round trip, not the vector.
    np.testing.assert_allclose(se3.exp6(V), T, rtol=0, atol=TOL_PI)
    np.testing.assert_allclose(mr.MatrixExp6(mr.VecTose3(V)), T, rtol=0, atol=TOL_PI)
    assert abs(abs(V[:3] @ w) - np.pi) < TOL_PI  # parallel to the true axis


def test_log3_near_pi_batched_mixed(rng: np.random.Generator) -> None:
    # A batch mixing half-turns, near half-turns and ordinary rotations takes each branch per row.
    axes = _unit(rng.normal(size=(30, 3)))
    angles = np.r_[np.full(10, np.pi), np.full(10, np.pi - 1e-7), rng.uniform(0.0, 3.0, size=10)]
    R = np.stack([mr.MatrixExp3(mr.VecToso3(a * t)) for a, t in zip(axes, angles, strict=True)])
    R[:10] = np.stack([_rotation_pi(a) for a in axes[:10]])
    w = se3.log3(R)
    np.testing.assert_allclose(np.linalg.norm(w, axis=-1), angles, rtol=0, atol=TOL_PI)
    back = np.stack([mr.MatrixExp3(mr.VecToso3(x)) for x in w])
    np.testing.assert_allclose(back, R, rtol=0, atol=TOL_PI)
    np.testing.assert_allclose(w[10:], axes[10:] * angles[10:, None], rtol=0, atol=TOL_PI)

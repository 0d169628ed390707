"""The numba kernels: pinv against numpy, pi_step batching, joint-limit methods on crafted cases."""

from __future__ import annotations

import numpy as np
import pytest

from youbot_env.core import _kernels as _kernels
from youbot_env.core import control, kinematics
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.control import gain_matrix, pi_step, pinv, twist_to_speeds
from youbot_env.core.params import JOINT_LIMITS

DT = 0.01
J3 = 2  # index of J3 among the arm joints; its speed is control 4 + 2 = 6
HI3 = float(JOINT_LIMITS.upper[J3])
# A pose of the arm well inside every bound except J3, which each case below sets.
ARM = np.array([0.3, 0.2, -1.0, -1.0, 0.4])


# --- pinv ------------------------------------------------------------------------------------------


def _random_matrices(rng: np.random.Generator) -> np.ndarray:
    """500 (6, 9) matrices: dense, with zeroed columns, rank-deficient, and real J_e with blocked joints."""
    dense = rng.normal(size=(150, 6, 9)) * rng.uniform(0.01, 100.0, size=(150, 1, 1))
    zeroed = rng.normal(size=(100, 6, 9))
    for J in zeroed:
        J[:, rng.choice(9, size=rng.integers(1, 6), replace=False)] = 0.0  # 3..8 columns left
    rank = rng.integers(1, 6, size=100)
    deficient = np.stack([rng.normal(size=(6, r)) @ rng.normal(size=(r, 9)) for r in rank])
    q = np.zeros((150, 12))
    q[:, 3:8] = rng.uniform(-2.5, 2.5, size=(150, 5))
    je = kinematics.jacobian(q)
    for J in je:
        J[:, 4 + rng.choice(5, size=rng.integers(0, 6), replace=False)] = 0.0  # blocked joints
    return np.concatenate([dense, zeroed, deficient, je])


@pytest.mark.parametrize("rcond", [1e-3, 1e-2])
def test_pinv_matches_numpy(rng: np.random.Generator, rcond: float) -> None:
    J = _random_matrices(rng)
    assert J.shape == (500, 6, 9)
    got = pinv(J, rcond)
    expected = np.linalg.pinv(J, rcond=rcond)
    scale = np.maximum(1.0, np.abs(expected).max(axis=(1, 2)))
    err = np.abs(got - expected).max(axis=(1, 2)) / scale
    assert err.max() < 1e-10, f"worst matrix {err.argmax()}: {err.max():.2e}"
    # Both branches of the kernel ran: full-rank Gram-matrix solves and Jacobi SVDs.
    ranks = np.linalg.matrix_rank(J)
    assert (ranks == 6).sum() > 100 and (ranks < 6).sum() > 100


def test_pinv_zero_tall_and_batched(rng: np.random.Generator) -> None:
    np.testing.assert_array_equal(pinv(np.zeros((6, 9))), np.zeros((9, 6)))
    tall = rng.normal(size=(4, 9, 6))  # m > n goes through pinv(J^T)^T
    np.testing.assert_allclose(pinv(tall), np.linalg.pinv(tall, rcond=1e-3), rtol=0, atol=1e-12)
    J = rng.normal(size=(2, 3, 6, 9))
    np.testing.assert_array_equal(pinv(J).reshape(6, 9, 6), pinv(J.reshape(6, 6, 9)))


def test_pinv_respects_the_relative_cutoff() -> None:
    # Singular values 1 and 0.005: rcond 1e-2 drops the second, 1e-3 keeps it (shared/capstone.md).
    J = np.zeros((6, 9))
    J[0, 0], J[1, 1] = 1.0, 0.005
    assert pinv(J, 1e-2)[1, 1] == 0.0
    assert pinv(J, 1e-3)[1, 1] == pytest.approx(200.0, rel=1e-14)


# --- pi_step ---------------------------------------------------------------------------------------


def _pi_inputs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    q = INITIAL_CONFIG + rng.normal(scale=0.3, size=(n, 12))
    X_d = kinematics.ee_pose(q + rng.normal(scale=0.05, size=(n, 12)))
    X_d_next = kinematics.ee_pose(q + rng.normal(scale=0.05, size=(n, 12)))
    integral = rng.normal(scale=0.1, size=(n, 6))
    return q, integral, X_d, X_d_next


@pytest.mark.parametrize("method", control.JOINT_LIMIT_METHODS)
@pytest.mark.parametrize("n", [7, _kernels.PARALLEL_MIN_LANES + 45])  # serial, then threaded
def test_pi_step_batched_equals_looped_bit_for_bit(rng: np.random.Generator, method: str, n: int) -> None:
    q, integral, X_d, X_d_next = _pi_inputs(rng, n)
    Kp, Ki = gain_matrix(3.0, "Kp"), gain_matrix(0.5, "Ki")
    kw = {"method": method, "speed_limit": 12.3}
    batched = pi_step(q, integral, X_d, X_d_next, DT, Kp, Ki, **kw)
    rows = [pi_step(q[i], integral[i], X_d[i], X_d_next[i], DT, Kp, Ki, **kw) for i in range(n)]
    for field, got in batched._asdict().items():
        np.testing.assert_array_equal(got, np.stack([getattr(r, field) for r in rows]), err_msg=field)
    if method != "none":
        assert batched.blocked.any()  # the inputs do exercise the joint limits
    # Two batch dimensions, and one reference pose broadcast to every lane.
    q23, integral23 = q[:6].reshape(2, 3, 12), integral[:6].reshape(2, 3, 6)
    two = pi_step(q23, integral23, X_d[0], X_d_next[0], DT, Kp, Ki, **kw)
    one = [pi_step(q[i], integral[i], X_d[0], X_d_next[0], DT, Kp, Ki, **kw) for i in range(6)]
    np.testing.assert_array_equal(two.speeds.reshape(6, 9), np.stack([r.speeds for r in one]))


@pytest.mark.parametrize("method", control.JOINT_LIMIT_METHODS)
def test_pi_step_equals_the_composed_functions(rng: np.random.Generator, method: str) -> None:
    q, integral, X_d, X_d_next = _pi_inputs(rng, 50)
    Kp, Ki = gain_matrix(3.0, "Kp"), gain_matrix(0.5, "Ki")
    step = pi_step(q, integral, X_d, X_d_next, DT, Kp, Ki, method=method, speed_limit=12.3)
    fc = control.feedback_control(kinematics.ee_pose(q), X_d, X_d_next, Kp, Ki, integral, DT)
    res = twist_to_speeds(q, fc.V, kinematics.jacobian(q), DT, method=method, speed_limit=12.3)
    np.testing.assert_array_equal(step.speeds, res.speeds)
    np.testing.assert_array_equal(step.blocked, res.blocked)
    for field in ("V", "X_err", "integral", "V_d"):
        np.testing.assert_array_equal(getattr(step, field), getattr(fc, field), err_msg=field)


def test_pi_step_rejects_bad_input() -> None:
    eye = np.eye(4)
    with pytest.raises(ValueError, match="method"):
        pi_step(np.zeros(12), np.zeros(6), eye, eye, DT, np.eye(6), np.eye(6), method="clip")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="config"):
        pi_step(np.zeros(11), np.zeros(6), eye, eye, DT, np.eye(6), np.eye(6))
    with pytest.raises(ValueError, match="Kp"):
        pi_step(np.zeros(12), np.zeros(6), eye, eye, DT, np.eye(5), np.eye(6))


# --- twist_to_speeds: crafted joint-limit cases -------------------------------------------------


def _config(theta3: float) -> np.ndarray:
    q = np.zeros(12)
    q[3:8] = ARM
    q[5] = theta3
    return q


def _twist_for_j3_speed(q: np.ndarray, speed: float) -> np.ndarray:
    """A twist whose unconstrained min-norm solution moves J3 at ``speed`` (and other joints a little)."""
    J = kinematics.jacobian(q)
    u = np.linalg.pinv(J, rcond=1e-3) @ (J[:, 4 + J3] * speed)  # e_J3 projected on J's row space
    return J @ (u * speed / u[4 + J3])


def _solve(q: np.ndarray, V: np.ndarray, method: str) -> control.SpeedsResult:
    return twist_to_speeds(q, V, kinematics.jacobian(q), DT, method=method, speed_limit=12.3)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["directional", "seed"])
def test_joint_past_its_bound_commanded_outward_stays_put(method: str) -> None:
    q = _config(HI3 + 0.05)  # past the upper bound (-0.2), as after a disturbance
    V = _twist_for_j3_speed(q, 0.5)  # outward
    assert _solve(q, V, "none").speeds[4 + J3] == pytest.approx(0.5, rel=1e-9)
    res = _solve(q, V, method)
    np.testing.assert_array_equal(res.blocked, [False, False, True, False, False])
    assert res.speeds[4 + J3] == 0.0
    assert res.passes == 2
    q1 = kinematics.next_state(q, res.speeds, DT, 12.3)
    assert q1[5] == q[5]


def test_joint_past_its_bound_commanded_inward_moves_directional_but_seed_locks() -> None:
    q = _config(HI3 + 0.05)
    V = _twist_for_j3_speed(q, -0.5)  # back inside
    free = _solve(q, V, "none")
    directional = _solve(q, V, "directional")
    np.testing.assert_array_equal(directional.speeds, free.speeds)  # nothing blocked: the plain solve
    np.testing.assert_array_equal(directional.blocked, np.zeros(5, dtype=bool))
    assert directional.passes == 1
    assert directional.speeds[4 + J3] == pytest.approx(-0.5, rel=1e-9)
    assert kinematics.next_state(q, directional.speeds, DT, 12.3)[5] == pytest.approx(HI3 + 0.045, abs=1e-12)
    # The seed method predicts J3 still outside its bounds and zeroes its column: locked at the limit.
    seed = _solve(q, V, "seed")
    np.testing.assert_array_equal(seed.blocked, [False, False, True, False, False])
    assert seed.speeds[4 + J3] == 0.0
    assert kinematics.next_state(q, seed.speeds, DT, 12.3)[5] == q[5]


def test_directional_lands_exactly_on_the_bound_when_the_step_would_overshoot() -> None:
    theta3 = HI3 - 0.001
    q = _config(theta3)
    V = _twist_for_j3_speed(q, 1.0)  # 1 rad/s * 0.01 s would end 0.009 rad past the bound
    res = _solve(q, V, "directional")
    np.testing.assert_array_equal(res.blocked, [False, False, True, False, False])
    assert res.speeds[4 + J3] == (HI3 - theta3) / DT  # 0.1 rad/s: exactly to the bound
    assert res.speeds[4 + J3] == pytest.approx(0.1, rel=1e-9)
    q1 = kinematics.next_state(q, res.speeds, DT, 12.3)
    assert q1[5] == pytest.approx(HI3, abs=1e-15)
    # The rest of the twist is re-solved without J3: J_e speeds = V holds for the other directions.
    J = kinematics.jacobian(q)
    assert np.linalg.norm(J @ res.speeds - V) < np.linalg.norm(V)
    # The seed method blocks the same joint but holds it where it is.
    seed = _solve(q, V, "seed")
    assert seed.blocked[J3]
    assert seed.speeds[4 + J3] == 0.0


def test_joint_prediction_uses_the_joint_speed_limits() -> None:
    # 1 rad/s toward a bound 0.008 rad away overshoots in 0.01 s; clipped to 0.5 rad/s it does not.
    q = _config(HI3 - 0.008)
    V = _twist_for_j3_speed(q, 1.0)
    J = kinematics.jacobian(q)
    fast = twist_to_speeds(q, V, J, DT, speed_limit=12.3)
    assert fast.blocked[J3]
    slow_joints = np.r_[np.full(4, 12.3), np.full(5, 0.5)]  # (9,): wheels then joints
    slow = twist_to_speeds(q, V, J, DT, speed_limit=slow_joints)
    assert not slow.blocked.any()
    np.testing.assert_array_equal(slow.speeds, twist_to_speeds(q, V, J, DT, method="none").speeds)


def test_none_method_ignores_limits() -> None:
    q = _config(HI3 + 0.05)
    res = _solve(q, _twist_for_j3_speed(q, 0.5), "none")
    assert res.passes == 1
    assert not res.blocked.any()
    assert res.speeds[4 + J3] > 0.0


# --- pi_rollout: the whole run in one call ----------------------------------------------------------


def _python_loop(task, config0, controller, k):
    """The control loop as a Python loop of control_step and next_state (run_capstone before the kernel)."""
    from youbot_env.core.control import control_step
    from youbot_env.core.kinematics import next_state_unchecked
    from youbot_env.core.trajectory import reference_from_task

    traj = reference_from_task(task, k=k)
    n = len(traj)
    configs, X_err, blocked = np.empty((n, 12)), np.empty((n - 1, 6)), np.empty((n - 1, 5), dtype=bool)
    q, integral = config0, np.zeros(6)
    configs[0] = q
    for i in range(n - 1):
        step = control_step(
            q, integral, traj.poses[i], traj.poses[i + 1], traj.dt, controller, blocked[i - 1] if i else None
        )
        integral = step.control.integral
        q = next_state_unchecked(q, step.controls, traj.dt, controller.speed_limit)
        configs[i + 1], X_err[i], blocked[i] = q, step.control.X_err, step.blocked
    return configs[::k], X_err[::k], blocked[::k]


@pytest.mark.parametrize(
    ("kind", "method", "k", "speed_limit"),
    [
        ("improved", "directional", 1, 12.3),
        ("capstone", "seed", 1, 12.3),
        ("improved", "none", 2, 12.3),
        ("capstone", "directional", 1, np.linspace(3.0, 12.0, 9)),
    ],
)
def test_pi_rollout_equals_the_python_loop_bit_for_bit(kind, method, k, speed_limit) -> None:
    from youbot_env.capstone.simulate import run_capstone
    from youbot_env.core.control import Controller
    from youbot_env.core.task import Task

    make = Controller.capstone if kind == "capstone" else Controller.from_gains
    controller = make(4.0, 0.2 if kind == "improved" else 6.0, method=method, speed_limit=speed_limit)
    task = Task(cube_initial=(-0.5, 1.0, 0.5), cube_goal=(1.0, -0.5, -0.8))
    rollout = run_capstone(task, INITIAL_CONFIG, controller, k=k)
    configs, X_err, blocked = _python_loop(task, INITIAL_CONFIG, controller, k)
    np.testing.assert_array_equal(rollout.configs, configs)
    np.testing.assert_array_equal(rollout.X_err, X_err)
    np.testing.assert_array_equal(rollout.blocked, blocked)
    if method == "seed":
        assert blocked.any()  # the seed's locking is exercised


# --- deferred numba and the ahead-of-time build ----------------------------------------------------


def test_run_chunks_covers_every_lane_once_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_kernels, "N_THREADS", 3)

    def kernel(tag: str, worker: int, i0: int, i1: int) -> tuple[str, int, int, int]:
        return tag, worker, i0, i1

    n = _kernels.PARALLEL_MIN_LANES * 4
    out = _kernels.run_chunks(kernel, n, "t", extra=[(0,), (1,), (2,)])
    assert out == [("t", 0, 0, n // 3), ("t", 1, n // 3, 2 * n // 3), ("t", 2, 2 * n // 3, n)]
    assert _kernels.run_chunks(kernel, 10, "t", extra=[(7,)]) == [("t", 7, 0, 10)]  # small: one chunk
    with pytest.raises(ValueError, match="extra must hold n_chunks"):
        _kernels.run_chunks(kernel, n, "t", extra=[(0,)])

"""Issue 11: every public function of youbot_env.core and the agents refuses bad input with a message.

One parametrized test per class of bad input (shape, type, NaN/inf, range, SE(3), unknown names,
wrong classes), each case asserting the exact message: the argument's name, what it got and what
it accepts. Valid inputs are covered by each module's own tests (the numbers did not change).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from youbot_env.core import cases, control, cube, kinematics, se3, task, trajectory
from youbot_env.core import validate as checks
from youbot_env.core.params import JointLimits, YoubotGeometry

Q = np.zeros(12)
X = kinematics.ee_pose(Q)
EYE6 = np.eye(6)
Z6 = np.zeros(6)
J = kinematics.jacobian(Q)
TASK = task.Task()
W = trajectory.segment_waypoints(
    TASK.T_se_initial, TASK.T_sc_initial, TASK.T_sc_final, TASK.T_ce_grasp, TASK.T_ce_standoff
)
STATE = cube.CubeState.at_rest(1.0, 0.0, 0.0)

SHEARED = np.eye(4)
SHEARED[0, 1] = 0.1  # R^T R - I = 0.1: not a rotation
REFLECTED = np.diag([1.0, 1.0, -1.0, 1.0])  # orthonormal, det -1
BAD_ROW = np.eye(4)
BAD_ROW[3, 0] = 0.5
NOT_SE3 = np.full((4, 4), 2.0)  # the example: went through feedback_control as a zero twist


def _fc(**kw: Any) -> Any:
    args = {"X": X, "X_d": X, "X_d_next": X, "Kp": EYE6, "Ki": EYE6, "integral": Z6, "dt": 0.01} | kw
    return control.feedback_control(**args)


def _tts(**kw: Any) -> Any:
    args = {"config": Q, "V": Z6, "J_e": J, "dt": 0.01} | kw
    return control.twist_to_speeds(**args)


def _pi(**kw: Any) -> Any:
    args = {"config": Q, "integral": Z6, "X_d": X, "X_d_next": X, "dt": 0.01, "Kp": EYE6, "Ki": EYE6} | kw
    return control.pi_step(**args)


def _ref(**kw: Any) -> Any:
    return trajectory.reference_from_task(TASK, **kw)


Case = tuple[Callable[[], Any], str]


def _run(call: Callable[[], Any], kind: type[Exception], message: str) -> None:
    with pytest.raises(kind, match="^" + re.escape(message) + "$"):
        call()


SHAPE: list[Case] = [
    (lambda: kinematics.jacobian(np.zeros(13)), "config must have shape (..., 12) or (..., 8), got (13,)"),
    (
        lambda: kinematics.ee_pose(np.zeros((2, 9))),
        "config must have shape (..., 12) or (..., 8), got (2, 9)",
    ),
    (lambda: kinematics.arm_points(np.zeros(3)), "config must have shape (..., 12) or (..., 8), got (3,)"),
    (
        lambda: kinematics.base_pose(np.zeros(5)),
        "config must have shape (..., 12) or (..., 8) or (..., 3), got (5,)",
    ),
    (lambda: kinematics.next_state(np.zeros(13), np.zeros(9)), "config must have shape (..., 12), got (13,)"),
    (lambda: kinematics.next_state(Q, np.zeros(8)), "controls must have shape (..., 9), got (8,)"),
    (lambda: kinematics.arm_jacobian(np.zeros(6)), "theta must have shape (..., 5), got (6,)"),
    (lambda: kinematics.chassis_twist(np.zeros(3)), "wheel_speeds must have shape (..., 4), got (3,)"),
    (lambda: kinematics.odometry(np.zeros(4), np.zeros(4)), "chassis must have shape (..., 3), got (4,)"),
    (lambda: se3.exp6(np.zeros(5)), "V must have shape (..., 6), got (5,)"),
    (lambda: se3.hat3(np.zeros(4)), "w must have shape (..., 3), got (4,)"),
    (lambda: se3.log6(np.eye(3)), "T must have shape (..., 4, 4), got (3, 3)"),
    (lambda: _fc(integral=np.zeros(5)), "integral must have shape (..., 6), got (5,)"),
    (lambda: _fc(Kp=np.eye(5)), "Kp must have shape (6, 6), got (5, 5)"),
    (lambda: _tts(config=np.zeros(13)), "config must have shape (..., 12), got (13,)"),
    (lambda: _tts(J_e=np.zeros((6, 8))), "J_e must have shape (..., 6, 9), got (6, 8)"),
    (lambda: _tts(method="seed", locked=np.zeros(4, bool)), "locked must have shape (..., 5), got (4,)"),
    (lambda: _pi(config=np.zeros(11)), "config must have shape (..., 12), got (11,)"),
    (lambda: control.clamp_to_limits(np.zeros(13)), "config must have shape (..., 12), got (13,)"),
    (
        lambda: control.gain_matrix(np.zeros(5), "Kp"),
        "Kp must be a scalar, 6 values or a 6x6 matrix, got shape (5,)",
    ),
    (lambda: control.pinv(np.zeros(3)), "J must have shape (..., m, n), got (3,)"),
    (lambda: trajectory.plan_references(W), "waypoints must have shape (L, 9, 4, 4), got (9, 4, 4)"),
    (
        lambda: trajectory.screw_twists(np.eye(4)),
        "waypoints must have shape (..., k, 4, 4) with k >= 2, got (4, 4)",
    ),
    (lambda: cube.place_errors(TASK.T_sc_initial, np.zeros(2)), "goal must have shape (..., 3), got (2,)"),
    (
        lambda: cube.grasp_errors(np.stack([X, X]), np.stack([X, X, X])),
        "the batch shapes must broadcast against each other, got T_se (2,), T_sc (3,)",
    ),
    (
        lambda: kinematics.next_state(np.zeros((2, 12)), np.zeros((3, 9))),
        "the batch shapes must broadcast against each other, got config (2,), controls (3,)",
    ),
    (
        lambda: _fc(X=np.stack([X, X]), integral=np.zeros((3, 6))),
        "the batch shapes must broadcast against each other, got X (2,), X_d (), X_d_next (), integral (3,)",
    ),
    (
        lambda: _tts(V=np.zeros((2, 6)), J_e=np.stack([J, J, J])),
        "the batch shapes must broadcast against each other, got config (), V (2,), J_e (3,)",
    ),
    (
        lambda: cube.track_cube(np.zeros((3, 12)), np.zeros(2), (1.0, 0.0, 0.0)),
        "gripper must have shape (3,), got (2,)",
    ),
    (lambda: task.Task(cube_initial=(1.0, 0.0)), "cube_initial must have shape (3,), got (2,)"),
    (
        lambda: task.check_tasks(np.zeros((2, 3)), np.zeros((3, 3))),
        "starts and goals must both be (k, 3) or (3,), got (2, 3) and (3, 3)",
    ),
    (lambda: JointLimits(lower=np.zeros(4)), "joint limits must have shape (5,), got lower (4,), upper (5,)"),
    (lambda: YoubotGeometry(B_list=np.zeros((4, 6))), "B_list must have shape (5, 6), got (4, 6)"),
]


@pytest.mark.parametrize(("call", "message"), SHAPE)
def test_wrong_shapes_raise_value_error(call: Callable[[], Any], message: str) -> None:
    _run(call, ValueError, message)


TYPE: list[Case] = [
    (
        lambda: kinematics.jacobian(["a"] * 12),
        "config must be real numbers with shape (...), got a list of <U1 entries",
    ),
    (lambda: kinematics.ee_pose(None), "config must be real numbers with shape (...), got None (NoneType)"),
    (
        lambda: kinematics.next_state(Q, np.zeros(9, dtype=bool)),
        "controls must be real numbers with shape (..., 9), got a ndarray of bool entries",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9, dtype=object)),
        "controls must be real numbers with shape (..., 9), got a ndarray of object entries",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9), dt="0.01"),
        "dt must be a real number in (0, inf), got '0.01' (str)",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9), dt=True),
        "dt must be a real number in (0, inf), got True (bool)",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9), speed_limit="fast"),
        "speed_limit must be a real number in (0, inf] (inf: no limit), got 'fast' (str)",
    ),
    (lambda: se3.exp6("abcdef"), "V must be real numbers with shape (..., 6), got 'abcdef' (str)"),
    (
        lambda: se3.trans_inv(np.eye(4) + 0j),
        "T must be real numbers with shape (..., 4, 4), got a ndarray of complex128 entries",
    ),
    (lambda: _fc(dt=None), "dt must be a real number in (0, inf), got None (NoneType)"),
    (lambda: _fc(Kp=True), "Kp must be real numbers with shape (6, 6), got True (bool)"),
    (lambda: control.gain_matrix("2", "Kp"), "Kp must be real numbers with shape (...), got '2' (str)"),
    (lambda: control.gain_matrix(True, "Ki"), "Ki must be real numbers with shape (...), got True (bool)"),
    (lambda: _tts(max_passes=2.0), "max_passes must be an integer in [1, inf), got 2.0 (float)"),
    (lambda: _tts(method=None), "method must be one of ['directional', 'seed', 'none'], got None (NoneType)"),
    (
        lambda: _tts(method="seed", locked=np.zeros(5)),
        "locked must be bools with shape (..., 5), got float64 entries",
    ),
    (lambda: _pi(rcond="1e-3"), "rcond must be a real number in [0, 1], got '1e-3' (str)"),
    (lambda: control.Solver(scale_speeds=1), "scale_speeds must be a bool, got int"),
    (
        lambda: control.Controller(method=3),
        "method must be one of ['directional', 'seed', 'none'], got 3 (int)",
    ),
    (
        lambda: trajectory.time_scaling(["x"], "cubic"),
        "t_over_T must be real numbers with shape (...), got a list of <U1 entries",
    ),
    (lambda: _ref(k=1.5), "k must be an integer in [1, inf), got 1.5 (float)"),
    (lambda: _ref(method=1), "method must be one of ['screw', 'cartesian'], got 1 (int)"),
    (lambda: _ref(gripper_time="1"), "gripper_time must be a real number in (0, inf), got '1' (str)"),
    (lambda: cube.CubeState.at_rest("1", 0.0, 0.0), "x must be real numbers with shape (...), got '1' (str)"),
    (
        lambda: cube.GraspTolerance(position="0.02"),
        "GraspTolerance.position must be a real number in (0, inf), got '0.02' (str)",
    ),
    (lambda: task.cube_pose(1.0, None, 0.0), "y must be a real number in (-inf, inf), got None (NoneType)"),
    (
        lambda: task.grasp_frames(standoff_height=[0.1]),
        "standoff_height must be a real number in (0, inf), got [0.1] (list)",
    ),
    (lambda: cases.get_case(1), "name must be a str, got int"),
    (
        lambda: JointLimits(upper=["a"] * 5),
        "upper must be real numbers with shape (...), got a list of <U1 entries",
    ),
]


@pytest.mark.parametrize(("call", "message"), TYPE)
def test_wrong_types_raise_type_error(call: Callable[[], Any], message: str) -> None:
    _run(call, TypeError, message)


NON_FINITE: list[Case] = [
    (
        lambda: kinematics.jacobian(np.r_[np.nan, np.zeros(11)]),
        "config must be finite, got nan at index (0,)",
    ),
    (
        lambda: kinematics.next_state(Q, np.r_[np.zeros(8), np.inf]),
        "controls must be finite, got inf at index (8,)",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9), dt=np.nan),
        "dt must be a finite number in (0, inf), got nan",
    ),
    (lambda: kinematics.arm_pose(np.full((2, 5), -np.inf)), "theta must be finite, got -inf at index (0, 0)"),
    (lambda: se3.exp6(np.r_[np.zeros(5), np.nan]), "V must be finite, got nan at index (5,)"),
    (lambda: _fc(integral=np.r_[np.nan, np.zeros(5)]), "integral must be finite, got nan at index (0,)"),
    (lambda: _fc(X=np.full((4, 4), np.nan)), "X must be finite, got nan at index (0, 0)"),
    (lambda: _fc(Ki=np.full((6, 6), np.inf)), "Ki must be finite, got inf at index (0, 0)"),
    (
        lambda: _fc(integral_limit=np.nan),
        "integral_limit must be a number in (0, inf] (inf: no limit), got nan",
    ),
    (
        lambda: _tts(speed_limit=np.full(9, np.nan)),
        "speed_limit entries must lie in (0, inf] (inf: no limit), got [nan nan nan nan nan nan nan nan nan]",
    ),
    (lambda: control.pinv(np.full((6, 9), np.nan)), "J must be finite, got nan at index (0, 0)"),
    (lambda: control.gain_matrix(np.nan, "Kp"), "Kp must be finite, got nan at index (0, 0)"),
    (
        lambda: trajectory.time_scaling(np.array([0.5, np.nan]), "cubic"),
        "t_over_T must be finite, got nan at index (1,)",
    ),
    (lambda: _ref(max_linear_speed=np.inf), "max_linear_speed must be a finite number in (0, inf), got inf"),
    (
        lambda: cube.track_cube(np.full((2, 12), np.nan), np.zeros(2), (1.0, 0.0, 0.0)),
        "configs must be finite, got nan at index (0, 0)",
    ),
    (lambda: cube.rest_yaw(np.full((4, 4), np.inf)), "T_sc must be finite, got inf at index (0, 0)"),
    (lambda: task.cube_pose(np.nan, 0.0, 0.0), "x must be a finite number in (-inf, inf), got nan"),
    (lambda: task.Task(cube_goal=(0.0, np.inf, 0.0)), "cube_goal must be finite, got inf at index (1,)"),
]


@pytest.mark.parametrize(("call", "message"), NON_FINITE)
def test_nan_and_inf_raise_value_error(call: Callable[[], Any], message: str) -> None:
    _run(call, ValueError, message)


RANGE: list[Case] = [
    (
        lambda: kinematics.next_state(Q, np.zeros(9), dt=0.0),
        "dt must be a finite number in (0, inf), got 0.0",
    ),
    (
        lambda: kinematics.next_state(Q, np.zeros(9), speed_limit=-1.0),
        "speed_limit must be a number in (0, inf] (inf: no limit), got -1.0",
    ),
    (lambda: _fc(dt=0), "dt must be a finite number in (0, inf), got 0"),
    (lambda: _fc(integral_limit=0.0), "integral_limit must be a number in (0, inf] (inf: no limit), got 0.0"),
    (lambda: _tts(dt=-0.01), "dt must be a finite number in (0, inf), got -0.01"),
    (lambda: _tts(max_passes=0), "max_passes must be an integer in [1, inf), got 0"),
    (lambda: _tts(rcond=1.5), "rcond must be a finite number in [0, 1], got 1.5"),
    (lambda: _pi(speed_limit=0.0), "speed_limit must be a number in (0, inf] (inf: no limit), got 0.0"),
    (
        lambda: control.gain_matrix(-1.0, "Kp"),
        "Kp diagonal entries must be >= 0, got [-1. -1. -1. -1. -1. -1.]",
    ),
    (lambda: control.Controller(rcond=1.0), "rcond must lie in (0, 1), got 1.0"),
    (lambda: control.Controller().settings(0.0), "dt must be a finite number in (0, inf), got 0.0"),
    (lambda: control.Solver(posture_gain=-1.0), "posture_gain must be a finite number in [0, inf), got -1.0"),
    (
        lambda: _tts(method="seed", locked=np.full(5, 2)),
        "locked must be bools with shape (..., 5) (or 0/1), got [2]",
    ),
    (lambda: _ref(k=0), "k must be an integer in [1, inf), got 0"),
    (lambda: _ref(min_duration=0.0), "min_duration must be a finite number in (0, inf), got 0.0"),
    (
        lambda: _ref(gripper_time=0.5),
        "gripper_time must be >= 0.625 s (the gripper needs that long to open or close), got 0.5",
    ),
    (
        lambda: cube.track_cube(np.zeros((2, 12)), [0.0, 2.0], (1.0, 0.0, 0.0)),
        "gripper values must lie in [0, 1] (0 open, 1 closed), got [0. 2.]",
    ),
    (
        lambda: cube.step_cube(STATE, X, 0.0, -1.0),
        "gripper_now values must lie in [0, 1] (0 open, 1 closed), got [-1.]",
    ),
    (lambda: cube.PlaceTolerance(yaw=0.0), "PlaceTolerance.yaw must be a finite number in (0, inf), got 0.0"),
    (
        lambda: task.grasp_frames(standoff_height=0.0),
        "standoff_height must be a finite number in (0, inf), got 0.0",
    ),
    (
        lambda: task.Task(cube_initial=(9.0, 0.0, 0.0)),
        "cube_initial is out of reach: its centre is 9 m from the origin; allowed |(x, y)| <= 5.0 m",
    ),
    (
        lambda: cases.Case("c", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), -1.0, 0.0, ""),
        "kp must be a finite number in [0, inf), got -1.0",
    ),
    (lambda: YoubotGeometry(wheel_radius=0.0), "wheel_radius must be a finite number in (0, inf), got 0.0"),
    (
        lambda: JointLimits(lower=np.ones(5), upper=np.zeros(5)),
        "joint limits need lower < upper, got lower=[1. 1. 1. 1. 1.], upper=[0. 0. 0. 0. 0.]",
    ),
]


@pytest.mark.parametrize(("call", "message"), RANGE)
def test_out_of_range_values_raise_value_error(call: Callable[[], Any], message: str) -> None:
    _run(call, ValueError, message)


ORTHO = "must be in SE(3) (rotation orthonormal within 1e-06), got max |R^T R - I| = "
DET = "must be in SE(3) (rotation with det +1), got det -1 (a reflection)"
ROW = "must be in SE(3) (last row (0, 0, 0, 1) within 1e-06), got 5.00e-01 away from it"

SE3: list[Case] = [
    (lambda: _fc(X=NOT_SE3), "X " + ORTHO + "1.20e+01"),  # the zero-twist example
    (lambda: _fc(X_d=SHEARED), "X_d " + ORTHO + "1.00e-01"),
    (lambda: _fc(X_d_next=REFLECTED), "X_d_next " + DET),
    (lambda: _pi(X_d=BAD_ROW), "X_d " + ROW),
    (lambda: se3.trans_inv(np.stack([X, SHEARED])), "T " + ORTHO + "1.00e-01"),
    (lambda: se3.adjoint(REFLECTED), "T " + DET),
    (lambda: se3.log6(BAD_ROW), "T " + ROW),
    (
        lambda: se3.log3(2 * np.eye(3)),
        "R must be in SO(3) (orthonormal within 1e-06), got max |R^T R - I| = 3.00e+00",
    ),
    (lambda: se3.log3(-np.eye(3)), "R must be in SO(3) (det +1), got det -1 (a reflection)"),
    (
        lambda: trajectory.reference_trajectory(SHEARED, *W[[1, 5]], np.eye(4), np.eye(4)),
        "T_se_initial " + ORTHO + "1.00e-01",
    ),
    (lambda: trajectory.plan_references(np.r_[W[:-1], REFLECTED[None]][None]), "waypoints " + DET),
    (lambda: trajectory.segment_durations(np.r_[W[:-1], BAD_ROW[None]]), "waypoints " + ROW),
    (
        lambda: trajectory.plan_twists(np.stack([np.eye(4), SHEARED]), "screw"),
        "waypoints " + ORTHO + "1.00e-01",
    ),
    (lambda: cube.capture_check(X, REFLECTED), "T_sc " + DET),
    (lambda: cube.grasp_errors(SHEARED, X), "T_se " + ORTHO + "1.00e-01"),
    (lambda: cube.rest_pose(BAD_ROW), "T_sc " + ROW),
    (lambda: cube.step_cube(STATE, REFLECTED, 0.0, 1.0), "T_se " + DET),
    (lambda: task.Task(T_ce_grasp=SHEARED), "T_ce_grasp " + ORTHO + "1.00e-01"),
    (lambda: YoubotGeometry(M_0e=REFLECTED), "M_0e " + DET),
]


@pytest.mark.parametrize(("call", "message"), SE3)
def test_poses_outside_se3_raise_value_error(call: Callable[[], Any], message: str) -> None:
    _run(call, ValueError, message)


def test_se3_tolerance_is_the_stated_one() -> None:
    nearly = np.eye(4)
    nearly[0, 1] = 0.9e-6  # R^T R - I = 9e-7 <= 1e-6: accepted
    assert se3.log6(nearly).shape == (6,)
    nearly[0, 1] = 1.1e-6
    with pytest.raises(ValueError, match=re.escape("T " + ORTHO + "1.10e-06")):
        se3.log6(nearly)
    assert checks.POSE_TOL == 1e-6


NAMES: list[Case] = [
    (lambda: _tts(method="clamp"), "method must be one of ['directional', 'seed', 'none'], got 'clamp'"),
    (lambda: _pi(method="Seed"), "method must be one of ['directional', 'seed', 'none'], got 'Seed'"),
    (
        lambda: control.Controller(method="clip"),
        "method must be one of ['directional', 'seed', 'none'], got 'clip'",
    ),
    (lambda: _ref(method="linear"), "method must be one of ['screw', 'cartesian'], got 'linear'"),
    (lambda: _ref(time_scaling="quartic"), "time_scaling must be one of ['cubic', 'quintic'], got 'quartic'"),
    (
        lambda: trajectory.time_scaling(0.5, "linear"),
        "time_scaling must be one of ['cubic', 'quintic'], got 'linear'",
    ),
    (
        lambda: trajectory.plan_twists(W, "spline"),
        "method must be one of ['screw', 'cartesian'], got 'spline'",
    ),
    (lambda: cases.get_case("worst"), "unknown case 'worst'; choose one of best, overshoot, newTask"),
]


@pytest.mark.parametrize(("call", "message"), NAMES)
def test_unknown_names_raise_value_error(call: Callable[[], Any], message: str) -> None:
    _run(call, ValueError, message)


CLASSES: list[Case] = [
    (lambda: kinematics.ee_pose(Q, geometry="youbot"), "geometry must be a YoubotGeometry, got str"),
    (lambda: _tts(limits=(np.zeros(5), np.ones(5))), "limits must be a JointLimits, got tuple"),
    (lambda: _tts(solver="improved"), "solver must be a Solver, got str"),
    (lambda: control.control_step(Q, Z6, X, X, 0.01, "best"), "controller must be a Controller, got str"),
    (lambda: control.Controller(solver=None), "solver must be a Solver, got NoneType"),
    (lambda: trajectory.reference_from_task("task"), "task must be a Task, got str"),
    (lambda: cube.step_cube("state", X, 0.0, 1.0), "state must be a CubeState, got str"),
    (lambda: cube.capture_check(X, X, tol=0.02), "tol must be a GraspTolerance, got float"),
]


@pytest.mark.parametrize(("call", "message"), CLASSES)
def test_arguments_of_the_wrong_class_raise_type_error(call: Callable[[], Any], message: str) -> None:
    _run(call, TypeError, message)


def test_valid_inputs_still_pass_in_every_accepted_form() -> None:
    # Lists, ints, float32, an (8,) configuration and inf limits where inf means "no limit".
    np.testing.assert_array_equal(kinematics.ee_pose([0] * 12), X)
    np.testing.assert_array_equal(kinematics.ee_pose(np.zeros(8, dtype=np.float32)), X)
    assert _tts(speed_limit=np.inf, locked=[False] * 5, method="seed").speeds.shape == (9,)
    assert _fc(Kp=EYE6.tolist(), dt=1).V.shape == (6,)
    assert control.Controller(speed_limit=np.full(9, 10.0)).speed_limit.shape == (9,)


# ---- agents: the PI policy and the residual agents' constructors and per-step inputs ----------


@pytest.fixture(scope="module")
def engine() -> Any:
    from youbot_env.sim.engine import Engine, EngineConfig

    e = Engine(2, EngineConfig())
    e.reset_lanes(np.arange(2), [np.random.default_rng(s) for s in range(2)])
    return e


def test_pi_policy_refuses_bad_environments_and_observations(engine: Any) -> None:
    from agents import FeedforwardPIPolicy

    _run(
        lambda: FeedforwardPIPolicy("env"),
        TypeError,
        "FeedforwardPIPolicy needs a youbot_env pick-and-place env, got str",
    )
    policy = FeedforwardPIPolicy(engine)
    obs = engine.observe(np.arange(2))
    bad = obs.copy()
    bad[1, 3] = np.nan
    _run(lambda: policy.predict(bad), ValueError, "observation must be finite, got nan at index (1, 3)")
    _run(
        lambda: policy.predict(obs.astype(str)),
        TypeError,
        "observation must be real numbers, got <U32 entries",
    )
    _run(
        lambda: policy.predict(obs[:, :-1]),
        ValueError,
        "observation must have shape (86,) or (N, 86), got (2, 85)",
    )
    _run(lambda: policy.twist(obs[0]), ValueError, "o must have shape (n, 86), got (86,)")
    _run(
        lambda: policy.speeds_of_twist(obs, np.zeros((1, 6))),
        ValueError,
        "V must have one row per observation, got 1 rows for 2",
    )


def test_residual_constructors_refuse_bad_arguments(engine: Any) -> None:
    from agents import FeedforwardPIPolicy, ResidualPI
    from agents.residual import Mixer, check_residual_args, task_error, task_weight_of
    from agents.residual_vec import ResidualAgent, ResidualVecEnv

    _run(
        lambda: check_residual_args("0.2", "speeds", "speeds", "task"),
        TypeError,
        "residual_scale must be a real number in (0, inf), got '0.2' (str)",
    )
    _run(
        lambda: check_residual_args(0.2, "torque", "speeds", "task"),
        ValueError,
        "space must be one of ['speeds', 'twist'], got 'torque'",
    )
    _run(
        lambda: check_residual_args(0.2, "speeds", "speeds", None),
        TypeError,
        "reward must be one of ['task', 'env'], got None (NoneType)",
    )
    _run(
        lambda: task_weight_of(None, np.inf),
        ValueError,
        "task_weight must be a finite number in [0, inf), got inf",
    )
    _run(lambda: ResidualPI("YoubotPickAndPlace-v0"), TypeError, "env must be an Env, got str")
    _run(lambda: ResidualVecEnv(num_envs=0), ValueError, "num_envs must be an integer in [1, inf), got 0")
    _run(
        lambda: ResidualVecEnv(num_envs=2.0),
        TypeError,
        "num_envs must be an integer in [1, inf), got 2.0 (float)",
    )
    _run(
        lambda: ResidualAgent(object(), engine),
        TypeError,
        "model must have a predict(observation, deterministic=...), got object",
    )
    pi = FeedforwardPIPolicy(engine)
    _run(
        lambda: Mixer(pi, 0.2, "speeds", np.zeros(6)),
        ValueError,
        "twist_scale entries must be > 0, got [0. 0. 0. 0. 0. 0.]",
    )
    _run(
        lambda: Mixer("pi", 0.2, "speeds", np.ones(6)), TypeError, "pi must be a FeedforwardPIPolicy, got str"
    )
    obs = engine.observe(np.arange(2))
    _run(lambda: task_error(obs, SHEARED, np.eye(4)), ValueError, "T_sc_believed " + ORTHO + "1.00e-01")

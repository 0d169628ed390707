"""The kinematic cube model: capture, rigid carry, release to the floor, place check and replay.

Rollouts are built from the kinematics itself: an arm configuration whose ee_pose is exactly
cube_pose(...) @ T_ce_grasp is solved once (a 1-D Newton loop on J2), so every grasp and
placement below is exact to machine precision and each test can assert numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from youbot_env.core import cube
from youbot_env.core.cube import (
    REST_HEIGHT,
    CubeEvent,
    CubeState,
    GraspTolerance,
    PlaceTolerance,
    capture_check,
    grasp_errors,
    place_check,
    place_errors,
    planar_pose,
    replay,
    rest_pose,
    rest_yaw,
    step_cube,
    track_cube,
)
from youbot_env.core.kinematics import ee_pose
from youbot_env.core.params import CUBE_SIDE, GRASP_PITCH
from youbot_env.core.se3 import trans_inv
from youbot_env.core.task import cube_pose, grasp_frames

T_CE, _ = grasp_frames()
T_EC = trans_inv(T_CE)
START = (1.0, 0.0, 0.0)
GOAL = (0.0, -1.0, -np.pi / 2)


def rot_z(a: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def rot_x(a: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def rot_y(a: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 0], T[0, 2], T[2, 0], T[2, 2] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    return T


def translate(d) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = d
    return T


# --- exact robot configurations -------------------------------------------------------------------


def _arm(j2: float, j3: float = -2.0) -> np.ndarray:
    """Arm angles with J1 = J5 = 0 and J2 + J3 + J4 = -GRASP_PITCH, so R_0e = Ry(3 pi / 4) = R_ce."""
    return np.array([0.0, j2, j3, -GRASP_PITCH - j2 - j3, 0.0])


def _config(chassis, arm) -> np.ndarray:
    return np.concatenate([chassis, arm, np.zeros(4)])


def _solve_grasp_arm() -> np.ndarray:
    """Newton on J2 until {e}'s origin sits at the cube centre height, z = 0.025 m."""
    j2, h = -1.0, 1e-7
    for _ in range(50):
        z = ee_pose(_config([0, 0, 0], _arm(j2)))[2, 3] - REST_HEIGHT
        if abs(z) < 1e-14:
            break
        dz = (ee_pose(_config([0, 0, 0], _arm(j2 + h)))[2, 3] - REST_HEIGHT - z) / h
        j2 -= z / dz
    return _arm(j2)


ARM_GRASP = _solve_grasp_arm()
ARM_UP = _arm(ARM_GRASP[1] + 0.6)  # same orientation, gripper higher and closer to the chassis
REACH = ee_pose(_config([0, 0, 0], ARM_GRASP))[0, 3]  # x of {e} in {b}'s heading at the grasp
# Chassis poses putting {e} exactly at the grasp of the start and of the goal cube.
CHASSIS_PICK = np.array([0.0, START[0] - REACH, 0.0])
CHASSIS_PLACE = np.array([-np.pi / 2, GOAL[0], GOAL[1] + REACH])
Q_PICK = _config(CHASSIS_PICK, ARM_GRASP)
Q_PLACE = _config(CHASSIS_PLACE, ARM_GRASP)


def _segment(q_from, q_to, n: int, gripper: float) -> tuple[np.ndarray, np.ndarray]:
    return np.linspace(q_from, q_to, n), np.full(n, gripper)


def full_rollout() -> tuple[np.ndarray, np.ndarray]:
    """490 rows: approach, close at row 100, carry, open at row 370 exactly on the goal, retreat."""
    up_pick = _config(CHASSIS_PICK, ARM_UP)
    up_place = _config(CHASSIS_PLACE, ARM_UP)
    parts = [
        _segment(up_pick, up_pick, 50, 0),  # rows 0..49
        _segment(up_pick, Q_PICK, 50, 0),  # rows 50..99, ends on the grasp
        _segment(Q_PICK, Q_PICK, 70, 1),  # rows 100..169, close at row 100
        _segment(Q_PICK, up_pick, 50, 1),  # rows 170..219
        _segment(up_pick, up_place, 100, 1),  # rows 220..319, chassis drives and turns
        _segment(up_place, Q_PLACE, 50, 1),  # rows 320..369, ends on the goal
        _segment(Q_PLACE, Q_PLACE, 70, 0),  # rows 370..439, open at row 370
        _segment(Q_PLACE, up_place, 50, 0),  # rows 440..489
    ]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def test_constructed_configs_are_exact_grasps():
    np.testing.assert_allclose(ee_pose(Q_PICK), cube_pose(*START) @ T_CE, atol=1e-12)
    np.testing.assert_allclose(ee_pose(Q_PLACE), cube_pose(*GOAL) @ T_CE, atol=1e-12)


# --- tolerances and their documentation -----------------------------------------------------------


@pytest.mark.parametrize("cls", [GraspTolerance, PlaceTolerance])
def test_docstring_table_matches_defaults(cls):
    rows = {
        line.split()[0]: line.split()[1]
        for line in cube.__doc__.splitlines()
        if line.startswith(cls.__name__)
    }
    for f in dataclasses.fields(cls):
        documented = float(rows[f"{cls.__name__}.{f.name}"])
        assert documented == pytest.approx(f.default, rel=1e-3), f.name


def test_default_tolerance_values():
    g, p = GraspTolerance(), PlaceTolerance()
    assert (g.position, g.centering) == (0.02, 0.01)
    assert g.approach_angle == pytest.approx(math.radians(15)) and g.alignment == pytest.approx(
        math.radians(15)
    )
    assert (p.position, p.max_drop_height) == (0.02, 0.03)
    assert p.yaw == pytest.approx(math.radians(10))
    # The centring tolerance is the clearance of a 5 cm cube in a gripper opening 0.07 m.
    assert g.centering == pytest.approx((0.07 - CUBE_SIDE) / 2)
    # The alignment tolerance keeps the turned cube's width inside the opening.
    assert CUBE_SIDE * (np.cos(g.alignment) + np.sin(g.alignment)) == pytest.approx(0.0612, abs=1e-4)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position": -0.01}, "GraspTolerance.position"),
        ({"centering": 0.0}, "GraspTolerance.centering"),
        ({"alignment": 1.0}, "modulo 90 deg"),
        ({"approach_angle": 2.0}, "pi/2"),
    ],
)
def test_grasp_tolerance_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GraspTolerance(**kwargs)


def test_place_tolerance_validation():
    with pytest.raises(ValueError, match=r"PlaceTolerance\.max_drop_height"):
        PlaceTolerance(max_drop_height=float("nan"))
    with pytest.raises(ValueError, match="modulo 90 deg"):
        PlaceTolerance(yaw=1.0)


# --- capture ---------------------------------------------------------------------------------------


@pytest.fixture
def nominal():
    """A cube at its start and the gripper exactly at the nominal grasp: (T_se, T_sc)."""
    T_sc = cube_pose(*START)
    return T_sc @ T_CE, T_sc


def test_capture_succeeds_at_nominal_grasp(nominal):
    T_se, T_sc = nominal
    ok, reason = capture_check(T_se, T_sc)
    assert ok
    assert reason.startswith("captured: cube centre 0.000 m from the gripper, 0.000 m off-centre")
    e = grasp_errors(T_se, T_sc)
    for value in (e.position, e.centering, e.tilt, e.alignment):
        assert float(value) == pytest.approx(0.0, abs=1e-12)


def test_capture_fails_with_offset_along_e_x(nominal):
    T_se, T_sc = nominal
    moved = translate(0.03 * T_se[:3, 0]) @ T_sc
    ok, reason = capture_check(T_se, moved)
    assert not ok
    assert reason == "cube centre 0.030 m from the gripper (max 0.02)"
    assert float(grasp_errors(T_se, moved).position) == pytest.approx(0.03)
    # 1.9 cm along e_z (the approach axis) is still inside the 2 cm position tolerance.
    assert capture_check(T_se, translate(0.019 * T_se[:3, 2]) @ T_sc)[0]


def test_capture_fails_off_centre_along_e_y(nominal):
    T_se, T_sc = nominal
    moved = translate(0.025 * T_se[:3, 1]) @ T_sc
    ok, reason = capture_check(T_se, moved)
    assert not ok
    assert reason == "cube centre 0.025 m off-centre between the fingers (max 0.01)"
    e = grasp_errors(T_se, moved)
    assert float(e.centering) == pytest.approx(0.025)
    assert float(e.position) == pytest.approx(0.0, abs=1e-12)
    assert capture_check(T_se, translate(0.009 * T_se[:3, 1]) @ T_sc)[0]


def test_capture_fails_when_cube_turned_30_deg(nominal):
    T_se, T_sc = nominal
    turned = T_sc @ rot_z(math.radians(30))
    ok, reason = capture_check(T_se, turned)
    assert not ok
    assert reason == "fingers 30.0 deg askew to the cube faces (max 15.0)"
    assert float(grasp_errors(T_se, turned).alignment) == pytest.approx(math.radians(30))
    # Modulo 90 deg: a cube turned 80 deg is 10 deg askew and is captured.
    assert float(grasp_errors(T_se, T_sc @ rot_z(math.radians(80))).alignment) == pytest.approx(
        math.radians(10)
    )
    assert capture_check(T_se, T_sc @ rot_z(math.radians(80)))[0]


def test_capture_fails_when_closing_axis_tilted_30_deg(nominal):
    T_se, T_sc = nominal
    # Tilt e_y by 30 deg about the horizontal axis {s} x, keeping {e}'s origin on the cube centre.
    p = T_se[:3, 3]
    tilted = translate(p) @ rot_x(math.radians(30)) @ translate(-p) @ T_se
    ok, reason = capture_check(tilted, T_sc)
    assert not ok
    assert reason == "closing axis tilted 30.0 deg out of horizontal (max 15.0)"
    e = grasp_errors(tilted, T_sc)
    assert float(e.tilt) == pytest.approx(math.radians(30))
    assert float(e.alignment) == pytest.approx(0.0, abs=1e-12)


def test_capture_reports_every_failure(nominal):
    T_se, T_sc = nominal
    bad = translate(0.03 * T_se[:3, 0] + 0.02 * T_se[:3, 1]) @ T_sc @ rot_z(math.radians(20))
    ok, reason = capture_check(T_se, bad)
    assert not ok
    assert reason.split("; ") == [
        "cube centre 0.030 m from the gripper (max 0.02)",
        "cube centre 0.020 m off-centre between the fingers (max 0.01)",
        "fingers 20.0 deg askew to the cube faces (max 15.0)",
    ]


def test_capture_check_validates_poses(nominal):
    T_se, _ = nominal
    with pytest.raises(ValueError, match=r"T_sc must have shape \(4, 4\)"):
        capture_check(T_se, np.eye(3))
    with pytest.raises(ValueError, match="T_se must be in SE"):
        capture_check(2.0 * T_se, T_se)


# --- stepping: capture, carry, release ---------------------------------------------------------------


def test_step_captures_then_carries_rigidly(nominal):
    T_se, _ = nominal
    state = CubeState.at_rest(*START)
    state = step_cube(state, T_se, 0.0, 1.0)
    assert state.event == CubeEvent.CAPTURED and bool(state.grasped)
    assert state.note == "captured (cube centre 0.000 m from the gripper)"
    np.testing.assert_allclose(state.T_ec, T_EC, atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(20):
        moved = (
            translate(rng.uniform(-0.5, 0.5, 3))
            @ rot_z(rng.uniform(-3, 3))
            @ rot_x(rng.uniform(-1, 1))
            @ T_se
        )
        state = step_cube(state, moved, 1.0, 1.0)
        assert state.event == CubeEvent.NONE and bool(state.grasped)
        np.testing.assert_allclose(trans_inv(moved) @ state.T_sc, T_EC, atol=1e-12)


def test_step_does_not_mutate_its_input(nominal):
    T_se, _ = nominal
    before = CubeState.at_rest(*START)
    T_sc0 = before.T_sc.copy()
    after = step_cube(before, T_se, 0, 1)
    assert bool(after.grasped) and not bool(before.grasped)
    np.testing.assert_array_equal(before.T_sc, T_sc0)


def test_release_at_height_rests_on_floor_and_reports_drop():
    state = step_cube(CubeState.at_rest(0.7, 0.2, 0.4), cube_pose(0.7, 0.2, 0.4) @ T_CE, 0, 1)
    high = translate([0.1, -0.05, 0.12]) @ cube_pose(0.7, 0.2, 0.4) @ T_CE
    state = step_cube(state, high, 1, 1)
    assert float(state.T_sc[2, 3]) == pytest.approx(REST_HEIGHT + 0.12)
    state = step_cube(state, high, 1, 0)
    assert state.event == CubeEvent.DROPPED and not bool(state.grasped)
    assert float(state.drop_height) == pytest.approx(0.12)
    np.testing.assert_allclose(state.T_sc, cube_pose(0.8, 0.15, 0.4), atol=1e-12)
    assert (
        state.note
        == "dropped 0.120 m above its resting height (max 0.03); it rests at (0.800, 0.150) m, yaw 22.9 deg"
    )
    # The open gripper no longer carries the cube.
    state = step_cube(state, translate([0, 0, 0.3]) @ high, 0, 0)
    np.testing.assert_allclose(state.T_sc, cube_pose(0.8, 0.15, 0.4), atol=1e-12)


def test_release_low_counts_as_released(nominal):
    T_se, _ = nominal
    state = step_cube(CubeState.at_rest(*START), T_se, 0, 1)
    state = step_cube(state, translate([0, 0, 0.02]) @ T_se, 1, 0)
    assert state.event == CubeEvent.RELEASED
    assert float(state.drop_height) == pytest.approx(0.02)
    assert state.note.startswith("released 0.020 m above its resting height; it rests at (1.000, 0.000) m")


def test_close_on_nothing_leaves_cube_and_notes_reason(nominal):
    T_se, _ = nominal
    state = step_cube(CubeState.at_rest(1.05, 0.0, 0.0), T_se, 0, 1)
    assert state.event == CubeEvent.CLOSED_ON_NOTHING and not bool(state.grasped)
    assert state.note == "closed on nothing: cube centre 0.050 m from the gripper (max 0.02)"
    np.testing.assert_array_equal(state.T_sc, cube_pose(1.05, 0.0, 0.0))
    # Opening an empty gripper is no event, and holding it closed does not capture later.
    assert step_cube(state, T_se, 1, 1).event == CubeEvent.NONE
    assert step_cube(state, T_se, 1, 0).event == CubeEvent.NONE


def test_custom_tolerances_are_used(nominal):
    T_se, T_sc = nominal
    moved = translate(0.03 * T_se[:3, 0]) @ T_sc
    assert capture_check(T_se, moved, GraspTolerance(position=0.04))[0]
    state = step_cube(CubeState.at_rest(*planar_pose(moved)), T_se, 0, 1, GraspTolerance(position=0.04))
    assert state.event == CubeEvent.CAPTURED
    up = translate([0, 0, 0.05]) @ T_se
    assert (
        step_cube(state, up, 1, 0, place_tol=PlaceTolerance(max_drop_height=0.06)).event == CubeEvent.RELEASED
    )
    assert step_cube(state, up, 1, 0).event == CubeEvent.DROPPED


def test_batched_step_equals_scalar_steps(nominal):
    T_se, T_sc = nominal
    xs = np.array([1.0, 1.05, 1.0])
    batch = CubeState.at_rest(xs, 0.0, 0.0)
    assert batch.T_sc.shape == (3, 4, 4) and batch.grasped.shape == (3,)
    T_se_b = np.stack([T_se] * 3)
    prev, now = np.array([0.0, 0.0, 1.0]), np.array([1.0, 1.0, 1.0])
    out = step_cube(batch, T_se_b, prev, now)
    assert out.note == ""
    assert out.event.tolist() == [CubeEvent.CAPTURED, CubeEvent.CLOSED_ON_NOTHING, CubeEvent.NONE]
    for i in range(3):
        single = step_cube(CubeState.at_rest(xs[i], 0.0, 0.0), T_se, prev[i], now[i])
        assert int(single.event) == int(out.event[i])
        assert bool(single.grasped) == bool(out.grasped[i])
        np.testing.assert_array_equal(single.T_sc, out.T_sc[i])
    # Carry and release in the batch: only the held cube moves, then it is dropped.
    up = np.stack([translate([0, 0, 0.1]) @ T_se] * 3)
    out = step_cube(out, up, now, np.zeros(3))
    assert out.event.tolist() == [CubeEvent.DROPPED, CubeEvent.NONE, CubeEvent.NONE]
    np.testing.assert_allclose(out.drop_height[0], 0.1)
    assert np.isnan(out.drop_height[1:]).all()
    np.testing.assert_allclose(out.T_sc[0], T_sc, atol=1e-12)


# --- resting yaw and rest pose ---------------------------------------------------------------------------


def test_rest_yaw_of_upright_and_tilted_cubes():
    assert rest_yaw(cube_pose(0, 0, 0.3)) == pytest.approx(0.3)
    assert rest_yaw(cube_pose(0, 0, -2.5)) == pytest.approx(-2.5)
    # Tilted 20 deg about its own x axis: x stays horizontal, yaw unchanged.
    assert rest_yaw(cube_pose(0, 0, 0.3) @ rot_x(math.radians(20))) == pytest.approx(0.3)
    # Tilted 60 deg about x: it settles on a y face; the reference is then the cube's z axis,
    # heading 0.3 - 90 deg.
    assert rest_yaw(cube_pose(0, 0, 0.3) @ rot_x(math.radians(60))) == pytest.approx(0.3 - np.pi / 2)
    batch = np.stack([cube_pose(0, 0, a) for a in (0.1, 0.2, 0.3)])
    np.testing.assert_allclose(rest_yaw(batch), [0.1, 0.2, 0.3])


@settings(deadline=None, max_examples=200)
@given(
    yaw=st.floats(-np.pi, np.pi, allow_nan=False),
    tilt=st.floats(-np.pi, np.pi, allow_nan=False),
    about_y=st.booleans(),
)
def test_rest_yaw_is_yaw_modulo_90_after_any_tip_over_a_horizontal_axis(yaw, tilt, about_y):
    tipped = cube_pose(0.2, -0.3, yaw) @ (rot_y(tilt) if about_y else rot_x(tilt)) @ translate([0, 0, 0.1])
    rest = rest_pose(tipped)
    assert rest[2, 3] == REST_HEIGHT
    np.testing.assert_allclose(rest[:2, 3], tipped[:2, 3])
    assert float(place_errors(rest, (*tipped[:2, 3], yaw)).yaw) == pytest.approx(0.0, abs=1e-9)


def test_rest_pose_and_planar_pose():
    high = cube_pose(0.4, 0.5, 1.0) @ translate([0, 0, 0.3]) @ rot_x(0.1)
    rest = rest_pose(high)
    np.testing.assert_allclose(rest, cube_pose(0.4, 0.5, 1.0), atol=1e-12)
    np.testing.assert_allclose(planar_pose(rest), [0.4, 0.5, 1.0])


# --- place check ------------------------------------------------------------------------------------------


def _rests(metres: float, degrees: float) -> str:
    return f"cube rests {metres:.3f} m and {degrees:.1f} deg (modulo 90 deg) from the goal"


def _yaw_off(degrees: float) -> str:
    return f"cube yaw {degrees:.1f} deg off the goal modulo 90 deg (max 10.0)"


@pytest.mark.parametrize(
    ("dx", "dy", "dyaw_deg", "placed", "reason"),
    [
        (0.0, 0.0, 0.0, True, _rests(0.0, 0.0)),
        (0.015, 0.0, 0.0, True, _rests(0.015, 0.0)),
        (0.0, -0.025, 0.0, False, "cube rests 0.025 m from the goal (max 0.02)"),
        (0.0, 0.0, 89.0, True, _rests(0.0, 1.0)),
        (0.0, 0.0, -9.0, True, _rests(0.0, 9.0)),
        (0.0, 0.0, 12.0, False, _yaw_off(12.0)),
        (0.0, 0.0, 45.0, False, _yaw_off(45.0)),
        (0.0, 0.0, 180.0, True, _rests(0.0, 0.0)),
        (0.03, 0.0, 70.0, False, "cube rests 0.030 m from the goal (max 0.02); " + _yaw_off(20.0)),
    ],
)
def test_place_check(dx, dy, dyaw_deg, placed, reason):
    rest = cube_pose(GOAL[0] + dx, GOAL[1] + dy, GOAL[2] + math.radians(dyaw_deg))
    assert place_check(rest, GOAL) == (placed, reason)


def test_place_check_yaw_89_deg_off_is_1_deg_off():
    e = place_errors(cube_pose(0.0, -1.0, GOAL[2] + math.radians(89)), GOAL)
    assert float(e.yaw) == pytest.approx(math.radians(1))
    assert float(e.position) == pytest.approx(0.0, abs=1e-15)


def test_place_check_counts_height_and_tolerance():
    held = translate([0, 0, 0.1]) @ cube_pose(*GOAL)
    assert place_check(held, GOAL) == (False, "cube rests 0.100 m from the goal (max 0.02)")
    assert place_check(cube_pose(0.0, -1.03, GOAL[2]), GOAL, PlaceTolerance(position=0.05))[0]
    with pytest.raises(ValueError, match=r"goal must have shape \(3,\)"):
        place_check(cube_pose(*GOAL), (0.0, 1.0))


# --- replay of whole rollouts ---------------------------------------------------------------------


def test_replay_full_rollout_succeeds():
    configs, gripper = full_rollout()
    v = replay(configs, gripper, START, GOAL)
    assert (v.grasped, v.placed, v.success) == (True, True, True)
    assert (v.grasp_row, v.release_row) == (100, 370)
    np.testing.assert_allclose(v.final_cube, GOAL, atol=1e-9)
    assert v.drop_height == pytest.approx(0.0, abs=1e-12)
    assert v.position_error == pytest.approx(0.0, abs=1e-12)
    assert v.yaw_error == pytest.approx(0.0, abs=1e-12)
    assert [row for row, _ in v.events] == [100, 370]
    assert v.reason == (
        "Success: the cube was grasped at row 100 and released at row 370 0.000 m above its resting "
        "height; it rests 0.000 m and 0.0 deg (modulo 90 deg) from the goal."
    )


def test_track_cube_follows_gripper_rigidly_while_grasped():
    configs, gripper = full_rollout()
    track = track_cube(configs, gripper, START)
    T_se = ee_pose(configs)
    assert track.T_sc.shape == (490, 4, 4)
    assert np.flatnonzero(track.grasped).tolist() == list(range(100, 370))
    rel = trans_inv(T_se[100:370]) @ track.T_sc[100:370]
    np.testing.assert_allclose(rel, np.broadcast_to(T_EC, rel.shape), atol=1e-12)
    # Before the capture and after the release the cube stays put while the arm moves.
    np.testing.assert_array_equal(track.T_sc[:100], np.broadcast_to(cube_pose(*START), (100, 4, 4)))
    np.testing.assert_allclose(track.T_sc[370:], np.broadcast_to(cube_pose(*GOAL), (120, 4, 4)), atol=1e-12)
    # Mid-carry it is up in the air, as high as the lifted gripper.
    assert track.T_sc[250, 2, 3] == pytest.approx(T_se[250, 2, 3])
    assert track.T_sc[250, 2, 3] > REST_HEIGHT + 0.05
    assert [(r, e) for r, e, _ in track.events] == [(100, CubeEvent.CAPTURED), (370, CubeEvent.RELEASED)]


def test_replay_closed_on_nothing():
    configs, gripper = full_rollout()
    v = replay(configs, gripper, (1.1, 0.0, 0.0), GOAL)
    assert (v.grasped, v.placed, v.success) == (False, False, False)
    assert (v.grasp_row, v.release_row) == (None, None)
    np.testing.assert_allclose(v.final_cube, (1.1, 0.0, 0.0))
    assert v.reason == (
        "Failure: at row 100 the gripper closed on nothing: cube centre 0.100 m from the gripper "
        "(max 0.02); the cube was never picked up."
    )
    assert v.position_error == pytest.approx(math.hypot(1.1, 1.0))


def test_replay_gripper_never_closes():
    configs, gripper = full_rollout()
    v = replay(configs, np.zeros_like(gripper), START, GOAL)
    assert (v.grasped, v.placed, v.success, v.events) == (False, False, False, ())
    assert v.reason == "Failure: the gripper never closed, so the cube was never picked up."
    np.testing.assert_allclose(v.final_cube, START)


def test_replay_never_released():
    configs, gripper = full_rollout()
    gripper[100:] = 1
    v = replay(configs, gripper, START, GOAL)
    assert (v.grasped, v.placed, v.success) == (True, False, False)
    assert (v.grasp_row, v.release_row, v.drop_height) == (100, None, None)
    height = ee_pose(configs[-1])[2, 3] - REST_HEIGHT  # {e}'s origin is the cube centre
    assert v.reason == (
        f"Failure: the cube was grasped at row 100 but never released; it ends in the gripper "
        f"{height:.3f} m above its resting height."
    )
    assert height > 0.05


def test_replay_second_close_on_nothing_is_only_noted():
    configs, gripper = full_rollout()
    gripper[460:] = 1  # rows 440..489 lift the arm, so at row 460 {e} is above the placed cube
    v = replay(configs, gripper, START, GOAL)
    assert (v.grasped, v.placed, v.success) == (True, True, True)
    assert (v.grasp_row, v.release_row) == (100, 370)
    assert [row for row, _ in v.events] == [100, 370, 460]
    assert v.events[2][1].startswith("closed on nothing: cube centre")
    assert v.reason.endswith("from the goal. The gripper also closed on nothing at row 460.")


def test_replay_regrasp_after_release_uses_latest_hold():
    configs, gripper = full_rollout()
    gripper[400:440] = 1  # close again on the placed cube (arm still at the goal grasp), then open
    v = replay(configs, gripper, START, GOAL)
    assert (v.grasp_row, v.release_row) == (400, 440)
    assert v.success
    assert [row for row, _ in v.events] == [100, 370, 400, 440]


def test_replay_dropped_on_goal_is_placed_but_no_success():
    configs, gripper = full_rollout()
    gripper[320:] = 0  # open at row 320, the arm still up above the goal
    land = rest_pose(ee_pose(configs[320]) @ T_EC)
    drop = ee_pose(configs[320])[2, 3] - REST_HEIGHT
    goal = tuple(planar_pose(land))
    v = replay(configs, gripper, START, goal)
    assert (v.grasped, v.placed, v.success) == (True, True, False)
    assert (v.grasp_row, v.release_row) == (100, 320)
    assert v.drop_height == pytest.approx(drop)
    assert drop > 0.03
    assert v.reason == (
        f"Failure: the cube was grasped at row 100 and dropped at row 320 from {drop:.3f} m above its "
        "resting height (max 0.03); it rests 0.000 m and 0.0 deg (modulo 90 deg) from the goal."
    )


def test_replay_released_off_goal():
    configs, gripper = full_rollout()
    v = replay(configs, gripper, START, (0.05, -1.0, -np.pi / 2))
    assert (v.grasped, v.placed, v.success) == (True, False, False)
    assert v.position_error == pytest.approx(0.05)
    assert v.reason.endswith("0.000 m above its resting height; cube rests 0.050 m from the goal (max 0.02).")


def test_replay_gripper_closed_on_first_row_closes_at_row_0():
    configs = np.repeat(Q_PICK[None], 10, axis=0)
    v = replay(configs, np.ones(10), START, GOAL)
    assert (v.grasped, v.grasp_row, v.release_row) == (True, 0, None)


@pytest.mark.parametrize(
    ("configs", "gripper", "match"),
    [
        (np.zeros((5, 12)), np.zeros(4), r"gripper must have shape \(5,\)"),
        (np.zeros((5, 13)), np.zeros(5), r"configs must have shape"),
        (np.zeros(12), np.zeros(1), r"configs must have shape \(N, 12\)"),
        (np.zeros((5, 12)), np.full(5, 2.0), r"gripper values must lie in \[0, 1\]"),
        (np.full((5, 12), np.nan), np.zeros(5), "configs must be finite"),
    ],
)
def test_replay_validates_inputs(configs, gripper, match):
    with pytest.raises(ValueError, match=match):
        replay(configs, gripper, START, GOAL)


def _track_row_by_row(configs, gripper, cube_initial):
    """``step_cube`` on every row in turn: the definition ``track_cube`` must reproduce."""
    T_se = ee_pose(configs)
    state = CubeState.at_rest(*cube_initial)
    poses, grasped, events, prev = [], [], [], 0.0
    for row, (T, now) in enumerate(zip(T_se, gripper, strict=True)):
        state = step_cube(state, T, prev, now)
        poses.append(state.T_sc)
        grasped.append(bool(state.grasped))
        prev = now
        if state.event != CubeEvent.NONE:
            events.append((row, CubeEvent(int(state.event)), state.note))
    return np.array(poses), np.array(grasped), tuple(events), state


@pytest.mark.parametrize(
    ("edit", "start"),
    [
        (lambda g: None, START),  # capture at 100, release at 370
        (lambda g: g.__setitem__(slice(320, None), 0), START),  # dropped from above
        (lambda g: g.__setitem__(slice(400, 440), 1), START),  # regrasp after the release
        (lambda g: g.__setitem__(slice(460, None), 1), START),  # closes on nothing at the end
        (lambda g: g.__setitem__(slice(100, None), 1), START),  # never released, held at the last row
        (lambda g: g.__setitem__(slice(0, 3), 1), START),  # closed on row 0, edges on early rows
        (lambda g: g.__setitem__(slice(None), np.tile([0.0, 0.7, 0.3, 1.0, 0.5], 98)), START),  # fractional
        (lambda g: None, (1.1, 0.0, 0.0)),  # closes on nothing
    ],
)
def test_track_cube_equals_step_cube_on_every_row_bit_for_bit(edit, start):
    configs, gripper = full_rollout()
    edit(gripper)
    track = track_cube(configs, gripper, start)
    poses, grasped, events, final = _track_row_by_row(configs, gripper, start)
    np.testing.assert_array_equal(track.T_sc, poses)
    np.testing.assert_array_equal(track.grasped, grasped)
    assert track.events == events
    for f in dataclasses.fields(CubeState):
        a, b = getattr(track.final, f.name), getattr(final, f.name)
        assert type(a) is type(b), f.name
        assert a == b if isinstance(a, str) else np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name

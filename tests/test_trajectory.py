import modern_robotics as mr
import numpy as np
import pytest

from youbot_env.core import _kernels as K
from youbot_env.core.params import DT, T_SE_INITIAL_REFERENCE
from youbot_env.core.se3 import log3, log6, trans_inv
from youbot_env.core.task import Task, check_tasks, cube_pose, grasp_frames
from youbot_env.core.trajectory import (
    HOLD_SEGMENTS,
    SEGMENT_NAMES,
    TIME_SCALING_PEAK_RATE,
    Trajectory,
    plan_references,
    plan_twists,
    reference_from_task,
    reference_trajectory,
    segment_durations,
    segment_waypoints,
    time_scaling,
)

TASK = Task()
FAR_TASK = Task(cube_initial=(3.0, 2.0, 1.0))
V_MAX, W_MAX = 0.25, 0.5


def waypoints(task=TASK):
    return segment_waypoints(
        task.T_se_initial, task.T_sc_initial, task.T_sc_final, task.T_ce_grasp, task.T_ce_standoff
    )


def segment_ends(traj):
    """Index of the last row of each segment."""
    return np.flatnonzero(np.diff(traj.segment, append=-1) != 0)


@pytest.fixture(scope="module")
def traj():
    return reference_from_task(TASK)


def test_segment_names():
    assert SEGMENT_NAMES == ("standoff", "down", "close", "up", "carry", "down", "open", "up")


def test_first_row_is_initial_pose_exactly(traj):
    np.testing.assert_array_equal(traj.poses[0], TASK.T_se_initial)
    assert traj.gripper[0] == 0.0
    assert traj.segment[0] == 0


def test_last_row_is_goal_standoff_exactly(traj):
    np.testing.assert_array_equal(traj.poses[-1], TASK.T_sc_final @ TASK.T_ce_standoff)
    assert traj.gripper[-1] == 0.0
    assert traj.segment[-1] == 7


@pytest.mark.parametrize("method", ["screw", "cartesian"])
def test_segment_ends_hit_the_waypoints(method):
    tr = reference_from_task(TASK, method=method)
    W = waypoints()
    ends = segment_ends(tr)
    assert len(ends) == 8
    np.testing.assert_allclose(tr.poses[ends], W[1:], atol=1e-12)
    # Named targets, spelled out once more.
    g, so = TASK.T_ce_grasp, TASK.T_ce_standoff
    c0, c1 = TASK.T_sc_initial, TASK.T_sc_final
    for idx, target in zip(
        ends, [c0 @ so, c0 @ g, c0 @ g, c0 @ so, c1 @ so, c1 @ g, c1 @ g, c1 @ so], strict=True
    ):
        np.testing.assert_allclose(tr.poses[idx], target, atol=1e-12)


def test_screw_and_cartesian_share_endpoints():
    a = reference_from_task(TASK, method="screw")
    b = reference_from_task(TASK, method="cartesian")
    np.testing.assert_allclose(a.poses[segment_ends(a)], b.poses[segment_ends(b)], atol=1e-12)
    np.testing.assert_array_equal(a.poses[0], b.poses[0])
    # The paths between do differ (the carry segment both translates and turns).
    mid_a = a.poses[a.segment == 4][len(a.poses[a.segment == 4]) // 2]
    mid_b = b.poses[b.segment == 4][len(b.poses[b.segment == 4]) // 2]
    assert np.abs(mid_a - mid_b).max() > 1e-3


@pytest.mark.parametrize("k", [1, 3])
def test_row_counts_follow_durations(k):
    tr = reference_from_task(TASK, k=k)
    assert tr.dt == pytest.approx(DT / k)
    counts = np.bincount(tr.segment, minlength=8)
    counts[0] -= 1  # row 0 (the initial pose) carries segment 0 but is not one of its samples
    expected = [round(d * k / DT) for d in tr.durations]
    assert counts.tolist() == expected
    for d, n in zip(tr.durations, expected, strict=True):
        assert d * k / DT == pytest.approx(n, abs=1e-9)  # a whole number of rows
    assert len(tr) == 1 + sum(expected)
    assert len(tr.rows()) == len(tr)


def test_k_refines_without_changing_durations():
    a, b = reference_from_task(TASK, k=1), reference_from_task(TASK, k=3)
    assert a.durations == b.durations
    np.testing.assert_allclose(b.poses[::3], a.poses, atol=1e-12)


def test_gripper_changes_exactly_twice_at_the_right_rows(traj):
    assert set(np.unique(traj.gripper)) == {0.0, 1.0}
    changes = np.flatnonzero(np.diff(traj.gripper)) + 1
    assert len(changes) == 2
    first_close = np.flatnonzero(traj.segment == 2)[0]
    first_open = np.flatnonzero(traj.segment == 6)[0]
    assert changes.tolist() == [first_close, first_open]
    assert traj.gripper[first_close - 1] == 0.0 and traj.gripper[first_close] == 1.0
    assert traj.gripper[first_open - 1] == 1.0 and traj.gripper[first_open] == 0.0


def test_hold_segments_keep_the_pose_with_the_new_flag(traj):
    for i, flag in zip(HOLD_SEGMENTS, (1.0, 0.0), strict=True):
        rows = np.flatnonzero(traj.segment == i)
        assert len(rows) >= 63
        # The hold repeats the previous segment's last pose, and that row keeps its own flag.
        np.testing.assert_array_equal(
            traj.poses[rows], np.broadcast_to(traj.poses[rows[0] - 1], (len(rows), 4, 4))
        )
        assert np.all(traj.gripper[rows] == flag)
        assert traj.gripper[rows[0] - 1] == 1.0 - flag


def test_hold_segments_at_least_63_rows_at_k1():
    tr = reference_from_task(TASK, gripper_time=0.625)
    for i in HOLD_SEGMENTS:
        assert np.count_nonzero(tr.segment == i) == 63
        assert tr.durations[i] == 0.63


def test_poses_are_in_se3(traj):
    for tr in (traj, reference_from_task(FAR_TASK, method="cartesian", time_scaling="cubic")):
        R = tr.poses[:, :3, :3]
        np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
        np.testing.assert_array_equal(tr.poses[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(tr), 4)))


def steps(tr):
    """Largest position step (m) and rotation step (rad) between consecutive rows."""
    dp = np.linalg.norm(np.diff(tr.poses[:, :3, 3], axis=0), axis=-1)
    R = tr.poses[:, :3, :3]
    dR = np.swapaxes(R[:-1], 1, 2) @ R[1:]
    dtheta = np.linalg.norm(log3(dR), axis=-1)
    return dp.max(), dtheta.max()


@pytest.mark.parametrize("task", [TASK, FAR_TASK], ids=["default", "far"])
@pytest.mark.parametrize("method", ["screw", "cartesian"])
@pytest.mark.parametrize("scaling", ["cubic", "quintic"])
@pytest.mark.parametrize("k", [1, 3])
def test_continuity_respects_speed_limits(task, method, scaling, k):
    tr = reference_from_task(task, method=method, time_scaling=scaling, k=k)
    dp, dtheta = steps(tr)
    assert dp <= V_MAX * tr.dt * 1.01
    assert dtheta <= W_MAX * tr.dt * 1.01


def test_far_cube_takes_longer_within_limits(traj):
    far = reference_from_task(FAR_TASK)
    assert far.durations[0] > traj.durations[0]
    assert far.durations[4] > traj.durations[4]
    assert len(far) > len(traj)
    dp, _ = steps(far)
    assert dp <= V_MAX * DT * 1.01


def test_speed_limit_is_tight_on_long_segments():
    # On the long carry the duration comes from the speed limit, so the peak step is close to it.
    tr = reference_from_task(FAR_TASK, method="cartesian")
    dp, _ = steps(tr)
    assert dp > 0.95 * V_MAX * DT


def test_duration_rule_by_hand():
    W = waypoints()
    for method in ("screw", "cartesian"):
        for scaling, c in TIME_SCALING_PEAK_RATE.items():
            d = segment_durations(W, method=method, time_scaling=scaling)
            rel = trans_inv(W[:-1]) @ W[1:]
            V = log6(rel)
            if method == "screw":
                length = np.linalg.norm(V[:, 3:], axis=-1)
            else:
                length = np.linalg.norm(W[1:, :3, 3] - W[:-1, :3, 3], axis=-1)
            angle = np.linalg.norm(V[:, :3], axis=-1)
            raw = np.maximum(c * np.maximum(length / V_MAX, angle / W_MAX), 1.0)
            expected = np.ceil(np.round(raw / DT, 6)) * DT
            expected[list(HOLD_SEGMENTS)] = 0.63
            np.testing.assert_allclose(d, expected, atol=1e-12)
            assert all(
                x >= r - 1e-12
                for x, r in zip(np.delete(d, HOLD_SEGMENTS), np.delete(raw, HOLD_SEGMENTS), strict=True)
            )


def test_min_duration_floor_and_whole_rows():
    # A tiny move is floored at min_duration; an odd min_duration rounds UP to whole 0.01 s rows.
    so = TASK.T_sc_initial @ TASK.T_ce_standoff
    near = so.copy()
    near[0, 3] += 1e-4
    tr = reference_trajectory(near, TASK.T_sc_initial, TASK.T_sc_final, TASK.T_ce_grasp, TASK.T_ce_standoff,
                              min_duration=1.234)  # fmt: skip
    assert tr.durations[0] == 1.24
    assert np.count_nonzero(tr.segment == 0) == 1 + 124
    d = segment_durations(waypoints(), gripper_time=0.7)
    assert d[2] == d[6] == 0.7


def test_documented_example_numbers(traj):
    assert len(traj) == 2595
    assert traj.durations == (8.37, 1.13, 0.63, 1.13, 11.79, 1.13, 0.63, 1.13)


def test_defaults_initial_pose_is_capstone_reference(traj):
    np.testing.assert_array_equal(traj.poses[0], T_SE_INITIAL_REFERENCE)


# ----- time scaling -------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["cubic", "quintic"])
def test_time_scaling_boundary_conditions(kind):
    h = 1e-6
    s = lambda u: time_scaling(np.asarray(u, dtype=float), kind)  # noqa: E731
    assert s(0.0) == 0.0 and s(1.0) == 1.0
    assert abs((s(h) - s(0.0)) / h) < 1e-5
    assert abs((s(1.0) - s(1.0 - h)) / h) < 1e-5
    u = np.linspace(0, 1, 10001)
    ds = np.gradient(s(u), u)
    assert ds.max() == pytest.approx(TIME_SCALING_PEAK_RATE[kind], rel=1e-6)
    assert np.all(np.diff(s(u)) >= 0)


def test_time_scaling_formulas():
    u = np.linspace(0, 1, 7)
    np.testing.assert_allclose(time_scaling(u, "cubic"), 3 * u**2 - 2 * u**3, atol=1e-15)
    np.testing.assert_allclose(time_scaling(u, "quintic"), 10 * u**3 - 15 * u**4 + 6 * u**5, atol=1e-15)
    for t in u * 2.0:
        assert time_scaling(np.array(t / 2.0), "cubic") == pytest.approx(mr.CubicTimeScaling(2.0, t))
        assert time_scaling(np.array(t / 2.0), "quintic") == pytest.approx(mr.QuinticTimeScaling(2.0, t))


# ----- modern_robotics oracle --------------------------------------------------------------


@pytest.mark.parametrize(
    ("method", "mr_fn", "seg", "scaling", "order"),
    [
        ("screw", mr.ScrewTrajectory, 4, "quintic", 5),
        ("cartesian", mr.CartesianTrajectory, 4, "quintic", 5),
        ("screw", mr.ScrewTrajectory, 0, "cubic", 3),
        ("cartesian", mr.CartesianTrajectory, 0, "cubic", 3),
    ],
)
def test_segment_matches_modern_robotics(method, mr_fn, seg, scaling, order):
    tr = reference_from_task(TASK, method=method, time_scaling=scaling, k=2)
    W = waypoints()
    rows = np.flatnonzero(tr.segment == seg)
    if seg == 0:
        rows = rows[1:]  # row 0 is the start pose, not a sample of the segment
    n = len(rows)
    Tf = tr.durations[seg]
    # mr samples t = j Tf / (N - 1), j = 0..N-1; with N = n + 1 its samples 1..n are our rows.
    full = np.array(mr_fn(W[seg], W[seg + 1], Tf, n + 1, order))
    np.testing.assert_allclose(full[0], W[seg], atol=1e-12)
    ref = full[1:]
    # mr rounds a rotation exponent s * theta below 1e-6 (its NearZero) down to no rotation at all,
    # an error of up to 1e-6 in the first few samples; hold those to that, the rest to 1e-9.
    theta = np.linalg.norm(log3(W[seg, :3, :3].T @ W[seg + 1, :3, :3]))
    coarse = theta * time_scaling(np.arange(1, n + 1) / n, scaling) < 1e-5
    np.testing.assert_allclose(tr.poses[rows][~coarse], ref[~coarse], atol=1e-9)
    np.testing.assert_allclose(tr.poses[rows][coarse], ref[coarse], atol=2e-6)
    assert np.count_nonzero(~coarse) > 0.9 * n


# ----- the lane evaluator -------------------------------------------------------------------


def test_lane_evaluator_holds_the_last_row_past_the_end(traj):
    W = waypoints()
    ends = np.cumsum(np.round(np.array(traj.durations) / DT).astype(np.int64))
    out = np.empty((len(traj) + 3, 4, 4))
    K.reference_rows_all(W, plan_twists(W, "screw"), ends, 0, 1, out)
    np.testing.assert_array_equal(out[: len(traj)], traj.poses)
    np.testing.assert_array_equal(out[len(traj) :], np.broadcast_to(W[-1], (3, 4, 4)))


def test_screw_twists_are_log6_of_the_relative_poses():
    # The kernels' own 4 x 4 product; modern_robotics' MatrixLog6 is the oracle.
    W = waypoints()
    V = plan_twists(W, "screw")
    np.testing.assert_allclose(V, log6(trans_inv(W[:-1]) @ W[1:]), rtol=0, atol=1e-12)
    for i in range(len(V)):
        expected = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(W[i]) @ W[i + 1]))
        np.testing.assert_allclose(V[i], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("kind", "numpy_form"),
    [
        ("cubic", lambda u: u * u * (3.0 - 2.0 * u)),
        ("quintic", lambda u: u**3 * (10.0 + u * (-15.0 + 6.0 * u))),
    ],
)
def test_time_scaling_is_the_numpy_polynomial_bit_for_bit(kind, numpy_form):
    u = np.random.default_rng(4).random(1000)
    np.testing.assert_array_equal(time_scaling(u, kind), numpy_form(u))


# ----- Scene 8 rows -------------------------------------------------------------------------


def test_rows_layout(traj):
    rows = traj.rows()
    assert rows.shape == (len(traj), 13)
    i = len(traj) // 2
    T = traj.poses[i]
    expected = [T[0, 0], T[0, 1], T[0, 2], T[1, 0], T[1, 1], T[1, 2], T[2, 0], T[2, 1], T[2, 2],
                T[0, 3], T[1, 3], T[2, 3], traj.gripper[i]]  # fmt: skip
    np.testing.assert_array_equal(rows[i], expected)
    np.testing.assert_array_equal(rows[0], [0, 0, 1, 0, 1, 0, -1, 0, 0, 0, 0, 0.5, 0])
    assert not np.any(np.all(rows == 0, axis=1))  # no stray all-zero row


def test_trajectory_is_read_only(traj):
    with pytest.raises(ValueError):
        traj.poses[0, 0, 0] = 5.0
    with pytest.raises(ValueError):
        traj.gripper[0] = 1.0


def test_trajectory_copies_its_inputs():
    poses = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    tr = Trajectory(poses=poses, gripper=np.zeros(3), segment=np.zeros(3, dtype=int), dt=0.01, durations=())
    poses[0, 0, 3] = 9.0
    assert tr.poses[0, 0, 3] == 0.0
    assert poses.flags.writeable
    with pytest.raises(ValueError, match=r"Trajectory needs poses \(N, 4, 4\)"):
        Trajectory(poses=poses, gripper=np.zeros(2), segment=np.zeros(3, dtype=int), dt=0.01, durations=())


def test_inputs_are_not_mutated():
    args = [TASK.T_se_initial.copy(), TASK.T_sc_initial, TASK.T_sc_final, TASK.T_ce_grasp, TASK.T_ce_standoff]
    before = [a.copy() for a in args]
    reference_trajectory(*args)
    for a, b in zip(args, before, strict=True):
        np.testing.assert_array_equal(a, b)


def test_reference_from_task_matches_explicit_call():
    task = Task(cube_initial=(1.2, 0.3, 0.4), cube_goal=(0.2, -1.1, -1.0))
    grasp, standoff = grasp_frames(standoff_height=0.2)
    task = Task(
        cube_initial=task.cube_initial, cube_goal=task.cube_goal, T_ce_grasp=grasp, T_ce_standoff=standoff
    )
    a = reference_from_task(task, k=2, method="cartesian")
    b = reference_trajectory(
        task.T_se_initial, cube_pose(1.2, 0.3, 0.4), cube_pose(0.2, -1.1, -1.0), grasp, standoff,
        k=2, method="cartesian",
    )  # fmt: skip
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.durations == b.durations


def test_half_turn_carry_is_handled():
    # Goal yaw differs by pi: log6 is at its singular angle; the segment must still end on target.
    task = Task(cube_initial=(1.0, 0.0, 0.0), cube_goal=(-1.0, 0.0, np.pi))
    for method in ("screw", "cartesian"):
        tr = reference_from_task(task, method=method)
        np.testing.assert_allclose(tr.poses[segment_ends(tr)], waypoints(task)[1:], atol=1e-12)
        dp, dtheta = steps(tr)
        assert dp <= V_MAX * DT * 1.01 and dtheta <= W_MAX * DT * 1.01


# ----- validation ---------------------------------------------------------------------------

BAD_POSE = np.diag([1.0, 1.0, -1.0, 1.0])  # a reflection


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k": 0}, r"k must be an integer in \[1, inf\), got 0"),
        ({"method": "linear"}, r"method must be one of \['screw', 'cartesian'\], got 'linear'"),
        ({"time_scaling": "linear"}, r"time_scaling must be one of"),
        ({"max_linear_speed": 0.0}, r"max_linear_speed must be a finite number in \(0, inf\)"),
        ({"max_angular_speed": -1.0}, r"max_angular_speed"),
        ({"max_linear_speed": float("nan")}, r"max_linear_speed"),
        ({"min_duration": 0.0}, r"min_duration"),
        ({"gripper_time": 0.5}, r"gripper_time must be >= 0.625 s"),
        ({"gripper_time": -1.0}, r"gripper_time"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        reference_from_task(TASK, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k": 1.5}, r"k must be an integer in \[1, inf\), got 1.5 \(float\)"),
        ({"k": True}, r"k must be an integer in \[1, inf\), got True \(bool\)"),
        ({"time_scaling": 5}, r"time_scaling must be one of \['cubic', 'quintic'\], got 5 \(int\)"),
        ({"max_linear_speed": "fast"}, r"max_linear_speed must be a real number in \(0, inf\), got 'fast'"),
    ],
)
def test_options_of_the_wrong_kind_raise_type_error(kwargs, match):
    with pytest.raises(TypeError, match=match):
        reference_from_task(TASK, **kwargs)


@pytest.mark.parametrize(
    "name", ["T_se_initial", "T_sc_initial", "T_sc_final", "T_ce_grasp", "T_ce_standoff"]
)
def test_bad_poses_raise(name):
    args = {
        "T_se_initial": TASK.T_se_initial,
        "T_sc_initial": TASK.T_sc_initial,
        "T_sc_final": TASK.T_sc_final,
        "T_ce_grasp": TASK.T_ce_grasp,
        "T_ce_standoff": TASK.T_ce_standoff,
    }
    args[name] = BAD_POSE
    with pytest.raises(ValueError, match=rf"{name} must be in SE\(3\)"):
        reference_trajectory(**args)
    args[name] = np.eye(3)
    with pytest.raises(ValueError, match=rf"{name} must have shape \(4, 4\)"):
        reference_trajectory(**args)


def test_plan_references_validates_its_batch_and_settings():
    W = waypoints()
    with pytest.raises(ValueError, match=r"waypoints must have shape \(L, 9, 4, 4\), got \(9, 4, 4\)"):
        plan_references(W)
    with pytest.raises(ValueError, match=r"k must be an integer in \[1, inf\), got 0"):
        plan_references(W[None], k=0)
    with pytest.raises(ValueError, match=r"gripper_time must be >= 0.625"):
        plan_references(W[None], gripper_time=0.5)
    with pytest.raises(ValueError, match=r"reference_trajectory plans one reference"):
        reference_trajectory(*(np.stack([T, T]) for T in (W[0], W[1], W[5], np.eye(4), np.eye(4))))


def test_segment_durations_validates_waypoints():
    with pytest.raises(ValueError, match=r"waypoints must have shape \(9, 4, 4\)"):
        segment_durations(waypoints()[:8])
    with pytest.raises(ValueError, match=r"time_scaling must be one of"):
        time_scaling(np.array([0.5]), "quartic")


# ----- the task's workspace rule --------------------------------------------------------------


@pytest.mark.parametrize(
    ("start", "goal", "match"),
    [
        ((9.0, 0.0, 0.0), (0.0, -1.0, 0.0), "cube_initial is out of reach: its centre is 9 m"),
        ((1.0, 0.0, 0.0), (0.0, 7.0, 0.0), "cube_goal is out of reach: its centre is 7 m"),
        ((1.0, 0.0, 0.0), (1.02, 0.0, 0.0), "overlap: centres 0.020 m apart, need >= 0.1 m"),
    ],
)
def test_workspace_rule_one_pair_and_a_batch(start, goal, match):
    with pytest.raises(ValueError, match=match):
        Task(cube_initial=start, cube_goal=goal)
    ok = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
    check_tasks(np.array([ok[0]] * 3), np.array([ok[1]] * 3))  # no error
    with pytest.raises(ValueError, match=match):  # the first bad pair of a batch is reported
        check_tasks(np.array([ok[0], start, (9.5, 0.0, 0.0)]), np.array([ok[1], goal, (0.0, 0.0, 0.0)]))

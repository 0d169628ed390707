"""The batched engine and the perturbation models: layout, lanes, noise, physics of each perturbation."""

from __future__ import annotations

import numpy as np
import pytest

from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core.control import feedback_control
from youbot_env.core.cube import CubeEvent
from youbot_env.core.kinematics import chassis_twist, ee_pose
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL, JOINT_LIMITS
from youbot_env.core.se3 import trans_inv
from youbot_env.core.task import cube_pose
from youbot_env.sim import perturb
from youbot_env.sim.config import PERTURBED, EnvConfig
from youbot_env.sim.engine import (
    OBS_DIM,
    OBS_FIELDS,
    OBS_HIGH,
    OBS_INDEX,
    OBS_LOW,
    Engine,
    EngineConfig,
    EpisodeRanges,
    initial_errors,
    sample_episode,
    validate_options,
)

SEED = 20240613  # tests/conftest.py SEED: no randomness without a seed


def _engine(n: int, seeds: list[int], **cfg_kwargs) -> tuple[Engine, np.ndarray]:
    e = Engine(n, EnvConfig(**cfg_kwargs).engine_config())
    obs, _ = e.reset_lanes(np.arange(n), [np.random.default_rng(s) for s in seeds])
    return e, obs


def _perturbed() -> dict:
    return PERTURBED.overrides()


# --- observation layout ---------------------------------------------------------------------


def test_obs_index_covers_every_entry_once():
    covered = np.concatenate([np.arange(OBS_DIM)[s] for s in OBS_INDEX.values()])
    assert sorted(covered.tolist()) == list(range(OBS_DIM))
    assert OBS_LOW.shape == OBS_HIGH.shape == (OBS_DIM,)
    assert np.all(OBS_LOW <= OBS_HIGH)
    assert sum(len(f.labels) for f in OBS_FIELDS) == OBS_DIM


def test_obs_blocks_hold_what_their_names_say():
    e, _ = _engine(1, [SEED], **_perturbed())
    for _ in range(40):
        res = e.step(np.full((1, 9), 0.3))
    o, ix = res.obs[0], OBS_INDEX
    q_bel, q_true = e.q_bel[0], e.q_true[0]
    assert o[ix["cos_phi"]][0] == np.cos(q_bel[0]) and o[ix["sin_phi"]][0] == np.sin(q_bel[0])
    np.testing.assert_array_equal(o[ix["chassis_xy"]], q_bel[1:3])
    np.testing.assert_array_equal(o[ix["arm"]], q_bel[3:8])
    X = ee_pose(q_bel)
    np.testing.assert_array_equal(o[ix["X_R"]], X[:3, :3].ravel())
    np.testing.assert_array_equal(o[ix["X_p"]], X[:3, 3])
    row = int(e.steps[0])
    ref = e.reference(0)  # trajectory.reference_from_task of the lane's believed task
    np.testing.assert_array_equal(o[ix["X_d_R"]], ref.poses[row, :3, :3].ravel())
    np.testing.assert_array_equal(o[ix["X_d_next_p"]], ref.poses[row + 1, :3, 3])
    np.testing.assert_array_equal(np.r_[o[ix["X_err_w"]], o[ix["X_err_v"]]], res.info["Xerr"][0])
    T_ec = trans_inv(ee_pose(q_true)) @ e.cube.T_sc[0]
    np.testing.assert_allclose(o[ix["cube_p"]], T_ec[:3, 3], atol=1e-12)
    np.testing.assert_allclose(o[ix["cube_R"]], np.r_[T_ec[:3, 0], T_ec[:3, 1]], atol=1e-12)
    T_eg = trans_inv(ee_pose(q_true)) @ cube_pose(*e.cube_goal[0])
    np.testing.assert_allclose(o[ix["goal_p"]], T_eg[:3, 3], atol=1e-12)
    assert o[ix["segment"]].sum() == 1.0 and o[ix["segment"]][0] == 1.0
    assert o[ix["progress"]][0] == pytest.approx(40 / (e.ref_len[0] - 1))
    assert np.all((o >= OBS_LOW) & (o <= OBS_HIGH))


def test_integral_accumulates_the_observed_error():
    e, obs = _engine(1, [SEED])
    ix = OBS_INDEX
    total = np.r_[obs[0, ix["X_err_w"]], obs[0, ix["X_err_v"]]] * 0.01
    for _ in range(5):
        obs = e.step(np.zeros((1, 9))).obs
        total = total + np.r_[obs[0, ix["X_err_w"]], obs[0, ix["X_err_v"]]] * 0.01
    np.testing.assert_allclose(np.r_[obs[0, ix["integral_w"]], obs[0, ix["integral_v"]]], total, rtol=1e-12)


# --- lanes ------------------------------------------------------------------------------------


@pytest.mark.parametrize("cfg", [{}, _perturbed()], ids=["nominal", "perturbed"])
def test_a_lane_behaves_like_a_single_engine_with_its_seed(cfg):
    seeds = [11, SEED, 3]
    many, obs_many = _engine(3, seeds, **cfg)
    one, obs_one = _engine(1, [SEED], **cfg)
    policy = FeedforwardPIPolicy(many)
    np.testing.assert_array_equal(obs_many[1], obs_one[0])
    for _ in range(300):
        a_many, _ = policy.predict(obs_many)
        a_one, _ = policy.predict(obs_one[0])
        np.testing.assert_array_equal(a_many[1], a_one)
        obs_many = many.step(a_many).obs
        obs_one = one.step(a_one[None]).obs
        np.testing.assert_array_equal(obs_many[1], obs_one[0])
    np.testing.assert_array_equal(many.q_true[1], one.q_true[0])


def test_reset_lanes_leaves_other_lanes_alone():
    e, _ = _engine(2, [1, 2])
    for _ in range(10):
        e.step(np.full((2, 9), 0.2))
    q1, integral1 = e.q_true[1].copy(), e.integral[1].copy()
    obs, info = e.reset_lanes(np.array([True, False]), [np.random.default_rng(5)])
    assert obs.shape == (1, OBS_DIM) and e.steps.tolist() == [0, 10]
    np.testing.assert_array_equal(e.q_true[1], q1)
    np.testing.assert_array_equal(e.integral[1], integral1)
    assert info["cube_initial"].shape == (1, 3)


def test_reset_lanes_rejects_bad_arguments():
    e = Engine(2)
    with pytest.raises(ValueError, match="one generator per reset lane"):
        e.reset_lanes([0, 1], [np.random.default_rng(0)])
    with pytest.raises(ValueError, match="distinct indices"):
        e.reset_lanes([0, 0], [np.random.default_rng(0)] * 2)
    with pytest.raises(ValueError, match="lane mask"):
        e.reset_lanes(np.array([True]), [np.random.default_rng(0)])
    with pytest.raises(ValueError, match="actions must have shape"):
        e.step(np.zeros((1, 9)))


def test_the_kernel_reference_rows_are_reference_from_task_bit_for_bit():
    # A lane holds only its reference's plan; the kernel evaluates any row from it, and every row
    # must be the row of trajectory.reference_from_task, for any believed cube.
    from youbot_env.sim import _kernels as EK

    e, _ = _engine(64, list(range(64)), **_perturbed())
    for i in range(64):
        ref = e.reference(i)
        L = len(ref)
        assert e.ref_len[i] == L
        rows = np.empty((L + 2, 4, 4))
        lanes, at = np.full(L + 2, i), np.arange(L + 2)  # two rows past the end hold the last one
        EK.reference_rows(e._wp, e._twists, e._i, e._cfg, lanes, at, rows)
        np.testing.assert_array_equal(rows[:L], ref.poses)
        np.testing.assert_array_equal(rows[L:], ref.poses[[-1, -1]])
    ends = e._is["ends"]  # cumulative segment ends: the segment and gripper of every row
    ref = e.reference(5)
    seg = (np.arange(len(ref))[:, None] > ends[5]).sum(axis=1)
    np.testing.assert_array_equal(seg, ref.segment)


def test_a_batch_of_plans_is_the_plans_of_its_tasks(rng):
    # The engine plans all reset lanes in one call; lane i's plan must be its task's alone.
    from youbot_env.core.task import Task
    from youbot_env.core.trajectory import (
        plan_references,
        reference_from_task,
        segment_durations,
        segment_waypoints,
    )

    starts = rng.uniform([0.5, -0.5, -np.pi], [1.5, 0.5, np.pi], size=(300, 3))
    goals = rng.uniform([-0.5, -1.5, -np.pi], [0.5, -0.5, np.pi], size=(300, 3))
    tasks = [Task(tuple(s), tuple(g)) for s, g in zip(starts, goals, strict=True)]
    frames = [np.array([getattr(t, name) for t in tasks]) for name in ("T_sc_initial", "T_sc_final")]
    W = segment_waypoints(tasks[0].T_se_initial, *frames, tasks[0].T_ce_grasp, tasks[0].T_ce_standoff)
    plan = plan_references(W)
    for i in (0, 1, 150, 299):
        t = tasks[i]
        poses = (t.T_se_initial, t.T_sc_initial, t.T_sc_final, t.T_ce_grasp, t.T_ce_standoff)
        one = plan_references(segment_waypoints(*poses)[None])
        for batched, single in zip(plan, one, strict=True):
            np.testing.assert_array_equal(batched[i], single[0])
        assert 1 + plan.ends[i, -1] == len(reference_from_task(t))
    durations = np.array([segment_durations(w) for w in W])
    np.testing.assert_array_equal(np.round(plan.steps * 0.01, 2), durations)


def test_a_long_episode_observes_every_reference_row():
    # The step kernel keeps X_d,next of one step as X_d of the next: every row still matches.
    e = Engine(1)
    opts = {"cube_initial": (3.0, 2.0, 0.0), "cube_goal": (-3.0, -2.0, 0.0)}
    obs, info = e.reset_lanes([0], [np.random.default_rng(0)], [opts])
    ref = e.reference(0)
    L = int(info["reference_length"][0])
    assert L == len(ref) > 3000
    ix = OBS_INDEX
    for t in range(1, L + 3):  # past the end: the rows hold at the last one
        obs = e.step(np.zeros((1, 9))).obs
        row = min(t, L - 1)
        np.testing.assert_array_equal(obs[0, ix["X_d_p"]], ref.poses[row, :3, 3])
        nxt = ref.poses[min(row + 1, L - 1)]
        np.testing.assert_array_equal(obs[0, ix["X_d_next_R"]], nxt[:3, :3].ravel())
        assert obs[0, ix["gripper"]] == ref.gripper[row] and obs[0, ix["segment"]][ref.segment[row]] == 1.0
    np.testing.assert_array_equal(e.reference_now()[0], ref.poses[-1])


# --- episodes -----------------------------------------------------------------------------------


def test_sampled_episodes_respect_their_ranges():
    cfg = EngineConfig()
    r = cfg.ranges
    for s in range(20):
        ep = sample_episode(cfg, np.random.default_rng(s))
        assert np.all(np.asarray(r.cube_initial[0]) <= ep.cube_initial) and np.all(
            ep.cube_initial <= np.asarray(r.cube_initial[1])
        )
        assert np.all(np.asarray(r.cube_goal[0]) <= ep.cube_goal) and np.all(
            ep.cube_goal <= np.asarray(r.cube_goal[1])
        )
        angle, dist = initial_errors(ep.config0[None])
        assert r.initial_error_angle[0] <= angle[0] <= r.initial_error_angle[1]
        assert r.initial_error_distance[0] <= dist[0] <= r.initial_error_distance[1]
        assert np.degrees(angle[0]) >= 30.0 and dist[0] >= 0.2  # the capstone's minimum error
        assert np.all(ep.config0[3:8] >= JOINT_LIMITS.lower) and np.all(ep.config0[3:8] <= JOINT_LIMITS.upper)


def test_the_fast_uniform_draws_are_generator_uniform():
    # reset draws low + (high - low) * random() itself: Generator.uniform's own formula.
    from youbot_env.sim.engine import _uniform_pose

    box = EpisodeRanges().cube_goal
    lo, hi = np.array([-0.3, 0.1, -2.0]), np.array([0.7, 0.9, 1.5])
    for s in range(200):
        a, b = np.random.default_rng(s), np.random.default_rng(s)
        assert _uniform_pose(a, box) == tuple(b.uniform(np.asarray(box[0]), np.asarray(box[1])).tolist())
        np.testing.assert_array_equal(lo + (hi - lo) * a.random((64, 3)), b.uniform(lo, hi, size=(64, 3)))
        assert a.random() == b.random()  # and the generators advanced alike


def test_options_override_draws_without_shifting_the_others():
    cfg = PERTURBED.engine_config()
    free = sample_episode(cfg, np.random.default_rng(4))
    fixed = sample_episode(
        cfg, np.random.default_rng(4), {"cube_initial": CUBE_INITIAL, "cube_goal": CUBE_GOAL}
    )
    assert fixed.cube_initial == CUBE_INITIAL and fixed.cube_goal == CUBE_GOAL
    np.testing.assert_array_equal(fixed.draw.slip, free.draw.slip)
    np.testing.assert_array_equal(fixed.config0, free.config0)
    assert fixed.draw.noise_key == free.draw.noise_key
    # The reference is planned for the believed cube: true start minus the drawn offset.
    np.testing.assert_allclose(np.subtract(fixed.cube_initial, fixed.cube_believed), fixed.draw.cube_offset)


def test_overlapping_cube_ranges_are_refused():
    with pytest.raises(ValueError, match="cubes would overlap"):
        EpisodeRanges(cube_initial=((0, 0, 0), (1, 1, 0)), cube_goal=((0.5, 1.05, 0), (2, 2, 0)))
    EpisodeRanges(cube_initial=((0, 0, 0), (1, 1, 0)), cube_goal=((0.5, 1.2, 0), (2, 2, 0)))


def test_tight_initial_error_ranges_fail_clearly():
    cfg = EnvConfig(initial_error_angle=(3.0, 3.1)).engine_config()
    with pytest.raises(ValueError, match="widen the ranges"):
        sample_episode(cfg, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"cube_start": (1, 0, 0)}, "unknown reset option"),
        ({"cube_initial": (1, 0)}, r"cube_initial must have shape \(3,\)"),
        ({"cube_goal": (np.nan, 0, 0)}, "cube_goal must be finite"),
        ({"cube_goal": (9.0, 0, 0)}, "out of reach"),
        ({"cube_initial": (1, 0, 0), "cube_goal": (1.01, 0, 0)}, "overlap"),
        ({"initial_config": np.zeros(11)}, r"initial_config must have shape \(12,\)"),
        ({"initial_config": np.zeros(12)}, "J3 = 0.0000 rad is outside its joint limits"),
        ({"initial_config": np.r_[0.0, 6.0, 0.0, np.zeros(9)]}, "puts the chassis out of the workspace"),
    ],
)
def test_validate_options_rejects(options, match):
    with pytest.raises(ValueError, match=match):
        validate_options(options)


@pytest.mark.parametrize(
    ("call", "exc", "match"),
    [
        (lambda e: e.reset_lanes([0.5], [np.random.default_rng(0)]), TypeError, r"^lanes must be integer"),
        (lambda e: e.reset_lanes([0], [0]), TypeError, r"^rngs must be numpy Generators, got 0 \(int\)$"),
        (lambda e: e.observe([0, 0]), ValueError, r"^lanes must be distinct indices in \[0, 2\), got \[0, 0"),
        (lambda e: e.observe(np.array([True])), ValueError, r"^a lane mask must have shape \(2,\), got \(1"),
        (lambda e: Engine(2, config={}), TypeError, r"^config must be an EngineConfig or None, got dict$"),
        (lambda e: Engine(2.0), TypeError, r"^num_lanes must be an integer in \[1, inf\), got 2.0 \(float"),
    ],
)
def test_engine_arguments_are_checked(call, exc, match):
    with pytest.raises(exc, match=match):
        call(Engine(2))


def test_validate_options_rejects_the_wrong_kind():
    wrong = r"options must be a dict or None, got \[\('cube_goal', \(0, 0, 0\)\)\] \(list\)"
    with pytest.raises(TypeError, match=wrong):
        validate_options([("cube_goal", (0, 0, 0))])
    text = r"cube_goal must be \(x, y, theta\) of real numbers, got 'far' \(str\)"
    with pytest.raises(TypeError, match=text):
        validate_options({"cube_goal": "far"})


# --- per-step noise -----------------------------------------------------------------------------


def test_hash_noise_is_counter_based_and_standard():
    keys = np.array([1, 2, 3], dtype=np.uint64)
    steps = np.array([0, 5, 9])
    a = perturb.hash_normal(keys, steps, 12)
    b = perturb.hash_normal(keys[1:2], steps[1:2], 12)  # lane 1 alone: same numbers
    np.testing.assert_array_equal(a[1], b[0])
    assert not np.array_equal(a[0], perturb.hash_normal(keys[:1], steps[:1] + 1, 12)[0])
    big = perturb.hash_normal(np.full(20000, 7, dtype=np.uint64), np.arange(20000), 12)
    assert abs(big.mean()) < 0.01 and abs(big.std() - 1.0) < 0.01
    u = perturb.hash_uniform(np.zeros(1000, dtype=np.uint64), np.arange(1000), 4)
    assert np.all((u > 0) & (u < 1)) and abs(u.mean() - 0.5) < 0.02


def test_perturbation_validates_magnitudes():
    with pytest.raises(ValueError, match=r"wheel_slip must be a finite number in \[0, 1\), got 1.0"):
        perturb.Perturbation(wheel_slip=1.0)
    with pytest.raises(ValueError, match=r"speed_noise must be a finite number in \[0, inf\), got -0.1"):
        perturb.Perturbation(speed_noise=-0.1)
    text = r"actuator_lag must be a real number in \[0, inf\), got '0.05' \(str\)"
    with pytest.raises(TypeError, match=text):
        perturb.Perturbation(actuator_lag="0.05")
    assert perturb.NOMINAL.odometry_exact and not perturb.PERTURBED.odometry_exact


# --- the physics of each perturbation -----------------------------------------------------------


def _drive(cfg: EngineConfig, action: np.ndarray, steps: int) -> Engine:
    e = Engine(1, cfg)
    e.reset_lanes([0], [np.random.default_rng(SEED)])
    for _ in range(steps):
        e.step(action[None])
    return e


def test_nominal_odometry_is_the_true_pose():
    e = _drive(EngineConfig(), np.r_[0.5, 0.5, 0.5, 0.5, 0.1, 0, 0, 0, 0], 50)
    np.testing.assert_array_equal(e.q_true, e.q_bel)


def test_wheel_slip_makes_the_chassis_fall_short_of_its_odometry():
    forward = np.r_[0.5, 0.5, 0.5, 0.5, 0, 0, 0, 0, 0]
    start = _drive(EngineConfig(), forward, 0).q_true[0, 1:3]
    e = _drive(EnvConfig(wheel_slip=0.2).engine_config(), forward, 100)
    moved_true = np.linalg.norm(e.q_true[0, 1:3] - start)
    moved_bel = np.linalg.norm(e.q_bel[0, 1:3] - start)
    assert moved_bel == pytest.approx(0.5 * 12.3 * 0.0475, rel=1e-9)  # odometry: r u t, no slip
    assert 0.75 * moved_bel < moved_true < 0.99 * moved_bel  # slipping wheels move the chassis less
    np.testing.assert_array_equal(e.q_true[0, 3:], e.q_bel[0, 3:])  # joint and wheel encoders are exact


def test_ground_increments_add_slip_and_twist_noise_exactly():
    u = np.array([[10.0, 10.0, 10.0, 10.0]])
    slip = np.array([[0.1, 0.0, 0.0, 0.1]])
    inc = perturb.ground_increments(u, slip, 0.01, 0.0, None)
    np.testing.assert_allclose(inc, [[0.09, 0.1, 0.1, 0.09]])
    normals = np.zeros((1, perturb.N_NOISE))
    normals[0, 10] = 1.0  # v_bx noise of one standard deviation
    noisy = perturb.ground_increments(u, np.zeros((1, 4)), 0.01, 0.2, normals)
    extra = chassis_twist(noisy / 0.01) - chassis_twist(u)
    np.testing.assert_allclose(extra, [[0.0, 0.2, 0.0]], atol=1e-12)


def test_actuator_lag_is_first_order():
    cmd = np.full((1, 9), 4.0)
    u1 = perturb.actuate(np.zeros((1, 9)), cmd, np.array([0.8]), 0.0, None)
    np.testing.assert_allclose(u1, 4.0 * 0.2)
    u2 = perturb.actuate(u1, cmd, np.array([0.8]), 0.0, None)
    np.testing.assert_allclose(u2, 4.0 * (1 - 0.8**2))
    assert np.array_equal(perturb.actuate(u1, cmd, np.array([0.0]), 0.0, None), cmd)  # bit for bit


def test_believed_cube_error_offsets_the_reference():
    cfg = EnvConfig(cube_position_error=0.05).engine_config()
    e = Engine(1, cfg)
    _, info = e.reset_lanes([0], [np.random.default_rng(SEED)], [{"cube_initial": CUBE_INITIAL}])
    believed = info["cube_initial_believed"][0]
    assert np.linalg.norm(believed[:2] - np.array(CUBE_INITIAL[:2])) > 1e-3
    np.testing.assert_array_equal(info["cube_initial"][0], CUBE_INITIAL)
    np.testing.assert_array_equal(e.cube.T_sc[0], cube_pose(*CUBE_INITIAL))  # the true cube


def test_joints_stop_at_their_bounds_and_contacts_are_counted():
    e = Engine(1)
    q0 = np.zeros(12)
    q0[3:8] = [0.0, 0.0, -0.21, -0.5, 0.0]
    e.reset_lanes([0], [np.random.default_rng(0)], [{"initial_config": q0}])
    push = np.zeros(9)
    push[6] = 1.0  # J3 upward at full speed: its bound -0.2 is 0.01 rad away
    res = e.step(push[None])
    assert e.q_true[0, 5] == JOINT_LIMITS.upper[2]
    assert res.info["joint_limit_contacts"][0] == 1 and res.reward[0] < 0
    for _ in range(3):
        res = e.step(push[None])
    assert e.q_true[0, 5] == JOINT_LIMITS.upper[2]
    assert res.info["joint_limit_contacts_total"][0] == 4
    assert res.info["reward_joint_limit"][0] == pytest.approx(-0.1)


def test_twist_mode_solves_the_commanded_twist():
    e = Engine(1, EnvConfig(control_mode="twist").engine_config())
    q0 = np.zeros(12)
    q0[3:8] = [0.0, -0.3, -0.8, -1.0, 0.0]
    e.reset_lanes([0], [np.random.default_rng(0)], [{"initial_config": q0}])
    X0 = ee_pose(e.q_bel[0])
    a = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2])  # 0.1 m/s along e_z
    e.step(a[None])
    X1 = ee_pose(e.q_bel[0])
    np.testing.assert_allclose((trans_inv(X0) @ X1)[:3, 3], [0.0, 0.0, 0.001], atol=2e-5)


def test_closing_on_nothing_terminates_the_episode():
    e = Engine(1)
    e.reset_lanes([0], [np.random.default_rng(0)])
    res = None
    for _ in range(3000):  # zero speeds: the gripper closes far from the cube
        res = e.step(np.zeros((1, 9)))
        if res.terminated[0]:
            break
    assert res is not None and res.terminated[0] and not res.info["is_success"][0]
    assert res.info["cube_event"][0] == CubeEvent.CLOSED_ON_NOTHING
    assert res.info["reward_failure"][0] == -50.0


def test_engine_measure_matches_feedback_control():
    e, _ = _engine(1, [SEED])
    c = e.config.controller
    ref = e.reference(0).poses
    out = feedback_control(ee_pose(e.q_bel), ref[None, 0], ref[None, 1], c.Kp, c.Ki, np.zeros((1, 6)), 0.01)
    np.testing.assert_array_equal(e.X_err, out.X_err)
    np.testing.assert_array_equal(e.integral, out.integral)


# --- first run ------------------------------------------------------------------------------


def test_the_first_engine_says_it_compiles_until_its_first_step(tmp_path, monkeypatch, caplog):
    from youbot_env.core import first_run
    from youbot_env.sim import engine

    Engine(1).step(np.zeros((1, 9)))  # the kernels are loaded in this process before the stamp dir moves
    monkeypatch.setattr(first_run.numba.config, "CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(first_run, "_announced", [])  # a fresh process
    stamp = first_run.stamp_path(engine.COMPILE_JOB)
    assert not stamp.exists()
    with caplog.at_level("WARNING", logger="youbot_env"):
        e = Engine(2)
        assert [r.getMessage() for r in caplog.records] == [
            "youbot-env: the youbot env compiles its numba kernels once "
            f"(about {engine.COMPILE_SECONDS:.0f} s on a 2-core machine); "
            "later runs load them from numba's cache"
        ]
        Engine(1)  # no step yet: still not compiled, but this process has said it once already
        assert len(caplog.records) == 1 and not stamp.exists()
        e.step(np.zeros((2, 9)))
        assert stamp.is_file()
        caplog.clear()
        Engine(3).step(np.zeros((3, 9)))
        assert caplog.records == []

"""The hard id's difficulties against known numbers: the camera's view cone, range, occlusion,
latency and dropout, the speed-dependent wheel slip and the grasp slip; and the nominal and
perturbed ids unchanged by them (stored rollout hashes)."""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest

from agents.feedforward_pi import FeedforwardPIPolicy
from agents.residual import believed_frames, task_error, x_err
from youbot_env.core.kinematics import ee_pose
from youbot_env.envs.registration import HARD_ID
from youbot_env.sim import perturb
from youbot_env.sim.config import HARD, PERTURBED, EnvConfig
from youbot_env.sim.engine import OBS_INDEX, Engine, sample_episode

CAMERA = slice(OBS_INDEX["cube_p"].start, OBS_INDEX["goal_R"].stop)
"""The 18 camera entries: cube_p, cube_R, goal_p, goal_R."""


def _engine(n: int = 1, seeds: tuple[int, ...] = (0,), **fields: object) -> tuple[Engine, list]:
    config = EnvConfig(**fields).engine_config()
    engine = Engine(n, config)
    engine.reset_lanes(np.arange(n), [np.random.default_rng(s) for s in seeds])
    draws = [sample_episode(config, np.random.default_rng(s)).draw for s in seeds]
    return engine, draws


def _pi_rollout(engine: Engine, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps + 1, N, 18) camera entries, the same of camera_truth, and (steps + 1, N) grasped."""
    policy = FeedforwardPIPolicy(engine)
    obs = engine.observe(np.arange(engine.n))
    seen, truth, held = [obs[:, CAMERA]], [engine.camera_truth()], [np.zeros(engine.n, bool)]
    for _ in range(steps):
        r = engine.step(policy.predict(obs)[0])
        obs = r.obs
        seen.append(obs[:, CAMERA])
        truth.append(engine.camera_truth())
        held.append(r.info["grasped"])
    return np.array(seen), np.array(truth), np.array(held)


def test_hard_config_is_the_perturbed_one_plus_the_difficulties() -> None:
    hard = gym.spec(HARD_ID).kwargs  # the documented magnitudes (sim.perturb's table)
    difficulties = {k: v for k, v in hard.items() if k not in PERTURBED.overrides()}
    assert difficulties == {
        "slip_gain": 0.1,
        "grasp_friction": 0.1,
        "camera_half_angle": pytest.approx(np.radians(35.0), abs=1e-15),
        "camera_range": (0.1, 1.0),
        "camera_occlusion": True,
        "camera_latency": 25,
        "camera_dropout": 0.5,
    }
    assert perturb.HARD.camera and not perturb.PERTURBED.camera and not perturb.NOMINAL.camera
    perturbed = PERTURBED.overrides()
    assert {k: HARD.overrides()[k] for k in perturbed} == perturbed
    assert EnvConfig().perturbation == perturb.NOMINAL


@pytest.mark.parametrize(
    ("p_e", "seen"),
    [
        ((0.0, 0.0, 0.3), True),  # on the axis
        ((0.3 * np.sin(np.radians(30)), 0.0, 0.3 * np.cos(np.radians(30))), True),  # 30 deg < 35
        ((0.0, 0.3 * np.sin(np.radians(34)), 0.3 * np.cos(np.radians(34))), True),
        ((0.3 * np.sin(np.radians(36)), 0.0, 0.3 * np.cos(np.radians(36))), False),  # 36 deg > 35
        ((0.0, 0.0, -0.3), False),  # behind the camera
        ((0.0, 0.0, 0.09), False),  # nearer than the 0.1 m minimum
        ((0.0, 0.0, 0.11), True),
        ((0.0, 0.0, 0.99), True),
        ((0.0, 0.0, 1.01), False),  # beyond the 1 m maximum
    ],
)
def test_field_of_view_and_range(p_e: tuple[float, float, float], seen: bool) -> None:
    engine, _ = _engine(camera_half_angle=float(np.radians(35)), camera_range=(0.1, 1.0))
    T_ec = np.eye(4)
    T_ec[:3, 3] = p_e
    engine.cube.T_sc[0] = ee_pose(engine.q_true[0]) @ T_ec  # a view: writes the engine's state
    cube = engine.observe([0])[0, CAMERA][:9]
    truth = engine.camera_truth()[0, :9]
    np.testing.assert_allclose(truth[:3], p_e, atol=1e-12)
    if seen:
        np.testing.assert_allclose(cube, truth, atol=1e-12)
    else:
        np.testing.assert_array_equal(cube, np.zeros(9))


def test_the_grasped_cube_is_hidden_and_the_goal_is_not() -> None:
    engine, _ = _engine(camera_occlusion=True)
    seen, truth, held = _pi_rollout(engine, 1400)
    assert held[:, 0].sum() > 100  # the cube was held for a while
    h = held[:, 0]
    np.testing.assert_array_equal(seen[h, 0, :9], 0.0)
    np.testing.assert_allclose(seen[~h, 0, :9], truth[~h, 0, :9], atol=1e-12)
    np.testing.assert_allclose(seen[:, 0, 9:], truth[:, 0, 9:], atol=1e-12)


def test_a_frame_arrives_exactly_latency_steps_late() -> None:
    seeds = (0, 1, 2, 3)
    engine, draws = _engine(4, seeds, camera_latency=12)
    lat = [d.latency for d in draws]
    assert len(set(lat)) > 1 and max(lat) > 0 and all(0 <= v <= 12 for v in lat)
    seen, truth, _ = _pi_rollout(engine, 80)
    for i, L in enumerate(lat):
        np.testing.assert_array_equal(seen[:L, i], 0.0)  # no frame has arrived yet
        np.testing.assert_allclose(seen[L:, i], truth[: len(truth) - L, i], atol=1e-12)


def test_frames_drop_by_the_hash_at_the_episode_rate() -> None:
    seeds = (0, 1, 2, 3, 4, 5)
    engine, draws = _engine(6, seeds, camera_dropout=0.8)
    steps = 600
    seen, _, _ = _pi_rollout(engine, steps)
    dropped = np.all(seen == 0.0, axis=2)  # (steps + 1, N)
    t = np.arange(steps + 1)
    for i, d in enumerate(draws):
        u = perturb.hash_uniform(np.full(steps + 1, d.noise_key, np.uint64), t, perturb.DROP_COMPONENT + 1)
        np.testing.assert_array_equal(dropped[:, i], u[:, perturb.DROP_COMPONENT] < d.dropout)
        n, p = steps + 1, d.dropout
        assert abs(dropped[:, i].sum() - n * p) <= 4.0 * np.sqrt(n * p * (1 - p)) + 1.0
    assert len({round(d.dropout, 3) for d in draws}) == len(draws)  # drawn per episode


def test_wheel_slip_grows_with_wheel_speed() -> None:
    engine, (draw,) = _engine(slip_gain=0.5)
    k = draw.slip_gain
    assert 0.0 < k < 0.5
    for c in (0.25, 0.5, 1.0):  # all four wheels at c of their limit: the chassis drives straight
        q_true, q_bel = engine.q_true[0].copy(), engine.q_bel[0].copy()
        engine.step(np.array([[c, c, c, c, 0, 0, 0, 0, 0]]))
        d_true = np.linalg.norm(engine.q_true[0, 1:3] - q_true[1:3])
        d_bel = np.linalg.norm(engine.q_bel[0, 1:3] - q_bel[1:3])
        assert d_true / d_bel == pytest.approx(1.0 - k * c, abs=1e-12)


def test_grasp_slip_is_coulomb_friction_on_the_filtered_acceleration() -> None:
    engine, (draw,) = _engine(grasp_friction=0.5)
    mu = draw.friction
    assert 0.5 <= mu <= 1.0
    engine._is["grasped"][0] = 1  # grasp with the T_ec the engine holds: the slip acts on the held cube
    T_ec0 = engine.cube.T_ec[0].copy()
    T0 = ee_pose(engine.q_true[0])
    engine.step(np.array([[0.5, 0.5, 0.5, 0.5, 0, 0, 0, 0, 0]]))
    T1 = ee_pose(engine.q_true[0])
    dt = 0.01
    alpha = -np.expm1(-dt / perturb.GRASP_FILTER)
    a_e = T1[:3, :3].T @ (alpha * (T1[:3, 3] - T0[:3, 3]) / dt / dt)  # the filter's rate from rest
    w = -a_e[0] * dt
    assert abs(w) > mu * dt  # beyond the reserve: it slides
    v_rel = w - mu * dt * np.sign(w)
    assert engine.cube.T_ec[0, 0, 3] - T_ec0[0, 3] == pytest.approx(v_rel * dt, abs=1e-15)
    np.testing.assert_array_equal(engine.cube.T_ec[0, 1:, 3], T_ec0[1:, 3])  # only along x_e
    for _ in range(100):  # the chassis stops: the filtered velocity decays (tau 0.1 s) below mu's rate
        engine.step(np.zeros((1, 9)))
    T_ec1 = engine.cube.T_ec[0].copy()
    for _ in range(5):
        engine.step(np.zeros((1, 9)))
    np.testing.assert_array_equal(engine.cube.T_ec[0], T_ec1)  # stiction


def test_rigid_grasp_and_an_unlimited_camera_by_default() -> None:
    engine, _ = _engine(wheel_slip=0.02, chassis_noise=0.005)
    seen, truth, held = _pi_rollout(engine, 1400)
    assert held.any()
    np.testing.assert_allclose(seen, truth, atol=1e-12)


def test_lane_equals_single_env_on_the_hard_id() -> None:
    seeds = (5, 6, 7)
    vec = gym.make_vec(HARD_ID, num_envs=3, vectorization_mode="vector_entry_point")
    obs_v, _ = vec.reset(seed=list(seeds))
    singles = [gym.make(HARD_ID) for _ in seeds]
    obs_s = np.stack([e.reset(seed=s)[0] for e, s in zip(singles, seeds, strict=True)])
    np.testing.assert_array_equal(obs_v, obs_s)
    policy = FeedforwardPIPolicy(singles[0])
    for _ in range(600):
        a = policy.predict(obs_v)[0]
        obs_v, r_v, te_v, tr_v, _ = vec.step(a)
        out = [e.step(a[i]) for i, e in enumerate(singles)]
        np.testing.assert_array_equal(obs_v, np.stack([o[0] for o in out]))
        np.testing.assert_array_equal(r_v, np.array([o[1] for o in out], dtype=r_v.dtype))
        assert not (te_v.any() or tr_v.any())


def _digest(env_id: str) -> str:
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=11)
    policy = FeedforwardPIPolicy(vec)
    h = hashlib.sha256()
    for _ in range(400):
        obs, r, te, tr, _ = vec.step(policy.predict(obs)[0])
        for a in (obs, r, te, tr):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


STORED = {
    "YoubotPickAndPlace-v0": "205de719444607bd9f93c08ec0c8fe787cb9ac494bc67d31b95f56d83ee177d0",
    "YoubotPickAndPlacePerturbed-v0": "7e788f8e75b708df580760f521527fdb0b3debfa669f83dca23c968469a703b7",
}
"""sha256 of 400 PI steps of 3 lanes seeded 11, before the hard id's fields existed."""


@pytest.mark.parametrize("env_id", sorted(STORED))
def test_nominal_and_perturbed_rollouts_are_unchanged(env_id: str) -> None:
    assert _digest(env_id) == STORED[env_id]


def test_task_error_without_a_camera_frame_is_x_err() -> None:
    env = gym.make("YoubotPickAndPlacePerturbed-v0", obs_dtype="float64")
    obs, _ = env.reset(seed=0)
    T_sc, T_sg = believed_frames(env.unwrapped.engine)
    blind = obs[None].copy()
    blind[0, CAMERA] = 0.0
    assert np.abs(task_error(obs[None], T_sc, T_sg) - x_err(obs[None])).max() > 1e-3  # the view corrects
    np.testing.assert_array_equal(task_error(blind, T_sc, T_sg), x_err(blind))

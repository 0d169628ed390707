"""The native vector env and the SB3 adapter: lane equivalence, autoreset, seeding, spaces, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode

from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core.kinematics import ee_pose
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim import _kernels as EK
from youbot_env.sim.engine import OBS_DIM

SEED = 20240613  # tests/conftest.py SEED
IDS = ("YoubotPickAndPlace-v0", "YoubotPickAndPlacePerturbed-v0")


def _make_vec(env_id: str, n: int, **kwargs) -> YoubotPickAndPlaceVectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _single_rollout(env_id, seed, actions_fn, steps, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    out = [(obs, 0.0, False, False)]
    for t in range(steps):
        obs, r, te, tr, _ = env.step(actions_fn(t, obs[None])[0])
        out.append((obs, r, te, tr))
        if te or tr:
            break
    env.close()
    return out


def _random_actions(seed, n, d):
    rng = np.random.default_rng(seed)
    table = rng.uniform(-1.2, 1.2, size=(400, n, d)).astype(np.float32)
    return lambda t, obs: table[t]


# --- registration ---------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_returns_the_native_vector_env(env_id):
    envs = _make_vec(env_id, 2)
    assert isinstance(envs, YoubotPickAndPlaceVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.config.perturbation == gym.make(env_id).unwrapped.config.perturbation
    envs.close()


def test_goal_env_has_no_vector_entry_point():
    assert gym.spec("YoubotPickAndPlaceGoal-v0").vector_entry_point is None


# --- lane i seeded s is the single env seeded s ------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("policy", ["pi", "random"])
def test_each_lane_equals_the_single_env(env_id, policy):
    n, steps, base = 3, 200, 11
    envs = _make_vec(env_id, n)
    if policy == "pi":
        pi = FeedforwardPIPolicy(envs)
        act = lambda t, obs: pi.predict(obs)[0]  # noqa: E731
    else:
        act = _random_actions(SEED, n, 9)
    obs, _ = envs.reset(seed=base)
    vec = [(obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool))]
    for t in range(steps):
        obs, r, te, tr, _ = envs.step(act(t, obs))
        vec.append((obs, r, te, tr))
    for i in range(n):
        if policy == "pi":
            lane_act = lambda t, obs: pi.predict(obs)[0]  # noqa: E731
        else:
            lane_act = lambda t, obs, i=i: act(t, None)[i : i + 1]  # noqa: E731
        single = _single_rollout(env_id, base + i, lane_act, steps)
        for (o, r, te, tr), (vo, vr, vte, vtr) in zip(single, vec, strict=False):
            np.testing.assert_array_equal(vo[i], o)
            assert (vr[i], vte[i], vtr[i]) == (r, te, tr)


def test_list_seeds_and_lane_zero_do_not_depend_on_n():
    act = _random_actions(SEED, 4, 9)
    rollouts = []
    for n in (1, 4):
        envs = _make_vec("YoubotPickAndPlacePerturbed-v0", n)
        obs, _ = envs.reset(seed=[7, *range(100, 100 + n - 1)])
        lane0 = [obs[0]]
        for t in range(150):
            obs, r, *_ = envs.step(act(t, None)[:n])
            lane0.append(np.append(obs[0], r[0]))
        rollouts.append(np.array(lane0[1:]))
    np.testing.assert_array_equal(rollouts[0], rollouts[1])


def test_reset_without_seed_keeps_each_lanes_generator():
    envs = _make_vec("YoubotPickAndPlace-v0", 2)
    envs.reset(seed=3)
    second, _ = envs.reset()
    single = gym.make("YoubotPickAndPlace-v0")
    single.reset(seed=4)
    o, _ = single.reset()
    np.testing.assert_array_equal(second[1], o)


# --- autoreset ----------------------------------------------------------------------------------


def test_next_step_autoreset_returns_the_reset_obs_with_zero_reward():
    n, limit = 3, 5
    envs = _make_vec("YoubotPickAndPlace-v0", n, max_episode_steps=limit)
    envs.reset(seed=SEED)
    single = gym.make("YoubotPickAndPlace-v0", max_episode_steps=limit)
    single.reset(seed=SEED + 1)
    a = np.zeros((n, 9), dtype=np.float32)
    for _ in range(limit - 1):
        _, _, te, tr, _ = envs.step(a)
        assert not (te.any() or tr.any())
    _, _, te, tr, info = envs.step(a)
    assert tr.all() and not te.any()
    # the next step resets every lane: obs of the lane's next episode (its generator continues)
    obs, r, te, tr, info = envs.step(a)
    expected, reset_info = single.reset()
    np.testing.assert_array_equal(obs[1], expected)
    assert np.all(r == 0.0) and not te.any() and not tr.any()
    assert info["_cube_initial"].all() and not info["_reward_tracking"].any()
    np.testing.assert_array_equal(info["cube_initial"][1], reset_info["cube_initial"])
    # and the step after that is an ordinary step of the new episode
    obs, r, te, tr, info = envs.step(a)
    o1, r1, *_ = single.step(a[1])
    np.testing.assert_array_equal(obs[1], o1)
    assert r[1] == r1 and info["_reward_tracking"].all() and "cube_initial" not in info


def test_autoreset_only_resets_the_finished_lanes():
    envs = _make_vec("YoubotPickAndPlace-v0", 2, max_episode_steps=4)
    envs.reset(seed=SEED)
    envs.engine.max_steps[1] = 10**6  # lane 1 runs on
    a = np.zeros((2, 9))
    for _ in range(4):
        _, _, _, tr, _ = envs.step(a)
    assert tr.tolist() == [True, False]
    _, r, _, _, info = envs.step(a)
    assert r[0] == 0.0 and r[1] != 0.0
    assert info["_cube_initial"].tolist() == [True, False]
    assert info["_reward_tracking"].tolist() == [False, True]
    assert envs.engine.steps.tolist() == [0, 5]


def test_same_step_autoreset_reports_the_final_obs():
    envs = YoubotPickAndPlaceVectorEnv(2, autoreset_mode="same_step", max_episode_steps=3)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    envs.reset(seed=SEED)
    single = gym.make("YoubotPickAndPlace-v0", max_episode_steps=3)
    single.reset(seed=SEED)
    a = np.zeros((2, 9))
    for _ in range(3):
        obs, _, _, tr, info = envs.step(a)
        o, *_ = single.step(a[0])
    assert tr.all() and info["_final_obs"].all()
    np.testing.assert_array_equal(info["final_obs"][0], o)
    np.testing.assert_array_equal(obs[0], single.reset()[0])
    assert info["final_info"]["_reward_tracking"].all()


# --- spaces, dtypes, errors -------------------------------------------------------------------


@pytest.mark.parametrize("obs_dtype", ["float32", "float64"])
def test_spaces_contain_the_observations(obs_dtype):
    n = 4
    envs = _make_vec("YoubotPickAndPlacePerturbed-v0", n, obs_dtype=obs_dtype)
    assert envs.single_observation_space.shape == (OBS_DIM,)
    assert envs.observation_space.shape == (n, OBS_DIM)
    assert envs.single_action_space.shape == (9,) and envs.action_space.shape == (n, 9)
    assert (
        envs.single_observation_space
        == gym.make("YoubotPickAndPlace-v0", obs_dtype=obs_dtype).observation_space
    )
    envs.action_space.seed(SEED)
    obs, info = envs.reset(seed=SEED)
    assert obs.dtype == np.dtype(obs_dtype) and obs in envs.observation_space
    for _ in range(20):
        obs, r, te, tr, info = envs.step(envs.action_space.sample())
        assert obs in envs.observation_space
        assert r.shape == te.shape == tr.shape == (n,) and r.dtype == np.float64
        assert te.dtype == tr.dtype == np.bool_
        for key, value in info.items():
            if not key.startswith("_"):
                assert value.shape[0] == n and info[f"_{key}"].shape == (n,)
    obs[:] = np.nan  # a returned obs shares no memory with the engine
    assert np.isfinite(envs.engine.q_bel).all()


def test_twist_mode_has_six_dimensional_actions():
    envs = _make_vec("YoubotPickAndPlace-v0", 2, control_mode="twist")
    assert envs.action_space.shape == (2, 6)
    envs.reset(seed=0)
    obs, *_ = envs.step(np.zeros((2, 6)))
    assert obs.shape == (2, OBS_DIM)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (np.zeros((2, 8)), r"shape \(3, 9\)"),
        (np.zeros(9), r"shape \(3, 9\)"),
        (np.where(np.eye(3, 9) > 0, np.nan, 0.0), "finite.*env 0 at index 0"),
        (np.full((3, 9), np.inf), "finite"),
    ],
)
def test_bad_actions_raise(actions, match):
    envs = _make_vec("YoubotPickAndPlace-v0", 3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        envs.step(actions)


def test_misuse_raises():
    envs = _make_vec("YoubotPickAndPlace-v0", 2)
    with pytest.raises(ResetNeeded):
        envs.step(np.zeros((2, 9)))
    with pytest.raises(ValueError, match="a list of 2 of them, got 3"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="unknown reset option"):
        envs.reset(seed=0, options={"cube": 1})
    with pytest.raises(ValueError, match="control_mode"):
        YoubotPickAndPlaceVectorEnv(2, control_mode="torque")
    with pytest.raises(ValueError, match="render_mode"):
        YoubotPickAndPlaceVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(TypeError):
        YoubotPickAndPlaceVectorEnv(2, no_such_argument=1)
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, inf\), got 0"):
        YoubotPickAndPlaceVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        YoubotPickAndPlaceVectorEnv(2, autoreset_mode="disabled")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="selects no env"):
        envs.reset(options={"reset_mask": np.zeros(2, dtype=bool)})


def test_arguments_build_the_single_envs_config():
    kwargs = {"kp": 3.0, "ki": 0.5, "speed_limit": 8.0, "reward_type": "sparse", "episode_margin": 7}
    vec = YoubotPickAndPlaceVectorEnv(2, **kwargs)
    single = gym.make("YoubotPickAndPlace-v0", **kwargs).unwrapped.config
    assert repr(vec.config) == repr(single)  # Controller holds arrays, so == is not defined


def test_reset_options_and_mask():
    envs = _make_vec("YoubotPickAndPlace-v0", 3)
    envs.reset(seed=0, options={"cube_initial": (1.0, 0.0, 0.0)})
    np.testing.assert_array_equal(envs.engine.cube_initial, [[1.0, 0.0, 0.0]] * 3)
    envs.step(np.zeros((3, 9)))
    obs, info = envs.reset(seed=5, options={"reset_mask": np.array([False, True, False])})
    assert envs.engine.steps.tolist() == [1, 0, 1]
    assert info["_cube_initial"].tolist() == [False, True, False]
    single = gym.make("YoubotPickAndPlace-v0")
    np.testing.assert_array_equal(obs[1], single.reset(seed=6)[0])


@pytest.mark.slow
def test_a_million_random_lane_steps_stay_finite_and_in_se3():
    # 4096 lanes x 245 steps = 1.0e6 lane-steps of random (clipped) actions with every
    # perturbation, episodes of 150 steps so that every lane also resets and starts over.
    n, steps = 4096, 245
    envs = _make_vec("YoubotPickAndPlacePerturbed-v0", n, max_episode_steps=150, obs_dtype="float64")
    obs, _ = envs.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    resets = 0
    for _ in range(steps):
        obs, r, _, _, info = envs.step(rng.uniform(-1.5, 1.5, size=(n, 9)))
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        resets += int(info.get("_cube_initial", np.zeros(n, dtype=bool)).sum())
    assert n * steps >= 1_000_000 and resets >= n  # every lane went through a reset
    e = envs.engine
    for T in (ee_pose(e.q_true), ee_pose(e.q_bel), e.cube.T_sc, e.reference_now()):
        R = T[:, :3, :3]
        np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
        np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (n, 4)))
    state = np.delete(e._f, EK.FS.drop, axis=1)  # drop heights are NaN until a first release
    assert np.isfinite(state).all()  # the whole packed state: speeds, integrals, cube frames, ...


# --- the SB3 adapter --------------------------------------------------------------------------


def _sb3():
    return pytest.importorskip("youbot_env.envs.sb3", exc_type=ImportError)


def test_sb3_adapter_semantics():
    sb3 = _sb3()
    venv = sb3.YoubotSB3VecEnv(num_envs=3, max_episode_steps=4)
    venv.seed(SEED)
    obs = venv.reset()
    assert obs.shape == (3, OBS_DIM) and all(o in venv.observation_space for o in obs)
    assert venv.action_space.shape == (9,) and len(venv.reset_infos) == 3
    single = gym.make("YoubotPickAndPlace-v0", max_episode_steps=4)
    single.reset(seed=SEED + 2)
    a = np.zeros((3, 9), dtype=np.float32)
    for _ in range(4):
        obs, rewards, dones, infos = venv.step(a)
        o, r, *_ = single.step(a[2])
        assert rewards.dtype == np.float32 and len(infos) == 3 and "Xerr" in infos[0]
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True and info["terminal_observation"].shape == (OBS_DIM,)
    np.testing.assert_array_equal(infos[2]["terminal_observation"], o)
    assert rewards[2] == np.float32(r)
    np.testing.assert_array_equal(obs[2], single.reset()[0])  # reset in the same step
    # PI policy reads the settings from the adapter
    action, _ = FeedforwardPIPolicy(venv).predict(obs)
    assert action.shape == (3, 9)
    venv.close()


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_sb3_algorithms_train_on_the_adapter(algo):
    sb3 = _sb3()
    import stable_baselines3
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(sb3.YoubotSB3VecEnv(num_envs=4, max_episode_steps=32))
    cls = getattr(stable_baselines3, algo)
    kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 1} if algo == "PPO" else {"learning_starts": 32}
    model = cls("MlpPolicy", venv, seed=SEED, device="cpu", policy_kwargs={"net_arch": [32, 32]}, **kwargs)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw episodes end (terminal info present)
    venv.close()

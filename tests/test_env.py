"""The Gymnasium envs over every registered id: registration, determinism, pickling, docs, episodes.

The API checkers and render_mode="human" run headless in tests/test_headless.py; every class of
bad argument, option and action is in tests/test_env_validation.py.
"""

from __future__ import annotations

import dataclasses
import inspect
import pickle
import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import youbot_env
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL
from youbot_env.envs import env as env_module
from youbot_env.envs.env import RENDER_FPS, YoubotPickAndPlaceEnv, YoubotPickAndPlaceGoalEnv
from youbot_env.sim import config as settings
from youbot_env.sim import perturb
from youbot_env.sim.config import FIELD_NAMES, EngineConfig, EnvConfig
from youbot_env.sim.engine import OBS_DIM, OBS_INDEX

ENV_IDS = youbot_env.ENV_IDS


def _rollout(env: gym.Env, seed: int, n: int, options=None) -> list:
    obs, info = env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    out = [(obs, info)]
    for _ in range(n):
        out.append(env.step(env.action_space.sample()))
    return out


def _assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    else:
        assert type(a) is type(b) and a == b


# --- registration (the API checkers: test_headless.py) --------------------------------------


def test_every_id_is_registered_with_a_string_entry_point():
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert isinstance(spec.entry_point, str) and spec.entry_point.startswith("youbot_env.envs.env:")
    assert gym.spec("YoubotPickAndPlacePerturbed-v0").kwargs["wheel_slip"] > 0


def test_gym_make_works_in_a_fresh_process():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('youbot_env:YoubotPickAndPlace-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape, env.unwrapped.spec.id)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.split() == [f"({OBS_DIM},)", "YoubotPickAndPlace-v0"]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("youbot_env:YoubotPickAndPlace-v0", num_envs=2, vectorization_mode=mode)
    try:
        obs, info = envs.reset(seed=[1, 2])
        assert obs.shape == (2, OBS_DIM) and obs.dtype == np.float32
        obs, reward, _, _, info = envs.step(np.zeros((2, 9), dtype=np.float32))
        assert reward.shape == (2,) and "Xerr" in info
        single = gym.make("YoubotPickAndPlace-v0")
        o1, _ = single.reset(seed=2)
        o1, *_ = single.step(np.zeros(9, dtype=np.float32))
        np.testing.assert_array_equal(obs[1], o1)  # sub-env 1 seeded 2 is the single env seeded 2
    finally:
        envs.close()


# --- the docs are generated from, and tested against, the code ----------------------------------


def test_observation_table_rows_match_the_space():
    env = YoubotPickAndPlaceEnv()
    rows = re.findall(r"^\s*\| (\d+) \|", env_module.observation_table(), flags=re.M)
    assert [int(r) for r in rows] == list(range(env.observation_space.shape[0]))
    assert env.observation_space.shape == (OBS_DIM,)
    assert env_module.observation_table() in YoubotPickAndPlaceEnv.__doc__


def test_documented_arguments_are_the_constructor_and_the_config_fields():
    params = inspect.signature(YoubotPickAndPlaceEnv.__init__).parameters
    assert list(params) == ["self", "render_mode", "config", "kwargs"]
    assert params["kwargs"].kind is inspect.Parameter.VAR_KEYWORD
    assert params["render_mode"].default is None and params["config"].default is None
    table = env_module.arguments_table()
    assert table in YoubotPickAndPlaceEnv.__doc__
    assert "| Parameter | Type | Default | Unit | Description |" in table
    rows = re.findall(r"^ *\| ``(\w+)`` \| (.+?) \| ``(.+?)`` \| (.+?) \| (.+?) \|$", table, flags=re.M)
    assert [r[0] for r in rows] == ["render_mode", "config", *FIELD_NAMES]
    for f, row in zip(dataclasses.fields(EnvConfig), rows[2:], strict=True):
        assert row[1:] == (
            str(f.type).replace(" | ", " or "),
            repr(f.default),
            f.metadata["unit"],
            f.metadata["doc"],
        )
    # every documented name reaches the env through gym.make, with its documented default
    defaults = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    assert (
        gym.make("YoubotPickAndPlace-v0", **defaults).unwrapped.env_config == EnvConfig() == settings.NOMINAL
    )
    goal = gym.make("YoubotPickAndPlaceGoal-v0").unwrapped
    assert goal.env_config == env_module.GOAL_DEFAULTS and goal.env_config.reward_type == "sparse"
    assert '"sparse"``\n            (the default here)' in YoubotPickAndPlaceGoalEnv.__doc__


def test_config_normalises_round_trips_and_derives_the_engine_settings():
    c = EnvConfig(kp=np.float64(3), ki=[0.1] * 6, speed_limit=np.full(9, 8.0), cube_yaw_error=np.float32(0.5))
    assert type(c.kp) is float and c.kp == 3.0 and c.ki == (0.1,) * 6 and c.speed_limit == (8.0,) * 9
    assert c.overrides() == {"kp": 3.0, "ki": (0.1,) * 6, "speed_limit": (8.0,) * 9, "cube_yaw_error": 0.5}
    assert EnvConfig.from_mapping(c.overrides()) == c  # a YAML env_kwargs mapping reads the same
    assert pickle.loads(pickle.dumps(c)) == c
    assert EnvConfig.from_mapping({"kp": 2.0}, base=c) == dataclasses.replace(c, kp=2.0)
    assert EnvConfig.from_mapping(None, base=c) is c
    assert EnvConfig(reward_weights={"grasp": 5}).reward_weights == {
        **dataclasses.asdict(youbot_env.sim.rewards.RewardWeights()),
        "grasp": 5.0,
    }
    # the registered ids' kwargs are the presets'
    assert gym.spec("YoubotPickAndPlacePerturbed-v0").kwargs == settings.PERTURBED.overrides()
    assert gym.make("YoubotPickAndPlacePerturbed-v0").unwrapped.env_config == settings.PERTURBED
    assert settings.PERTURBED.perturbation == perturb.PERTURBED
    # keyword arguments override a config; the engine's settings are derived in one place
    env = YoubotPickAndPlaceEnv(config=c, control_mode="twist")
    assert env.env_config == dataclasses.replace(c, control_mode="twist")
    assert isinstance(env.config, EngineConfig) and env.config.control_mode == "twist"
    assert repr(env.config) == repr(env.env_config.engine_config())
    np.testing.assert_array_equal(env.config.controller.Kp, 3.0 * np.eye(6))
    np.testing.assert_array_equal(env.config.controller.speed_limit, np.full(9, 8.0))
    assert env.config.perturbation.cube_yaw_error == 0.5 and env.config.ranges == settings.EpisodeRanges()


def test_docstring_has_gymnasium_sections_in_order():
    doc = YoubotPickAndPlaceEnv.__doc__
    sections = [
        "Description",
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
        "Version History",
    ]
    positions = [doc.index(f"## {s}") for s in sections]
    assert positions == sorted(positions)
    assert "<<" not in doc and ">>>" in doc


# --- behaviour ------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id):
    a = _rollout(gym.make(env_id), 7, 60)
    b = _rollout(gym.make(env_id), 7, 60)
    _assert_same(a, b)
    c = _rollout(gym.make(env_id), 8, 2)
    assert not np.array_equal(np.asarray(a[0][1]["cube_initial"]), np.asarray(c[0][1]["cube_initial"]))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickled_env_continues_identically(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    _rollout(env, 3, 30)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-1, 1, 9).astype(np.float32)
        _assert_same(env.step(action), clone.step(action))
    assert clone.render().shape == env.render().shape


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_lie_in_the_space_and_share_no_memory(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=1)
    engine = env.unwrapped.engine
    for _ in range(20):
        assert env.observation_space.contains(obs)
        arrays = list(obs.values()) if isinstance(obs, dict) else [obs]
        state = [v for v in vars(engine).values() if isinstance(v, np.ndarray)] + [engine.cube.T_sc]
        for a in arrays:
            assert not any(np.shares_memory(a, s) for s in state)
            assert not np.shares_memory(info["Xerr"], engine.X_err)
        q = engine.q_true.copy()
        for a in arrays:
            a[...] = 1e6  # scribbling on an observation leaves the env untouched
        np.testing.assert_array_equal(engine.q_true, q)
        obs, _, _, _, info = env.step(env.action_space.sample())


def test_step_returns_python_types_and_every_term_in_info():
    env = gym.make("YoubotPickAndPlace-v0")
    _, info = env.reset(seed=0)
    assert isinstance(info["cube_initial"], tuple) and len(info["cube_goal"]) == 3
    _, reward, terminated, truncated, info = env.step(np.zeros(9, dtype=np.float32))
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert type(info["is_success"]) is bool and type(info["grasped"]) is bool
    assert type(info["joint_limit_contacts"]) is int and info["Xerr"].shape == (6,)
    terms = [k for k in info if k.startswith("reward_")]
    assert len(terms) == 6 and sum(info[k] for k in terms) == pytest.approx(reward, abs=1e-12)
    sparse = gym.make("YoubotPickAndPlace-v0", reward_type="sparse")
    sparse.reset(seed=0)
    _, r, *_ = sparse.step(np.zeros(9, dtype=np.float32))
    assert r == 0.0


def test_reset_options_set_the_episode():
    env = gym.make("YoubotPickAndPlace-v0")
    opts = {"cube_initial": CUBE_INITIAL, "cube_goal": CUBE_GOAL, "initial_config": INITIAL_CONFIG}
    obs, info = env.reset(seed=0, options=opts)
    assert info["cube_initial"] == CUBE_INITIAL and info["cube_goal"] == CUBE_GOAL
    np.testing.assert_array_equal(obs[OBS_INDEX["arm"]], INITIAL_CONFIG[3:8].astype(np.float32))


def test_out_of_range_actions_are_clipped():
    a, b = YoubotPickAndPlaceEnv(), YoubotPickAndPlaceEnv()
    a.reset(seed=0)
    b.reset(seed=0)
    _assert_same(a.step(np.full(9, 5.0)), b.step(np.ones(9)))


def test_step_before_reset_raises_reset_needed():
    with pytest.raises(ResetNeeded):
        gym.make("YoubotPickAndPlace-v0").step(np.zeros(9, dtype=np.float32))  # OrderEnforcing
    with pytest.raises(ResetNeeded, match="call reset"):
        YoubotPickAndPlaceEnv().step(np.zeros(9))  # the env's own check


def test_episode_end_truncates_and_then_needs_reset():
    env = YoubotPickAndPlaceEnv(max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(9))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(9))
    _, info = YoubotPickAndPlaceEnv().reset(seed=0)
    assert info["max_episode_steps"] == info["reference_length"] - 1 + 100 == 3002


def test_episode_limit_is_the_reference_plus_the_margin_capped_by_max_episode_steps():
    rows = np.array([2393, 2903])
    for kwargs, limits in [
        ({}, [2492, 3002]),
        ({"episode_margin": 0}, [2392, 2902]),
        ({"max_episode_steps": 2500}, [2492, 2500]),
        ({"max_episode_steps": 10**6}, [2492, 3002]),
    ]:
        np.testing.assert_array_equal(EnvConfig(**kwargs).engine_config().episode_limit(rows), limits)


def _end_step(step, horizon: int = 4000) -> tuple[int, bool, bool]:
    """(step, terminated, truncated) of the first step that ends the episode."""
    for t in range(1, horizon + 1):
        terminated, truncated = step()
        if terminated or truncated:
            return t, terminated, truncated
    raise AssertionError("no episode end")


@pytest.mark.parametrize("limit", [9, 700, 10**6, None])
def test_max_episode_steps_truncates_at_the_same_step_on_every_path(limit):
    """gym.make's TimeLimit, the class, the vector env and the SB3 adapter end lane 1 alike.

    Lane 1 seeded 1 (nominal) fails at step 782 with zero actions (the gripper closes on
    nothing): a limit of 9 or 700 truncates first; 10**6 or none leaves that step unchanged.
    """
    kw = {} if limit is None else {"max_episode_steps": limit}
    expected = (limit, False, True) if limit is not None and limit < 782 else (782, True, False)
    single = gym.make("YoubotPickAndPlace-v0", **kw)
    assert single.spec.max_episode_steps == limit
    direct = YoubotPickAndPlaceEnv(**kw)
    vec = gym.make_vec("YoubotPickAndPlace-v0", 2, vectorization_mode="vector_entry_point", **kw)
    for env in (single, direct):
        env.reset(seed=1)
        a = np.zeros(9, dtype=np.float32)
        assert _end_step(lambda env=env, a=a: env.step(a)[2:4]) == expected
    vec.reset(seed=0)
    a2 = np.zeros((2, 9), dtype=np.float32)
    assert _end_step(lambda: tuple(bool(x[1]) for x in vec.step(a2)[2:4])) == expected
    sb3 = pytest.importorskip("youbot_env.envs.sb3")
    venv = sb3.YoubotSB3VecEnv(2, **kw)
    venv.seed(0)
    venv.reset()

    def sb3_step() -> tuple[bool, bool]:
        _, _, dones, infos = venv.step(a2)
        return bool(dones[1] and not infos[1]["TimeLimit.truncated"]), bool(
            infos[1].get("TimeLimit.truncated")
        )

    assert _end_step(sb3_step) == expected


@pytest.mark.parametrize("limit", [None, 2400, 3000])
def test_the_envs_own_limit_truncates_alike_on_both_paths(limit):
    """Seed 1001 of the perturbed id: the PI policy carries the cube but misses the place
    tolerance, so the episode runs to its own limit, reference rows - 1 + episode_margin = 2457,
    unless max_episode_steps stops it before (2400); a larger one (3000) changes nothing."""
    from agents import FeedforwardPIPolicy

    env_id, kw = "YoubotPickAndPlacePerturbed-v0", {"episode_margin": 20}
    kw |= {} if limit is None else {"max_episode_steps": limit}
    expected = (min(limit or 2457, 2457), False, True)
    single = gym.make(env_id, **kw)
    pi = FeedforwardPIPolicy(single)
    obs, info = single.reset(seed=1001)
    assert info["max_episode_steps"] == info["reference_length"] - 1 + 20 == 2457  # the env's own
    ends = []
    for t in range(1, 4000):
        obs, _, terminated, truncated, _ = single.step(pi.predict(obs)[0])
        if terminated or truncated:
            ends.append((t, terminated, truncated))
            break
    vec = gym.make_vec(env_id, 1, vectorization_mode="vector_entry_point", **kw)
    obs, info = vec.reset(seed=1001)
    assert info["max_episode_steps"].tolist() == [expected[0]]  # the vector env applies the cap itself
    for t in range(1, 4000):
        obs, _, terminated, truncated, _ = vec.step(pi.predict(obs)[0])
        if terminated[0] or truncated[0]:
            ends.append((t, bool(terminated[0]), bool(truncated[0])))
            break
    assert ends == [expected, expected]


def test_twist_mode_has_a_six_dimensional_action():
    env = gym.make("YoubotPickAndPlace-v0", control_mode="twist")
    assert env.action_space.shape == (6,)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(6, dtype=np.float32))
    assert obs.shape == (OBS_DIM,)
    np.testing.assert_array_equal(env.unwrapped.action_scale, [1.0, 1.0, 1.0, 0.5, 0.5, 0.5])


# --- rendering ------------------------------------------------------------------------------------


def test_rgb_array_frames_show_the_scene():
    pytest.importorskip("pygame")
    env = gym.make("YoubotPickAndPlace-v0", render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    assert first.std() > 10 and len(np.unique(first.reshape(-1, 3), axis=0)) > 20  # not blank
    for _ in range(50):
        env.step(np.ones(9, dtype=np.float32))
    assert not np.array_equal(env.render(), first)  # the robot moved
    assert env.metadata["render_fps"] == RENDER_FPS == 100  # one 0.01 s step per frame


def test_render_without_mode_warns_and_before_reset_raises():
    env = YoubotPickAndPlaceEnv()
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None
    with pytest.raises(ResetNeeded):
        YoubotPickAndPlaceEnv(render_mode="rgb_array").render()


@pytest.mark.slow
def test_record_video_writes_a_real_video(tmp_path):
    pytest.importorskip("moviepy")
    from moviepy import VideoFileClip

    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(
        gym.make("YoubotPickAndPlace-v0", render_mode="rgb_array", render_width=96, render_height=96),
        str(folder),
        episode_trigger=lambda i: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(49):
        env.step(np.ones(9, dtype=np.float32))
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1
    clip = VideoFileClip(str(videos[0]))
    try:  # 50 frames (reset + 49 steps) at 100 fps: half a second, in real time
        assert clip.fps == RENDER_FPS and clip.duration == pytest.approx(0.5, abs=0.02)
        assert clip.size == [96, 96] and not np.array_equal(clip.get_frame(0.0), clip.get_frame(0.45))
    finally:
        clip.close()


# --- the goal-conditioned variant --------------------------------------------------------------


def test_goal_env_compute_reward_is_batched_and_matches_step():
    env = gym.make("YoubotPickAndPlaceGoal-v0")
    obs, _ = env.reset(seed=0, options={"cube_initial": CUBE_INITIAL, "cube_goal": CUBE_GOAL})
    obs, reward, _, _, info = env.step(np.zeros(9, dtype=np.float32))
    u = env.unwrapped
    assert reward == -1.0 == u.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    np.testing.assert_allclose(
        obs["desired_goal"], [0.0, -1.0, 0.025, np.cos(-2 * np.pi), np.sin(-2 * np.pi)], atol=1e-6
    )
    batch = np.stack([obs["achieved_goal"], obs["desired_goal"]])
    r = u.compute_reward(batch, np.stack([obs["desired_goal"]] * 2), np.array([info, info]))
    np.testing.assert_array_equal(r, [-1.0, 0.0])
    dense = YoubotPickAndPlaceGoalEnv(reward_type="dense")
    d = dense.compute_reward(batch, np.stack([obs["desired_goal"]] * 2), None)
    assert d[0] < 0.0 == d[1]


@pytest.mark.slow
def test_her_trains_on_the_goal_env():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3 import HerReplayBuffer

    env = gym.make("YoubotPickAndPlaceGoal-v0", max_episode_steps=40)
    model = sb3.SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 2, "goal_selection_strategy": "future"},
        learning_starts=90,
        batch_size=32,
        policy_kwargs={"net_arch": [32]},
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=120)
    assert model.replay_buffer.size() > 0

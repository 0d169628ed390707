"""The Gymnasium envs over every registered id: API checkers, determinism, pickling, docs, errors."""

from __future__ import annotations

import inspect
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import youbot_env
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL
from youbot_env.envs import env as env_module
from youbot_env.envs.env import ARGUMENTS, RENDER_FPS, YoubotPickAndPlaceEnv, YoubotPickAndPlaceGoalEnv
from youbot_env.sim.engine import OBS_DIM, OBS_INDEX

ENV_IDS = youbot_env.ENV_IDS
ALLOWED_WARNINGS = (
    # Positions, errors and integrals have no physical bound: their Box limits are +-inf, which
    # Gymnasium's checker flags as "probably too low/high".
    r"A Box observation space minimum value is -infinity",
    r"A Box observation space maximum value is infinity",
)


@pytest.fixture
def headless_window(monkeypatch):
    """Let render_mode="human" open SDL's invisible window (HumanWindow refuses it otherwise)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")


def _unexpected(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if not any(re.search(p, str(w.message)) for p in ALLOWED_WARNINGS)]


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


# --- registration and the API checkers --------------------------------------------------------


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


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id, headless_window):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert _unexpected(caught) == []
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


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


def test_documented_arguments_match_the_signature():
    params = inspect.signature(YoubotPickAndPlaceEnv.__init__).parameters
    documented = {a.name: a.default for a in ARGUMENTS}
    assert list(documented) == [p for p in params if p != "self"]
    for name, default in documented.items():
        assert params[name].default == default, name
    doc = YoubotPickAndPlaceEnv.__doc__
    for a in ARGUMENTS:
        assert f"| ``{a.name}`` | {a.type} | ``{a.default!r}`` |" in doc
    goal = inspect.signature(YoubotPickAndPlaceGoalEnv.__init__).parameters
    assert (
        goal["reward_type"].default == "sparse"
        and '"sparse"`` (default)' in YoubotPickAndPlaceGoalEnv.__doc__
    )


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


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"cube": (1, 0, 0)}, "unknown reset option"),
        ({"cube_initial": (1, 0)}, r"cube_initial must have shape \(3,\)"),
        ({"cube_initial": "here"}, "cube_initial must be numeric"),
        ({"cube_goal": (np.inf, 0, 0)}, "cube_goal must be finite"),
        ({"cube_goal": (0, 7.0, 0)}, "out of reach"),
        ({"cube_initial": (1, 0, 0), "cube_goal": (1.02, 0.0, 0)}, "overlap"),
        ({"initial_config": np.zeros(8)}, r"initial_config must have shape \(12,\)"),
        ({"initial_config": np.r_[np.zeros(3), 0, 0, 0.5, -1, 0, np.zeros(4)]}, "J3 = 0.5000 rad is outside"),
        ("cube_initial", "options must be a dict"),
    ],
)
def test_bad_reset_options_raise(options, match):
    env = gym.make("YoubotPickAndPlace-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.full(9, np.nan), "action must be finite, got nan at index 0"),
        (np.r_[np.zeros(8), np.inf], "action must be finite, got inf at index 8"),
        (np.zeros(6), r"action must have shape \(9,\), got \(6,\)"),
        (np.zeros((1, 9)), r"action must have shape \(9,\), got \(1, 9\)"),
        ("fast", "action must be a numeric array"),
    ],
)
def test_bad_actions_raise(action, match):
    env = gym.make("YoubotPickAndPlace-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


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
    wrapped = gym.make("YoubotPickAndPlace-v0", max_episode_steps=3)  # gym.make's TimeLimit
    wrapped.reset(seed=0)
    assert [wrapped.step(np.zeros(9, dtype=np.float32))[3] for _ in range(3)] == [False, False, True]
    _, info = YoubotPickAndPlaceEnv().reset(seed=0)
    assert info["max_episode_steps"] == info["reference_length"] - 1 + 100


def test_constructor_rejects_bad_arguments():
    with pytest.raises(ValueError, match="control_mode must be one of"):
        YoubotPickAndPlaceEnv(control_mode="torque")
    with pytest.raises(ValueError, match="reward_type must be one of"):
        YoubotPickAndPlaceEnv(reward_type="shaped")
    with pytest.raises(ValueError, match="unknown reward weights"):
        YoubotPickAndPlaceEnv(reward_weights={"speed": 1.0})
    with pytest.raises(ValueError, match="obs_dtype"):
        YoubotPickAndPlaceEnv(obs_dtype="float16")
    with pytest.raises(ValueError, match="max_episode_steps must be an int >= 1"):
        YoubotPickAndPlaceEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match="wheel_slip must lie in"):
        YoubotPickAndPlaceEnv(wheel_slip=1.5)
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        YoubotPickAndPlaceEnv(render_mode="ascii")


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


def test_human_mode_shows_frames(headless_window):
    pytest.importorskip("pygame")
    env = gym.make("YoubotPickAndPlace-v0", render_mode="human", render_width=64, render_height=64)
    env.reset(seed=0)
    env.step(np.zeros(9, dtype=np.float32))
    assert env.render() is None
    env.close()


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

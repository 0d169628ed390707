"""RecordRollout: the files it writes, and that replaying them gives the env's own verdict."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from agents import FeedforwardPIPolicy
from youbot_env.core.csv_io import read_configs, read_xerr
from youbot_env.core.cube import replay
from youbot_env.envs.wrappers import SIDECAR_KEYS, RecordRollout


def _run_episode(env: gym.Env, policy: FeedforwardPIPolicy, seed: int) -> dict:
    obs, info = env.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    return info


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env_id", "seeds"), [("YoubotPickAndPlace-v0", [0]), ("YoubotPickAndPlacePerturbed-v0", [0, 2, 4, 5])]
)
def test_replayed_rollouts_reach_the_envs_verdict(tmp_path, env_id, seeds):
    env = RecordRollout(gym.make(env_id), tmp_path, name_prefix="ep")
    policy = FeedforwardPIPolicy(env)
    verdicts = []
    try:
        from youbot_env.capstone import check_csv as check
    except ImportError:  # the checker module is optional here
        check = None
    for k, seed in enumerate(seeds):
        info = _run_episode(env, policy, seed)
        csv, xerr, sidecar = env.written[k]
        meta = json.loads(sidecar.read_text())
        assert sorted(meta) == sorted(SIDECAR_KEYS)
        assert meta["seed"] == seed and meta["env_id"] == env_id and meta["is_success"] == info["is_success"]
        configs, gripper = read_configs(csv)
        assert len(read_xerr(xerr)) == len(configs) - 1
        v = replay(configs, gripper, meta["cube_initial"], meta["cube_goal"])
        assert v.success == info["is_success"], v.reason
        verdicts.append(v.success)
        if check is not None:  # ``youbot check FILE.csv`` finds the sidecar by itself
            assert check.check_file(csv).success == info["is_success"]
    # The perturbed seeds include a success and a failure (the nominal PI baseline has no failure).
    assert True in verdicts
    if env_id == "YoubotPickAndPlacePerturbed-v0":
        assert False in verdicts


def test_files_hold_the_true_states(tmp_path):
    env = RecordRollout(gym.make("YoubotPickAndPlacePerturbed-v0", max_episode_steps=30), tmp_path)
    _, info = env.reset(seed=1)
    engine = env.unwrapped.engine
    first = engine.q_true[0].copy()
    for _ in range(30):
        env.step(np.full(9, 0.5, dtype=np.float32))
    configs, _ = read_configs(env.written[0][0])
    assert configs.shape == (31, 12)
    np.testing.assert_array_equal(configs[0], first)
    np.testing.assert_array_equal(configs[-1], engine.q_true[0])  # true, not odometry
    assert not np.array_equal(configs[-1, :3], engine.q_bel[0, :3])
    meta = json.loads(env.written[0][2].read_text())
    assert meta["cube_initial"] == list(info["cube_initial"]) and meta["is_success"] is False
    assert env.written[0][0].name == "rollout-00000.csv"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


def test_unfinished_episodes_are_not_written(tmp_path):
    env = RecordRollout(gym.make("YoubotPickAndPlace-v0", max_episode_steps=3), tmp_path, name_prefix="x")
    env.reset(seed=0)
    env.step(np.zeros(9, dtype=np.float32))
    env.reset(seed=1)  # the first episode is cut short
    for _ in range(3):
        env.step(np.zeros(9, dtype=np.float32))
    assert [p[0].name for p in env.written] == ["x-00000.csv"]
    assert json.loads(env.written[0][2].read_text())["seed"] == 1


def test_record_rollout_rejects_other_envs(tmp_path):
    with pytest.raises(ValueError, match="needs a youbot_env pick-and-place env, got CartPoleEnv"):
        RecordRollout(gym.make("CartPole-v1"), tmp_path)
    with pytest.raises(TypeError, match=r"^env must be a gymnasium.Env, got 'CartPole-v1' \(str\)$"):
        RecordRollout("CartPole-v1", tmp_path)


@pytest.mark.parametrize(
    ("directory", "prefix", "exc", "match"),
    [
        ("{tmp}", "", ValueError, r"^name_prefix must be a non-empty file name part, got ''$"),
        ("{tmp}", "a/b", ValueError, r"^name_prefix must be a non-empty file name part, got 'a/b'$"),
        ("{tmp}", 3, TypeError, r"^name_prefix must be a str, got 3 \(int\)$"),
        (None, "ep", TypeError, r"^directory must be a folder path, got None \(NoneType\)$"),
        ("{tmp}/file.txt", "ep", ValueError, r"^directory: cannot make the folder '.*t': File exists$"),
        ("{tmp}/file.txt/b", "ep", ValueError, r"^directory: cannot make the folder '.*b': Not a directory$"),
    ],
)
def test_record_rollout_rejects_bad_arguments(tmp_path, directory, prefix, exc, match):
    (tmp_path / "file.txt").write_text("a file, not a folder\n")
    folder = directory if directory is None else directory.format(tmp=tmp_path)
    with pytest.raises(exc, match=match):
        RecordRollout(gym.make("YoubotPickAndPlace-v0"), folder, name_prefix=prefix)

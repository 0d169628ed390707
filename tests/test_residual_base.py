"""A residual on a hand policy's twist (``residual_base``): zero residual is that policy bit for bit."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents import CameraIdentifyPIPolicy, make_residual_env
from agents.residual import task_error

pytest.importorskip("stable_baselines3")
from agents.residual_vec import ResidualAgent, ResidualVecEnv
from train.config import check_extras
from train.envs import make_lanes
from train.evaluate import agent_of
from train.models import load_predictor
from youbot_env.envs.sb3 import YoubotSB3VecEnv

HARD = "YoubotPickAndPlaceHard-v0"
N, SEED, STEPS, EPISODE = 3, 7, 420, 200  # two resets of every lane


class _ZeroModel:
    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros((len(obs), 6), dtype=np.float32), None


def test_zero_residual_vec_env_is_camera_identify_bit_for_bit() -> None:
    venv = ResidualVecEnv(N, HARD, space="twist", base="camera_identify", max_episode_steps=EPISODE)
    ref = YoubotSB3VecEnv(N, HARD, max_episode_steps=EPISODE)
    policy = CameraIdentifyPIPolicy(ref.venv.engine)
    venv.seed(SEED)
    ref.seed(SEED)
    venv.reset()
    ref_obs = ref.reset()
    filled = resets = 0
    for _ in range(STEPS):
        action = venv.mixer.env_action(venv.pi_action, np.zeros((N, 6)))
        before = policy.snapshot()  # a copy's memory: seeing with it leaves the policy's alone
        filled += int((before.seen(ref_obs, *before.frames()) != ref_obs).any(axis=1).sum())
        np.testing.assert_array_equal(action, policy.predict(ref_obs)[0])
        _, _, dones, infos = venv.step(np.zeros((N, 6), dtype=np.float32))
        ref_obs, _, ref_dones, ref_infos = ref.step(action)
        np.testing.assert_array_equal(dones, ref_dones)
        for i in np.flatnonzero(dones):
            t = infos[i]["terminal_observation"]
            np.testing.assert_array_equal(t[:86], ref_infos[i]["terminal_observation"])
        resets += int(dones.sum())
    assert resets == 2 * N and filled > 100  # the memory filled frames: the base is not the camera policy
    venv.close()
    ref.close()


def test_features_task_error_is_on_the_memory_filled_observation() -> None:
    venv = ResidualVecEnv(N, HARD, space="twist", base="camera_identify", max_episode_steps=EPISODE)
    shadow = CameraIdentifyPIPolicy(venv.engine)  # sees the same observations as the base
    venv.seed(SEED)
    obs = venv.reset()[:, :86]
    shadow.seen(obs, *shadow.frames())
    differs = ended = 0
    for _ in range(STEPS):
        before, old = shadow.snapshot(), tuple(np.copy(T) for T in shadow.frames())
        out, _, dones, infos = venv.step(np.zeros((N, 6), dtype=np.float32))
        obs = out[:, :86]
        frames = shadow.frames()
        expected, raw = task_error(shadow.seen(obs, *frames), *frames), task_error(obs, *frames)
        got = np.stack([inf["task_error"] for inf in infos])
        live = ~dones  # a finished lane's task error is its terminal observation's
        np.testing.assert_array_equal(got[live], expected[live])
        differs += int((np.abs(expected - raw) > 1e-9).any(axis=1)[live].sum())
        if dones.any():  # the memory before the step, on the old episodes' last observations
            full = obs.astype(np.float64)
            full[dones] = [infos[i]["terminal_observation"][:86] for i in np.flatnonzero(dones)]
            V, seen = before.command(full, old, np.zeros(N, dtype=bool))
            np.testing.assert_array_equal(got[dones], task_error(seen, *old)[dones])
            for i in np.flatnonzero(dones):
                command = infos[i]["terminal_observation"][86:92]
                np.testing.assert_array_equal(
                    command, np.clip(V[i] / venv.mixer.twist_scale, -1, 1).astype(np.float32)
                )
            ended += int(dones.sum())
    assert differs > 100 and ended == 2 * N
    venv.close()


def test_zero_residual_agent_is_camera_identify_bit_for_bit() -> None:
    lanes = [
        gym.make_vec(HARD, num_envs=N, vectorization_mode="vector_entry_point", max_episode_steps=EPISODE)
        for _ in range(2)
    ]
    agent = ResidualAgent(_ZeroModel(), lanes[0].unwrapped.engine, 0.2, "twist", base="camera_identify")
    policy = CameraIdentifyPIPolicy(lanes[1].unwrapped.engine)
    obs = [e.reset(seed=SEED)[0] for e in lanes]
    start, resets = np.ones(N, dtype=bool), 0
    for _ in range(STEPS):
        a, _ = agent.predict(obs[0], None, start)
        b, _ = policy.predict(obs[1])
        np.testing.assert_array_equal(a, b)
        obs[0], _, term, trunc, _ = lanes[0].step(a)
        obs[1], *_ = lanes[1].step(b)
        np.testing.assert_array_equal(obs[0], obs[1])
        start = term | trunc
        resets += int(start.sum())
    assert resets >= 2 * N
    for e in lanes:
        e.close()


def test_single_env_with_a_base_and_bad_bases() -> None:
    env = make_residual_env(HARD, space="twist", base="camera_identify")
    ref = gym.make(HARD)
    policy = CameraIdentifyPIPolicy(ref)
    env.reset(seed=SEED)
    ref_obs, _ = ref.reset(seed=SEED)
    for _ in range(150):
        a = env.env_action(np.zeros(6))
        np.testing.assert_array_equal(a, policy.predict(ref_obs)[0])
        env.step(np.zeros(6))
        ref_obs, *_ = ref.step(a)
    with pytest.raises(ValueError, match="base must be one of"):
        make_residual_env(HARD, space="twist", base="oracle")
    with pytest.raises(ValueError, match="needs space='twist'"):
        make_residual_env(HARD, space="speeds", base="camera")
    with pytest.raises(ValueError, match="residual_base must be one of"):
        check_extras({"residual_base": "pi", "residual_space": "twist"})
    with pytest.raises(ValueError, match="needs residual_space twist"):
        check_extras({"residual_base": "camera_identify", "residual_space": "speeds"})


@pytest.mark.slow
def test_train_stores_the_base_and_eval_rebuilds_it(tmp_path: Path) -> None:
    from youbot_env.capstone.cli import main

    out, config = tmp_path / "run", tmp_path / "c.yml"
    config.write_text("residual_base: camera_identify\nn_envs: 4\nn_steps: 32\nbatch_size: 64\nn_epochs: 1\n")
    argv = ["train", "--algo", "ppo", "--env", HARD, "--out", str(out), "--timesteps", "128"]
    argv += ["--config", str(config), "--eval-freq", "128", "--eval-episodes", "2"]
    assert main([*argv, "--max-episode-steps", "60", "--no-progress-bar"]) == 0
    meta = json.loads((out / "model.json").read_text())
    assert (meta["base"], meta["space"]) == ("camera_identify", "twist")
    model, meta = load_predictor(str(out / "model.zip"))
    envs = make_lanes(HARD, {"max_episode_steps": 60}, 2)
    agent = agent_of(model, meta, envs.unwrapped.engine)
    assert type(agent.mixer.base) is CameraIdentifyPIPolicy
    envs.close()
    js = tmp_path / "eval.json"
    argv = ["eval", "--policy", str(out / "model.zip"), "--env", HARD, "--episodes", "2", "--json", str(js)]
    assert main([*argv, "--max-episode-steps", "60"]) == 0
    assert json.loads(js.read_text())["episodes"] == 2

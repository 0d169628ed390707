"""train.zoo: the RL Zoo files are a fresh generation of train/*.yml, and rl_zoo3 trains and replays them."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

if importlib.util.find_spec("rl_zoo3") is None:  # found, not imported: importing rl_zoo3 patches
    pytest.skip("rl_zoo3 is not installed", allow_module_level=True)  # gymnasium's TimeLimit for all

from agents.residual import N_FEATURES
from train import zoo
from train.config import ALGOS, load_hyperparams

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "YoubotPickAndPlacePerturbed-v0"


def test_shipped_files_are_a_fresh_generation(tmp_path: Path) -> None:
    zoo.main(["--out", str(tmp_path)])
    for algo in ALGOS:
        shipped = (zoo.ZOO_DIR / f"{algo}.yml").read_text()
        assert shipped == (tmp_path / f"{algo}.yml").read_text(), f"run `python -m train.zoo` ({algo})"


@pytest.mark.parametrize("algo", ALGOS)
def test_zoo_mapping_carries_train_yml_values(algo: str) -> None:
    table = yaml.safe_load((zoo.ZOO_DIR / f"{algo}.yml").read_text())
    flat = {"YoubotPickAndPlace-v0", ENV_ID, "YoubotPickAndPlaceHard-v0"}
    assert set(table) == flat  # the Dict goal id has no residual agent
    hp, zoo_hp = load_hyperparams(algo, ENV_ID, None), table[ENV_ID]
    keys = ("n_timesteps", "n_envs", "learning_rate", "batch_size", "gamma", "policy_kwargs", "env_kwargs")
    for key in keys:
        assert zoo_hp[key] == hp[key], key
    [wrapper] = zoo_hp["env_wrapper"]
    assert wrapper == {
        zoo.WRAPPER: {"residual_scale": 0.2, "space": "twist", "reward": "task", "task_weight": 10.0}
    }
    [callback] = zoo_hp["callback"]
    assert callback[zoo.CALLBACK]["actor_init_scale"] == hp["actor_init_scale"]
    assert not {"eval_freq", "eval_episodes", "checkpoint_freq", "residual_scale"} & set(zoo_hp)
    assert ("noise_std" in zoo_hp) == (algo == "td3")


def test_actor_start_shrinks_then_freezes_and_releases_the_actor() -> None:
    from stable_baselines3 import PPO

    from agents.residual import make_residual_env

    model = PPO("MlpPolicy", make_residual_env(ENV_ID, space="twist"), n_steps=8, batch_size=8, device="cpu")
    w0 = model.policy.action_net.weight.detach().clone()
    cb = zoo.ActorStart("ppo", actor_init_scale=0.1, actor_warmup=5)
    cb.init_callback(model)
    cb.on_training_start({}, {})
    assert (model.policy.action_net.weight.detach() == 0.1 * w0).all()
    assert not any(p.requires_grad for p in model.policy.action_net.parameters())
    model.num_timesteps = 5
    cb.on_step()
    assert all(p.requires_grad for p in model.policy.action_net.parameters())


def _zoo(module: str, *args: str) -> str:
    cmd = [sys.executable, "-m", f"rl_zoo3.{module}", "--algo", "ppo", "--env", ENV_ID, "--gym-packages"]
    done = subprocess.run(
        [*cmd, "youbot_env", *args], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return done.stdout


@pytest.mark.slow
def test_rl_zoo_trains_evaluates_and_enjoys_the_residual_agent(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    _zoo(
        "train", "--conf-file", "train/zoo/ppo.yml", "-f", str(tmp_path), "--seed", "1", "--device", "cpu",
        "-n", "256", "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1",
        "--eval-freq", "256", "--eval-episodes", "1", "--n-eval-envs", "1",
    )  # fmt: skip
    run = tmp_path / "ppo" / f"{ENV_ID}_1"
    config = yaml.load((run / ENV_ID / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["env_wrapper"][0][zoo.WRAPPER]["space"] == "twist"
    model = PPO.load(run / f"{ENV_ID}.zip", device="cpu")
    assert model.observation_space.shape == (86 + 6 + N_FEATURES,)  # the ResidualPI observation
    assert model.action_space.shape == (6,)  # a twist residual
    assert model.num_timesteps == 256
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["ep_lengths"].shape == (1, 1) and evaluations["ep_lengths"].min() > 100
    out = _zoo("enjoy", "-f", str(tmp_path), "--exp-id", "1", "-n", "3000", "--no-render", "--deterministic")
    assert "1 Episodes" in out and "Success rate:" in out

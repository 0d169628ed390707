"""Residual RL: the ResidualPI wrapper, and ``youbot train`` / ``youbot eval`` end to end.

The evaluation loop and its statistics: tests/test_evaluate.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents import FeedforwardPIPolicy, ResidualPI, make_residual_env
from agents.residual import N_FEATURES, TASK_ERROR_SCALE, x_err
from youbot_env.capstone.cli import main

pytest.importorskip("stable_baselines3")

from agents.residual_vec import ResidualVecEnv
from train.config import load_hyperparams
from train.evaluate import evaluate
from train.models import load_policy, load_predictor
from train.stats import EVAL_KEYS
from train.train import EVAL_SEED_BASE

PERTURBED = "YoubotPickAndPlacePerturbed-v0"
TINY = {
    "sac": "learning_starts: 50\nbatch_size: 32\nbuffer_size: 2000\npolicy_kwargs: {net_arch: [16]}\n",
    "td3": "learning_starts: 50\nbatch_size: 32\nbuffer_size: 2000\npolicy_kwargs: {net_arch: [16]}\n",
    "ppo": "n_envs: 1\nn_steps: 128\nbatch_size: 64\nn_epochs: 1\n"
    "policy_kwargs: {net_arch: [16], log_std_init: -2.0}\n",
}


def _train(tmp_path: Path, algo: str, out: Path, timesteps: int, *extra: str) -> int:
    config = tmp_path / f"{algo}.yml"
    config.write_text(TINY[algo])
    argv = ["train", "--algo", algo, "--env", PERTURBED, "--seed", "0", "--out", str(out)]
    argv += ["--timesteps", str(timesteps), "--config", str(config), "--n-envs", "1"]
    argv += ["--eval-freq", "100000", "--max-episode-steps", "100", "--no-progress-bar", *extra]
    return main(argv)


# --- the wrapper ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("env_id", "space"),
    [
        ("YoubotPickAndPlace-v0", None),
        (PERTURBED, None),
        (PERTURBED, "twist"),
        ("YoubotPickAndPlaceHard-v0", None),
    ],
)
def test_zero_residual_is_the_pi_rollout_bit_for_bit(env_id: str, space: str | None) -> None:
    plain = gym.make(env_id)
    policy = FeedforwardPIPolicy(plain)
    residual = make_residual_env(env_id, space=space, reward="env")
    o_pi, _ = plain.reset(seed=7)
    o_res, _ = residual.reset(seed=7)
    zero = np.zeros(residual.action_space.shape, dtype=np.float32)
    assert zero.shape == ((6,) if space == "twist" else (9,))
    steps, done = 0, False
    while not done:
        a_pi = policy.predict(o_pi)[0]
        np.testing.assert_array_equal(o_res[: o_pi.shape[0]], o_pi)
        if space is None:  # the PI action itself; a twist residual sees the PI twist instead
            np.testing.assert_array_equal(o_res[o_pi.shape[0] : o_pi.shape[0] + a_pi.shape[0]], a_pi)
        o_pi, r_pi, te_pi, tr_pi, i_pi = plain.step(a_pi)
        o_res, r_res, te_res, tr_res, i_res = residual.step(zero)
        assert (r_pi, te_pi, tr_pi) == (r_res, te_res, tr_res)
        np.testing.assert_array_equal(i_pi["Xerr"], i_res["Xerr"])
        done = te_pi or tr_pi
        steps += 1
    np.testing.assert_array_equal(o_res[: o_pi.shape[0]], o_pi)
    assert steps > 500
    assert i_pi["is_success"] == i_res["is_success"]


def test_observation_and_action_spaces() -> None:
    env = make_residual_env("YoubotPickAndPlace-v0", residual_scale=0.1)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == (86 + 9 + N_FEATURES,)
    assert env.observation_space.dtype == np.float32
    assert obs in env.observation_space
    a = np.ones(9, dtype=np.float32)
    np.testing.assert_allclose(env.env_action(a), np.clip(env.pi_action + 0.1, -1, 1))
    twist = make_residual_env("YoubotPickAndPlace-v0", control_mode="twist")
    assert twist.observation_space.shape == (86 + 6 + N_FEATURES,)
    assert twist.action_space.shape == (6,)
    # The ablation: the same observation without its last 12 entries, the task-error features.
    bare = make_residual_env("YoubotPickAndPlace-v0", residual_scale=0.1, task_features=False)
    bare_obs, _ = bare.reset(seed=0)
    assert bare.observation_space.shape == (86 + 9,)
    np.testing.assert_array_equal(bare_obs, obs[: 86 + 9])


def test_task_error_is_x_err_on_the_nominal_env_until_the_grasp() -> None:
    # Exact odometry and cube: before the grasp the re-anchored reference is the reference.
    env = make_residual_env("YoubotPickAndPlace-v0", obs_dtype="float64")
    obs, _ = env.reset(seed=3)
    d = env.pi_action.shape[0]
    pre, post, done = 0.0, 0.0, False
    while not done:
        np.testing.assert_array_equal(
            obs[86 + d : 92 + d], (env.task_error / TASK_ERROR_SCALE).astype(np.float32)
        )
        diff = float(np.abs(env.task_error - x_err(obs[None, :86])[0]).max())
        if env.unwrapped.engine.cube.grasped[0]:
            post = max(post, diff)
        else:
            pre = max(pre, diff)
        obs, _, term, trunc, info = env.step(np.zeros(d))
        done = term or trunc
    assert info["is_success"]
    assert pre < 1e-6
    # Held: it also corrects for where the cube sits in the fingers (PI grasps ~4 mm off).
    assert 1e-3 < post < 1e-2


def _truth(engine: object, X_d: np.ndarray) -> np.ndarray:
    """task_error from the engine's ground truth (true gripper, true cube), not the observation."""
    from youbot_env.core.kinematics import ee_pose
    from youbot_env.core.se3 import log6, trans_inv
    from youbot_env.core.task import Task, cube_pose

    T_se = ee_pose(engine.q_true[0])
    if engine.cube.grasped[0]:
        T_ec = trans_inv(T_se) @ engine.cube.T_sc[0]
        return log6(trans_inv(T_se) @ X_d @ trans_inv(T_ec @ Task().T_ce_grasp))
    T_sc = cube_pose(*engine.cube_initial[0])
    return log6(trans_inv(T_se) @ T_sc @ trans_inv(cube_pose(*engine.cube_believed[0])) @ X_d)


def test_task_error_against_the_ground_truth_on_the_perturbed_env() -> None:
    from youbot_env.sim.engine import OBS_INDEX

    env = make_residual_env(PERTURBED, obs_dtype="float64")
    obs, _ = env.reset(seed=1002)  # PI grasps (and places) this one
    engine = env.unwrapped.engine
    assert np.abs(np.asarray(engine.cube_initial[0]) - engine.cube_believed[0]).max() > 1e-4
    checked = {False: 0, True: 0}
    for _ in range(2000):
        seg = int(np.argmax(obs[OBS_INDEX["segment"]]))
        if seg < 6:
            X_d = np.eye(4)
            X_d[:3, :3] = obs[OBS_INDEX["X_d_R"]].reshape(3, 3)
            X_d[:3, 3] = obs[OBS_INDEX["X_d_p"]]
            np.testing.assert_allclose(env.task_error, _truth(engine, X_d), atol=1e-7)
            checked[bool(engine.cube.grasped[0])] += 1
        obs, _, term, trunc, _ = env.step(np.zeros(9))
        if term or trunc:
            break
    assert checked[False] > 100 and checked[True] > 100, checked


@pytest.mark.slow
def test_camera_correction_oracle_beats_pi_on_the_perturbed_env() -> None:
    # The fixed correction 4 (task_error - X_err) on the twist, on 12 seeds PI fails (of
    # 1000-1029): task_error carries what the residual needs (module docstring).
    seeds = [1000, 1001, 1003, 1007, 1009, 1010, 1012, 1013, 1014, 1015, 1017, 1022]
    results = []
    for gain in (0.0, 4.0):
        venv = ResidualVecEnv(len(seeds), PERTURBED, control_mode="twist")
        scale = venv.engine.config.twist_scale * venv.residual_scale
        venv.seed(0)
        venv.venv._seeds = list(seeds)
        obs = venv.reset()
        done, success = np.zeros(len(seeds), bool), np.zeros(len(seeds), bool)
        while not done.all():
            gap = obs[:, -6:].astype(np.float64) * TASK_ERROR_SCALE
            obs, _, dones, infos = venv.step(np.clip(gain * gap / scale, -1, 1))
            for i in np.flatnonzero(dones & ~done):
                success[i] = infos[i]["is_success"]
            done |= dones
        venv.close()
        results.append(int(success.sum()))
    assert results[0] == 0 and results[1] >= 11, results


@pytest.mark.parametrize(
    "kw",
    [{"control_mode": "twist"}, {"space": "twist"}, {"space": "twist", "task_features": False}],
    ids=["twist-env", "twist-on-speeds", "without-task-features"],
)
def test_vector_residual_lanes_equal_single_residual_envs(kw: dict) -> None:
    n, seed = 3, 40
    venv = ResidualVecEnv(n, PERTURBED, max_episode_steps=60, **kw)
    venv.seed(seed)
    obs = venv.reset()
    singles = [make_residual_env(PERTURBED, max_episode_steps=60, **kw) for _ in range(n)]
    first = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(first))
    rng = np.random.default_rng(0)
    for step in range(61):  # noqa: B007 (asserted below)
        a = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
        obs, rew, dones, infos = venv.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(a[i])
            assert dones[i] == (te or tr)
            if dones[i]:
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset()
            else:
                np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == pytest.approx(r, rel=1e-5, abs=1e-5)
            np.testing.assert_allclose(infos[i]["task_error"], info["task_error"], atol=1e-12)
    assert step == 60


def test_bad_wrapper_arguments() -> None:
    with pytest.raises(ValueError, match="residual_scale must be"):
        make_residual_env("YoubotPickAndPlace-v0", residual_scale=0.0)
    with pytest.raises(ValueError, match="space='speeds' needs an env with control_mode='speeds'"):
        ResidualPI(gym.make("YoubotPickAndPlace-v0", control_mode="twist"), space="speeds")
    with pytest.raises(ValueError, match="reward must be"):
        make_residual_env("YoubotPickAndPlace-v0", reward="dense")
    with pytest.raises(ValueError, match="task_weight must be"):
        make_residual_env("YoubotPickAndPlace-v0", task_weight=-1.0)
    with pytest.raises(ValueError, match="flat Box"):
        make_residual_env("YoubotPickAndPlaceGoal-v0")
    with pytest.raises(TypeError, match="task_features must be a bool, got 1"):
        make_residual_env("YoubotPickAndPlace-v0", task_features=1)


# --- the CLI --------------------------------------------------------------------------------


def test_defaults_are_read_from_where_they_are_defined() -> None:
    """The default id, residual scale and joint-limit method: one value each, wherever they default."""
    from inspect import signature

    from agents.residual import DEFAULT_RESIDUAL_SCALE
    from agents.residual_vec import ResidualAgent
    from youbot_env.capstone.cli import build_parser
    from youbot_env.core.control import Controller
    from youbot_env.envs import registration, sb3
    from youbot_env.sim.config import EnvConfig

    assert registration.DEFAULT_ID == PERTURBED
    assert signature(ResidualVecEnv).parameters["env_id"].default == registration.DEFAULT_ID
    assert signature(sb3.YoubotSB3VecEnv).parameters["env_id"].default == registration.NOMINAL_ID
    for f in (ResidualPI, make_residual_env, ResidualVecEnv, ResidualAgent):
        assert signature(f).parameters["residual_scale"].default == DEFAULT_RESIDUAL_SCALE == 0.2
    run = build_parser(plugins=False).parse_args(["run", "best"])
    assert EnvConfig().joint_limit_method == run.joint_limit_method == Controller.method == "directional"


def test_config_file_flat_or_per_env_id(tmp_path: Path) -> None:
    base = load_hyperparams("sac", "YoubotPickAndPlacePerturbed-v0", None)
    flat = tmp_path / "flat.yml"
    flat.write_text("batch_size: 1024\npolicy_kwargs: {net_arch: [32, 32]}\n")
    hp = load_hyperparams("sac", "YoubotPickAndPlacePerturbed-v0", flat)
    assert hp["batch_size"] == 1024 and hp["policy_kwargs"]["net_arch"] == [32, 32]
    assert hp["n_envs"] == base["n_envs"]  # everything else from train/sac.yml
    # A copy of train/sac.yml's layout: "default", then the env id's mapping, over the shipped file.
    table = tmp_path / "table.yml"
    table.write_text(
        "default: {batch_size: 64, gamma: 0.9}\n"
        "YoubotPickAndPlacePerturbed-v0:\n"
        "  {batch_size: 2048, env_kwargs: {reward_weights: {joint_limit: 5.0}}}\n"
        "YoubotPickAndPlace-v0: {batch_size: 7}\n"
    )
    hp = load_hyperparams("sac", "YoubotPickAndPlacePerturbed-v0", table)
    assert (hp["batch_size"], hp["gamma"]) == (2048, 0.9)
    assert hp["env_kwargs"]["reward_weights"]["joint_limit"] == 5.0
    assert "default" not in hp and "YoubotPickAndPlace-v0" not in hp
    assert load_hyperparams("sac", "YoubotPickAndPlace-v0", table)["batch_size"] == 7


def _check_eval_json(path: Path, episodes: int) -> dict:
    doc = json.loads(path.read_text())
    assert set(EVAL_KEYS) <= set(doc)
    assert doc["episodes"] == episodes
    assert 0.0 <= doc["success_ci95"][0] <= doc["success_rate"] <= doc["success_ci95"][1] <= 1.0
    assert doc["max_tracking_error"] >= doc["mean_tracking_error"] > 0
    assert doc["mean_grasp_error"] is None or doc["mean_grasp_error"] >= 0
    assert isinstance(doc["joint_limit_contacts"], int)
    steps = doc["mean_episode_length"] * episodes
    assert doc["joint_limit_contacts_per_1k_steps"] == pytest.approx(
        1000 * doc["joint_limit_contacts"] / steps
    )
    assert doc["mean_episode_length"] == 100
    return doc


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "ppo", "td3"])
def test_train_then_eval_smoke(tmp_path: Path, algo: str) -> None:
    out = tmp_path / "run"
    assert _train(tmp_path, algo, out, 256) == 0
    for name in ("model.zip", "best_model.zip", "model.json", "args.json", "checkpoint/model.zip"):
        assert (out / name).is_file(), name
    assert (out / "checkpoint/replay_buffer.pkl").is_file() == (algo != "ppo")
    args = json.loads((out / "args.json").read_text())
    assert args["args"]["seed"] == 0
    assert args["run_name"].startswith(f"{PERTURBED}__residual_{algo}__0__")
    assert any(p.name.startswith("events.out.tfevents") for p in out.rglob("*"))
    meta = json.loads((out / "model.json").read_text())
    # the perturbed id's yml makes the residual a twist (env control_mode "twist")
    assert (meta["algo"], meta["wrapper"], meta["space"], meta["reward"]) == (
        algo,
        "ResidualPI",
        "twist",
        "task",
    )
    js = tmp_path / "eval.json"
    argv = ["eval", "--policy", str(out / "model.zip"), "--env", PERTURBED, "--episodes", "2"]
    assert main([*argv, "--seed", "3", "--json", str(js), "--max-episode-steps", "100"]) == 0
    _check_eval_json(js, 2)

    # save / load round trip: the reloaded model predicts the same actions
    model, _ = load_policy(str(out / "model.zip"), trust_pickle=True)  # written by this test
    model.save(tmp_path / "copy.zip")
    again = type(model).load(tmp_path / "copy.zip")
    obs = np.random.default_rng(0).uniform(-1, 1, (5, *model.observation_space.shape)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], expected)
    # youbot eval's loader (the policy alone, no optimizers) predicts the same actions too
    predictor, _ = load_predictor(str(out / "model.zip"))
    np.testing.assert_array_equal(predictor.predict(obs, deterministic=True)[0], expected)


@pytest.mark.slow
def test_the_ablation_without_task_features_trains_and_evaluates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    config = tmp_path / "bare.yml"
    config.write_text(TINY["ppo"] + "residual_task_features: false\n")
    argv = ["train", "--env", PERTURBED, "--seed", "0", "--out", str(out), "--timesteps", "256"]
    argv += ["--config", str(config), "--n-envs", "1", "--max-episode-steps", "100", "--no-progress-bar"]
    assert main(argv) == 0
    assert json.loads((out / "model.json").read_text())["task_features"] is False
    predictor, _ = load_predictor(str(out / "model.zip"))
    assert predictor.observation_space.shape == (86 + 6,)  # no task-error entries
    js = tmp_path / "eval.json"
    argv = ["eval", "--policy", str(out / "model.zip"), "--env", PERTURBED, "--episodes", "2"]
    assert main([*argv, "--seed", "3", "--json", str(js), "--max-episode-steps", "100"]) == 0
    _check_eval_json(js, 2)
    bad = tmp_path / "bad.yml"
    bad.write_text("residual_task_features: 'no'\n")
    assert main(["train", "--env", PERTURBED, "--out", str(tmp_path / "b"), "--config", str(bad)]) == 2
    assert "youbot: error: residual_task_features must be a bool, got 'no'" in capsys.readouterr().err


@pytest.mark.slow
def test_training_evaluations_are_youbot_eval_on_held_out_seeds(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _train(tmp_path, "ppo", out, 256, "--eval-freq", "128", "--eval-episodes", "2") == 0
    docs = [json.loads(line) for line in (out / "evaluations.jsonl").read_text().splitlines()]
    assert [d["num_timesteps"] for d in docs] == [128, 256]
    assert all(d["episodes"] == 2 and d["seed"] == EVAL_SEED_BASE for d in docs)
    assert (out / "best_model.zip").is_file()
    # best_model.zip is the model its evaluation scored: youbot eval on the same seeds agrees.
    best = max(docs, key=lambda d: (d["success_rate"], -d["mean_tracking_error"]))
    doc, _ = evaluate(str(out / "best_model.zip"), PERTURBED, 2, EVAL_SEED_BASE, {"max_episode_steps": 100})
    for key in ("successes", "mean_tracking_error", "joint_limit_contacts", "mean_return"):
        assert doc[key] == best[key], key


@pytest.mark.slow
def test_resume_continues_the_step_count(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _train(tmp_path, "sac", out, 200) == 0
    first, _ = load_policy(str(out / "model.zip"), trust_pickle=True)  # written by this test
    assert first.num_timesteps == 200
    assert _train(tmp_path, "sac", out, 400, "--resume") == 0
    second, _ = load_policy(str(out / "model.zip"), trust_pickle=True)  # written by this test
    assert second.num_timesteps == 400
    second.load_replay_buffer(out / "checkpoint/replay_buffer.pkl")
    assert second.replay_buffer.size() == 400
    assert json.loads((out / "checkpoint/state.json").read_text())["num_timesteps"] == 400


def test_eval_pi_and_compare(tmp_path: Path) -> None:
    js, png = tmp_path / "pi.json", tmp_path / "cmp.png"
    argv = ["eval", "--policy", "pi", "--env", PERTURBED, "--episodes", "2", "--seed", "0"]
    assert main([*argv, "--json", str(js), "--max-episode-steps", "100"]) == 0
    _check_eval_json(js, 2)
    argv = ["eval", "--compare", "pi", "pi", "--env", PERTURBED, "--episodes", "1"]
    assert main([*argv, "--out", str(png), "--max-episode-steps", "100"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_export_csv(tmp_path: Path) -> None:
    argv = ["eval", "--policy", "pi", "--env", PERTURBED, "--episodes", "1", "--max-episode-steps", "50"]
    assert main([*argv, "--export-csv", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "rollout-00000.csv",
        "rollout-00000.json",
        "rollout-00000_Xerr.csv",
    ]


def test_bad_cli_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--algo", "a2c", "--env", PERTURBED, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "invalid choice: 'a2c'" in capsys.readouterr().err

    assert main(["eval", "--policy", str(tmp_path / "missing.zip"), "--episodes", "1"]) == 2
    assert "youbot: error: no such model file" in capsys.readouterr().err

    assert main(["train", "--algo", "sac", "--env", "Nope-v0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown env id 'Nope-v0'" in err
    assert "YoubotPickAndPlacePerturbed-v0" in err

    assert main(["eval", "--policy", "pi", "--env", "Nope-v0", "--episodes", "1"]) == 2
    assert "unknown env id 'Nope-v0'" in capsys.readouterr().err

    assert main(["train", "--algo", "sac", "--out", str(tmp_path / "r"), "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err

    assert main(["eval", "--policy", "pi", "--episodes", "0"]) == 2
    assert "--episodes must be an integer >= 1" in capsys.readouterr().err


def test_eval_video(tmp_path: Path) -> None:
    pytest.importorskip("moviepy")
    argv = ["eval", "--policy", "pi", "--env", PERTURBED, "--episodes", "1", "--max-episode-steps", "20"]
    assert main([*argv, "--video", str(tmp_path / "video")]) == 0
    assert [p.suffix for p in (tmp_path / "video").glob("*.mp4")] == [".mp4"]

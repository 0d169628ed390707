"""The camera baseline: PI at zero gain, the hand formula, the lanes, and ``youbot eval --policy camera``."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import modern_robotics as mr
import numpy as np
import pytest

from agents import CameraPIPolicy, FeedforwardPIPolicy
from agents.camera_pi import DEFAULT_GAINS
from train.envs import make_lanes
from train.evaluate import evaluate
from youbot_env.sim.engine import OBS_INDEX as IX

PERTURBED = "YoubotPickAndPlacePerturbed-v0"


@pytest.mark.parametrize("mode", ["speeds", "twist"])
def test_zero_gain_is_pi_bit_for_bit(mode: str) -> None:
    envs = make_lanes(PERTURBED, {"control_mode": mode, "max_episode_steps": 80}, 4)
    camera, pi = CameraPIPolicy(envs, 0.0, 0.0), FeedforwardPIPolicy(envs)
    obs, _ = envs.reset(seed=1000)
    for _ in range(200):  # over resets (80-step episodes)
        a, want = camera.predict(obs)[0], pi.predict(obs)[0]
        assert a.dtype == want.dtype == np.float32
        np.testing.assert_array_equal(a, want)
        obs = envs.step(want)[0]
    envs.close()


def _hand_gap(obs: np.ndarray, believed: np.ndarray) -> np.ndarray:
    """task_error - X_err before the grasp, by modern_robotics: log(T_ec inv(T_sc,believed) X_d) - X_err."""
    x, y = obs[IX["cube_R"]][:3], obs[IX["cube_R"]][3:]
    T_ec = mr.RpToTrans(np.column_stack([x, y, np.cross(x, y)]), obs[IX["cube_p"]])
    c, s = np.cos(believed[2]), np.sin(believed[2])
    T_sc = mr.RpToTrans(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [believed[0], believed[1], 0.025])
    X_d = mr.RpToTrans(obs[IX["X_d_R"]].reshape(3, 3), obs[IX["X_d_p"]])
    E = T_ec @ mr.TransInv(T_sc) @ X_d
    return mr.se3ToVec(mr.MatrixLog6(E)) - np.concatenate([obs[IX["X_err_w"]], obs[IX["X_err_v"]]])


def test_action_is_the_hand_formula_on_a_known_observation() -> None:
    # Twist mode: the action is a_PI + K (task_error - X_err) / twist_scale, entry by entry.
    env = gym.make(PERTURBED, control_mode="twist", obs_dtype="float64")
    obs, _ = env.reset(seed=0)
    gap = _hand_gap(obs, env.unwrapped.engine.cube_believed[0])
    # The perturbation of seed 0 as the camera sees it: 46 mrad of heading, 37 and 26 mm.
    np.testing.assert_allclose(
        gap, [-0.046291, -0.003779, -0.011691, -0.001702, -0.037398, 0.025739], atol=2e-6
    )
    a_pi = FeedforwardPIPolicy(env).predict(obs)[0]
    K = np.array([2.0, 2.0, 2.0, 5.0, 5.0, 5.0])
    want = np.clip(a_pi + K * gap / np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5]), -1, 1)
    np.testing.assert_allclose(CameraPIPolicy(env, 2.0, 5.0).predict(obs)[0], want, atol=1e-12)
    # Speeds mode: the corrected twist through the PI's own solve.
    env = gym.make(PERTURBED, obs_dtype="float64")
    obs, _ = env.reset(seed=0)
    pi = FeedforwardPIPolicy(env)
    V = pi.twist(obs[None]) + K * _hand_gap(obs, env.unwrapped.engine.cube_believed[0])
    want = np.clip(pi.speeds_of_twist(obs[None], V)[0] / pi.action_scale, -1, 1)
    np.testing.assert_allclose(CameraPIPolicy(env, 2.0, 5.0).predict(obs)[0], want, atol=1e-12)


def test_lanes_equal_one_by_one() -> None:
    # One engine of 3 lanes, and one env reset for each episode in turn (the frames re-read).
    kw = {"max_episode_steps": 1500}
    _, b = evaluate("camera", PERTURBED, 3, 5, kw)
    _, o = evaluate("camera", PERTURBED, 3, 5, kw, batched=False)
    for key in ("success", "length", "joint_limit_contacts", "grasp_error", "max_xerr"):
        np.testing.assert_array_equal(getattr(b, key), getattr(o, key), err_msg=key)


def test_youbot_eval_policy_camera(tmp_path: Path) -> None:
    # Seeds 1000 and 1001: PI misses both grasps, the camera baseline places both cubes.
    from youbot_env.capstone.cli import main

    for policy, successes in (("pi", 0), ("camera", 2)):
        out = tmp_path / f"{policy}.json"
        assert (
            main(["eval", "--policy", policy, "--episodes", "2", "--seed", "1000", "--json", str(out)]) == 0
        )
        doc = json.loads(out.read_text())
        assert (doc["policy"], doc["successes"]) == (policy, successes)


def test_bad_arguments_name_themselves() -> None:
    env = gym.make(PERTURBED)
    with pytest.raises(ValueError, match="gain_v"):
        CameraPIPolicy(env, DEFAULT_GAINS[0], -1.0)
    with pytest.raises(TypeError, match="CameraPIPolicy needs a youbot_env env"):
        CameraPIPolicy(object())
    with pytest.raises(
        ValueError, match=r"observation must have shape \(86,\), one row per lane, got \(2, 86\)"
    ):
        CameraPIPolicy(env).predict(np.zeros((2, 86)))


def test_youbot_collect_records_the_camera_policy(tmp_path: Path) -> None:
    pytest.importorskip("minari")
    from train.collect import collect

    ds = collect("camera", PERTURBED, 2, 1000, "youbot/camera-test-v0", tmp_path, {"max_episode_steps": 40})
    assert ds.storage.metadata["algorithm_name"] == "CameraPIPolicy" and ds.total_steps == 80
    for i, ep in enumerate(ds.iterate_episodes()):  # the single env under the policy takes the same actions
        env = gym.make(PERTURBED, max_episode_steps=40)
        obs, _ = env.reset(seed=1000 + i)
        policy = CameraPIPolicy(env)
        for stored in ep.actions:
            a = policy.predict(obs)[0]
            np.testing.assert_array_equal(a, stored)
            obs = env.step(a)[0]

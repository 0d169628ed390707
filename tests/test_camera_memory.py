"""The camera policy with memory and the oracle: equal to the camera policy when nothing is hidden,
a frame carried forward by a known odometry motion, the held cube frozen in {e}."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import modern_robotics as mr
import numpy as np
import pytest

from agents import CameraIdentifyPIPolicy, CameraMemoryPIPolicy, CameraPIPolicy, OraclePIPolicy
from agents.camera_memory import CAMERA, MEMORY_LATENCY
from agents.camera_pi import DEFAULT_GAINS
from train.envs import make_lanes
from youbot_env.envs.registration import HARD_ID
from youbot_env.sim.config import HARD, EnvConfig
from youbot_env.sim.engine import OBS_INDEX as IX
from youbot_env.sim.engine import sample_episode

PERTURBED = "YoubotPickAndPlacePerturbed-v0"


MEMORY_AT_ONCE = functools.partial(
    CameraMemoryPIPolicy, gain_w=DEFAULT_GAINS[0], gain_v=DEFAULT_GAINS[1], latency=0
)
"""The memory policy with the camera policy's gains and no latency compensation."""


@pytest.mark.parametrize("other, atol", [(MEMORY_AT_ONCE, 0.0), (OraclePIPolicy, 1e-12)])
def test_equals_the_camera_policy_while_every_frame_arrives(other: Any, atol: float) -> None:
    # The perturbed id's camera is the truth, every frame: memory (latency 0) adds nothing, bit for
    # bit; the oracle's camera_truth is the same frames computed apart (equal to rounding).
    envs = make_lanes(PERTURBED, {"obs_dtype": "float64"}, 3)
    camera, policy = CameraPIPolicy(envs), other(envs)
    obs, _ = envs.reset(seed=1000)
    ends = 0
    for _ in range(3000):  # whole episodes (grasp, carry, place) and their resets
        want = camera.predict(obs)[0]
        np.testing.assert_allclose(policy.predict(obs)[0], want, rtol=0.0, atol=atol)
        obs, _, terminated, truncated, _ = envs.step(want)
        ends += int(np.sum(terminated | truncated))
    assert ends >= 3
    envs.close()


def _pose(obs: np.ndarray, block: str) -> np.ndarray:
    """(4, 4) a camera frame of one observation, by modern_robotics."""
    x, y = obs[IX[f"{block}_R"]][:3], obs[IX[f"{block}_R"]][3:]
    return mr.RpToTrans(np.column_stack([x, y, np.cross(x, y)]), obs[IX[f"{block}_p"]])


def _with_x(obs: np.ndarray, X: np.ndarray, gripper: float) -> np.ndarray:
    """``obs`` with believed pose ``X``, the gripper flag, and no camera frame."""
    o = obs.copy()
    o[IX["X_R"]], o[IX["X_p"]], o[IX["gripper"]] = X[:3, :3].ravel(), X[:3, 3], gripper
    o[CAMERA] = 0.0
    return o


def _seen(policy: CameraMemoryPIPolicy, obs: np.ndarray, block: str) -> np.ndarray:
    return _pose(policy.seen(obs[None], *policy.frames())[0], block)


def test_carries_the_last_frame_forward_by_the_odometry_motion() -> None:
    env = gym.make(PERTURBED, obs_dtype="float64")
    policy = CameraMemoryPIPolicy(env)
    obs0, _ = env.reset(seed=3)
    T_ec0, T_eg0 = _pose(obs0, "cube"), _pose(obs0, "goal")
    X0 = mr.RpToTrans(obs0[IX["X_R"]].reshape(3, 3), obs0[IX["X_p"]])
    policy.seen(obs0[None], *policy.frames())  # the frame arrives at the reset
    env.step(np.zeros(9, dtype=np.float32))  # a step: the episode goes on
    # The believed gripper turns 0.2 rad about z_s and moves 0.1 m along x_s, frames dropped.
    motion = mr.RpToTrans(mr.MatrixExp3(mr.VecToso3([0.0, 0.0, 0.2])), [0.1, 0.0, 0.0])
    X1 = motion @ X0
    obs1 = _with_x(obs0, X1, 0.0)
    np.testing.assert_allclose(_seen(policy, obs1, "cube"), mr.TransInv(X1) @ X0 @ T_ec0, atol=1e-12)
    np.testing.assert_allclose(_seen(policy, obs1, "goal"), mr.TransInv(X1) @ X0 @ T_eg0, atol=1e-12)
    # The gripper closes: the cube is frozen in {e} where the floor estimate put it, whatever X does.
    held = mr.TransInv(X1) @ X0 @ T_ec0
    X2 = motion @ X1
    np.testing.assert_allclose(_seen(policy, _with_x(obs0, X1, 1.0), "cube"), held, atol=1e-12)
    np.testing.assert_allclose(_seen(policy, _with_x(obs0, X2, 1.0), "cube"), held, atol=1e-12)
    np.testing.assert_allclose(
        _seen(policy, _with_x(obs0, X2, 1.0), "goal"), mr.TransInv(X2) @ X0 @ T_eg0, atol=1e-12
    )
    # It opens at X3: the cube rests where it was let go, then is seen from the next pose X4.
    X3, X4 = motion @ X2, motion @ motion @ X2
    np.testing.assert_allclose(_seen(policy, _with_x(obs0, X3, 0.0), "cube"), held, atol=1e-12)
    want = mr.TransInv(X4) @ X3 @ held
    np.testing.assert_allclose(_seen(policy, _with_x(obs0, X4, 0.0), "cube"), want, atol=1e-12)
    env.close()


def test_latency_takes_the_frame_from_the_pose_of_its_capture() -> None:
    env = gym.make(PERTURBED, obs_dtype="float64")
    policy = CameraMemoryPIPolicy(env, latency=2)
    obs0, _ = env.reset(seed=3)
    X0 = mr.RpToTrans(obs0[IX["X_R"]].reshape(3, 3), obs0[IX["X_p"]])
    policy.seen(obs0[None], *policy.frames())
    env.step(np.zeros(9, dtype=np.float32))
    shift = mr.RpToTrans(np.eye(3), [0.05, 0.0, 0.0])
    X1, X2 = shift @ X0, shift @ shift @ X0
    policy.seen(_with_x(obs0, X1, 0.0)[None], *policy.frames())
    # At X2 a frame arrives that was captured 2 steps ago, at X0: it is seen from X2 as X2^-1 X0 T.
    obs2 = obs0.copy()
    obs2[IX["X_R"]], obs2[IX["X_p"]] = X2[:3, :3].ravel(), X2[:3, 3]
    want = mr.TransInv(X2) @ X0 @ _pose(obs0, "cube")
    np.testing.assert_allclose(_seen(policy, obs2, "cube"), want, atol=1e-12)
    env.close()


def test_camera_policy_without_a_frame_is_pi() -> None:
    # No frame and no memory: the believed frames, so the correction is zero (open and held).
    env = gym.make(PERTURBED, obs_dtype="float64")
    obs, _ = env.reset(seed=3)
    policy = CameraPIPolicy(env)
    for gripper in (0.0, 1.0):
        o = obs.copy()
        o[CAMERA], o[IX["gripper"]] = 0.0, gripper
        np.testing.assert_allclose(policy.correction(o[None]), 0.0, atol=1e-12)
    env.close()


@pytest.mark.slow
def test_youbot_eval_hard_id_hand_policies(tmp_path: Path) -> None:
    # Hard id, seeds 1000-1002: PI and the camera policy miss every grasp; the memory places
    # two, and so do the memory with the identified latency and the shipped residual on it; the
    # oracle, on the true frames, places all three.
    from youbot_env.capstone.cli import main

    shipped = str(Path(__file__).parents[1] / "agents" / "models" / "ppo_hard" / "model.zip")
    cases = (("pi", 0), ("camera", 0), ("camera_memory", 2), ("camera_identify", 2), ("oracle", 3))
    for policy, successes in (*cases, (shipped, 2)):
        out = tmp_path / f"{Path(policy).name}.json"  # the shipped model's name, not its folder
        args = ["eval", "--policy", policy, "--env", "YoubotPickAndPlaceHard-v0", "--episodes", "3"]
        assert main([*args, "--seed", "1000", "--json", str(out)]) == 0
        doc = json.loads(out.read_text())
        assert (doc["policy"], doc["successes"]) == (policy, successes)


def test_identifies_each_episodes_latency_from_the_frames() -> None:
    # Hard id, seeds 1000-1007 (latencies 7, 18, 23, 10, 5, 22, 3, 7 steps, the engine's draws):
    # by step 500 every lane has seen the cube on the floor often enough to name its latency.
    seeds = range(1000, 1008)
    config = EnvConfig(**HARD.overrides()).engine_config()
    want = [sample_episode(config, np.random.default_rng(s)).draw.latency for s in seeds]
    assert want == [7, 18, 23, 10, 5, 22, 3, 7]
    envs = make_lanes(HARD_ID, {}, len(seeds))
    policy = CameraIdentifyPIPolicy(envs)
    obs, _ = envs.reset(seed=seeds[0])
    assert policy.identified().tolist() == [MEMORY_LATENCY] * len(seeds)  # nothing seen yet
    for _ in range(500):
        obs = envs.step(policy.predict(obs)[0])[0]
    assert policy.identified().tolist() == want
    envs.close()


def test_identify_with_one_candidate_is_the_memory_policy() -> None:
    # One candidate latency: nothing to identify, the memory policy bit for bit, over whole
    # episodes of the hard id (grasp, carry and place included) and their resets.
    envs = make_lanes(HARD_ID, {"obs_dtype": "float64"}, 3)
    memory = CameraMemoryPIPolicy(envs, latency=9)
    policy = CameraIdentifyPIPolicy(envs, latency=9, candidates=(9,))
    obs, _ = envs.reset(seed=1000)
    ends = 0
    for _ in range(3000):
        want = memory.predict(obs)[0]
        np.testing.assert_array_equal(policy.predict(obs)[0], want)
        obs, _, terminated, truncated, _ = envs.step(want)
        ends += int(np.sum(terminated | truncated))
    assert ends >= 3
    envs.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"candidates": (0, 5)}, "latency must be one of candidates"),
        ({"candidates": ()}, "latency must be one of candidates"),
        ({"latency": -1}, "latency must be"),
        ({"candidates": (-1, 16)}, "candidates"),
        ({"smoothing": 0.0}, "smoothing"),
        ({"min_frames": 0}, "min_frames"),
    ],
)
def test_identify_refuses_bad_settings(kwargs: dict[str, Any], match: str) -> None:
    env = gym.make(HARD_ID)
    with pytest.raises(ValueError, match=match):
        CameraIdentifyPIPolicy(env, **kwargs)
    env.close()

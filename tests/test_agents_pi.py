"""The feedforward + PI policy: exact capstone reproduction, batching, success rates."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import FeedforwardPIPolicy
from agents.feedforward_pi import previous_integral, success_rate
from youbot_env.capstone.simulate import run_capstone
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.control import Controller
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL
from youbot_env.core.task import Task
from youbot_env.sim.config import PERTURBED
from youbot_env.sim.engine import DEFAULT_KI, DEFAULT_KP, OBS_DIM, EngineConfig

CAPSTONE = {"cube_initial": CUBE_INITIAL, "cube_goal": CUBE_GOAL, "initial_config": INITIAL_CONFIG}


def _pi_rollout(**env_kwargs) -> tuple[np.ndarray, dict, bool]:
    """Scene 6 rows of the PI policy on the nominal env from the capstone start, float64 obs."""
    env = gym.make("YoubotPickAndPlace-v0", obs_dtype="float64", **env_kwargs).unwrapped
    policy = FeedforwardPIPolicy(env)
    obs, info = env.reset(seed=0, options=CAPSTONE)
    rows, xerr = [env.scene6_row()], [info["Xerr"]]
    done = terminated = False
    while not done:
        action, _ = policy.predict(obs)
        assert action.dtype == np.float64
        obs, _, terminated, truncated, info = env.step(action)
        rows.append(env.scene6_row())
        xerr.append(info["Xerr"])
        done = terminated or truncated
    return np.array(rows), {**info, "Xerr": np.array(xerr[:-1])}, terminated


def _capstone(speed_limit: float):
    return run_capstone(
        Task(CUBE_INITIAL, CUBE_GOAL),
        INITIAL_CONFIG,
        Controller.from_gains(DEFAULT_KP, DEFAULT_KI, speed_limit=speed_limit),
    )


@pytest.mark.slow
def test_pi_policy_reproduces_run_capstone_bit_for_bit():
    # A power-of-two speed limit makes the action normalisation u / limit * limit exact, so any
    # difference would come from the observation, the integral or the controller arithmetic.
    rows, info, terminated = _pi_rollout(speed_limit=16.0)
    roll = _capstone(16.0)
    assert terminated and info["is_success"] and roll.verdict.success
    assert rows.shape == (len(roll.configs), 13)
    np.testing.assert_array_equal(rows[:, :12], roll.configs)
    np.testing.assert_array_equal(rows[:, 12], roll.gripper)
    np.testing.assert_array_equal(info["Xerr"], roll.X_err)


@pytest.mark.slow
def test_pi_policy_matches_run_capstone_at_the_default_speed_limit():
    # With 12.3 rad/s, u -> u / 12.3 -> * 12.3 may move a speed by one ulp; the closed loop keeps
    # that at rounding level for the whole run.
    rows, info, _ = _pi_rollout()
    roll = _capstone(12.3)
    assert info["is_success"] and roll.verdict.success and rows.shape == (len(roll.configs), 13)
    np.testing.assert_allclose(rows[:, :12], roll.configs, rtol=0, atol=1e-11)


@given(
    st.floats(-1e3, 1e3, allow_nan=False),
    st.floats(-10, 10, allow_nan=False),
)
@settings(deadline=None, max_examples=300)
def test_previous_integral_inverts_the_update_exactly(integral_prev, x_err):
    integral = np.array([integral_prev]) + np.array([x_err]) * 0.01
    p = previous_integral(integral, np.array([x_err]), 0.01)
    assert p + x_err * 0.01 == integral[0]


def test_batched_predict_equals_single_calls():
    env = gym.make("YoubotPickAndPlacePerturbed-v0")
    policy = FeedforwardPIPolicy(env)
    observations = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(seed * 40):
            obs, *_ = env.step(policy.predict(obs)[0])
        observations.append(obs)
    batch = np.stack(observations)
    actions, state = policy.predict(batch, state=None, episode_start=np.ones(4, dtype=bool))
    assert actions.shape == (4, 9) and actions.dtype == np.float32 and state is None
    for i, obs in enumerate(observations):
        np.testing.assert_array_equal(actions[i], policy.predict(obs)[0])
    assert np.all(np.abs(actions) <= 1.0)


def test_policy_reads_its_settings_from_the_env():
    env = gym.make("YoubotPickAndPlace-v0", kp=3.0, ki=0.5, speed_limit=8.0, joint_limit_method="seed")
    policy = FeedforwardPIPolicy(env)
    np.testing.assert_array_equal(np.diag(policy.controller.Kp), np.full(6, 3.0))
    np.testing.assert_array_equal(np.diag(policy.controller.Ki), np.full(6, 0.5))
    assert policy.controller.method == "seed" and policy.dt == 0.01
    np.testing.assert_array_equal(policy.action_scale, np.full(9, 8.0))
    vec = gym.make_vec("YoubotPickAndPlace-v0", num_envs=2, vectorization_mode="sync", kp=3.0)
    np.testing.assert_array_equal(np.diag(FeedforwardPIPolicy(vec).controller.Kp), np.full(6, 3.0))
    vec.close()


def test_policy_handles_goal_dicts_and_rejects_bad_shapes():
    env = gym.make("YoubotPickAndPlaceGoal-v0")
    obs, _ = env.reset(seed=0)
    policy = FeedforwardPIPolicy(env)
    np.testing.assert_array_equal(policy.predict(obs)[0], policy.predict(obs["observation"])[0])
    with pytest.raises(ValueError, match=rf"observation must have shape \({OBS_DIM},\)"):
        policy.predict(np.zeros(OBS_DIM - 1))
    with pytest.raises(TypeError, match="needs a youbot_env pick-and-place env, got TimeLimit"):
        FeedforwardPIPolicy(gym.make("CartPole-v1"))


@pytest.mark.slow
def test_pi_policy_in_twist_mode_succeeds():
    env = gym.make("YoubotPickAndPlace-v0", control_mode="twist")
    policy = FeedforwardPIPolicy(env)
    obs, _ = env.reset(seed=0, options=CAPSTONE)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    assert info["is_success"]


@pytest.mark.slow
def test_sb3_evaluate_policy_scores_the_pi_policy():
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    env = gym.make("YoubotPickAndPlace-v0")
    env.reset(seed=1)
    mean, _ = evaluation.evaluate_policy(FeedforwardPIPolicy(env), env, n_eval_episodes=1, warn=False)
    # SB3's loop must score exactly what a hand-written rollout of the same episode returns.
    twin = gym.make("YoubotPickAndPlace-v0")
    twin.reset(seed=1)
    policy = FeedforwardPIPolicy(twin)
    obs, _ = twin.reset()
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = twin.step(policy.predict(obs)[0])
        total += reward
        done = terminated or truncated
    assert info["is_success"]
    assert mean == pytest.approx(total, rel=1e-4)  # SB3 feeds float32 actions back


@pytest.mark.slow
def test_pi_success_rate_on_the_nominal_env():
    rate, failed = success_rate(EngineConfig(), range(50))
    assert rate >= 0.98, f"PI failed on seeds {failed}"


@pytest.mark.slow
def test_pi_success_rate_on_the_perturbed_env_is_between_40_and_70_percent():
    rate, _ = success_rate(PERTURBED.engine_config(), range(100))
    assert 0.4 <= rate <= 0.7

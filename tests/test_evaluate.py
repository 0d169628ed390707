"""``train.evaluate`` (one loop over a vector env's arrays), ``train.stats`` and ``ResidualAgent``.

The pinned numbers are those of the implementation before the array loop (SB3's per-lane info
dicts): the same episodes, successes, lengths, contacts and |X_err|, bit for bit.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from train.evaluate import evaluate, run_lanes
from train.stats import EpisodeStats, format_table, summarize, wilson_interval

PERTURBED = "YoubotPickAndPlacePerturbed-v0"
MODELS = Path(__file__).parents[1] / "agents" / "models"
# Seeds 1000-1011 on the perturbed id, per episode: successes, joint-limit contacts, lengths.
PI_SUCCESS = [0, 0, 1, 0, 1, 1, 1, 0, 1, 0, 0, 1]
SAC_SUCCESS = [1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 0, 0]


# --- statistics -----------------------------------------------------------------------------


def test_wilson_interval_known_value() -> None:
    low, high = wilson_interval(45, 50)
    z = 1.959963984540054
    p, n = 0.9, 50
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (low, high) == pytest.approx((centre - half, centre + half), abs=1e-15)
    assert (round(low, 4), round(high, 4)) == (0.7864, 0.9565)
    assert wilson_interval(0, 10)[0] == 0.0
    assert wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_summary_document_and_table() -> None:
    a = EpisodeStats.of(
        success=[True],
        length=[100],
        mean_xerr=[0.01],
        max_xerr=[0.1],
        grasp_error=[],
        joint_limit_contacts=[1],
        ret=[-1.0],
    )
    b = EpisodeStats.of(
        success=[False],
        length=[300],
        mean_xerr=[0.03],
        max_xerr=[0.2],
        grasp_error=[0.004],
        joint_limit_contacts=[3],
        ret=[-3.0],
    )
    doc = summarize(EpisodeStats.concatenate([a, b]), "pi", PERTURBED, 7)
    assert (doc["episodes"], doc["successes"], doc["success_rate"], doc["seed"]) == (2, 1, 0.5, 7)
    assert doc["success_ci95"] == list(wilson_interval(1, 2))
    assert doc["mean_tracking_error"] == pytest.approx(0.02)
    assert doc["max_tracking_error"] == 0.2
    assert doc["mean_grasp_error"] == 0.004
    assert doc["joint_limit_contacts"] == 4
    assert doc["joint_limit_contacts_per_1k_steps"] == 10.0  # 4 contacts in 400 steps
    assert (doc["mean_episode_length"], doc["mean_return"]) == (200.0, -2.0)
    assert summarize(a, "pi", PERTURBED, 0)["mean_grasp_error"] is None
    row = format_table([doc]).splitlines()[2]
    assert row.split()[:3] == ["pi", "1/2", "[0.095,"]


# --- the loop -------------------------------------------------------------------------------


def test_pi_on_perturbed_seeds_known_episodes() -> None:
    doc, stats = evaluate("pi", PERTURBED, 12, 1000)
    assert stats.success.astype(int).tolist() == PI_SUCCESS
    assert stats.joint_limit_contacts.tolist() == [2, 2, 2, 2, 2, 3, 3, 2, 2, 2, 2, 2]
    # Lanes run on after their episode ended until the last one ends (2965 steps): not counted.
    assert stats.length.tolist() == [1100, 2537, 2580, 1038, 2965, 2538, 2846, 790, 2319, 827, 1017, 2536]
    assert doc["mean_tracking_error"] == pytest.approx(0.03821551687348315, rel=1e-12)


@pytest.mark.slow
def test_pi_on_200_perturbed_seeds_scores_the_readme_row() -> None:
    doc, _ = evaluate("pi", PERTURBED, 200, 1000)
    assert (doc["successes"], doc["joint_limit_contacts"]) == (96, 410)
    assert round(doc["mean_tracking_error"], 4) == 0.0407
    assert doc["mean_episode_length"] == pytest.approx(2043.3, abs=0.05)


def test_batched_eval_equals_one_by_one() -> None:
    kw = {"max_episode_steps": 1500}
    batched, b = evaluate("pi", PERTURBED, 3, 5, kw)
    one_by_one, o = evaluate("pi", PERTURBED, 3, 5, kw, batched=False)
    for key in ("success", "length", "joint_limit_contacts", "grasp_error", "max_xerr"):
        np.testing.assert_array_equal(getattr(b, key), getattr(o, key), err_msg=key)
    np.testing.assert_allclose(b.mean_xerr, o.mean_xerr, rtol=1e-12)
    np.testing.assert_allclose(b.ret, o.ret, rtol=1e-9)
    assert batched["mean_grasp_error"] is not None
    assert batched["successes"] == one_by_one["successes"]


def test_bad_episode_count() -> None:
    for batched in (True, False):
        with pytest.raises(ValueError, match="episodes must be an integer >= 1, got 0"):
            evaluate("pi", PERTURBED, 0, 0, batched=batched)


def test_pi_on_running_lanes_only_is_the_same_evaluation() -> None:
    from agents import FeedforwardPIPolicy

    results = []
    for live_only in (False, True):
        envs = gym.make_vec(
            PERTURBED, num_envs=4, vectorization_mode="vector_entry_point", max_episode_steps=1500
        )
        stats = run_lanes(envs, FeedforwardPIPolicy(envs.unwrapped.engine), 1000, live_only=live_only)
        results.append(stats)
    assert results[0].length.tolist() == [1100, 1500, 1500, 1038]
    for key in EpisodeStats.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(results[0], key), getattr(results[1], key), err_msg=key)


def test_truncated_lanes_count_their_steps_only() -> None:
    envs = gym.make_vec(
        "YoubotPickAndPlace-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=40
    )
    from agents import FeedforwardPIPolicy

    stats = run_lanes(envs, FeedforwardPIPolicy(envs.unwrapped.engine), 3)
    assert stats.length.tolist() == [40, 40]
    assert not stats.success.any()
    assert stats.grasp_error.size == 0  # nobody closed the gripper in 0.4 s
    assert stats.joint_limit_contacts.tolist() == [0, 0]


def test_eval_says_when_it_compiles_and_prints_its_wall_time(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    from youbot_env.capstone.cli import main
    from youbot_env.core import first_run

    monkeypatch.setattr(first_run, "stamp_dir", lambda: tmp_path)  # no stamp yet: a "first" run
    monkeypatch.setattr(first_run, "_announced", [])  # as in a fresh process
    argv = ["eval", "--policy", "pi", "--episodes", "2", "--max-episode-steps", "30"]
    for first in (True, False):
        caplog.clear()
        assert main(argv) == 0
        assert ("youbot eval compiles its numba kernels once" in caplog.text) == first
        out = capsys.readouterr().out
        assert "wall " in out and "for 60 env steps (compiling kernels " in out


def test_pi_eval_imports_no_torch() -> None:
    # youbot eval --policy pi needs neither SB3 nor torch (their import is seconds).
    code = (
        "import sys; from youbot_env.capstone.cli import main; "
        "assert main(['eval', '--policy', 'pi', '--episodes', '1', '--max-episode-steps', '5']) == 0; "
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules, 'imported'"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]


# --- residual agents ------------------------------------------------------------------------

pytest.importorskip("stable_baselines3")


class _RowModel:
    """A stand-in model whose residual of each row depends on that row only (no batch effects)."""

    def __init__(self, d: int = 6) -> None:
        self.d = d

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.tanh(obs[:, -self.d :] * 0.3 + obs[:, : self.d]).astype(np.float32), None


@pytest.mark.parametrize(
    "kw", [{"control_mode": "twist"}, {"space": "twist"}, {}], ids=["twist", "through-solve", "speeds"]
)
def test_residual_agent_lanes_equal_single_residual_envs(kw: dict) -> None:
    # Lane i of the batched agent is ResidualPI(gym.make(id)) with seed 40 + i, over 2 resets.
    from agents import make_residual_env
    from agents.residual_vec import ResidualAgent

    n, seed = 3, 40
    env_kw = {"max_episode_steps": 60, **{k: v for k, v in kw.items() if k != "space"}}
    envs = gym.make_vec(PERTURBED, num_envs=n, vectorization_mode="vector_entry_point", **env_kw)
    singles = [make_residual_env(PERTURBED, **env_kw, space=kw.get("space")) for _ in range(n)]
    model = _RowModel(singles[0].action_space.shape[0])
    agent = ResidualAgent(model, envs.unwrapped.engine, 0.2, kw.get("space"))
    obs, _ = envs.reset(seed=seed)
    agent_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    start, ended = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    for _ in range(130):
        actions, _ = agent.predict(obs, None, start)
        obs, _, term, trunc, _ = envs.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:  # the lane resets on the step after its episode ended (NEXT_STEP)
                agent_obs[i] = env.reset()[0]
            else:
                a = model.predict(agent_obs[i][None])[0][0]
                np.testing.assert_array_equal(actions[i], env.env_action(a))
                agent_obs[i], _, te, tr, _ = env.step(a)
                assert bool(term[i] or trunc[i]) == (te or tr)
            np.testing.assert_array_equal(obs[i], agent_obs[i][: obs.shape[1]])
        start, ended = ended, term | trunc


@pytest.mark.slow
@pytest.mark.parametrize(("name", "success"), [("ppo_perturbed", [1] * 12), ("sac_perturbed", SAC_SUCCESS)])
def test_shipped_residual_models_known_episodes(name: str, success: list[int]) -> None:
    # The README's models on seeds 1000-1011 (PI succeeds on 6 of them), episode by episode.
    doc, stats = evaluate(str(MODELS / name / "model.zip"), PERTURBED, 12, 1000)
    assert stats.success.astype(int).tolist() == success
    assert doc["joint_limit_contacts"] == {"ppo_perturbed": 25, "sac_perturbed": 26}[name]
    expected = {"ppo_perturbed": 0.045708349747878484, "sac_perturbed": 0.06396727166826938}[name]
    assert doc["mean_tracking_error"] == pytest.approx(expected, rel=1e-12)


def test_residual_agent_rejects_a_batch_of_the_wrong_size() -> None:
    from agents.residual_vec import ResidualAgent

    envs = gym.make_vec(PERTURBED, num_envs=2, vectorization_mode="vector_entry_point")
    agent = ResidualAgent(_RowModel(), envs.unwrapped.engine, 0.2, "twist")
    with pytest.raises(ValueError, match=r"observation must have shape \(2, D\)"):
        agent.predict(np.zeros((3, 86), dtype=np.float32))
    with pytest.raises(ValueError, match="residual_scale must be"):
        ResidualAgent(_RowModel(), envs.unwrapped.engine, 0.0)


@pytest.mark.parametrize("module", ["train.stats", "train.config", "train.evaluate"])
def test_docstring_examples(module: str) -> None:
    # pytest's --doctest-modules collects youbot_env/ and agents/ only.
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0


def test_statistics_refuse_bad_input_naming_the_argument() -> None:
    with pytest.raises(ValueError, match=r"successes must be an integer in \[0, 2\], got 3"):
        wilson_interval(3, 2)
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, inf\), got 0"):
        wilson_interval(0, 0)
    with pytest.raises(TypeError, match=r"n must be an integer in \[1, inf\), got 2.0 \(float\)"):
        wilson_interval(1, 2.0)
    fields = dict(success=[True, False], length=[1, 2], mean_xerr=[0.1, 0.2], max_xerr=[0.3, 0.4],
                  grasp_error=[0.01], joint_limit_contacts=[0, 1], ret=[-1.0, -2.0])  # fmt: skip
    with pytest.raises(
        ValueError, match=r"length must be a 1-D array of the 2 episodes' values, got shape \(3,\)"
    ):
        EpisodeStats.of(**{**fields, "length": [1, 2, 3]})
    with pytest.raises(ValueError, match="mean_xerr must be finite, got nan"):
        EpisodeStats.of(**{**fields, "mean_xerr": [0.1, np.nan]})
    with pytest.raises(TypeError, match=r"EpisodeStats\.of needs the fields"):
        EpisodeStats.of(success=[True])


def test_policy_and_env_checks_name_what_is_wrong(tmp_path: Path) -> None:
    from train.envs import check_env_id
    from train.evaluate import check_policy

    assert check_policy("pi") is None and check_policy("camera") is None
    assert check_policy(str(MODELS / "ppo_perturbed" / "model.zip"))["algo"] == "ppo"
    (tmp_path / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"model\.zip: not a model zip written by youbot train"):
        check_policy(str(tmp_path / "model.zip"))
    with pytest.raises(
        TypeError,
        match="policy must be 'pi', 'camera', 'camera_memory', 'camera_identify', 'oracle' or the path of a "
        "model zip, got 3 ",
    ):
        check_policy(3)
    with pytest.raises(ValueError, match=r"env_id must be a youbot env id \(YoubotPickAndPlace-v0, "):
        check_env_id("CartPole-v1")
    with pytest.raises(ValueError, match="env_id: unknown env id 'Nope-v0'"):
        check_env_id("Nope-v0")

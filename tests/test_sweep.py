"""``youbot sweep``: trials on a real two-node Ray cluster, and a resume after the driver is SIGKILLed.

The trials are real ``youbot train`` runs with a tiny budget (100 SAC env steps, one evaluation
of one 50-step episode, a held-out evaluation of 2 episodes).
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")
ray = pytest.importorskip("ray")

from train import sweep as sw  # noqa: E402
from train import sweep_report as report  # noqa: E402
from train import sweep_spec as ss  # noqa: E402

TINY: dict[str, Any] = {
    "algo": "sac",
    "env": "YoubotPickAndPlacePerturbed-v0",
    "timesteps": 100,
    "eval": {"episodes": 2, "seed": 1000},
    "hyperparams": {
        "n_envs": 1,
        "learning_starts": 50,
        "batch_size": 16,
        "buffer_size": 1000,
        "actor_warmup": 0,
        "eval_freq": 100,
        "eval_episodes": 1,
        "checkpoint_freq": 50,
        "policy_kwargs": {"net_arch": [8]},
        "env_kwargs": {"max_episode_steps": 50},
    },
}
"""A sweep spec of tiny trials (add ``seeds``)."""


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_bad_spec_names_the_key_before_ray_starts(tmp_path: Path) -> None:
    bad = [
        ({"seedz": [0]}, "seedz"),
        ({"seeds": [0, 0]}, "distinct"),
        ({"seeds": [-1]}, "seeds"),
        ({"seeds": [0], "eval": {"episodes": 0}}, "eval.episodes"),
        ({"seeds": [0], "grid": {"batch_sise": [8]}}, "batch_sise"),
        ({"seeds": [0], "grid": {"residual_scale": [0.1, -1.0]}}, "residual_scale"),
        ({"seeds": [0], "optuna": {"space": {"gamma": {"normal": [0, 1]}}}}, "optuna.space.gamma"),
        ({"seeds": [0], "asha": {"reduction_factor": 1}}, "asha.reduction_factor"),
        ({"seeds": [0], "grid": {"gamma": [0.9]}, "optuna": {"space": {"gamma": {"choice": [0.9]}}}}, "both"),
        ({"seeds": [0], "hyperparams": {"n_timesteps": 9}}, r"hyperparams\.n_timesteps"),
        ({"seeds": [0], "grid": {"n_timesteps": [64, 128]}}, r"grid\.n_timesteps: the budget of a sweep"),
    ]
    for extra, word in bad:
        with pytest.raises(ValueError, match=word):
            ss.parse_spec({**TINY, **extra})
    path = tmp_path / "spec.yml"
    path.write_text("algo: sac\nseeds: [0]\ntimestep: 5\n")
    with pytest.raises(ValueError, match=r"spec\.yml: unknown keys \['timestep'\]"):
        ss.load_spec(path)
    with pytest.raises(FileNotFoundError, match="no sweep to resume"):
        sw.check_out(tmp_path / "none", resume=True)
    assert not ray.is_initialized()


def test_shipped_specs_parse() -> None:
    root = Path(ss.__file__).with_name("sweeps")
    for name, algo in (("ppo_seeds.yml", "ppo"), ("sac_seeds.yml", "sac")):
        seeds = ss.load_spec(root / name)
        assert seeds.algo == algo and seeds.seeds == (0, 1, 2, 3, 4)
        assert (seeds.eval_episodes, seeds.eval_seed) == (200, 1000)
    assert ss.parse_spec({"seeds": [0]}).algo == "ppo"  # the default residual agent
    search = ss.load_spec(root / "search.yml")
    assert search.grid and search.asha
    optuna = ss.load_spec(root / "optuna.yml")
    assert optuna.optuna and optuna.optuna["samples"] >= 2


def test_summary_over_seeds_beside_the_hand_baselines() -> None:
    spec = ss.parse_spec({**TINY, "seeds": [0, 1, 2], "grid": {"residual_scale": [0.1, 0.2]}})
    rows = [
        {
            "hp.residual_scale": "0.1",
            "seed": 0,
            "status": "done",
            "heldout_success": 0.9,
            "contacts_per_1k_steps": 1.0,
            "nominal_success": 1.0,
        },
        {
            "hp.residual_scale": "0.1",
            "seed": 1,
            "status": "done",
            "heldout_success": 1.0,
            "contacts_per_1k_steps": 3.0,
            "nominal_success": 0.99,
        },
        {"hp.residual_scale": "0.2", "seed": 0, "status": "stopped", "heldout_success": ""},
    ]

    def doc(rate: float, contacts: float) -> dict:
        return {"success_rate": rate, "joint_limit_contacts_per_1k_steps": contacts}

    nominal, perturbed = "YoubotPickAndPlace-v0", "YoubotPickAndPlacePerturbed-v0"
    baselines = {
        "pi": {perturbed: doc(0.48, 1.0), nominal: doc(1.0, 0.0)},
        "camera": {perturbed: doc(0.99, 0.5), nominal: doc(1.0, 0.0)},
        "camera_memory": {perturbed: doc(0.7, 0.5), nominal: doc(0.6, 0.0)},
        "oracle": {perturbed: doc(1.0, 0.4), nominal: doc(1.0, 0.0)},
    }
    text = report.summary_markdown(spec, rows, baselines)
    # Two seeds: IQM = mean; the bootstrap's resampled means are 0.9, 0.95 or 1.0.
    cells = (
        "| 0 1 | 0.950 | 0.950 | [0.900, 1.000] | 0.900 | 1.000 | -0.040 [-0.090, +0.010] | 2.000 | 0.995 "
    )
    assert f"| residual_scale=0.1 {cells}| 0.990 | - |" in text
    assert "| residual_scale=0.2 | - | - | - | - | - | - | - | - | - | - | seed 0 stopped |" in text
    assert (
        "| PI (no residual) | - | 0.480 | 0.480 | - | 0.480 | 0.480 | -0.510 | 1.000 | 1.000 | 1.000 | - |"
        in text
    )
    assert "| camera (PI + camera correction) | - | 0.990 | 0.990 | - | 0.990 | 0.990 | - | 0.500 |" in text
    assert (
        "| camera_memory (camera + last-frame memory) | - | 0.700 | 0.700 | - | 0.700 | 0.700 | -0.290 |"
        in text
    )
    # The oracle reads the true state: shown, never the baseline a result is compared with.
    assert (
        "| oracle (privileged: the true camera frames) | - | 1.000 | 1.000 | - | 1.000 | 1.000 | +0.010 |"
        in text
    )


def test_the_best_hand_baseline_is_never_the_privileged_oracle() -> None:
    from train.baselines import best_hand

    def docs(rate: float) -> dict:
        return {"hard": {"success_rate": rate}}

    assert (
        best_hand({"pi": docs(0.13), "camera": docs(0.07), "camera_memory": docs(0.68)}, "hard")
        == "camera_memory"
    )
    assert best_hand({"pi": docs(0.5), "oracle": docs(1.0)}, "hard") == "pi"
    assert (
        best_hand({"camera": docs(0.5), "camera_memory": docs(0.5)}, "hard") == "camera"
    )  # the first on a tie
    assert best_hand(None, "hard") is None


def test_trial_rows_say_how_a_trial_ended(tmp_path: Path) -> None:
    spec = ss.parse_spec({**TINY, "seeds": [0], "grid": {"residual_scale": [0.123456]}})
    config = {"seed": 0, "residual_scale": 0.123456}
    done = {"trial_id": "a_00000", "success_rate": 0.5, "heldout_episodes": 2, "env_steps": 100}
    done["contacts_per_1k_steps"] = 1.5
    row = report.trial_row(spec, config, done, tmp_path / "a_00000_seed0", None)
    assert (row["status"], row["heldout_success"], row["env_steps"], row["error"]) == ("done", 0.5, 100, "")
    assert row["hp.residual_scale"] == "0.123456" and row["trial_dir"] == "a_00000_seed0"
    stopped = report.trial_row(
        spec, config, {"success_rate": 0.0, "env_steps": 50}, tmp_path / "b_00001_seed0", None
    )
    assert (stopped["status"], stopped["heldout_success"], stopped["trial_id"]) == ("stopped", "", "b_00001")
    failed = report.trial_row(spec, config, {}, tmp_path / "c_00002_seed0", RuntimeError("out of\nmemory"))
    assert (failed["status"], failed["error"]) == ("error", "out of memory")
    text = report.summary_markdown(spec, [row, stopped, failed])
    cells = "| 0 | 0.500 | 0.500 | - (one seed) | 0.500 | 0.500 | - | 1.500 | - | - "
    cells += "| seed 0 stopped, seed 0 error |"
    assert f"| residual_scale=0.1235 {cells}" in text


def test_command_line_bad_spec_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "spec.yml"
    path.write_text("algo: sac\nseeds: [0]\ngrid: {residual_scale: [0.1, bad]}\n")
    assert sw.main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("youbot: error: SPEC ") and "residual_scale" in err and "\n" not in err
    assert not (tmp_path / "out").exists() and not ray.is_initialized()


@pytest.fixture(scope="module")
def two_nodes() -> Any:
    """A real local Ray cluster of two nodes, one CPU each; this process is connected to it."""
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address)
    try:
        yield cluster
    finally:
        ray.shutdown()
        cluster.shutdown()


@pytest.mark.slow
def test_two_optuna_trials_on_two_nodes(two_nodes: Any, tmp_path: Path) -> None:
    nodes = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
    assert len(nodes) == 2
    out = tmp_path / "sweep"
    space = {"residual_scale": {"uniform": [0.1, 0.3]}}
    spec = ss.parse_spec({**TINY, "seeds": [3, 7], "optuna": {"samples": 1, "space": space}})
    rows = sw.sweep(spec, out, address=two_nodes.address)
    table = _read_csv(out / "trials.csv")
    assert list(table[0]) == ["hp.residual_scale", *report.CSV_COLUMNS]
    assert len(table) == len(rows) == 2 and sorted(int(r["seed"]) for r in table) == [3, 7]
    scales = {float(r["hp.residual_scale"]) for r in table}  # Optuna's one configuration, on both seeds
    assert len(scales) == 1 and 0.1 <= scales.pop() <= 0.3
    assert {r["node_id"] for r in table} == nodes  # one trial on each node
    for r in table:
        assert (
            r["status"] == "done"
            and r["error"] == ""
            and int(r["env_steps"]) == 100
            and int(r["heldout_episodes"]) == 2
        )
        rate, low, high = (float(r[k]) for k in ("heldout_success", "heldout_ci95_low", "heldout_ci95_high"))
        assert low <= rate <= high and rate == int(r["heldout_successes"]) / 2
        assert (
            float(r["contacts_per_1k_steps"]) >= 0 and float(r["wall_s"]) > 0 and r["host"] and r["node_ip"]
        )
        folder = out / r["trial_dir"]
        for name in (
            "args.json",
            "model.json",
            "model.zip",
            "best_model.zip",
            "heldout.json",
            "nominal.json",
            "evaluations.jsonl",
        ):
            assert (folder / name).is_file(), name
        assert (folder / "checkpoint").is_symlink() and (folder / "checkpoint" / "state.json").is_file()
    summary = (out / "summary.md").read_text()
    assert "| residual_scale=" in summary and "| 3 7 | " in summary
    assert "| PI (no residual) | - |" in summary and (out / "pi.json").is_file()
    assert "| camera (PI + camera correction) | - |" in summary and (out / "camera.json").is_file()
    assert (
        "| oracle (privileged: the true camera frames) | - |" in summary and (out / "oracle.json").is_file()
    )
    assert (out / "success_curves.png").stat().st_size > 1000


def _sweep_process(spec: Path, out: Path, log: Path, *extra: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "TUNE_GLOBAL_CHECKPOINT_S": "1", "RAY_DEDUP_LOGS": "0"}
    argv = [sys.executable, "-m", "train.sweep", str(spec), "--out", str(out), *extra]
    with log.open("wb") as f:
        return subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def _wait_group_gone(pgid: int, timeout: float) -> None:
    """Wait for every process of the killed driver's session to end; SIGKILL them after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    os.killpg(pgid, signal.SIGKILL)  # only the processes this test started (its own session)


@pytest.mark.slow
def test_resume_after_the_driver_is_killed(two_nodes: Any, tmp_path: Path) -> None:
    import yaml

    spec = tmp_path / "spec.yml"
    # Three one-CPU trials on the two one-CPU nodes: when the first has finished, the third has
    # not (it waits for a free node); ASHA is on (grace period one evaluation, no trial stopped).
    asha = {"grace_period": 100, "reduction_factor": 2}
    spec.write_text(yaml.safe_dump({**TINY, "seeds": [0, 1, 2], "asha": asha}))
    out, log = tmp_path / "sweep", tmp_path / "first.log"
    proc = _sweep_process(spec, out, log, "--address", two_nodes.address)
    deadline = time.monotonic() + 150
    while "[sweep] finished" not in log.read_text() and time.monotonic() < deadline:
        assert proc.poll() is None, log.read_text()
        time.sleep(0.2)
    # Kill once Tune's saved experiment state holds the finished trial (it saves every second or
    # so; a driver killed before its first save leaves nothing to resume, which is not this test).
    while time.monotonic() < deadline and not any(
        '\\"status\\": \\"TERMINATED\\"' in f.read_text() for f in out.glob("experiment_state-*.json")
    ):
        assert proc.poll() is None, log.read_text()
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _wait_group_gone(proc.pid, 20.0)
    finished = {p.parent: p.stat().st_mtime_ns for p in out.glob("*/heldout.json")}
    assert 1 <= len(finished) < 3 and not (out / "trials.csv").exists(), log.read_text()[-3000:]
    ours = [f for folder in finished for f in folder.rglob("*") if f.is_file() and not _tune_file(f)]
    files = {f: f.stat().st_mtime_ns for f in ours}

    second = tmp_path / "second.log"
    resumed = _sweep_process(spec, out, second, "--address", two_nodes.address, "--resume")
    assert resumed.wait(timeout=240) == 0, second.read_text()[-3000:]
    with pytest.raises(ValueError, match="holds a sweep already"):
        sw.check_out(out, resume=False)
    table = _read_csv(out / "trials.csv")
    assert sorted(int(r["seed"]) for r in table) == [0, 1, 2] and {r["status"] for r in table} == {"done"}
    # Not re-run: a trial whose heldout.json was written keeps every file of its run, and no second train
    # run starts in it. (One killed between that file and its report is restarted by Tune and only
    # reports again: sweep.run_trial.)
    for folder, mtime in finished.items():
        assert (folder / "heldout.json").stat().st_mtime_ns == mtime
        assert not (folder / "args_resume.json").exists()
    assert {f: f.stat().st_mtime_ns for f in files} == files


def _tune_file(path: Path) -> bool:
    """A file Ray Tune writes into a trial's folder itself (its logger's), not the train run's."""
    return path.name in {"params.pkl", "params.json", "result.json", "progress.csv"} or path.name.startswith(
        "events.out.tfevents"
    )


def test_train_seeds_is_a_sweep_over_seeds_of_the_train_arguments(tmp_path: Path) -> None:
    import argparse

    config = tmp_path / "c.yml"
    config.write_text("batch_size: 48\n")
    flags = {"timesteps": 300, "n_envs": 2, "eval_freq": None, "eval_episodes": 3, "checkpoint_freq": None}
    args = argparse.Namespace(
        algo="sac",
        env="YoubotPickAndPlacePerturbed-v0",
        config=config,
        max_episode_steps=40,
        residual_scale=0.3,
        torch_threads=1,
        resume=False,
        **flags,
    )
    spec = ss.seeds_spec(args, [4, 5])
    assert (spec.seeds, spec.timesteps, spec.cpus, spec.grid, spec.optuna) == ((4, 5), 300, 1, {}, None)
    hp = spec.hyperparams
    assert (hp["batch_size"], hp["n_envs"], hp["eval_episodes"], hp["residual_scale"]) == (48, 2, 3, 0.3)
    assert hp["env_kwargs"] == {"reward_weights": {"joint_limit": 1.0}, "max_episode_steps": 40}
    assert hp["eval_freq"] == 500000  # the yml's, as youbot train resolves it
    config.write_text("batch_size: 48\nn_timesteps: 777\n")  # no --timesteps: the config's budget
    assert ss.seeds_spec(argparse.Namespace(**{**vars(args), "timesteps": None}), [4]).timesteps == 777
    args.config = None  # neither: the yml's
    assert ss.seeds_spec(argparse.Namespace(**{**vars(args), "timesteps": None}), [4]).timesteps == 2000000

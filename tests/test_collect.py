"""``youbot collect``: Minari datasets from the batched engine's lanes, re-run from seeds and actions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("minari")
from train.collect import INFO_KEYS, check_dataset_id, collect, dataset_env, read_dataset
from youbot_env.capstone.cli import main

PERTURBED = "YoubotPickAndPlacePerturbed-v0"
MODELS = Path(__file__).parents[1] / "agents" / "models"
STEPS = 1100
"""Truncation of the test episodes: seed 2's PI episode on the perturbed id terminates at step
1008, so its lane ends first and is reset by the env while seeds 0 and 1 run on to STEPS."""


@pytest.fixture(scope="module")
def pi_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """Three PI episodes of the perturbed id (seeds 0, 1, 2) written by ``youbot collect``."""
    out = tmp_path_factory.mktemp("datasets")
    argv = ["collect", "--policy", "pi", "--env", PERTURBED, "--episodes", "3", "--seed", "0"]
    argv += ["--dataset-id", "youbot/pi-test-v0", "--out", str(out), "--max-episode-steps", str(STEPS)]
    assert main(argv) == 0
    return out, read_dataset("youbot/pi-test-v0", out)


def replay(env_id: str | Any, max_steps: int, seed: int, actions: np.ndarray) -> dict[str, Any]:
    """Re-run an episode in a fresh single env (of an id, or a dataset's) from its seed and stored actions."""
    env = gym.make(env_id, max_episode_steps=max_steps) if isinstance(env_id, str) else dataset_env(env_id)
    obs, info = env.reset(seed=seed)
    run: dict[str, list[Any]] = {"obs": [obs], "reward": [], "terminated": [], "truncated": []}
    run.update({k: [info[k]] for k in INFO_KEYS})
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        for key, value in zip(run, (obs, reward, terminated, truncated), strict=False):
            run[key].append(value)
        for key in INFO_KEYS:
            run[key].append(info[key])
    env.close()
    return {k: np.array(v) for k, v in run.items()}


def test_dataset_loads_with_the_episodes_seeds_spec_and_infos(pi_dataset: tuple[Path, Any]) -> None:
    out, ds = pi_dataset
    assert (out / "youbot" / "pi-test-v0").is_dir()
    assert ds.total_episodes == 3
    seeds = [m["seed"] for m in ds.storage.get_episode_metadata(range(3))]
    assert seeds == [0, 1, 2]
    spec = ds.env_spec
    assert (spec.id, spec.max_episode_steps) == (PERTURBED, STEPS)
    assert spec.kwargs == gym.spec(PERTURBED).kwargs
    lengths = [len(ep) for ep in ds.iterate_episodes()]
    assert lengths == [STEPS, STEPS, 1008]  # lane 2 ended first: its autoreset steps are not there
    assert ds.total_steps == sum(lengths)
    for ep in ds.iterate_episodes():
        n = len(ep)
        assert ep.observations.shape == (n + 1, 86) and ep.observations.dtype == np.float32
        assert ep.actions.shape == (n, 9) and ep.actions.dtype == np.float32
        assert ds.action_space.contains(ep.actions[0])
        assert sorted(ep.infos) == sorted(INFO_KEYS)
        assert ep.infos["Xerr"].shape == (n + 1, 6) and ep.infos["cube_event"].shape == (n + 1,)
        done = ep.terminations | ep.truncations
        assert done[-1] and not done[:-1].any()  # one episode, ended by its last step
    assert ds[2].terminations[-1] and ds[0].truncations[-1]


def test_stored_episodes_rerun_exactly_from_their_seeds_and_actions(pi_dataset: tuple[Path, Any]) -> None:
    """Exact equality (not to float32 rounding): a lane is the single env, step for step."""
    _, ds = pi_dataset
    for ep, meta in zip(ds.iterate_episodes(), ds.storage.get_episode_metadata(range(3)), strict=True):
        run = replay(ds, STEPS, meta["seed"], ep.actions)  # the dataset's env, made from the registry
        np.testing.assert_array_equal(run["obs"], ep.observations)
        np.testing.assert_array_equal(run["reward"], ep.rewards)
        np.testing.assert_array_equal(run["terminated"], ep.terminations)
        np.testing.assert_array_equal(run["truncated"], ep.truncations)
        for key in INFO_KEYS:
            np.testing.assert_array_equal(run[key], ep.infos[key])


def test_a_wrong_seed_does_not_rerun_the_episode(pi_dataset: tuple[Path, Any]) -> None:
    """The re-run test can fail: another seed's start differs from the stored one."""
    _, ds = pi_dataset
    run = replay(PERTURBED, STEPS, 1, ds[0].actions[:5])
    assert not np.array_equal(run["obs"], ds[0].observations[:6])


@pytest.mark.slow
def test_behaviour_cloning_fits_the_pi_actions(pi_dataset: tuple[Path, Any]) -> None:
    """A linear policy fitted by gradient descent: its loss falls and beats the mean action."""
    _, ds = pi_dataset
    x = np.concatenate([ep.observations[:-1] for ep in ds.iterate_episodes()]).astype(np.float64)
    y = np.concatenate([ep.actions for ep in ds.iterate_episodes()]).astype(np.float64)
    scale = x.std(axis=0)
    x = (x - x.mean(axis=0)) / np.where(scale > 0, scale, 1.0)
    x = np.hstack([x, np.ones((x.shape[0], 1))])
    w = np.zeros((x.shape[1], y.shape[1]))
    rate = x.shape[0] / np.linalg.norm(x, 2) ** 2  # 1 / the largest curvature of the mean squared error
    losses = []
    for _ in range(300):
        err = x @ w - y
        losses.append(float(np.mean(err**2)))
        w -= rate * x.T @ err / x.shape[0]
    baseline = float(np.mean((y - y.mean(axis=0)) ** 2))
    assert np.all(np.diff(losses) <= 0) and losses[-1] < 0.5 * losses[0]  # 0.057 -> 0.020
    assert losses[-1] < 0.6 * baseline  # the mean action's 0.049


def test_a_residual_model_stores_the_actions_the_env_received(tmp_path: Path) -> None:
    """A residual model's episode re-runs in the bare env from the stored (env) actions."""
    pytest.importorskip("stable_baselines3")
    model = MODELS / "sac_perturbed" / "model.zip"
    ds = collect(str(model), PERTURBED, 2, 5, "youbot/sac-test-v0", tmp_path, {"max_episode_steps": 40})
    assert ds.total_episodes == 2 and ds.total_steps == 80
    assert "ResidualPI sac" in ds.storage.metadata["algorithm_name"]
    pi = collect("pi", PERTURBED, 1, 5, "youbot/pi5-test-v0", tmp_path, {"max_episode_steps": 40})
    assert not np.array_equal(ds[0].actions, pi[0].actions)  # the residual is in the stored actions
    for i, ep in enumerate(ds.iterate_episodes()):
        np.testing.assert_array_equal(replay(PERTURBED, 40, 5 + i, ep.actions)["obs"], ep.observations)


def test_more_episodes_than_one_engine_batch_continue_the_seeds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Episodes past ``BATCH_EPISODES`` go to the next engine and are appended, seeds continuing."""
    monkeypatch.setattr("train.collect.BATCH_EPISODES", 2)
    ds = collect(
        "pi", "YoubotPickAndPlace-v0", 3, 10, "youbot/batches-v0", tmp_path, {"max_episode_steps": 5}
    )
    assert [m["seed"] for m in ds.storage.get_episode_metadata(range(3))] == [10, 11, 12]
    for i, ep in enumerate(ds.iterate_episodes()):
        run = replay("YoubotPickAndPlace-v0", 5, 10 + i, ep.actions)
        np.testing.assert_array_equal(run["obs"], ep.observations)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--dataset-id", "no-namespace-v0"], "--dataset-id must be NAMESPACE/NAME-vN"),
        (["--dataset-id", "youbot/pi"], "--dataset-id must be NAMESPACE/NAME-vN"),
        (["--env", "YoubotPickAndPlaceGoal-v0"], "collect runs on the lanes of the batched engine"),
        (["--episodes", "0"], "--episodes must be an integer >= 1, got 0"),
        (["--seed", "-1"], "--seed"),
        (["--max-episode-steps", "0"], "--max-episode-steps must be an integer >= 1"),
        (["--policy", "missing.zip"], "no such model file: missing.zip"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    out = tmp_path / "datasets"
    argv = ["collect", "--policy", "pi", "--dataset-id", "youbot/x-v0", "--out", str(out), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()  # nothing written


def test_an_existing_dataset_is_refused_before_collecting(
    pi_dataset: tuple[Path, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    out, _ = pi_dataset
    argv = ["collect", "--policy", "pi", "--dataset-id", "youbot/pi-test-v0", "--out", str(out)]
    assert main(argv) == 2
    assert "youbot/pi-test-v0: a dataset of that id is already there" in capsys.readouterr().err


def test_check_dataset_id() -> None:
    assert check_dataset_id("youbot/pi-perturbed-v0") == "youbot/pi-perturbed-v0"
    assert check_dataset_id("a/b/c_d-v12") == "a/b/c_d-v12"
    for bad in ("pi-v0", "youbot/pi-v", "youbot/pi v0-v0", "/pi-v0", 3):
        with pytest.raises(ValueError, match="NAMESPACE/NAME-vN"):
            check_dataset_id(bad)


class _Float64Policy:
    """The PI controller's actions plus a float64 offset that float32 cannot hold (as a speeds residual)."""

    def __init__(self, engine: Any) -> None:
        from agents import FeedforwardPIPolicy

        self.pi = FeedforwardPIPolicy(engine)

    def predict(self, obs: Any, state: Any, start: Any, deterministic: bool) -> tuple[Any, Any]:
        action, state = self.pi.predict(obs, state, start, deterministic)
        return np.clip(action.astype(np.float64) * (1.0 + 1e-3 * np.pi), -1.0, 1.0), state


def test_actions_are_stored_as_sent_in_the_env_action_space() -> None:
    """float64 actions are rounded to the action space's float32 before the step that stores them."""
    from train.collect import record_lanes
    from train.envs import make_lanes

    envs = make_lanes(PERTURBED, {"max_episode_steps": 300}, 2)
    buffers = record_lanes(envs, _Float64Policy(envs.unwrapped.engine), 3)
    envs.close()
    for i, buf in enumerate(buffers):
        assert buf.seed == 3 + i and buf.actions.dtype == np.float32
        np.testing.assert_array_equal(replay(PERTURBED, 300, 3 + i, buf.actions)["obs"], buf.observations)


def _collect_argv(out: Path, dataset_id: str, episodes: int, *extra: str) -> list[str]:
    argv = ["collect", "--policy", "pi", "--episodes", str(episodes), "--dataset-id", dataset_id]
    return [*argv, "--out", str(out), "--max-episode-steps", "20", *extra]


def test_an_existing_dataset_is_replaced_only_with_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_collect_argv(tmp_path, "youbot/x-v0", 1)) == 0
    assert main(_collect_argv(tmp_path, "youbot/x-v0", 2)) == 2
    assert capsys.readouterr().err.endswith(
        f"already there ({tmp_path / 'youbot' / 'x-v0'}): --overwrite replaces it\n"
    )
    assert main(_collect_argv(tmp_path, "youbot/x-v0", 2, "--overwrite")) == 0
    assert read_dataset("youbot/x-v0", tmp_path).total_episodes == 2
    hidden = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
    assert hidden == [".youbot--x-v0.lock"]  # no staging folder left


def test_a_second_collect_of_an_id_is_refused_while_the_first_runs(tmp_path: Path) -> None:
    """The first, a real child collecting many episodes, holds the id's lock until SIGKILL."""
    import signal
    import subprocess
    import sys
    import time

    cli = [sys.executable, "-m", "youbot_env.capstone.cli"]
    argv = [*_collect_argv(tmp_path, "youbot/long-v0", 400)[:-2], "--max-episode-steps", "100000"]
    first = subprocess.Popen([*cli, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lock_file, deadline = tmp_path / ".youbot--long-v0.lock", time.monotonic() + 120
    try:
        while not (lock_file.is_file() and lock_file.read_text() == f"{first.pid}\n"):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        second = subprocess.run(
            [*cli, *_collect_argv(tmp_path, "youbot/long-v0", 1)], capture_output=True, text=True
        )
        assert second.returncode == 2
        assert second.stderr.splitlines()[-1] == (
            f"youbot: error: --dataset-id youbot/long-v0 in {tmp_path} is in use by another youbot process "
            f"(pid {first.pid}): "
            "wait for it to end, or choose another folder"
        )
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    assert not (tmp_path / "youbot" / "long-v0").exists()
    assert main(_collect_argv(tmp_path, "youbot/long-v0", 1)) == 0  # the lock went with the killed child
    assert not (tmp_path / ".youbot--long-v0.staging").exists()


def test_a_file_size_limit_leaves_no_dataset_half_written_and_the_old_one_in_place(tmp_path: Path) -> None:
    """Under RLIMIT_FSIZE HDF5's writes fail (h5py may even crash the process): nothing of the id changes."""
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    cli = [sys.executable, "-m", "youbot_env.capstone.cli"]
    for dataset_id, extra in (("youbot/big-v0", ()), ("youbot/kept-v0", ("--overwrite",))):
        if extra:
            assert main(_collect_argv(tmp_path, dataset_id, 1)) == 0  # the dataset --overwrite would replace
        argv = [*cli, *_collect_argv(tmp_path, dataset_id, 2, *extra)]
        proc = subprocess.run(argv, preexec_fn=limit, capture_output=True, text=True, timeout=300)
        assert proc.returncode != 0
        if proc.returncode == 2:  # h5py raised: one line naming the dataset
            folder = tmp_path / dataset_id
            assert proc.stderr.splitlines()[-1].startswith(f"youbot: error: cannot write {folder}")
    assert not (tmp_path / "youbot" / "big-v0").exists()
    assert read_dataset("youbot/kept-v0", tmp_path).total_episodes == 1


def _copy(pi_dataset: tuple[Path, Any], tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the PI dataset's folder: (datasets folder, its data folder)."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(pi_dataset[0], out)
    return out, out / "youbot" / "pi-test-v0" / "data"


@pytest.mark.parametrize("kind", ["external link", "soft link", "external storage", "virtual dataset"])
def test_datasets_holding_other_files_data_are_refused(pi_dataset, tmp_path: Path, kind: str) -> None:
    import h5py

    out, data = _copy(pi_dataset, tmp_path)
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(8, dtype=np.float64).tobytes())
    with h5py.File(tmp_path / "other.hdf5", "w") as other:
        other["x"] = np.arange(8.0)
    with h5py.File(data / "main_data.hdf5", "a") as f:
        if kind == "external link":
            f["episode_0/extra"] = h5py.ExternalLink(str(tmp_path / "other.hdf5"), "/x")
        elif kind == "soft link":
            f["episode_1/extra"] = h5py.SoftLink("/episode_0/actions")
        elif kind == "external storage":
            f["episode_2"].create_dataset("extra", (8,), np.float64, external=[(str(secret), 0, 64)])
        else:
            layout = h5py.VirtualLayout((8,), np.float64)
            layout[:] = h5py.VirtualSource(str(tmp_path / "other.hdf5"), "x", (8,))
            f["episode_0"].create_virtual_dataset("extra", layout)
    message = {
        "external link": "is a ExternalLink",
        "soft link": "is a SoftLink",
        "external storage": "is stored in another file",
        "virtual dataset": "is a virtual dataset",
    }[kind]
    with pytest.raises(ValueError, match=message) as info:
        read_dataset("youbot/pi-test-v0", out)
    assert str(data / "main_data.hdf5") in str(info.value) and "\n" not in str(info.value)


def test_a_dataset_spec_is_never_made(pi_dataset, tmp_path: Path) -> None:
    """A spec whose entry point runs a command: Minari's own loader would gym.make it; ours does not."""
    import json

    out, data = _copy(pi_dataset, tmp_path)
    marker = tmp_path / "spec-ran"
    meta = json.loads((data / "metadata.json").read_text())
    spec = json.loads(meta["env_spec"])
    spec.update(entry_point="subprocess:run", kwargs={"args": f"touch {marker}", "shell": True})
    meta["env_spec"] = json.dumps(spec)
    (data / "metadata.json").write_text(json.dumps(meta))
    ds = read_dataset("youbot/pi-test-v0", out)  # the spaces are in the metadata: no env is made
    with pytest.raises(ValueError, match="names another entry point"):
        dataset_env(ds)
    del meta["observation_space"]
    (data / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="names no observation_space and action_space"):
        read_dataset("youbot/pi-test-v0", out)
    assert not marker.exists()


def test_yaml_is_read_with_safe_load_only(tmp_path: Path) -> None:
    """A YAML tag that would build a Python object is refused, in every YAML reader of the project."""
    import re

    from train.config import load_hyperparams
    from train.sweep import load_spec

    marker = tmp_path / "yaml-ran"
    text = f"policy: !!python/object/apply:os.system ['touch {marker}']\n"
    (tmp_path / "evil.yml").write_text(text)
    with pytest.raises(ValueError, match="python/object/apply"):
        load_hyperparams("sac", PERTURBED, tmp_path / "evil.yml")
    with pytest.raises(ValueError, match="python/object/apply"):
        load_spec(tmp_path / "evil.yml")
    unsafe = re.compile(r"yaml\.(load|unsafe_load|full_load|load_all)\(|yaml\.(Full|Unsafe)?Loader\b")
    root = MODELS.parents[1]
    sources = [p for d in ("youbot_env", "agents", "train") for p in (root / d).rglob("*.py")]
    assert len(sources) > 50 and not [p for p in sources if unsafe.search(p.read_text())]
    assert not marker.exists()

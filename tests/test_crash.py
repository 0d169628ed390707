"""Crash safety: ``kill -9`` of ``youbot train``, ``youbot eval --json`` and ``youbot run`` at random moments.

Each command runs as a real subprocess and gets a real SIGKILL, at seeded random delays and right
while a file is being written (polling for a half-written checkpoint folder or a temporary file).
After every kill, every file in the output folder must be complete and readable (zips open and
load with SB3, JSON and JSONL parse, pickles load, TensorBoard logs read), a checkpoint's model
and replay buffer must be of the same step, and ``--resume`` must continue from the newest
complete checkpoint to the full budget, leaving no temporary file.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC

CLI = [sys.executable, "-m", "youbot_env.capstone.cli"]
PERTURBED = "YoubotPickAndPlacePerturbed-v0"
TINY_SAC = "learning_starts: 50\nbatch_size: 32\nbuffer_size: 2000\npolicy_kwargs: {net_arch: [16]}\n"
BUDGET, CHECKPOINT_FREQ, EVAL_FREQ = 300, 50, 100
"""SAC env steps in all, between checkpoints and between evaluations (of one 100-step episode)."""


def _train_argv(out: Path, config: Path, *extra: str) -> list[str]:
    argv = [*CLI, "train", "--algo", "sac", "--env", PERTURBED, "--seed", "0", "--out", str(out)]
    argv += ["--timesteps", str(BUDGET), "--config", str(config), "--n-envs", "1"]
    argv += ["--checkpoint-freq", str(CHECKPOINT_FREQ), "--eval-freq", str(EVAL_FREQ), "--eval-episodes", "1"]
    return [*argv, "--max-episode-steps", "100", "--no-progress-bar", *extra]


def _start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as f:
        return subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT)


def _kill_when(proc: subprocess.Popen[bytes], ready, deadline: float, log: Path) -> bool:
    """SIGKILL ``proc`` as soon as ``ready()`` holds, or after ``deadline`` s (polled every ~1 ms).

    Returns:
        Whether it was killed (False: it had finished, successfully, before).
    """
    start = time.monotonic()
    while not ready() and time.monotonic() - start < deadline:
        if proc.poll() is not None:
            assert proc.returncode == 0, log.read_text()
            return False
        time.sleep(0.001)
    proc.kill()
    return proc.wait() == -9


def _folders(out: Path) -> list[Path]:
    root = out / "checkpoints"
    return sorted(root.iterdir()) if root.is_dir() else []


def _half_written(out: Path) -> bool:
    """A new checkpoint folder is being written while a complete one exists.

    The newest folder: an older one without its ``state.json`` may be one being removed.
    """
    folders = _folders(out)
    return (
        len(folders) >= 2
        and not (folders[-1] / "state.json").is_file()
        and any((f / "state.json").is_file() for f in folders[:-1])
    )


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.startswith(".") and p.name.endswith(".tmp")]


def _check_readable(folder: Path) -> None:
    """Every file but the temporaries in ``folder`` (recursively) is complete and readable."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    from train.run_folder import LOCK

    temporaries = set(_temporaries(folder))
    for path in folder.rglob("*"):
        if path.is_dir() or path in temporaries:
            continue
        if path.suffix == ".zip":
            with zipfile.ZipFile(path) as z:
                assert z.testzip() is None, path
            SAC.load(path, device="cpu")
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".jsonl":
            assert path.read_text().endswith("\n"), path
            [json.loads(line) for line in path.read_text().splitlines()]
        elif path.suffix == ".pkl":
            with path.open("rb") as f:
                pickle.load(f)
        elif path.name.startswith("events.out.tfevents"):
            list(EventFileLoader(str(path)).Load())
        elif path.name == LOCK:  # the run folder's lock: the pid of its last holder
            assert path.read_text().strip().isdigit(), path
        else:
            raise AssertionError(f"unexpected file {path}")


def _newest_complete(out: Path) -> int:
    """Check the checkpoints after a kill; the step count of the newest complete one.

    Complete: its ``state.json`` is there. Its model and replay buffer are of that step, and
    ``out/checkpoint`` points at a complete checkpoint.
    """
    _check_readable(out)
    complete = [f for f in _folders(out) if (f / "state.json").is_file()]
    assert complete, "no complete checkpoint"
    newest = complete[-1]
    steps = json.loads((newest / "state.json").read_text())["num_timesteps"]
    assert newest.name == f"{steps:09d}"
    model = SAC.load(newest / "model.zip", device="cpu")
    model.load_replay_buffer(newest / "replay_buffer.pkl")
    assert model.num_timesteps == model.replay_buffer.size() == steps
    assert (out / "checkpoint" / "state.json").is_file()  # the link names a complete checkpoint
    return steps


@pytest.mark.slow
def test_train_killed_mid_checkpoint_and_at_random_resumes_from_the_last_complete_one(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    out, config = tmp_path / "run", tmp_path / "sac.yml"
    config.write_text(TINY_SAC)

    # 1. killed while a checkpoint is being written: the previous one is complete, one interval back
    for attempt in range(3):  # again (resumed) if the write ended between the poll and the kill
        log = tmp_path / f"1-{attempt}.log"
        proc = _start(_train_argv(out, config, *(["--resume"] if attempt else [])), log)
        assert _kill_when(proc, lambda: _half_written(out), 120.0, log)
        if _half_written(out):
            break
    assert _half_written(out), "no kill landed while a checkpoint was being written"
    steps = _newest_complete(out)
    assert steps == int(_folders(out)[-1].name) - CHECKPOINT_FREQ

    # 2. resumed, killed at a random moment (loading, rewinding, training or checkpointing)
    log = tmp_path / "2.log"
    proc = _start(_train_argv(out, config, "--resume"), log)
    _kill_when(proc, lambda: False, float(rng.uniform(3.0, 8.0)), log)
    steps, before = _newest_complete(out), steps
    assert steps >= before

    # 3. resumed to the end: from the last complete checkpoint to the full budget
    result = subprocess.run(_train_argv(out, config, "--resume"), capture_output=True, text=True, check=True)
    total, this_run = map(int, re.search(r"(\d+) steps \((\d+) this run", result.stdout).groups())
    assert (total, total - this_run) == (BUDGET, steps)
    assert _newest_complete(out) == BUDGET
    assert _temporaries(out) == [] and [f.name for f in _folders(out)] == [f"{BUDGET:09d}"]
    assert os.readlink(out / "checkpoint") == f"checkpoints/{BUDGET:09d}"
    assert SAC.load(out / "model.zip", device="cpu").num_timesteps == BUDGET
    # the evaluations of the steps a kill lost were dropped and redone: one per eval_freq
    evaluations = [json.loads(line) for line in (out / "evaluations.jsonl").read_text().splitlines()]
    assert [doc["num_timesteps"] for doc in evaluations] == list(range(EVAL_FREQ, BUDGET + 1, EVAL_FREQ))


def _kill_writer_repeatedly(argv_of, folder: Path, runs: int, seed: int, check, catch: bool) -> None:
    """Run ``argv_of(k)`` ``runs`` times and ``check(k)`` after each: run 0 to its end, then each
    SIGKILLed when a temporary file shows in ``folder`` (odd k) or at a random delay (even k).

    ``catch``: the writes last long enough that every odd run must be killed mid-write (a small
    JSON lives as a temporary file for well under a millisecond on tmpfs, polls can miss it).
    """
    rng = np.random.default_rng(seed)
    for k in range(runs):
        log = folder.parent / f"writer-{k}.log"
        proc = _start(argv_of(k), log)
        if k == 0:  # a complete file first, the one a killed writer must leave in place
            assert proc.wait() == 0, log.read_text()
        elif k % 2:
            killed = _kill_when(proc, lambda: bool(_temporaries(folder)), 60.0, log)
            assert killed or not catch, f"run {k}: no temporary file seen while {argv_of(k)} wrote"
        else:
            _kill_when(proc, lambda: False, float(rng.uniform(0.3, 1.2)), log)
        check(k)


@pytest.mark.slow
def test_eval_json_killed_leaves_the_previous_file_or_none(tmp_path: Path) -> None:
    """Runs alternate seeds 0 and 1: the file must be absent, the previous one, or this run's, whole."""
    from train.stats import EVAL_KEYS

    base = [*CLI, "eval", "--policy", "pi", "--env", PERTURBED, "--episodes", "2"]
    folder = tmp_path / "eval"
    folder.mkdir()
    target, previous = folder / "out.json", [b""]

    def check(k: int) -> None:
        now = target.read_bytes() if target.exists() else b""
        if now != previous[0]:  # written by this run: a whole document of its seed
            doc = json.loads(now)
            assert set(EVAL_KEYS) <= set(doc) and (doc["seed"], doc["episodes"]) == (k % 2, 2), now
        previous[0] = now

    def argv_of(k: int) -> list[str]:
        return [*base, "--seed", str(k % 2), "--json", str(target), "--max-episode-steps", "50"]

    _kill_writer_repeatedly(argv_of, folder, 4, 3, check, catch=False)


@pytest.mark.slow
def test_run_csv_export_killed_leaves_each_file_previous_or_none(tmp_path: Path) -> None:
    """``youbot run best`` rewrites the same CSVs: after each kill they are run 0's, byte for byte."""
    folder = tmp_path / "out"
    first: dict[str, bytes] = {}

    def check(k: int) -> None:
        files = {p.name: p.read_bytes() for p in folder.iterdir() if p not in _temporaries(folder)}
        logs = [name for name in files if not name.endswith(".csv")]
        assert logs == ["log_best.txt"] and files.pop("log_best.txt").endswith(b"\n")
        first.update(files if k == 0 else {})
        assert len(first) == 3 and files == first, f"run {k}: a CSV is missing or truncated"

    argv = [*CLI, "run", "best", "--no-plot", "--out", str(folder)]
    _kill_writer_repeatedly(lambda k: argv, folder, 4, 5, check, catch=True)


# --- the checkpoint layout, without a subprocess ----------------------------------------------


def _tiny_sac() -> SAC:
    return SAC("MlpPolicy", "Pendulum-v1", buffer_size=100, policy_kwargs={"net_arch": [8]}, device="cpu")


def test_newest_checkpoint_skips_half_written_and_damaged_folders(tmp_path: Path) -> None:
    from train.checkpoints import newest_checkpoint, save_checkpoint

    model, out = _tiny_sac(), tmp_path / "run"
    assert newest_checkpoint(out) is None
    for steps in (50, 100):
        model.num_timesteps = steps
        save_checkpoint(model, out, "sac", (0.5, -0.25))
    assert [f.name for f in _folders(out)] == ["000000100"]  # the previous one removed once published
    assert os.readlink(out / "checkpoint") == "checkpoints/000000100"
    expected = newest_checkpoint(out)
    assert (expected.folder.name, expected.num_timesteps, expected.best) == ("000000100", 100, (0.5, -0.25))
    files = ["model.zip", "replay_buffer.pkl", "state.json"]
    assert sorted(p.name for p in expected.folder.iterdir()) == files

    half = out / "checkpoints" / "000000150"  # killed before its state.json
    half.mkdir()
    (half / "model.zip").write_bytes((expected.folder / "model.zip").read_bytes())
    assert newest_checkpoint(out).num_timesteps == 100
    damaged = out / "checkpoints" / "000000200"  # complete once, then a file lost its tail
    damaged.mkdir()
    for path in expected.folder.iterdir():
        (damaged / path.name).write_bytes(path.read_bytes())
    with (damaged / "replay_buffer.pkl").open("r+b") as f:
        f.truncate(100)
    assert newest_checkpoint(out).num_timesteps == 100


def test_old_layout_checkpoint_folder_still_resumes(tmp_path: Path) -> None:
    from train.checkpoints import newest_checkpoint

    old = tmp_path / "run" / "checkpoint"
    old.mkdir(parents=True)
    _tiny_sac().save(old / "model.zip")
    assert newest_checkpoint(tmp_path / "run") is None  # a model without its state.json
    (old / "state.json").write_text('{"num_timesteps": 7}\n')
    found = newest_checkpoint(tmp_path / "run")
    assert (found.folder, found.num_timesteps, found.best) == (old, 7, None)


def test_resuming_rewinds_evaluations_and_best_model_to_the_checkpoint(tmp_path: Path) -> None:
    from train.checkpoints import newest_checkpoint, save_checkpoint, start_checkpoints

    model, out = _tiny_sac(), tmp_path / "run"
    lines = [json.dumps({"num_timesteps": n, "success_rate": n / 1000}) + "\n" for n in (50, 100, 150)]
    out.mkdir()
    (out / "best_model.zip").write_bytes(b"best at 50")
    model.num_timesteps = 100
    save_checkpoint(model, out, "sac", (0.05, -1.0))
    (out / "evaluations.jsonl").write_text("".join(lines) + '{"num_timest')  # a line cut by a power loss
    (out / "best_model.zip").write_bytes(b"best at 150, after the checkpoint")
    (out / ".model.zip.abc123.tmp").write_bytes(b"half a zip")
    start = newest_checkpoint(out)
    start_checkpoints(out, start)
    assert (out / "evaluations.jsonl").read_text() == "".join(lines[:2])
    assert (out / "best_model.zip").read_bytes() == b"best at 50"
    assert _temporaries(out) == []


def test_an_on_policy_checkpoint_is_the_model_and_its_state(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from train.checkpoints import newest_checkpoint, save_checkpoint

    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, policy_kwargs={"net_arch": [8]})
    model.num_timesteps = 64
    folder = save_checkpoint(model, tmp_path, "ppo")
    assert sorted(p.name for p in folder.iterdir()) == ["model.zip", "state.json"]
    assert newest_checkpoint(tmp_path).num_timesteps == 64
    assert PPO.load(tmp_path / "checkpoint" / "model.zip", device="cpu").num_timesteps == 64

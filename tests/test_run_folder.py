"""No run is lost: a folder held by a live process is refused, naming its pid; a run is not overwritten.

The holders are real child processes, killed with SIGKILL: the OS lock goes with them.
"""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from train.run_folder import LOCK, claim, previous_run
from youbot_env.capstone.cli import main

CLI = [sys.executable, "-m", "youbot_env.capstone.cli"]
HOLD = """import sys, time
from train.run_folder import claim
with claim(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""
"""A child that holds a folder's lock until it is killed."""


def _holder(folder: Path) -> subprocess.Popen[str]:
    child = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline() == "held\n"
    return child


def _error(argv: list[str]) -> str:
    proc = subprocess.run([*CLI, *argv], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    return proc.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_a_held_folder_is_refused_naming_the_pid_until_the_holder_is_killed(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    child = _holder(folder)
    try:
        busy = f"--out {folder} is in use by another youbot process (pid {child.pid}): wait for it to end"
        with pytest.raises(ValueError, match=re.escape(busy) + ", or choose another folder$"), claim(folder):
            pass
        refused = f"youbot: error: {busy}"
        assert _error(["train", "--out", str(folder), "--timesteps", "10"]).startswith(refused)
        spec = tmp_path / "spec.yml"
        spec.write_text("algo: sac\nseeds: [0]\n")
        if all(importlib.util.find_spec(m) for m in ("ray", "optuna")):
            assert _error(["sweep", str(spec), "--out", str(folder)]).startswith(refused)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    with claim(folder) as held:  # the kernel dropped the killed holder's lock
        assert held == folder and (folder / LOCK).read_text() == f"{os.getpid()}\n"
    assert sorted(p.name for p in folder.iterdir()) == [LOCK]  # nothing else written


def _run_folder(folder: Path) -> None:
    """The files of a finished ``youbot train`` run, and a file of the user's."""
    (folder / "checkpoints" / "000000100").mkdir(parents=True)
    (folder / "checkpoints" / "000000100" / "model.zip").write_bytes(b"zip")
    (folder / "checkpoint").symlink_to(Path("checkpoints") / "000000100")
    (folder / "env__residual_sac__0__1_1").mkdir()
    (folder / "env__residual_sac__0__1_1" / "events.out.tfevents.1.host").write_bytes(b"tb")
    for name in ("model.json", "args.json", "model.zip", "best_model.zip", "evaluations.jsonl", "notes.txt"):
        (folder / name).write_text("{}")


def test_a_folder_holding_a_run_is_refused_unless_resumed_or_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    _run_folder(folder)
    assert main(["train", "--out", str(folder), "--timesteps", "10"]) == 2
    assert capsys.readouterr().err == (
        f"youbot: error: --out {folder} holds a run already (args.json, checkpoints, model.json): "
        "--resume it, --overwrite it, or choose another folder\n"
    )
    assert main(["train", "--out", str(folder), "--resume", "--overwrite"]) == 2
    assert capsys.readouterr().err == "youbot: error: give --resume or --overwrite, not both\n"
    assert len(previous_run(folder)) == 8  # untouched
    with claim(folder, resume=True):
        assert len(previous_run(folder)) == 8
    with claim(folder, overwrite=True):
        assert sorted(p.name for p in folder.iterdir()) == [LOCK, "notes.txt"]  # the user's file stays


def test_a_folder_holding_a_sweep_is_refused_and_overwritten_whole(tmp_path: Path) -> None:
    folder = tmp_path / "sweep"
    (folder / "abc_00000_seed0").mkdir(parents=True)
    (folder / "abc_00000_seed0" / "params.json").write_text("{}")  # a Ray trial that died early
    (folder / "abc_00001_seed1").mkdir()
    _run_folder(folder / "abc_00001_seed1")
    for name in (
        "experiment_state-2026-01-01.json",
        "basic-variant-state-2026.json",
        "tuner.pkl",
        "trials.csv",
    ):
        (folder / name).write_text("{}")
    message = rf"--out {folder} holds a sweep already \(experiment_state-2026-01-01.json\): --resume it"
    with pytest.raises(ValueError, match=message), claim(folder):
        pass
    with claim(folder, overwrite=True):
        assert sorted(p.name for p in folder.iterdir()) == [LOCK]


@pytest.mark.slow
def test_two_trainings_on_one_folder_cannot_mix(tmp_path: Path) -> None:
    """A real ``youbot train`` holds its --out; a second is refused naming it; SIGKILL frees the folder."""
    pytest.importorskip("stable_baselines3")
    folder, config = tmp_path / "run", tmp_path / "tiny.yml"
    config.write_text(
        "learning_starts: 50\nbatch_size: 16\nbuffer_size: 100000\npolicy_kwargs: {net_arch: [8]}\n"
    )
    argv = ["train", "--algo", "sac", "--n-envs", "1", "--timesteps", "100000", "--config", str(config)]
    argv += ["--no-progress-bar", "--out", str(folder)]
    first = subprocess.Popen([*CLI, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not ((folder / LOCK).is_file() and (folder / LOCK).read_text() == f"{first.pid}\n"):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        refused = _error(argv)
        assert refused in (  # refused by the lock, or by the run files the first has written already
            f"youbot: error: --out {folder} is in use by another youbot process (pid {first.pid}): "
            "wait for it to end, or choose another folder",
            f"youbot: error: --out {folder} holds a run already (args.json, model.json): "
            "--resume it, --overwrite it, or choose another folder",
        )
        assert _error([*argv, "--overwrite"]).endswith(
            f"(pid {first.pid}): wait for it to end, or choose another folder"
        )
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    with claim(folder, overwrite=True):  # the killed training's lock went with it
        assert (folder / LOCK).read_text() == f"{os.getpid()}\n"

"""Checkpoints of a ``youbot train`` run, each complete or absent, and the evaluations log they rewind.

Every ``checkpoint_freq`` env steps and at the end, a run writes a checkpoint::

    out/checkpoints/000400000/     one folder per checkpoint, named by its step count
        model.zip                  the model (SB3 ``model.save``)
        replay_buffer.pkl          SAC and TD3 (``save_replay_buffer``)
        best_model.zip             a copy of out/best_model.zip at that step, if there was one
        state.json                 written last: num_timesteps, the best evaluation key so far,
                                   and each file's size and SHA-256
    out/checkpoint -> checkpoints/000400000   a symlink to the newest complete checkpoint

Every file is written to a temporary name, synced and renamed over the old one
(``youbot_env.core.atomic``). The folder becomes a checkpoint in one atomic step, when its
``state.json`` is renamed into place; only then is ``out/checkpoint`` re-pointed (one
``os.replace`` of the link) and the previous checkpoint removed. So a run killed at any moment
(``kill -9``, a power loss) leaves the previous checkpoint or the new one complete, never a model
and a buffer of different steps. An ``out/checkpoint/`` folder of the first layout (``model.zip``,
``replay_buffer.pkl``, ``state.json`` without hashes) also resumes; the first new checkpoint
replaces it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from youbot_env.core.atomic import atomic_path, atomic_write_text, fsync_dir, remove_temporaries

from .config import OFF_POLICY
from .models import write_json

CHECKPOINTS = "checkpoints"
"""The folder in ``out`` holding one folder per checkpoint, named by its step count (9 digits)."""
LATEST = "checkpoint"
"""The symlink in ``out`` to the newest complete checkpoint (a first-layout checkpoint folder)."""
STATE = "state.json"
"""A checkpoint's manifest, written last: a folder without a matching one is not a checkpoint."""
EVALUATIONS = "evaluations.jsonl"
"""The run's evaluations log in ``out``: one JSON document per training evaluation."""


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint on disk.

    Attributes:
        folder: ``out/checkpoints/<steps>`` (or a first-layout ``out/checkpoint`` folder).
        num_timesteps: the env steps its model had taken.
        best: the best evaluation key so far, (success rate, -mean tracking error), or None.
    """

    folder: Path
    num_timesteps: int
    best: tuple[float, float] | None


def save_atomic(write: Callable[[str], Any], path: Path) -> None:
    """``write(tmp)`` to a temporary file beside ``path``, synced and renamed over it (``atomic_path``)."""
    with atomic_path(path) as tmp:
        write(tmp)


def copy_atomic(source: Path, path: Path) -> None:
    """Copy ``source`` over ``path`` atomically."""
    save_atomic(functools.partial(shutil.copyfile, source), path)


def _file_record(path: Path) -> dict[str, Any]:
    """Size (bytes) and SHA-256 of a file."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"bytes": path.stat().st_size, "sha256": digest.hexdigest()}


def save_checkpoint(model: Any, out: Path, algo: str, best: tuple[float, float] | None = None) -> Path:
    """Write ``out/checkpoints/<steps>/`` complete (module docstring), publish it, remove the older ones.

    ``best`` is the best evaluation key so far (``Checkpoint.best``). A write error removes the
    folder before it is raised.

    Returns:
        The folder written.
    """
    root = out / CHECKPOINTS
    folder = root / f"{int(model.num_timesteps):09d}"
    shutil.rmtree(folder, ignore_errors=True)  # never a published one: steps only grow within a run
    folder.mkdir(parents=True)
    fsync_dir(root)
    state = {"num_timesteps": int(model.num_timesteps), "best": list(best) if best else None}
    try:
        save_atomic(model.save, folder / "model.zip")
        if algo in OFF_POLICY:
            save_atomic(model.save_replay_buffer, folder / "replay_buffer.pkl")
        if (out / "best_model.zip").is_file():
            copy_atomic(out / "best_model.zip", folder / "best_model.zip")
        files = {path.name: _file_record(path) for path in sorted(folder.iterdir())}
        write_json(folder / STATE, {**state, "files": files})
    except BaseException:  # a write error: no incomplete folder left (a kill's is skipped on resume)
        shutil.rmtree(folder, ignore_errors=True)
        raise
    _publish(out, folder)
    return folder


def _publish(out: Path, folder: Path) -> None:
    """Point the ``out/checkpoint`` symlink at ``folder`` (one ``os.replace``); remove the others."""
    latest, tmp = out / LATEST, out / f".{LATEST}.tmp"
    if latest.is_dir() and not latest.is_symlink():
        shutil.rmtree(latest)  # a first-layout folder; the complete new checkpoint supersedes it
    tmp.unlink(missing_ok=True)
    os.symlink(Path(CHECKPOINTS) / folder.name, tmp)
    os.replace(tmp, latest)
    fsync_dir(out)
    for other in (out / CHECKPOINTS).iterdir():
        if other != folder:
            shutil.rmtree(other)


def _complete_state(folder: Path) -> dict[str, Any] | None:
    """The ``state.json`` of ``folder`` when every file it lists is there with its size and hash."""
    try:
        state = json.loads((folder / STATE).read_text())
        files = state["files"]
        intact = all(_file_record(folder / name) == rec for name, rec in files.items())
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return state if intact and "model.zip" in files else None


def own_files(root: Path, folder: Path) -> None:
    """ValueError unless ``folder`` and its files are the run's own: no symbolic link out of ``root``.

    A checkpoint is read with SB3's ``load`` and its replay buffer unpickled, which runs any code
    the files hold; so only files the run wrote into its own ``out/checkpoints`` are resumed.
    """
    for path in (root, folder, *folder.iterdir()):
        if path.is_symlink():
            raise ValueError(
                f"--resume: {path} is not a file of the run's own folder {root} (a symbolic link); "
                "a checkpoint is unpickled, so only the run's own files are resumed"
            )


def newest_checkpoint(out: Path) -> Checkpoint | None:
    """The complete checkpoint with the most steps in ``out``, else a first-layout ``out/checkpoint``."""
    root = out / CHECKPOINTS
    folders = sorted((p for p in root.iterdir() if p.name.isdigit()), reverse=True) if root.is_dir() else []
    for folder in folders:
        own_files(root, folder)
        state = _complete_state(folder)
        if state is not None:
            best = state.get("best")
            key = (float(best[0]), float(best[1])) if best else None
            return Checkpoint(folder, int(state["num_timesteps"]), key)
    old = out / LATEST
    if not old.is_symlink() and (old / "model.zip").is_file() and (old / STATE).is_file():
        own_files(old, old)
        return Checkpoint(old, int(json.loads((old / STATE).read_text())["num_timesteps"]), None)
    return None


def start_checkpoints(out: Path, start: Checkpoint | None) -> None:
    """Before training: a fresh run (``start`` None) removes old checkpoints; a resumed one rewinds ``out``.

    Both first remove the temporary files a killed run left in ``out``. Rewinding re-publishes the
    checkpoint (half-written and older folders removed), drops the ``evaluations.jsonl`` lines after
    its step and restores its ``best_model.zip`` (or removes a later one): the run redoes those steps.
    """
    remove_temporaries(out)
    if start is None:
        shutil.rmtree(out / CHECKPOINTS, ignore_errors=True)
        if (out / LATEST).is_symlink():
            (out / LATEST).unlink()
        elif (out / LATEST).is_dir():
            shutil.rmtree(out / LATEST)  # a first-layout checkpoint
        return
    if start.folder.parent != out / CHECKPOINTS:
        return  # a first-layout checkpoint: nothing recorded to rewind to
    _publish(out, start.folder)
    evaluations = out / EVALUATIONS
    if evaluations.is_file():
        lines = [ln for ln in evaluations.read_text(encoding="utf-8").splitlines(keepends=True) if ln.strip()]
        kept = "".join(ln for ln in lines if _evaluation_step(ln) <= start.num_timesteps)
        if kept:
            atomic_write_text(evaluations, kept)
        else:
            evaluations.unlink()
    best = start.folder / "best_model.zip"
    if best.is_file():
        copy_atomic(best, out / "best_model.zip")
    else:
        (out / "best_model.zip").unlink(missing_ok=True)


def _evaluation_step(line: str) -> float:
    """The ``num_timesteps`` of an ``evaluations.jsonl`` line (infinite for a line that is not one)."""
    try:
        return float(json.loads(line)["num_timesteps"])
    except (ValueError, KeyError, TypeError):
        return float("inf")


def append_evaluation(out: Path, doc: dict[str, Any]) -> None:
    """Add ``doc`` as one line to ``out/evaluations.jsonl``, rewriting the file atomically."""
    path = out / EVALUATIONS
    old = path.read_text(encoding="utf-8") if path.is_file() else ""
    atomic_write_text(path, old + json.dumps(doc) + "\n")


def read_evaluations(out: Path) -> list[dict[str, Any]]:
    """The documents of ``out/evaluations.jsonl`` (none before the first evaluation)."""
    path = out / EVALUATIONS
    if not path.is_file():
        return []
    return [json.loads(ln) for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]

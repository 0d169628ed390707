"""The output folders of ``youbot train``, ``sweep`` and ``collect``: one process at a time, no run lost.

The lock is an OS lock (``fcntl.flock``, exclusive, not waiting) that the kernel drops when the
process ends, however it ends (``kill -9`` included), so no stale lock is ever left to clear. A
folder that holds a run is refused rather than numbered anew (RL Zoo's ``DIR_2``, ``DIR_3``): the
folder a command names is the one it writes, so what follows (``youbot eval --policy
DIR/model.zip``, ``--resume``) finds the run where the user said, and a rerun by mistake stops
with a message instead of growing folders nobody asked for.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK = ".youbot.lock"
"""The lock file in a run's or a sweep's folder."""
MARKERS: tuple[str, ...] = ("model.json", "args.json", "checkpoints", "experiment_state-*.json")
"""What makes a folder hold a run (``youbot train``: its sidecar, arguments or checkpoints) or a
sweep (Ray Tune's experiment state)."""
TRAIN_FILES = ("model.zip", "best_model.zip", "args_resume.json", "evaluations.jsonl", "checkpoint")
RAY_FILES = ("*state-*.json", "tuner.pkl", "trainable.pkl")
REPORT_FILES = ("heldout.json", "nominal.json", "pi.json", "trials.csv", "summary.md", "success_curves.png")
RUN_FILES: tuple[str, ...] = (*MARKERS, *TRAIN_FILES, *RAY_FILES, *REPORT_FILES)
"""The files and folders of a run or a sweep that ``--overwrite`` removes (with the subfolders
holding a trial's ``model.json`` or ``params.json``, or TensorBoard event files)."""


@contextmanager
def lock(folder: Path, name: str = LOCK, what: str | None = None) -> Iterator[Path]:
    """Hold the lock ``folder/name`` (made with its folders) for the block; refuse a held one.

    The file holds the holder's pid, which a refused process names.

    Raises:
        ValueError: another process holds it; the message names ``what`` (default ``--out
            FOLDER``) and the holder's pid.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / name, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ValueError(
                f"{what or f'--out {folder}'} is in use by another youbot process (pid {pid}): "
                "wait for it to end, or choose another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield folder / name
    finally:
        os.close(fd)  # drops the lock


def previous_run(folder: Path) -> list[Path]:
    """The files and folders a run or a sweep wrote into ``folder`` (``RUN_FILES``, trials, TensorBoard)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = {p for pattern in RUN_FILES for p in folder.glob(pattern)}
    for sub in folder.iterdir():
        trial = (sub / "model.json").is_file() or (sub / "params.json").is_file()  # youbot train's, Ray's
        if sub.is_dir() and (trial or any(sub.glob("events.out.tfevents.*"))):
            found.add(sub)
    return sorted(found)


def refuse_previous_run(folder: Path, resume: bool, overwrite: bool, flag: str = "--out") -> None:
    """ValueError if ``folder`` holds a run or a sweep (``MARKERS``), unless ``resume`` or ``overwrite``."""
    if resume and overwrite:
        raise ValueError("give --resume or --overwrite, not both")
    held = sorted(p.name for pattern in MARKERS for p in Path(folder).glob(pattern))
    if held and not (resume or overwrite):
        what = "a sweep" if any(n.startswith("experiment_state") for n in held) else "a run"
        raise ValueError(
            f"{flag} {folder} holds {what} already ({', '.join(held)}): --resume it, "
            "--overwrite it, or choose another folder"
        )


@contextmanager
def claim(folder: Path, resume: bool = False, overwrite: bool = False, flag: str = "--out") -> Iterator[Path]:
    """Lock ``folder`` for the block, refuse a previous run in it, remove that run's files on ``overwrite``.

    Raises:
        ValueError: the folder is locked by another process, or holds a run and neither
            ``resume`` nor ``overwrite`` is given.
    """
    with lock(folder, LOCK, f"{flag} {folder}"):
        refuse_previous_run(folder, resume, overwrite, flag)
        if overwrite:
            for path in previous_run(folder):
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink()
        yield Path(folder)

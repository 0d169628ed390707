"""``RecordRollout``: each finished episode as capstone deliverables that ``youbot check`` judges.

Example:
    >>> import tempfile, gymnasium as gym
    >>> from agents import FeedforwardPIPolicy
    >>> env = RecordRollout(gym.make("youbot_env:YoubotPickAndPlace-v0"), tempfile.mkdtemp())
    >>> policy = FeedforwardPIPolicy(env)
    >>> obs, info = env.reset(seed=3)
    >>> done = False
    >>> while not done:
    ...     obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
    ...     done = terminated or truncated
    >>> sorted(p.name for p in env.written[0])
    ['rollout-00000.csv', 'rollout-00000.json', 'rollout-00000_Xerr.csv']
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from youbot_env.core.atomic import atomic_write_text
from youbot_env.core.csv_io import write_configs, write_xerr

SIDECAR_KEYS: tuple[str, ...] = ("cube_initial", "cube_goal", "seed", "env_id", "is_success")
"""Keys of the JSON sidecar ``<name>.json`` (``youbot check`` reads the cube poses from it)."""


class RecordRollout(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Write each finished episode as ``<name>.csv``, ``<name>_Xerr.csv`` and ``<name>.json``.

    ``<name>`` is ``{name_prefix}-{episode:05d}``. An episode is written when ``step`` returns
    ``terminated`` or ``truncated`` (one cut short by ``reset`` or ``close`` is dropped), each
    file atomically and the sidecar last, so a sidecar always describes complete CSVs.

    - ``<name>.csv``: Scene 6 rows of the TRUE states, one per 0.01 s, first to last, so
      ``cube.replay`` of it with the sidecar's cube poses reaches the env's ``is_success``.
    - ``<name>_Xerr.csv``: the observed X_err at each control step, one row fewer.
    - ``<name>.json``: ``SIDECAR_KEYS``: true ``cube_initial`` and ``cube_goal`` ([x, y, theta]),
      the ``reset`` ``seed`` and the spec's ``env_id`` (or null), ``is_success``.

    Args:
        env: a youbot_env pick-and-place env (possibly wrapped).
        directory: output directory, created if missing.
        name_prefix: file name prefix.

    Attributes:
        written: one (csv, xerr, json) path tuple per written episode.

    Raises:
        TypeError: ``env`` is not a Gymnasium env, ``directory`` not a path, ``name_prefix`` not a str.
        ValueError: ``env`` is not a pick-and-place env, ``name_prefix`` is empty or holds a path
            separator, or ``directory`` cannot be made or written to.
    """

    def __init__(
        self, env: gym.Env[Any, Any], directory: str | os.PathLike[str], name_prefix: str = "rollout"
    ) -> None:
        if not isinstance(env, gym.Env):
            raise TypeError(f"env must be a gymnasium.Env, got {env!r} ({type(env).__name__})")
        if not hasattr(env.unwrapped, "scene6_row"):
            raise ValueError(
                f"RecordRollout needs a youbot_env pick-and-place env, got {type(env.unwrapped).__name__}"
            )
        if not isinstance(name_prefix, str):
            raise TypeError(f"name_prefix must be a str, got {name_prefix!r} ({type(name_prefix).__name__})")
        if not name_prefix or any(sep and sep in name_prefix for sep in (os.sep, os.altsep)):
            raise ValueError(f"name_prefix must be a non-empty file name part, got {name_prefix!r}")
        self.directory = _writable_folder(directory)
        gym.utils.RecordConstructorArgs.__init__(self, directory=str(directory), name_prefix=name_prefix)
        gym.Wrapper.__init__(self, env)
        self.name_prefix = name_prefix
        self.episode = 0
        self.written: list[tuple[Path, Path, Path]] = []
        self._rows: list[NDArray[np.float64]] = []
        self._xerr: list[NDArray[np.float64]] = []
        self._meta: dict[str, Any] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start recording an episode."""
        obs, info = self.env.reset(seed=seed, options=options)
        spec = self.env.spec
        self._rows = [self.env.unwrapped.scene6_row()]  # type: ignore[attr-defined]
        self._xerr = [np.asarray(info["Xerr"], dtype=np.float64)]
        self._meta = {
            "cube_initial": list(info["cube_initial"]),
            "cube_goal": list(info["cube_goal"]),
            "seed": seed,
            "env_id": spec.id if spec is not None else None,
        }
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env, record the new true state, and write the episode when it ends."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._rows.append(self.env.unwrapped.scene6_row())  # type: ignore[attr-defined]
        if terminated or truncated:
            self._write(bool(info["is_success"]))
        else:
            self._xerr.append(np.asarray(info["Xerr"], dtype=np.float64))
        return obs, reward, terminated, truncated, info

    def _write(self, is_success: bool) -> None:
        name = f"{self.name_prefix}-{self.episode:05d}"
        rows = np.array(self._rows)
        csv = write_configs(self.directory / f"{name}.csv", rows[:, :12], rows[:, 12])
        xerr = write_xerr(self.directory / f"{name}_Xerr.csv", np.array(self._xerr))
        meta = {**self._meta, "is_success": is_success}
        sidecar = atomic_write_text(self.directory / f"{name}.json", json.dumps(meta, indent=2) + "\n")
        self.written.append((csv, xerr, sidecar))
        self.episode += 1
        self._rows, self._xerr = [], []


def _writable_folder(directory: Any) -> Path:
    """``directory`` as a Path, made if missing, after checking files can be written there."""
    if not isinstance(directory, (str, os.PathLike)):
        raise TypeError(f"directory must be a folder path, got {directory!r} ({type(directory).__name__})")
    folder = Path(directory)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"directory: cannot make the folder {str(folder)!r}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"directory: cannot write to the folder {str(folder)!r}")
    return folder


__all__ = ["SIDECAR_KEYS", "RecordRollout"]

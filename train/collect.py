"""``youbot collect``: a Minari dataset of a policy's episodes, collected on the lanes of the batched engine.

Episode i runs in a lane of one batched engine reset with seed S + i (``evaluate.lane_steps``;
up to ``BATCH_EPISODES`` lanes per engine). Minari's ``DataCollector`` records one env at a
time, so the lanes' step arrays are cut into one ``EpisodeBuffer`` per episode and written with
``minari.create_dataset_from_buffers``, then ``update_dataset_from_buffer``. An episode holds:

- ``observations``: its T + 1 observations, the reset's first;
- ``actions``: the T normalised actions the env received, in the env's action space (float32;
  for a residual model, the PI action plus its residual, rounded to float32 before the step);
- ``rewards``, ``terminations``, ``truncations``: the T steps';
- ``infos``: ``INFO_KEYS`` of the reset and of each step (T + 1 rows);
- its seed (``dataset.storage.get_episode_metadata([i])``'s ``"seed"``).

The autoreset step after a lane's episode is not recorded. The dataset's env spec is the id's
with the env kwargs used, so its env reset with an episode's seed and stepped with its actions
makes its observations again. ``read_dataset`` and ``dataset_env`` read a dataset back without
importing or calling what its file names (``gym.make(dataset.env_spec)`` would).

Example:
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> ds = collect("pi", "YoubotPickAndPlace-v0", 2, 0, "youbot/pi-v0", out, {"max_episode_steps": 50})
    >>> ds.total_episodes, ds.total_steps, ds[1].observations.shape
    (2, 100, (51, 86))
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import shutil
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import youbot_env
from youbot_env.capstone.arguments import writable_folder
from youbot_env.core import validate as checks
from youbot_env.core.atomic import WriteError, atomic_write_text, fsync_dir

from .config import positive_int
from .envs import check_env_id, check_env_kwargs, is_native
from .evaluate import LaneStep, check_policy, lane_steps, load_for_lanes, run_batched
from .run_folder import lock

INFO_KEYS: tuple[str, ...] = ("is_success", "Xerr", "cube_event")
"""The per-step infos a dataset keeps: the episode's success, the task-space error (6,) and the
cube's event (``youbot_env.core.cube.CubeEvent``)."""
BATCH_EPISODES: int = 1000
"""Episodes per batched engine: a batch's steps are held in memory (~0.8 GB for 1,000 PI
episodes of ~2,040 steps) before they are written."""
BLOCK_LANES: int = 64
"""Lanes cut into episodes at a time (bounds the lane-major copy of a batch's steps)."""
DATASET_ID = re.compile(r"[-\w]+(?:/[-\w]+)*/[-\w]+-v\d+")
"""``NAMESPACE/NAME-vN``: a Minari dataset id with a namespace and a version."""
DATASETS_PATH = "MINARI_DATASETS_PATH"
"""The environment variable naming Minari's datasets folder (``--out``)."""
_MINARI_NONE_WARNINGS = r"`(author|author_email|code_permalink)` is set to None"


def check_dataset_id(dataset_id: Any) -> str:
    """``dataset_id`` after checking it is ``NAMESPACE/NAME-vN`` (``DATASET_ID``).

    Raises:
        ValueError: another form.
    """
    if not isinstance(dataset_id, str) or DATASET_ID.fullmatch(dataset_id) is None:
        raise ValueError(
            f"--dataset-id must be NAMESPACE/NAME-vN (letters, digits, '_' and '-'), got {dataset_id!r}"
        )
    return dataset_id


class _InSpace:
    """A policy whose actions are cast to the action space's dtype (what the dataset stores)."""

    def __init__(self, policy: Any, dtype: np.dtype[Any]) -> None:
        self.policy, self.dtype = policy, dtype

    def predict(self, obs: Any, state: Any, episode_start: Any, deterministic: bool) -> tuple[Any, Any]:
        """The policy's ``predict``, its action cast to ``dtype``."""
        action, state = self.policy.predict(obs, state, episode_start, deterministic)
        return np.asarray(action).astype(self.dtype), state


_STEP_SERIES = ("actions", "rewards", "terminations", "truncations")
"""An ``EpisodeBuffer``'s series of T rows (observations and infos have T + 1)."""


class _Recorder:
    """The step arrays of every lane, cut into one Minari ``EpisodeBuffer`` per lane's episode."""

    def __init__(self, obs: NDArray[Any], info: dict[str, Any], action_dtype: np.dtype[Any]) -> None:
        self.length = np.zeros(obs.shape[0], dtype=np.int64)
        self.action_dtype = action_dtype
        self.series: dict[str, list[NDArray[Any]]] = {"observations": [np.array(obs)]}
        self.series.update({k: [np.array(info[k])] for k in INFO_KEYS})
        self.series.update({k: [] for k in _STEP_SERIES})

    def add(self, step: LaneStep) -> None:
        """Keep a step's arrays (copies) and count it for the lanes still in their episode."""
        self.length += step.live
        s = self.series
        s["observations"].append(np.array(step.obs))
        s["actions"].append(np.array(step.action, dtype=self.action_dtype))
        s["rewards"].append(np.array(step.reward))
        s["terminations"].append(np.array(step.terminated))
        s["truncations"].append(np.array(step.truncated))
        for key in INFO_KEYS:
            s[key].append(np.array(step.info[key]))

    def buffers(self, seed: int) -> list[Any]:
        """One ``EpisodeBuffer`` per lane (lane i with seed ``seed + i``), its T steps and T + 1 states."""
        from minari.data_collector import EpisodeBuffer

        out = []
        for lo in range(0, self.length.shape[0], BLOCK_LANES):
            rows = slice(lo, lo + BLOCK_LANES)
            block = {k: np.stack([a[rows] for a in v], axis=1) for k, v in self.series.items()}
            for j, steps in enumerate(self.length[rows]):
                lane = {k: v[j, : steps if k in _STEP_SERIES else steps + 1] for k, v in block.items()}
                infos = {k: lane[k] for k in INFO_KEYS}
                series = {k: lane[k] for k in ("observations", *_STEP_SERIES)}
                out.append(EpisodeBuffer(seed=seed + lo + j, infos=infos, **series))
        return out


def record_lanes(
    envs: Any, policy: Any, seed: int, deterministic: bool = True, live_only: bool = False
) -> list[Any]:
    """``evaluate.run_lanes``'s episodes as Minari episode buffers, actions cast to the action dtype."""
    dtype = envs.single_action_space.dtype
    obs, info = envs.reset(seed=seed)
    recorder = _Recorder(obs, info, dtype)
    for step in lane_steps(envs, _InSpace(policy, dtype), obs, deterministic, live_only):
        recorder.add(step)
    return recorder.buffers(seed)


def dataset_env_spec(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """The id's ``EnvSpec`` with ``env_kwargs``: ``gym.make`` of it makes the env the lanes ran."""
    spec = gym.spec(env_id.rpartition(":")[2])
    kwargs = {**spec.kwargs, **env_kwargs}
    steps = kwargs.pop("max_episode_steps", spec.max_episode_steps)  # as gym.make(id, max_episode_steps=n)
    return dataclasses.replace(spec, kwargs=kwargs, max_episode_steps=steps)


@contextmanager
def _datasets_path(out: Path | None) -> Iterator[None]:
    """Minari's ``MINARI_DATASETS_PATH`` set to ``out`` within the block (unchanged for None)."""
    if out is None:
        yield
        return
    old = os.environ.get(DATASETS_PATH)
    os.environ[DATASETS_PATH] = str(Path(out).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(DATASETS_PATH, None)
        else:
            os.environ[DATASETS_PATH] = old


def check_collect(
    spec: str,
    env_id: str,
    episodes: int,
    seed: int,
    dataset_id: str,
    out: Path | None,
    env_kwargs: dict[str, Any],
    overwrite: bool = False,
    trust_pickle: bool = False,
) -> None:
    """Check every argument of ``collect`` (the messages name ``youbot collect``'s flags); nothing is written.

    Raises:
        ValueError, TypeError, FileNotFoundError: a bad argument, Minari not installed, or a
            dataset ``dataset_id`` already there and not ``overwrite``.
    """
    positive_int(episodes, "--episodes")
    checks.integer(seed, "--seed", low=0)
    check_env_id(env_id, "--env")
    if not is_native(env_id):
        flat = [i for i in youbot_env.ENV_IDS if is_native(i)]
        raise ValueError(f"--env {env_id}: collect runs on the lanes of the batched engine of {flat}")
    meta = check_policy(spec, "--policy", trust_pickle)
    where = "--max-episode-steps" if meta is None else f"{spec}: model.json env_kwargs or --max-episode-steps"
    check_env_kwargs(env_id, {**(meta or {}).get("env_kwargs", {}), **env_kwargs}, where)
    check_dataset_id(dataset_id)
    writable_folder(out, "--out")
    if importlib.util.find_spec("minari") is None or importlib.util.find_spec("h5py") is None:
        raise ValueError("youbot collect needs minari: pip install 'youbot-env[minari]'")
    if not overwrite and (out is None or Path(out).is_dir()):
        _refuse_existing(dataset_id, out)


def _dataset_folder(dataset_id: str, out: Path | None) -> Path:
    """The folder of the dataset ``dataset_id`` in ``out`` (None: Minari's datasets folder)."""
    from minari.storage import get_dataset_path

    with _datasets_path(out):
        return get_dataset_path(dataset_id)


def _refuse_existing(dataset_id: str, out: Path | None) -> None:
    """ValueError if the dataset's folder is there (a complete dataset, or one a killed collect left)."""
    folder = _dataset_folder(dataset_id, out)
    if folder.exists():
        raise ValueError(
            f"--dataset-id {dataset_id}: a dataset of that id is already there ({folder}): "
            "--overwrite replaces it"
        )


def collect(
    spec: str,
    env_id: str,
    episodes: int,
    seed: int,
    dataset_id: str,
    out: Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
    overwrite: bool = False,
    trust_pickle: bool = False,
) -> Any:
    """Collect ``episodes`` episodes of a hand policy or a model zip into the Minari dataset ``dataset_id``.

    Under the datasets folder's lock for ``dataset_id`` (``run_folder.lock``) the dataset is written
    into a hidden staging folder and renamed into place when complete (replacing an old one only
    then), so a collect that fails or is killed leaves no dataset half-written, and the old one.

    ``spec``, ``env_id`` (an id with the batched engine's vector env), ``episodes``, ``seed``,
    ``env_kwargs`` and ``trust_pickle`` are as ``evaluate.evaluate``'s; ``dataset_id`` is
    ``NAMESPACE/NAME-vN``, ``out`` the datasets folder (``MINARI_DATASETS_PATH``; None: Minari's),
    ``overwrite`` replaces a dataset ``dataset_id`` that is already there (else refused).

    Returns:
        The ``minari.MinariDataset``.

    Raises:
        As ``check_collect``.
    """
    import minari

    env_kwargs = dict(env_kwargs or {})
    check_collect(spec, env_id, episodes, seed, dataset_id, out, env_kwargs, overwrite, trust_pickle)
    model, meta, kwargs = load_for_lanes(spec, env_id, episodes, env_kwargs, trust_pickle)
    env_spec = dataset_env_spec(env_id, kwargs)
    name = model.__name__ if meta is None else f"ResidualPI {meta['algo']} ({spec})"
    about = (
        f"youbot collect: {episodes} episodes of {name} on {env_id}; episode i was reset with seed "
        f"{seed} + i (its seed); actions are the env's normalised actions; infos: {', '.join(INFO_KEYS)}"
    )
    folder, root = _dataset_folder(dataset_id, out), _dataset_folder("", out)
    stem = dataset_id.replace("/", "--")
    staging = root / f".{stem}.staging"  # MINARI_DATASETS_PATH while writing; renamed into place
    with lock(root, f".{stem}.lock", f"--dataset-id {dataset_id} in {root}"):
        if not overwrite:
            _refuse_existing(dataset_id, out)  # under the lock: another collect may have written it
        shutil.rmtree(staging, ignore_errors=True)  # what a killed collect left
        try:
            with _datasets_path(staging), warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=_MINARI_NONE_WARNINGS, category=UserWarning)
                dataset = None
                for lo in range(0, episodes, BATCH_EPISODES):
                    n = min(BATCH_EPISODES, episodes - lo)
                    buffers = run_batched(model, meta, env_id, kwargs, n, seed + lo, run=record_lanes)
                    if dataset is None:
                        dataset = minari.create_dataset_from_buffers(
                            dataset_id,
                            buffers,
                            env=env_spec,
                            eval_env=env_spec,
                            algorithm_name=name,
                            description=about,
                        )
                    else:
                        dataset.update_dataset_from_buffer(buffers)
            shutil.rmtree(folder, ignore_errors=True)  # --overwrite: the old dataset goes only now
            _publish(staging, root, dataset_id)
        except WriteError:
            raise  # it names its own file already
        except OSError as exc:
            raise WriteError(exc.errno, exc.strerror or str(exc), str(folder)) from exc
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return read_dataset(dataset_id, out)


def _publish(staging: Path, root: Path, dataset_id: str) -> None:
    """Move the dataset written in ``staging`` into ``root`` (one rename), its namespaces' metadata first."""
    for meta in sorted(staging.rglob("namespace_metadata.json")):
        if not (root / meta.relative_to(staging)).exists():
            atomic_write_text(root / meta.relative_to(staging), meta.read_text(encoding="utf-8"))
    (root / dataset_id).parent.mkdir(parents=True, exist_ok=True)
    os.rename(staging / dataset_id, root / dataset_id)
    fsync_dir((root / dataset_id).parent)


def datasets_root(out: Path | None = None) -> Path:
    """Minari's datasets folder: ``out``, else ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    if out is not None:
        return Path(out)
    return Path(os.environ.get(DATASETS_PATH) or Path.home() / ".minari" / "datasets")


def check_hdf5(path: Path) -> None:
    """ValueError unless the HDF5 file ``path`` holds only its own data.

    Refused, links read without being followed: external and soft links, datasets with external
    storage (raw bytes of another file) and virtual datasets (views of other files).

    Raises:
        ValueError: one of those, naming the object; or a file HDF5 cannot open.
    """
    import h5py

    def walk(group: Any, seen: set[Any]) -> None:
        for name in group:
            link = group.get(name, getlink=True)
            where = f"{path}: {group.name.rstrip('/')}/{name}"
            if not isinstance(link, h5py.HardLink):
                raise ValueError(f"{where} is a {type(link).__name__}; a dataset must hold its own data")
            obj = group[name]
            if isinstance(obj, h5py.Group) and obj.id not in seen:
                seen.add(obj.id)
                walk(obj, seen)
            elif isinstance(obj, h5py.Dataset) and (obj.is_virtual or obj.external):
                kind = "a virtual dataset" if obj.is_virtual else "stored in another file"
                raise ValueError(f"{where} is {kind}; a dataset must hold its own data")

    try:
        with h5py.File(path, "r") as f:
            walk(f, set())
    except (OSError, KeyError, RuntimeError) as exc:
        raise ValueError(f"{path}: not a readable HDF5 file ({' '.join(str(exc).split())})") from None


def read_dataset(dataset_id: str, out: Path | None = None) -> Any:
    """The Minari dataset ``dataset_id`` of ``out`` (``datasets_root``), after checking its files.

    Its ``metadata.json`` must name the HDF5 format and the spaces (else Minari builds the env of
    the file's ``env_spec``, importing what it names); the HDF5 file must pass ``check_hdf5``.

    Raises:
        ValueError: a bad id, no such dataset, or a file that fails those checks.
    """
    from minari import MinariDataset

    folder = datasets_root(out) / check_dataset_id(dataset_id) / "data"
    path = folder / "metadata.json"
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise ValueError(f"--dataset-id {dataset_id}: no readable {path} ({exc})") from None
    if not isinstance(meta, dict) or meta.get("data_format") != "hdf5":
        raise ValueError(f"{path}: not the metadata of an HDF5 Minari dataset")
    if not all(isinstance(meta.get(k), str) for k in ("observation_space", "action_space")):
        raise ValueError(f"{path}: names no observation_space and action_space")
    check_hdf5(folder / "main_data.hdf5")
    try:
        return MinariDataset(folder)
    except (ValueError, KeyError, TypeError, AssertionError, OSError) as exc:
        raise ValueError(f"{folder}: not a Minari dataset ({' '.join(str(exc).split())})") from None


def dataset_env(dataset: Any) -> Any:
    """The env of a dataset's episodes, made from the registry, never from the file's spec.

    The spec's id must be a youbot id with the registry's entry point and its kwargs the env's own
    (``check_env_kwargs``), so nothing the file names is imported or called.

    Raises:
        ValueError: a spec without a youbot id, with another entry point or unknown arguments.
    """
    spec = dataset.env_spec
    env_id = getattr(spec, "id", None)
    check_env_id(env_id, "the dataset's env_spec id")
    if spec.entry_point != gym.spec(env_id).entry_point or spec.additional_wrappers:
        raise ValueError(f"the dataset's env_spec of {env_id} names another entry point or wrappers")
    kwargs = dict(spec.kwargs)
    check_env_kwargs(env_id, kwargs, "the dataset's env_spec kwargs")
    return gym.make(env_id, max_episode_steps=spec.max_episode_steps, **kwargs)

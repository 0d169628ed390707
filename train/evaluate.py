"""``youbot eval``'s evaluation: one loop over the arrays of a vector env, episode i with seed S + i.

``run_lanes`` runs one episode in every lane of a Gymnasium vector env and scores it from the
step's arrays, one forward pass of the policy for all lanes: a hand policy
(``agents.HAND_POLICIES``) or a trained residual model as ``agents.residual_vec.ResidualAgent``.

``evaluate`` runs the episodes as the N lanes of one batched engine (``run_batched``). Lane i of
that engine is the single env reset with seed S + i, so these are the episodes of a one-by-one
run; when CSVs or videos are recorded (the recording wrappers wrap one env), or the id has no
vector entry point, the same loop runs one episode at a time on a one-env ``SyncVectorEnv``.

Example:
    >>> doc, stats = evaluate("pi", "YoubotPickAndPlace-v0", 2, 1000)
    >>> doc["successes"], stats.length.shape
    (2, (2,))
"""

from __future__ import annotations

import importlib.util
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.cube import CubeEvent
from youbot_env.core.task import Task

from .config import ALGOS, check_base, positive_int
from .envs import check_env_id, is_native, make_env, make_lanes
from .model_files import residual_of
from .models import SIDECAR, load_predictor, model_sidecar, read_sidecar
from .stats import EpisodeStats, summarize

Array = NDArray[np.float64]


def grasp_error(obs: NDArray[Any]) -> Array:
    """(n,) distance of the seen cube centre from the grasp point of {e}, m, of (n, >= 86) observations."""
    from youbot_env.sim.engine import OBS_INDEX

    o = np.asarray(obs, dtype=np.float64)
    target = np.linalg.inv(Task().T_ce_grasp)[:3, 3]
    return np.linalg.norm(o[:, OBS_INDEX["cube_p"]] - target, axis=1)


class _Tally:
    """Running per-lane sums of an evaluation (lanes that ended are no longer counted)."""

    def __init__(self, xerr0: Array) -> None:
        n = xerr0.shape[0]
        err = np.linalg.norm(xerr0, axis=1)
        self.err_sum, self.err_max, self.count = err.copy(), err.copy(), np.ones(n)
        self.length = np.zeros(n, dtype=np.int64)
        self.ret = np.zeros(n)
        self.grasp = np.full(n, np.nan)
        self.success = np.zeros(n, dtype=bool)
        self.contacts = np.zeros(n, dtype=np.int64)
        self.closing = (int(CubeEvent.CAPTURED), int(CubeEvent.CLOSED_ON_NOTHING))

    def add(self, step: LaneStep) -> None:
        """Count a step of the live lanes (length, return, |X_err|, grasp error), record ended lanes."""
        live, reward, info = step.live, step.reward, step.info
        self.length += live
        self.count += live
        np.add(self.ret, reward, out=self.ret, where=live)
        err = np.linalg.norm(info["Xerr"], axis=1)
        np.add(self.err_sum, err, out=self.err_sum, where=live)
        np.maximum(self.err_max, err, out=self.err_max, where=live)
        event = info["cube_event"]
        closed = live & ((event == self.closing[0]) | (event == self.closing[1])) & np.isnan(self.grasp)
        if closed.any():
            self.grasp[closed] = grasp_error(_flat(step.obs)[closed])
        ended = live & (step.terminated | step.truncated)
        self.success[ended] = info["is_success"][ended]
        self.contacts[ended] = info["joint_limit_contacts_total"][ended]

    def stats(self) -> EpisodeStats:
        """The per-episode results, lane i first."""
        return EpisodeStats.of(
            success=self.success,
            length=self.length,
            mean_xerr=self.err_sum / self.count,
            max_xerr=self.err_max,
            grasp_error=self.grasp[np.isfinite(self.grasp)],
            joint_limit_contacts=self.contacts,
            ret=self.ret,
        )


def _flat(obs: Any) -> NDArray[Any]:
    """The flat observations of a batch (the goal env's ``"observation"`` entry)."""
    return obs["observation"] if isinstance(obs, dict) else obs


class LaneStep(NamedTuple):
    """One step of every lane (``lane_steps``); the arrays are valid until the next step."""

    live: NDArray[np.bool_]
    """(N,) the lanes in their episode on this step (a lane's step that ends it is live)."""
    action: NDArray[Any]
    """(N, d) the actions sent (zero for finished lanes with ``live_only``)."""
    obs: Any
    reward: Array
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    info: dict[str, Any]


def lane_steps(
    envs: Any, policy: Any, obs: Any, deterministic: bool = True, live_only: bool = False
) -> Iterator[LaneStep]:
    """Step ``envs`` from its reset observations ``obs`` until every lane has ended one episode.

    Finished lanes are reset on the next step (``NEXT_STEP``) and step on with ``live`` False.
    Arguments as ``run_lanes``.
    """
    live = np.ones(envs.num_envs, dtype=bool)
    start, ended = live.copy(), ~live
    action = np.zeros(envs.action_space.shape) if live_only else None
    while live.any():
        if live_only:
            rows = np.flatnonzero(live)
            action[rows] = policy.predict(_rows(obs, rows), None, start[rows], deterministic)[0]
        else:
            action, _ = policy.predict(obs, None, start, deterministic)
        obs, reward, terminated, truncated, info = envs.step(action)
        start = ended  # the lanes that ended on the previous step were reset by this one
        ended = terminated | truncated
        yield LaneStep(live.copy(), action, obs, reward, terminated, truncated, info)
        live &= ~ended


def run_lanes(
    envs: Any, policy: Any, seed: int, deterministic: bool = True, live_only: bool = False
) -> EpisodeStats:
    """One episode in every lane of ``envs``, lane i reset with seed ``seed + i``.

    The steps are those of ``lane_steps``, scored from ``info``'s ``is_success``,
    ``joint_limit_contacts_total``, ``Xerr`` (N, 6; its 2-norm, mean over the reset state and every
    step) and ``cube_event`` (the grasp error of the step where the gripper closed).

    Args:
        envs: a Gymnasium vector env of youbot envs with ``NEXT_STEP`` autoreset (the native
            ``YoubotPickAndPlaceVectorEnv`` or a ``SyncVectorEnv``).
        policy: has ``predict(observation, state, episode_start, deterministic)`` on (N, D)
            batches; ``episode_start`` marks the lanes whose observation starts an episode.
        seed: seed of lane 0.
        deterministic: passed to ``predict``.
        live_only: ask ``predict`` for the running lanes only (finished lanes get zero actions):
            for a policy whose action of a row depends on that row alone (``FeedforwardPIPolicy``).

    Returns:
        The ``EpisodeStats`` of the N episodes, lane order.
    """
    obs, info = envs.reset(seed=seed)
    tally = _Tally(np.asarray(info["Xerr"], dtype=np.float64))
    for step in lane_steps(envs, policy, obs, deterministic, live_only):
        tally.add(step)
    return tally.stats()


def _rows(obs: Any, rows: NDArray[np.int64]) -> Any:
    """The observations of lanes ``rows`` (each entry of the goal env's dict)."""
    return {k: v[rows] for k, v in obs.items()} if isinstance(obs, dict) else obs[rows]


def agent_of(model: Any, meta: dict[str, Any] | None, engine: Any) -> Any:
    """The policy of the engine's lanes: a hand policy's class built on it, or a model's ``ResidualAgent``."""
    if meta is None:
        return model(engine)
    from agents.residual_vec import ResidualAgent

    r = residual_of(meta or {})
    return ResidualAgent(model, engine, r["residual_scale"], r["space"], r["task_features"], r["base"])


def run_batched(
    model: Any,
    meta: dict[str, Any] | None,
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    seed: int,
    run: Callable[..., Any] = run_lanes,
) -> Any:
    """``run(envs, policy, seed, live_only=...)`` on ``episodes`` lanes of one batched engine.

    ``run`` is ``run_lanes`` or one with its arguments (``collect.record_lanes``); the rest as
    ``run_episodes``.
    """
    envs = make_lanes(env_id, env_kwargs, episodes)
    try:
        from agents import FeedforwardPIPolicy

        policy = agent_of(model, meta, envs.unwrapped.engine)
        return run(envs, policy, seed, live_only=model is FeedforwardPIPolicy)  # PI acts row by row
    finally:
        envs.close()


def run_episodes(
    model: Any,
    meta: dict[str, Any] | None,
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    seed: int,
    record_dir: Path | None = None,
    video_dir: Path | None = None,
    batched: bool = True,
) -> EpisodeStats:
    """``run_batched`` when the id has a vector entry point and nothing is recorded, else one by one.

    Arguments as ``evaluate``'s; ``model`` and ``meta`` as ``load_for_lanes`` returns them (an SB3
    model or a hand policy's class; its sidecar, None for a hand policy), ``env_kwargs`` all of them.
    """
    if batched and record_dir is None and video_dir is None and is_native(env_id):
        return run_batched(model, meta, env_id, env_kwargs, episodes, seed)

    def build() -> Any:
        env = make_env(env_id, env_kwargs, None, "rgb_array" if video_dir else None, record_dir)
        if video_dir is None:
            return env
        if importlib.util.find_spec("moviepy") is None:
            raise ValueError("--video needs moviepy: pip install 'youbot-env[video]'")
        n = min(3, episodes)
        return RecordVideo(env, str(video_dir), episode_trigger=lambda e: e < n, disable_logger=True)

    envs = gym.vector.SyncVectorEnv([build])  # one by one, through the recording wrappers
    try:
        policy = agent_of(model, meta, envs.envs[0].unwrapped.engine)
        return EpisodeStats.concatenate([run_lanes(envs, policy, seed + i) for i in range(episodes)])
    finally:
        envs.close()


MODEL_ENTRIES: frozenset[str] = frozenset({"data", "policy.pth"})
"""Entries every SB3 model zip holds (its settings and the policy's weights)."""


def check_policy(spec: Any, flag: str = "policy", trust_pickle: bool = False) -> dict[str, Any] | None:
    """Check that ``spec`` names a hand policy or is a model zip of ``youbot train``, without loading it.

    A model is an SB3 zip (``MODEL_ENTRIES``) with a ``model.json`` sidecar naming a known algo, a
    mapping of env kwargs and valid ``ResidualPI`` arguments (without one: ``models.model_sidecar``).

    Args:
        spec: a name of ``agents.HAND_POLICIES`` (``"pi"``, ``"camera"``) or the model zip's path.
        flag: the argument's name in the messages (``--policy`` on the command line).
        trust_pickle: accept a zip without a sidecar (``models.model_sidecar``).

    Returns:
        The model's sidecar; None for a hand policy.

    Raises:
        TypeError: ``spec`` is not a string.
        FileNotFoundError: no such file.
        ValueError: a folder, not a zip, a zip that is not an SB3 model, no sidecar or a bad one.
    """
    from agents import HAND_POLICIES

    names = ", ".join(map(repr, HAND_POLICIES))
    if not isinstance(spec, str):
        raise TypeError(
            f"{flag} must be {names} or the path of a model zip, got {spec!r} ({type(spec).__name__})"
        )
    if spec in HAND_POLICIES:
        return None
    path = Path(spec)
    if path.is_dir():
        raise ValueError(
            f"{flag} must be {names} or a model zip written by youbot train, got the folder {spec!r}"
        )
    if path.is_file() and not _is_model_zip(path):
        raise ValueError(
            f"{flag} {spec}: not a model zip written by youbot train (no SB3 {sorted(MODEL_ENTRIES)})"
        )
    try:
        meta = read_sidecar(path)
    except ValueError as exc:  # read_sidecar's "not JSON, or not a mapping"
        raise ValueError(f"{flag} {spec}: its {SIDECAR} is not a JSON mapping ({exc})") from None
    except FileNotFoundError:
        if not path.is_file():
            raise
        try:  # a zip youbot train did not write: refused, unless trust_pickle
            meta = model_sidecar(spec, trust_pickle)[1]
        except ValueError as exc:
            raise ValueError(f"{flag} {exc}") from None
    _check_sidecar(meta, f"{flag} {spec}: {SIDECAR}")
    return meta


def _is_model_zip(path: Path) -> bool:
    """True when ``path`` is a zip file holding the ``MODEL_ENTRIES`` of an SB3 model."""
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as z:
        return set(z.namelist()) >= MODEL_ENTRIES


def _check_sidecar(meta: dict[str, Any], where: str) -> None:
    """ValueError naming ``where`` unless the sidecar's algo, env kwargs and residual arguments are valid."""
    from agents.residual import check_residual_args

    if meta.get("algo") not in ALGOS:
        raise ValueError(f"{where} names algo {meta.get('algo')!r}, expected one of {ALGOS}")
    if not isinstance(meta.get("env_kwargs", {}), dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping, got {meta['env_kwargs']!r}")
    try:
        r = residual_of(meta)
    except (KeyError, TypeError, ValueError) as exc:
        what = f"{exc.args[0]!r} is missing" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{where} must give residual_scale (a number) and space: {what}") from None
    try:  # the space's own check: the env's control mode is checked when the env is built
        check_residual_args(r["residual_scale"], r["space"], r["space"], r["reward"])
        checks.boolean(r["task_features"], "task_features")
        check_base(r["base"], r["space"], "base")
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_for_lanes(
    spec: str,
    env_id: str,
    episodes: int,
    env_kwargs: dict[str, Any] | None = None,
    trust_pickle: bool = False,
) -> tuple[Any, dict[str, Any] | None, dict[str, Any]]:
    """(model or hand policy class, sidecar, the sidecar's env kwargs under ``env_kwargs``), checked.

    The model is ``models.load_predictor``'s.

    Raises:
        ValueError, FileNotFoundError: as ``evaluate``.
    """
    positive_int(episodes, "episodes")
    check_env_id(env_id)
    from agents import HAND_POLICIES

    check_policy(spec, trust_pickle=trust_pickle)
    if spec in HAND_POLICIES:
        return HAND_POLICIES[spec], None, dict(env_kwargs or {})
    model, meta = load_predictor(spec, trust_pickle)
    return model, meta, {**(meta or {}).get("env_kwargs", {}), **(env_kwargs or {})}


def evaluate(
    spec: str,
    env_id: str,
    episodes: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    record_dir: Path | None = None,
    video_dir: Path | None = None,
    batched: bool = True,
    trust_pickle: bool = False,
) -> tuple[dict[str, Any], EpisodeStats]:
    """Evaluate a hand policy or a model zip on ``env_id``: (``summarize`` document, per-episode stats).

    Args:
        spec: ``"pi"``, ``"camera"`` or the path of a model zip written by ``youbot train`` (its
            ``model.json`` names the env kwargs and residual settings).
        env_id: a Gymnasium id of this package (or ``"module:id"``).
        env_kwargs: env arguments over the model's (e.g. ``max_episode_steps``).
        episodes: number of episodes, >= 1; episode i has seed ``seed + i``.
        seed: seed of episode 0.
        record_dir: write each episode's CSVs here (one by one).
        video_dir: record MP4s of the first three episodes here (one by one).
        batched: False runs one by one even without recording (the same episodes).
        trust_pickle: load the model with SB3's own ``load``, which runs code from the file.

    Raises:
        ValueError: fewer than one episode, an env id that is not a youbot env's, or a policy
            file that is not a model of ``youbot train`` (``check_policy``; one without a sidecar
            unless ``trust_pickle``).
        FileNotFoundError: a missing model zip.
    """
    model, meta, kwargs = load_for_lanes(spec, env_id, episodes, env_kwargs, trust_pickle)
    stats = run_episodes(model, meta, env_id, kwargs, episodes, seed, record_dir, video_dir, batched)
    return summarize(stats, spec, env_id, seed), stats

"""``youbot train`` (residual SAC / PPO / TD3 on the PI controller) and ``youbot eval``.

``youbot train --algo sac --env YoubotPickAndPlacePerturbed-v0 --seed 0 --out DIR`` writes into DIR:

- ``args.json``: every argument, the seed, the run name ``{env_id}__residual_{algo}__{seed}__{time}``
  and the resolved hyperparameters;
- ``model.json``: the sidecar ``youbot eval`` reads to rebuild the env of a saved model
  (algo, wrapper, residual_scale, space, env id and kwargs);
- TensorBoard event files (``DIR/<run name>_1``), with ``eval/success_rate``;
- ``checkpoint/model.zip`` (+ ``checkpoint/replay_buffer.pkl`` for SAC and TD3) every
  ``checkpoint_freq`` env steps, each written to a temporary file and renamed over the old one;
- ``best_model.zip`` (best ``eval/success_rate``, then lowest tracking error) and ``model.zip``.

``--resume`` loads ``DIR/checkpoint`` and trains on to the same ``n_timesteps`` with
``reset_num_timesteps=False``, so the step count (and the TensorBoard curve) continues.

``youbot eval --policy {pi,PATH.zip}`` scores the PI controller or a learned residual agent with
one loop (episode i uses seed S + i) and prints and writes the statistics (``EVAL_KEYS``);
``youbot eval --compare pi A.zip B.zip --out FILE.png`` plots them side by side.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

ALGOS: tuple[str, ...] = ("sac", "ppo", "td3")
"""The SB3 algorithms ``youbot train`` offers; each has ``train/<algo>.yml``."""
OFF_POLICY: frozenset[str] = frozenset({"sac", "td3"})
EXTRA_KEYS: frozenset[str] = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "residual_scale",
        "actor_init_scale",
        "init_log_std",
        "action_noise_sigma",
        "eval_freq",
        "eval_episodes",
        "checkpoint_freq",
        "env_kwargs",
        "residual_reward",
        "task_weight",
        "actor_warmup",
        "residual_space",
    }
)
"""Hyperparameter keys that are not SB3 constructor arguments."""
EVAL_KEYS: tuple[str, ...] = (
    "policy",
    "env_id",
    "episodes",
    "seed",
    "successes",
    "success_rate",
    "success_ci95",
    "mean_tracking_error",
    "max_tracking_error",
    "mean_grasp_error",
    "joint_limit_contacts",
    "joint_limit_contacts_per_1k_steps",
    "mean_episode_length",
    "mean_return",
)
"""Keys of the ``youbot eval --json`` document."""
EVAL_SEED_BASE: int = 1_000_000
"""Seeds of the evaluation episodes during training: EVAL_SEED_BASE + k, held out from training."""
SIDECAR = "model.json"
_Z95 = 1.959963984540054  # the 97.5 % quantile of the standard normal


def _require_rl(torch_threads: int | None = None) -> None:
    for mod in ("stable_baselines3", "torch"):
        if importlib.util.find_spec(mod) is None:
            raise ImportError(f"{mod} is not installed: pip install 'youbot-env[rl]'")
    if torch_threads is not None:
        import torch

        # One intra-op thread: with small MLPs and a shared 2-core CPU, torch's second thread
        # spin-waits against the env (measured: 118 SAC steps/s with 1 thread, 8 with 2).
        torch.set_num_threads(_positive_int(torch_threads, "--torch-threads"))


# --- statistics ---------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a success probability (95 % by default).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with p = successes / n.

    Args:
        successes: number of successes, 0 <= successes <= n.
        n: number of trials, > 0.
        z: normal quantile.

    Returns:
        (low, high) in [0, 1].

    Example:
        >>> tuple(round(v, 4) for v in wilson_interval(45, 50))
        (0.7864, 0.9565)
    """
    if n <= 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n > 0, got successes={successes}, n={n}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # The bounds at p = 0 and p = 1 are exactly 0 and 1; the formula rounds them by an ulp.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


# --- envs and policies ----------------------------------------------------------------------


def check_env_id(env_id: str) -> None:
    """Raise ``ValueError`` naming ``env_id`` and the youbot ids if Gymnasium does not know it."""
    import gymnasium as gym

    import youbot_env

    module, _, name = env_id.rpartition(":")
    try:
        if module:  # gym.make's "module:id" form imports the module first
            importlib.import_module(module)
        gym.spec(name)
    except (gym.error.Error, ImportError) as exc:
        raise ValueError(
            f"unknown env id {env_id!r} ({exc}); youbot ids: {', '.join(youbot_env.ENV_IDS)}"
        ) from None


def make_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    residual: dict[str, Any] | None,
    render_mode: str | None = None,
    record_dir: Path | None = None,
) -> Any:
    """The env of a policy: ``gym.make`` (+ ``RecordRollout``) (+ ``ResidualPI`` when ``residual``)."""
    import gymnasium as gym

    from youbot_env.envs.wrappers import RecordRollout

    check_env_id(env_id)
    kwargs = dict(env_kwargs)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    env = gym.make(env_id, **kwargs)
    if record_dir is not None:
        env = RecordRollout(env, record_dir)
    if residual is not None:
        from agents.residual import ResidualPI

        env = ResidualPI(
            env,
            residual_scale=residual["residual_scale"],
            space=residual["space"],
            reward=residual.get("reward", "env"),
            task_weight=residual.get("task_weight"),
        )
    return env


def make_vec_env(env_id: str, env_kwargs: dict[str, Any], residual: dict[str, Any] | None, n: int) -> Any:
    """N envs of one batched engine: ``YoubotSB3VecEnv`` (+ ``ResidualVecEnv`` when ``residual``)."""
    check_env_id(env_id)
    name = env_id.rpartition(":")[2]
    if residual is None:
        from youbot_env.envs.sb3 import YoubotSB3VecEnv

        return YoubotSB3VecEnv(n, name, **env_kwargs)
    from agents.residual_vec import ResidualVecEnv

    return ResidualVecEnv(
        n,
        name,
        residual_scale=residual["residual_scale"],
        space=residual["space"],
        reward=residual.get("reward", "env"),
        task_weight=residual.get("task_weight"),
        **env_kwargs,
    )


def read_sidecar(model_path: Path) -> dict[str, Any]:
    """The ``model.json`` of a saved model: next to the zip, or one folder up (checkpoints)."""
    if not model_path.is_file():
        raise FileNotFoundError(f"no such model file: {model_path}")
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / SIDECAR).is_file():
            return dict(json.loads((folder / SIDECAR).read_text()))
    raise FileNotFoundError(f"no {SIDECAR} next to {model_path} (written by youbot train)")


def load_policy(spec: str, env: Any = None) -> tuple[Any, dict[str, Any] | None]:
    """(policy with ``predict``, sidecar or None) for ``"pi"`` or a model zip written by ``youbot train``."""
    if spec == "pi":
        return None, None
    _require_rl()
    path = Path(spec)
    meta = read_sidecar(path)
    algo = meta.get("algo")
    if algo not in ALGOS:
        raise ValueError(f"{path}: {SIDECAR} names algo {algo!r}, expected one of {ALGOS}")
    return _algo_class(algo).load(str(path), device="cpu"), meta


def _algo_class(algo: str) -> Any:
    import stable_baselines3 as sb3

    return {"sac": sb3.SAC, "ppo": sb3.PPO, "td3": sb3.TD3}[algo]


# --- evaluation ---------------------------------------------------------------------------


@dataclass
class EpisodeStats:
    """Per-episode results of an evaluation, one entry per episode."""

    success: list[bool] = field(default_factory=list)
    length: list[int] = field(default_factory=list)
    mean_xerr: list[float] = field(default_factory=list)
    max_xerr: list[float] = field(default_factory=list)
    grasp_error: list[float] = field(default_factory=list)
    joint_limit_contacts: list[int] = field(default_factory=list)
    ret: list[float] = field(default_factory=list)


def run_episodes(env: Any, policy: Any, episodes: int, seed: int, deterministic: bool = True) -> EpisodeStats:
    """Roll out ``policy.predict`` (SB3 ``PolicyPredictor``) for ``episodes`` episodes, seeds seed + i.

    The tracking error of a step is ``|info["Xerr"]|`` (the 6-vector's 2-norm); the grasp error
    is ``grasp_error`` of the observation of the step where the gripper closed.
    """
    from youbot_env.core.cube import CubeEvent

    closing = (int(CubeEvent.CAPTURED), int(CubeEvent.CLOSED_ON_NOTHING))
    stats = EpisodeStats()
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        errs = [float(np.linalg.norm(info["Xerr"]))]
        done, n, ret, grasp = False, 0, 0.0, None
        while not done:
            action, _ = policy.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            n += 1
            ret += float(reward)
            errs.append(float(np.linalg.norm(info["Xerr"])))
            if grasp is None and int(info.get("cube_event", 0)) in closing:
                grasp = float(grasp_error(np.asarray(obs)[None])[0])
        stats.success.append(bool(info.get("is_success", False)))
        stats.length.append(n)
        stats.mean_xerr.append(float(np.mean(errs)))
        stats.max_xerr.append(float(np.max(errs)))
        if grasp is not None:
            stats.grasp_error.append(grasp)
        stats.joint_limit_contacts.append(int(info.get("joint_limit_contacts_total", 0)))
        stats.ret.append(ret)
    return stats


def grasp_error(obs: NDArray[Any]) -> NDArray[np.float64]:
    """(n,) distance of the seen cube centre from the grasp point of {e}, m, of (n, >= 86) observations."""
    from youbot_env.core.task import Task
    from youbot_env.sim.engine import OBS_INDEX

    o = np.asarray(obs, dtype=np.float64)
    target = np.linalg.inv(Task().T_ce_grasp)[:3, 3]
    return np.linalg.norm(o[:, OBS_INDEX["cube_p"]] - target, axis=1)


def run_episodes_vec(
    venv: Any, policy: Any, episodes: int, seed: int, deterministic: bool = True
) -> EpisodeStats:
    """``run_episodes`` on the lanes of one batched SB3 ``VecEnv``: episode i is lane i, seed seed + i.

    Every lane runs one episode (lanes that finish keep stepping until all have; their later
    steps are ignored). Lane i is the single env reset with seed + i (the engine's lanes are
    independent), so the episodes are those of ``run_episodes``; a learned policy's batched
    forward pass may round differently from its one-by-one passes.

    Args:
        venv: ``YoubotSB3VecEnv`` or ``ResidualVecEnv`` with ``num_envs == episodes``.
        policy: has SB3's ``predict(obs, deterministic=...)`` on (N, D) batches.
        episodes: number of episodes (= lanes).
        seed: seed of lane 0.
        deterministic: passed to ``predict``.
    """
    from youbot_env.core.cube import CubeEvent

    n = venv.num_envs
    if n != episodes:
        raise ValueError(f"run_episodes_vec needs num_envs == episodes, got {n} and {episodes}")
    venv.seed(seed)
    obs = venv.reset()
    err0 = np.array([np.linalg.norm(i["Xerr"]) for i in venv.reset_infos])
    err_sum, err_max, count = err0.copy(), err0.copy(), np.ones(n)
    done = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)
    contacts = np.zeros(n, dtype=np.int64)
    ret = np.zeros(n)
    grasp = np.full(n, np.nan)
    closing = (int(CubeEvent.CAPTURED), int(CubeEvent.CLOSED_ON_NOTHING))
    while not done.all():
        action, _ = policy.predict(obs, deterministic=deterministic)
        obs, reward, dones, infos = venv.step(action)
        live = ~done
        length += live
        ret += np.where(live, reward, 0.0)
        err = np.array([np.linalg.norm(i["Xerr"]) for i in infos])
        err_sum += np.where(live, err, 0.0)
        err_max = np.where(live, np.maximum(err_max, err), err_max)
        count += live
        for i in np.flatnonzero(live):
            info = infos[i]
            if np.isnan(grasp[i]) and int(info["cube_event"]) in closing:
                seen = info["terminal_observation"] if dones[i] else obs[i]
                grasp[i] = grasp_error(np.asarray(seen)[None])[0]
            if dones[i]:
                success[i] = bool(info.get("is_success", False))
                contacts[i] = int(info.get("joint_limit_contacts_total", 0))
        done |= dones
    stats = EpisodeStats()
    stats.success = success.tolist()
    stats.length = length.tolist()
    stats.mean_xerr = (err_sum / count).tolist()
    stats.max_xerr = err_max.tolist()
    stats.grasp_error = [float(g) for g in grasp if np.isfinite(g)]
    stats.joint_limit_contacts = contacts.tolist()
    stats.ret = ret.tolist()
    return stats


def summarize(stats: EpisodeStats, policy: str, env_id: str, seed: int) -> dict[str, Any]:
    """The ``EVAL_KEYS`` document of an evaluation."""
    n = len(stats.success)
    k = int(sum(stats.success))
    low, high = wilson_interval(k, n)
    return {
        "policy": policy,
        "env_id": env_id,
        "episodes": n,
        "seed": seed,
        "successes": k,
        "success_rate": k / n,
        "success_ci95": [low, high],
        "mean_tracking_error": float(np.mean(stats.mean_xerr)),
        "max_tracking_error": float(np.max(stats.max_xerr)),
        "mean_grasp_error": float(np.mean(stats.grasp_error)) if stats.grasp_error else None,
        "joint_limit_contacts": int(sum(stats.joint_limit_contacts)),
        # A policy whose grasps fail ends its episodes early (closing on nothing terminates), so
        # it has fewer steps in which to touch a limit: the rate is the fair comparison.
        "joint_limit_contacts_per_1k_steps": 1000.0
        * sum(stats.joint_limit_contacts)
        / max(sum(stats.length), 1),
        "mean_episode_length": float(np.mean(stats.length)),
        "mean_return": float(np.mean(stats.ret)),
    }


def evaluate(
    spec: str,
    env_id: str,
    episodes: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    record_dir: Path | None = None,
    video_dir: Path | None = None,
    batched: bool = True,
) -> tuple[dict[str, Any], EpisodeStats]:
    """Evaluate ``"pi"`` or a model zip on ``env_id``: (summary document, per-episode stats).

    The episodes run as the lanes of one batched engine (``run_episodes_vec``) unless
    ``batched`` is False, CSVs or videos are recorded, or the id has no native vector env;
    then one by one (``run_episodes``). Both score the same episodes.
    """
    from agents import FeedforwardPIPolicy

    check_env_id(env_id)
    model, meta = load_policy(spec)
    kwargs = dict(meta.get("env_kwargs", {})) if meta else {}
    kwargs.update(env_kwargs or {})
    residual = None if meta is None else residual_of(meta)
    if batched and record_dir is None and video_dir is None and _native(env_id):
        env, run = make_vec_env(env_id, kwargs, residual, episodes), run_episodes_vec
    else:
        env = make_env(env_id, kwargs, residual, "rgb_array" if video_dir else None, record_dir)
        if video_dir is not None:
            env = _record_video(env, video_dir, episodes)
        run = run_episodes
    try:
        policy = FeedforwardPIPolicy(env) if model is None else model
        stats = run(env, policy, episodes, seed)
    finally:
        env.close()
    return summarize(stats, spec, env_id, seed), stats


def residual_of(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``ResidualPI`` arguments a model's sidecar names (``reward`` "env" for older sidecars)."""
    return {
        "residual_scale": float(meta["residual_scale"]),
        "space": str(meta["space"]),
        "reward": str(meta.get("reward", "env")),
        "task_weight": meta.get("task_weight"),
    }


def _native(env_id: str) -> bool:
    """True when ``env_id`` has the native batched env (``vector_entry_point``)."""
    import gymnasium as gym

    return gym.spec(env_id.rpartition(":")[2]).vector_entry_point is not None


def _record_video(env: Any, directory: Path, episodes: int) -> Any:
    if importlib.util.find_spec("moviepy") is None:
        raise ValueError("--video needs moviepy: pip install 'youbot-env[video]'")
    from gymnasium.wrappers import RecordVideo

    n = min(3, episodes)
    return RecordVideo(env, str(directory), episode_trigger=lambda e: e < n, disable_logger=True)


def policy_label(policy: str) -> str:
    """A short name of an evaluated policy: ``"pi"``, or the model zip with its folder."""
    if policy == "pi":
        return policy
    path = Path(policy)
    return f"{path.parent.name}/{path.name}" if path.parent.name else path.name


def format_table(docs: list[dict[str, Any]]) -> str:
    """A text table of evaluation documents, one row per policy."""
    head = f"{'policy':<28} {'success':>9} {'95% CI':>15} {'mean|Xerr|':>11} {'max|Xerr|':>10} "
    head += f"{'jl contacts':>11} {'/1k steps':>9} {'length':>8}"
    lines = [head, "-" * len(head)]
    for d in docs:
        lo, hi = d["success_ci95"]
        lines.append(
            f"{policy_label(d['policy']):<28} "
            f"{d['successes']:>4}/{d['episodes']:<4} {f'[{lo:.3f}, {hi:.3f}]':>15} "
            f"{d['mean_tracking_error']:>11.4f} {d['max_tracking_error']:>10.4f} "
            f"{d['joint_limit_contacts']:>11} {d['joint_limit_contacts_per_1k_steps']:>9.3f} "
            f"{d['mean_episode_length']:>8.1f}"
        )
    return "\n".join(lines)


def plot_compare(path: Path, docs: list[dict[str, Any]], stats: list[EpisodeStats]) -> Path:
    """Success rates with Wilson 95 % intervals, and per-episode mean |X_err| distributions, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [policy_label(d["policy"]).replace("/", "/\n") for d in docs]  # two lines: no overlap
    rates = np.array([d["success_rate"] for d in docs])
    ci = np.array([d["success_ci95"] for d in docs])
    x = np.arange(len(docs))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(4 + 2 * len(docs), 4.5))
    ax1.bar(x, rates, yerr=np.abs(ci.T - rates), capsize=6, color="tab:blue")
    ax1.set(xticks=x, xticklabels=labels, ylim=(0, 1.05), ylabel="success rate (95 % Wilson CI)")
    ax1.set_title(f"{docs[0]['env_id']}, {docs[0]['episodes']} episodes")
    ax2.boxplot([s.mean_xerr for s in stats])
    ax2.set_xticks(x + 1, labels)
    ax2.set(ylabel="episode mean |X_err|", title="tracking error")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix or '.png'}")
    fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _write_json(path: Path, doc: Any) -> None:
    from youbot_env.capstone.report import atomic_write_text

    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")


def _positive_int(value: Any, name: str) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _eval_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}


def cmd_eval(args: argparse.Namespace) -> int:
    """``youbot eval``: score one policy (``--policy``) or compare several (``--compare``)."""
    episodes = _positive_int(args.episodes, "--episodes")
    if any(spec != "pi" for spec in [args.policy, *(args.compare or [])] if spec):
        _require_rl(torch_threads=1)  # see _require_rl
    kw = _eval_kwargs(args)
    if args.compare:
        if args.out is None:
            raise ValueError("--compare needs --out FILE.png")
        results = [evaluate(spec, args.env, episodes, args.seed, kw) for spec in args.compare]
        docs, stats = [r[0] for r in results], [r[1] for r in results]
        print(format_table(docs))
        plot_compare(args.out, docs, stats)
        if args.json:
            _write_json(args.json, docs)
        print(f"wrote {args.out}")
        return 0
    if args.policy is None:
        raise ValueError("give --policy {pi,PATH.zip} or --compare POLICY [POLICY ...]")
    doc, _ = evaluate(args.policy, args.env, episodes, args.seed, kw, args.export_csv, args.video)
    print(format_table([doc]))
    if args.json:
        _write_json(args.json, doc)
    return 0


# --- training -----------------------------------------------------------------------------


def load_hyperparams(algo: str, env_id: str, config: Path | None) -> dict[str, Any]:
    """``train/<algo>.yml``'s ``default`` mapping, then its ``env_id`` mapping, then ``config``'s.

    ``config`` is either a flat mapping of hyperparameters or a table laid out like
    ``train/<algo>.yml`` (top-level ``default`` and/or env-id keys, RL Zoo style), of which its
    ``default`` and then its ``env_id`` mappings are merged in; nested mappings (``policy_kwargs``,
    ``env_kwargs``) merge key by key.
    """
    import yaml

    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGOS}")
    table = yaml.safe_load((Path(__file__).with_name(f"{algo}.yml")).read_text()) or {}
    hp = _merge(dict(table.get("default", {})), table.get(env_id, {}))
    if config is not None:
        if not config.is_file():
            raise FileNotFoundError(f"--config: no such file: {config}")
        extra = yaml.safe_load(config.read_text()) or {}
        if not isinstance(extra, dict):
            raise ValueError(f"--config {config}: expected a mapping of hyperparameters")
        if _is_table(extra):
            extra = _merge(dict(extra.get("default") or {}), extra.get(env_id) or {})
        hp = _merge(hp, extra)
    return hp


def _is_table(doc: dict[str, Any]) -> bool:
    """A hyperparameter file laid out per env id (``default`` or ``Name-vN`` keys holding mappings)."""
    return any(
        isinstance(v, dict) and (k == "default" or re.fullmatch(r"[\w.:/]+-v\d+", str(k)) is not None)
        for k, v in doc.items()
    )


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _apply_flags(hp: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    hp = dict(hp)
    for flag, key in (
        ("timesteps", "n_timesteps"),
        ("n_envs", "n_envs"),
        ("eval_freq", "eval_freq"),
        ("eval_episodes", "eval_episodes"),
        ("checkpoint_freq", "checkpoint_freq"),
        ("residual_scale", "residual_scale"),
    ):
        value = getattr(args, flag)
        if value is not None:
            hp[key] = value
    for key in ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        hp[key] = _positive_int(hp.get(key, 1), key)
    return hp


def _shrink_actor(model: Any, algo: str, scale: float, init_log_std: float | None) -> None:
    """Scale the actor's output layer by ``scale`` (and set SAC's log-std bias): residual ~0 at start."""
    import torch as th

    with th.no_grad():
        if algo == "sac":
            model.actor.mu.weight.mul_(scale)
            model.actor.mu.bias.zero_()
            if init_log_std is not None:
                model.actor.log_std.weight.mul_(scale)
                model.actor.log_std.bias.fill_(init_log_std)
        elif algo == "td3":
            last = [m for m in model.actor.mu if isinstance(m, th.nn.Linear)][-1]
            last.weight.mul_(scale)
            last.bias.zero_()
            model.actor_target.load_state_dict(model.actor.state_dict())
        else:
            model.policy.action_net.weight.mul_(scale)
            model.policy.action_net.bias.zero_()


def _freeze_actor(model: Any, algo: str, frozen: bool) -> None:
    """Stop (or restart) the actor's updates: the critic warms up on the near-PI actor first.

    With ``requires_grad`` off the actor loss still back-propagates into the critic, but SB3
    zeroes the critic's gradients before each critic step, so only the critic learns.
    """
    actor = model.policy.action_net if algo == "ppo" else model.actor
    for p in actor.parameters():
        p.requires_grad_(not frozen)


def _atomic_save(model: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.stem}.tmp.zip")
    model.save(str(tmp))
    os.replace(tmp, path)


class _TrainCallbacks:
    """Factory of the SB3 callback (built lazily: SB3 is an optional dependency)."""

    @staticmethod
    def build(out: Path, algo: str, hp: dict[str, Any], eval_env: Any, seed_base: int) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class EvalAndCheckpoint(BaseCallback):
            """Evaluate every ``eval_freq`` env steps (``eval/success_rate``); checkpoint too."""

            def __init__(self) -> None:
                super().__init__()
                self.next_eval = 0
                self.next_ckpt = 0
                self.best: tuple[float, float] | None = None

            def _on_training_start(self) -> None:
                n = self.num_timesteps
                self.warmup = int(hp.get("actor_warmup", 0))
                if n < self.warmup:
                    _freeze_actor(self.model, algo, True)
                self.next_eval = (n // hp["eval_freq"] + 1) * hp["eval_freq"]
                self.next_ckpt = (n // hp["checkpoint_freq"] + 1) * hp["checkpoint_freq"]

            def _on_step(self) -> bool:
                if self.warmup and self.num_timesteps >= self.warmup:
                    _freeze_actor(self.model, algo, False)
                    self.warmup = 0
                if self.num_timesteps >= self.next_eval:
                    self.next_eval += hp["eval_freq"]
                    self.evaluate()
                if self.num_timesteps >= self.next_ckpt:
                    self.next_ckpt += hp["checkpoint_freq"]
                    save_checkpoint(self.model, out, algo)
                return True

            def evaluate(self) -> None:
                stats = eval_env.run(self.model, hp["eval_episodes"], seed_base)
                doc = summarize(stats, "training", "", seed_base)
                self.logger.record("eval/success_rate", doc["success_rate"])
                self.logger.record("eval/mean_tracking_error", doc["mean_tracking_error"])
                self.logger.record("eval/mean_return", doc["mean_return"])
                self.logger.record("eval/mean_ep_length", doc["mean_episode_length"])
                self.logger.dump(self.num_timesteps)
                key = (doc["success_rate"], -doc["mean_tracking_error"])
                if self.best is None or key > self.best:
                    self.best = key
                    _atomic_save(self.model, out / "best_model.zip")
                with (out / "evaluations.jsonl").open("a") as f:
                    f.write(json.dumps({"num_timesteps": self.num_timesteps, **doc}) + "\n")

        return EvalAndCheckpoint()


class _EvalEnv:
    """The periodic evaluation of ``youbot train``: batched lanes when the id has them."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], residual: dict[str, Any]) -> None:
        self.args = (env_id, env_kwargs, residual)
        self.native = _native(env_id)
        self.env = None if self.native else make_env(env_id, env_kwargs, residual)

    def run(self, model: Any, episodes: int, seed: int) -> EpisodeStats:
        if self.env is not None:
            return run_episodes(self.env, model, episodes, seed)
        venv = make_vec_env(*self.args, episodes)
        try:
            return run_episodes_vec(venv, model, episodes, seed)
        finally:
            venv.close()

    def close(self) -> None:
        if self.env is not None:
            self.env.close()


def save_checkpoint(model: Any, out: Path, algo: str) -> None:
    """Write ``out/checkpoint``: model zip, replay buffer (off-policy) and ``state.json``, each atomically."""
    ckpt = out / "checkpoint"
    ckpt.mkdir(parents=True, exist_ok=True)
    _atomic_save(model, ckpt / "model.zip")
    if algo in OFF_POLICY:
        tmp = ckpt / ".replay_buffer.tmp.pkl"
        model.save_replay_buffer(str(tmp))
        os.replace(tmp, ckpt / "replay_buffer.pkl")
    _write_json(ckpt / "state.json", {"num_timesteps": int(model.num_timesteps)})


def _build_model(algo: str, hp: dict[str, Any], vec_env: Any, seed: int, out: Path) -> Any:
    sb3_kwargs = {k: v for k, v in hp.items() if k not in EXTRA_KEYS}
    policy = sb3_kwargs.pop("policy", "MlpPolicy")
    if algo == "td3" and "action_noise_sigma" in hp:
        from stable_baselines3.common.noise import NormalActionNoise

        d = vec_env.action_space.shape[0]
        sigma = float(hp["action_noise_sigma"])
        sb3_kwargs["action_noise"] = NormalActionNoise(np.zeros(d), sigma * np.ones(d))
    try:
        model = _algo_class(algo)(
            policy, vec_env, seed=seed, tensorboard_log=str(out), device="cpu", verbose=0, **sb3_kwargs
        )
    except TypeError as exc:
        raise ValueError(f"bad {algo} hyperparameters: {exc}") from None
    _shrink_actor(model, algo, float(hp.get("actor_init_scale", 1.0)), hp.get("init_log_std"))
    return model


def _progress_bar(args: argparse.Namespace) -> bool:
    have = all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))
    return have and not args.no_progress_bar


def cmd_train(args: argparse.Namespace) -> int:
    """``youbot train``: residual RL on ``ResidualPI(gym.make(--env))`` (see the module docstring)."""
    _require_rl(args.torch_threads)
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    check_env_id(args.env)
    hp = _apply_flags(load_hyperparams(args.algo, args.env, args.config), args)
    out: Path = args.out
    ckpt = out / "checkpoint" / "model.zip"
    if args.resume and not ckpt.is_file():
        raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = {**dict(hp.get("env_kwargs") or {}), **_eval_kwargs(args)}
    residual = {
        "residual_scale": float(hp.get("residual_scale", 0.2)),
        "space": "speeds",
        "reward": str(hp.get("residual_reward", "task")),
        "task_weight": hp.get("task_weight"),
    }
    probe = make_env(args.env, env_kwargs, None)
    residual["space"] = str(hp.get("residual_space") or probe.unwrapped.control_mode)
    probe.close()
    run_name = f"{args.env}__residual_{args.algo}__{args.seed}__{int(time.time())}"
    if args.resume:  # continue the TensorBoard run of the first invocation
        run_name = _previous_run(out, run_name)
    sidecar = {"algo": args.algo, "wrapper": "ResidualPI", "env_id": args.env, "env_kwargs": env_kwargs}
    _write_json(out / SIDECAR, {**sidecar, **residual})
    record = {**{k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "func"}}
    doc = {"run_name": run_name, "args": record, "hyperparams": hp}
    _write_json(out / ("args_resume.json" if args.resume else "args.json"), doc)

    if _native(args.env):
        vec_env = VecMonitor(make_vec_env(args.env, env_kwargs, residual, hp["n_envs"]))
        vec_env.seed(args.seed)
    else:
        vec_env = sb3_make_vec_env(
            lambda: make_env(args.env, env_kwargs, residual),
            n_envs=hp["n_envs"],
            seed=args.seed,
            vec_env_cls=DummyVecEnv,
        )
    eval_env = _EvalEnv(args.env, env_kwargs, residual)
    if args.resume:
        model = _algo_class(args.algo).load(str(ckpt), env=vec_env, device="cpu", tensorboard_log=str(out))
        if args.algo in OFF_POLICY and (out / "checkpoint" / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(str(out / "checkpoint" / "replay_buffer.pkl"))
    else:
        model = _build_model(args.algo, hp, vec_env, args.seed, out)
    remaining = hp["n_timesteps"] - (model.num_timesteps if args.resume else 0)
    callback = _TrainCallbacks.build(out, args.algo, hp, eval_env, EVAL_SEED_BASE)
    start, n0 = time.perf_counter(), model.num_timesteps
    try:
        if remaining > 0:
            model.learn(
                remaining,
                callback=callback,
                tb_log_name=run_name,
                reset_num_timesteps=not args.resume,
                progress_bar=_progress_bar(args),
            )
    finally:
        vec_env.close()
        eval_env.close()
    wall = time.perf_counter() - start
    save_checkpoint(model, out, args.algo)
    _atomic_save(model, out / "model.zip")
    if not (out / "best_model.zip").is_file():
        shutil.copyfile(out / "model.zip", out / "best_model.zip")
    steps = model.num_timesteps - n0
    print(
        f"{run_name}: {model.num_timesteps} steps ({steps} this run, {steps / max(wall, 1e-9):.1f} steps/s); "
        f"model in {out / 'model.zip'}"
    )
    return 0


def _previous_run(out: Path, default: str) -> str:
    prev = out / "args.json"
    return str(json.loads(prev.read_text()).get("run_name", default)) if prev.is_file() else default


# --- argparse -----------------------------------------------------------------------------


def add_subcommands(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    """Add ``train`` and ``eval`` to the ``youbot`` parser's subparsers ``sub``."""
    t = sub.add_parser(
        "train",
        help="train a residual RL agent (SB3) on top of the PI controller",
        description="Residual RL: the agent's action, times residual_scale, is added to the PI "
        "action (agents.ResidualPI). Hyperparameters from train/<algo>.yml, then --config, "
        "then the flags. Writes args.json, model.json, TensorBoard logs, checkpoint/, "
        "best_model.zip and model.zip into --out.",
        formatter_class=fmt,
    )
    t.add_argument("--algo", choices=ALGOS, required=True, help="SB3 algorithm")
    t.add_argument("--env", default="YoubotPickAndPlacePerturbed-v0", help="Gymnasium env id")
    t.add_argument("--seed", type=int, default=0, help="seed of the model and the training envs")
    t.add_argument("--out", type=Path, required=True, help="output directory")
    t.add_argument("--timesteps", type=int, help="total env steps (default: the yml's n_timesteps)")
    t.add_argument(
        "--config",
        type=Path,
        metavar="FILE.yml",
        help="hyperparameter overrides: a mapping, or a table like train/<algo>.yml",
    )
    t.add_argument("--resume", action="store_true", help="continue from --out/checkpoint")
    t.add_argument(
        "--n-envs", type=int, help="training envs, lanes of one batched engine (default from the yml)"
    )
    t.add_argument("--eval-freq", type=int, help="env steps between evaluations")
    t.add_argument("--eval-episodes", type=int, help="episodes per evaluation (held-out seeds)")
    t.add_argument("--checkpoint-freq", type=int, help="env steps between checkpoints")
    t.add_argument("--residual-scale", type=float, help="ResidualPI residual_scale")
    t.add_argument("--max-episode-steps", type=int, help="truncate episodes (smoke tests)")
    t.add_argument("--no-progress-bar", action="store_true", help="no SB3 progress bar")
    t.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser(
        "eval",
        help="evaluate the PI controller or a trained residual agent",
        description="Roll out --policy (pi or a model zip from youbot train) for --episodes "
        "episodes (episode i uses seed --seed + i); print success rate (95%% Wilson interval), "
        "tracking error and joint-limit contacts; or --compare several policies into a PNG.",
        formatter_class=fmt,
    )
    e.add_argument("--policy", help="pi, or PATH.zip written by youbot train")
    e.add_argument("--compare", nargs="+", metavar="POLICY", help="policies to compare (pi, PATH.zip...)")
    e.add_argument("--env", default="YoubotPickAndPlacePerturbed-v0", help="Gymnasium env id")
    e.add_argument("--episodes", type=int, default=20, help="number of episodes")
    e.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    e.add_argument("--json", type=Path, metavar="FILE", help="write the statistics as JSON")
    e.add_argument("--export-csv", type=Path, metavar="DIR", help="write each episode's CSVs (RecordRollout)")
    e.add_argument("--video", type=Path, metavar="DIR", help="record the first episodes as MP4 (moviepy)")
    e.add_argument("--out", type=Path, metavar="FILE.png", help="--compare: the plot")
    e.add_argument("--max-episode-steps", type=int, help="truncate episodes")
    e.set_defaults(func=cmd_eval)


__all__ = [
    "ALGOS",
    "EVAL_KEYS",
    "add_subcommands",
    "check_env_id",
    "evaluate",
    "load_hyperparams",
    "run_episodes",
    "summarize",
    "wilson_interval",
]

"""``youbot train``: residual SAC / PPO / TD3 on the PI controller with Stable-Baselines3.

``plan_run`` resolves a run (hyperparameters, env, residual settings, run name); ``write_run_files``
writes into the run's folder ``out`` ``args.json`` (``args_resume.json`` when resuming: every
argument, the run name ``{env_id}__residual_{algo}__{seed}__{time}``, the hyperparameters) and
``model.json`` (the sidecar ``youbot eval`` rebuilds a saved model's env from, :mod:`train.models`).
``train`` then writes TensorBoard event files (``out/<run name>_1``), ``best_model.zip`` (best
``eval/success_rate``, then lowest tracking error), ``evaluations.jsonl`` (one line per
evaluation), ``model.zip`` and checkpoints (:mod:`train.checkpoints`).

A resumed run (``--resume``) starts from the newest complete checkpoint, rewound as
``start_checkpoints`` says, loads the model and replay buffer and trains on to the same
``n_timesteps`` with ``reset_num_timesteps=False``, so the step count (and the TensorBoard curve)
continues and a kill loses at most the steps since the last checkpoint. ``youbot train`` holds
``out``'s lock while it writes the files and trains (:mod:`train.run_folder`).

Needs the ``rl`` extra (stable-baselines3, torch).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.residual import DEFAULT_RESIDUAL_SCALE

from .checkpoints import (
    CHECKPOINTS,
    LATEST,
    Checkpoint,
    append_evaluation,
    copy_atomic,
    newest_checkpoint,
    save_atomic,
    save_checkpoint,
    start_checkpoints,
)
from .config import EXTRA_KEYS, OFF_POLICY, algo_class, apply_overrides, load_hyperparams
from .envs import check_env_id, make_env, make_sb3_vec_env
from .evaluate import run_episodes
from .models import SIDECAR, write_json
from .stats import summarize

EVAL_SEED_BASE: int = 1_000_000
"""Seeds of the evaluation episodes during training: EVAL_SEED_BASE + k, held out from training."""


@dataclass(frozen=True)
class TrainRun:
    """Everything a training run is made of, resolved before anything is written.

    Attributes:
        algo: ``"sac"``, ``"ppo"`` or ``"td3"``.
        env_id: the Gymnasium id trained on.
        seed: seed of the model and of the training envs (lane i: seed + i).
        out: the run's folder.
        hp: the merged hyperparameters (``config.load_hyperparams`` + overrides).
        env_kwargs: env arguments (the hyperparameters' ``env_kwargs`` + command-line ones).
        residual: the ``ResidualPI`` arguments (``residual_settings``).
        run_name: the TensorBoard run name.
        resume: continue from ``start``.
        start: the checkpoint a resumed run starts from (``newest_checkpoint``), else None.
    """

    algo: str
    env_id: str
    seed: int
    out: Path
    hp: dict[str, Any]
    env_kwargs: dict[str, Any]
    residual: dict[str, Any]
    run_name: str
    resume: bool
    start: Checkpoint | None = None


def plan_run(
    algo: str,
    env_id: str,
    seed: int,
    out: Path,
    config: Path | None = None,
    overrides: dict[str, Any] | None = None,
    env_overrides: dict[str, Any] | None = None,
    resume: bool = False,
) -> TrainRun:
    """Resolve a run: hyperparameters (yml, ``config``, ``overrides``), env kwargs, residual, name.

    Raises:
        ValueError: an unknown algo or env id, or a bad hyperparameter.
        FileNotFoundError: a missing config file, or ``resume`` without a checkpoint.
    """
    check_env_id(env_id)
    hp = apply_overrides(load_hyperparams(algo, env_id, config), overrides or {})
    start = newest_checkpoint(out) if resume else None
    if resume and start is None:
        raise FileNotFoundError(f"--resume: no checkpoint in {out / CHECKPOINTS} (nor {out / LATEST})")
    env_kwargs = {**dict(hp.get("env_kwargs") or {}), **(env_overrides or {})}
    run_name = f"{env_id}__residual_{algo}__{seed}__{int(time.time())}"
    if resume:  # continue the TensorBoard run of the first invocation
        run_name = _previous_run(out, run_name)
    residual = residual_settings(hp, env_id, env_kwargs)
    return TrainRun(algo, env_id, seed, out, hp, env_kwargs, residual, run_name, resume, start)


def residual_settings(hp: dict[str, Any], env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The ``ResidualPI`` arguments of the hyperparameters; the space defaults to the env's control mode.

    ``base`` only when ``residual_base`` names one, ``task_features`` only when False.
    """
    space = hp.get("residual_space")
    if not space:
        probe = make_env(env_id, env_kwargs)
        space = probe.unwrapped.control_mode
        probe.close()
    return {
        "residual_scale": float(hp.get("residual_scale", DEFAULT_RESIDUAL_SCALE)),
        "space": str(space),
        "reward": str(hp.get("residual_reward", "task")),
        "task_weight": hp.get("task_weight"),
        **({"task_features": False} if hp.get("residual_task_features") is False else {}),
        **({"base": hp["residual_base"]} if hp.get("residual_base") else {}),
    }


def _previous_run(out: Path, default: str) -> str:
    prev = out / "args.json"
    return str(json.loads(prev.read_text()).get("run_name", default)) if prev.is_file() else default


def write_run_files(run: TrainRun, args: dict[str, Any]) -> None:
    """Write ``model.json`` and ``args.json`` (module docstring) into ``run.out``.

    Args:
        run: the planned run.
        args: the command-line arguments, recorded as given (paths as strings).
    """
    run.out.mkdir(parents=True, exist_ok=True)
    sidecar = {"algo": run.algo, "wrapper": "ResidualPI", "env_id": run.env_id, "env_kwargs": run.env_kwargs}
    write_json(run.out / SIDECAR, {**sidecar, **run.residual})
    record = {k: (str(v) if isinstance(v, Path) else v) for k, v in args.items()}
    doc = {"run_name": run.run_name, "args": record, "hyperparams": run.hp}
    write_json(run.out / ("args_resume.json" if run.resume else "args.json"), doc)


# --- the model --------------------------------------------------------------------------------


def build_model(run: TrainRun, vec_env: Any) -> Any:
    """A new SB3 model of ``run.hp`` (SB3's own keys), its actor shrunk so the residual starts near 0.

    Raises:
        ValueError: hyperparameters SB3 does not take.
    """
    sb3_kwargs = {k: v for k, v in run.hp.items() if k not in EXTRA_KEYS}
    policy = sb3_kwargs.pop("policy", "MlpPolicy")
    if run.algo == "td3" and "action_noise_sigma" in run.hp:
        from stable_baselines3.common.noise import NormalActionNoise

        d = vec_env.action_space.shape[0]
        sigma = float(run.hp["action_noise_sigma"])
        sb3_kwargs["action_noise"] = NormalActionNoise(np.zeros(d), sigma * np.ones(d))
    try:
        model = algo_class(run.algo)(
            policy,
            vec_env,
            seed=run.seed,
            device="cpu",
            verbose=0,
            tensorboard_log=str(run.out),
            **sb3_kwargs,
        )
    except (TypeError, ValueError, AssertionError) as exc:  # SB3 checks some of its arguments with assert
        raise ValueError(f"bad {run.algo} hyperparameters: {exc}") from None
    shrink_actor(model, run.algo, float(run.hp.get("actor_init_scale", 1.0)), run.hp.get("init_log_std"))
    return model


def load_checkpoint(run: TrainRun, vec_env: Any) -> Any:
    """The model of ``run.start`` on ``vec_env``, with its replay buffer (off-policy)."""
    assert run.start is not None, "load_checkpoint needs a resumed run"
    folder = run.start.folder
    model = algo_class(run.algo).load(
        str(folder / "model.zip"), env=vec_env, device="cpu", tensorboard_log=str(run.out)
    )
    buffer = folder / "replay_buffer.pkl"
    if run.algo in OFF_POLICY and buffer.is_file():
        model.load_replay_buffer(str(buffer))
    return model


def shrink_actor(model: Any, algo: str, scale: float, init_log_std: float | None) -> None:
    """Scale the actor's output layer by ``scale`` (and set SAC's log-std bias): residual ~0 at start."""
    import torch as th

    if algo == "sac":
        last = model.actor.mu
    elif algo == "td3":
        last = [m for m in model.actor.mu if isinstance(m, th.nn.Linear)][-1]
    else:
        last = model.policy.action_net
    with th.no_grad():
        last.weight.mul_(scale)
        last.bias.zero_()
        if algo == "sac" and init_log_std is not None:
            model.actor.log_std.weight.mul_(scale)
            model.actor.log_std.bias.fill_(init_log_std)
        if algo == "td3":
            model.actor_target.load_state_dict(model.actor.state_dict())


def freeze_actor(model: Any, algo: str, frozen: bool) -> None:
    """Stop (or restart) the actor's updates: the critic warms up on the near-PI actor first.

    With ``requires_grad`` off the actor loss still back-propagates into the critic, but SB3
    zeroes the critic's gradients before each critic step, so only the critic learns.
    """
    actor = model.policy.action_net if algo == "ppo" else model.actor
    for p in actor.parameters():
        p.requires_grad_(not frozen)


def save_final(model: Any, run: TrainRun, trained: bool, best: tuple[float, float] | None) -> None:
    """The last checkpoint (if ``trained``), ``model.zip``; ``best_model.zip`` if no evaluation wrote one.

    A resumed run with nothing left to train writes no checkpoint: the one it loaded is its model.
    """
    if trained:
        save_checkpoint(model, run.out, run.algo, best)
    save_atomic(model.save, run.out / "model.zip")
    if not (run.out / "best_model.zip").is_file():
        copy_atomic(run.out / "model.zip", run.out / "best_model.zip")


# --- the callback -----------------------------------------------------------------------------


class EvalAndCheckpoint(BaseCallback):
    """The training callback: evaluations, checkpoints, the end of the actor's warm-up.

    Every ``eval_freq`` env steps it evaluates (``evaluate``); every ``checkpoint_freq`` it
    checkpoints at the end of that step's rollout, except at the last step (``save_final``'s);
    after ``actor_warmup`` steps it unfreezes the actor.
    """

    def __init__(self, run: TrainRun) -> None:
        super().__init__()
        self.run = run
        self.sidecar = {"env_kwargs": run.env_kwargs, **run.residual}
        self.next_eval = self.next_ckpt = self.warmup = 0
        self.checkpoint_due = False
        self.best: tuple[float, float] | None = run.start.best if run.start else None

    def _on_training_start(self) -> None:
        hp, n = self.run.hp, self.num_timesteps
        self.warmup = int(hp.get("actor_warmup", 0))
        if n < self.warmup:
            freeze_actor(self.model, self.run.algo, True)
        self.next_eval = (n // hp["eval_freq"] + 1) * hp["eval_freq"]
        self.next_ckpt = (n // hp["checkpoint_freq"] + 1) * hp["checkpoint_freq"]

    def _on_step(self) -> bool:
        if self.warmup and self.num_timesteps >= self.warmup:
            freeze_actor(self.model, self.run.algo, False)
            self.warmup = 0
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.run.hp["eval_freq"]
            self.evaluate()
        if self.num_timesteps >= self.next_ckpt:
            self.next_ckpt += self.run.hp["checkpoint_freq"]
            self.checkpoint_due = True
        return True

    def _on_rollout_end(self) -> None:
        # Not in _on_step: SB3 stores a step's transition after the step's callback, so a
        # checkpoint written there would hold one transition fewer than its step count.
        if self.checkpoint_due and self.num_timesteps < self.run.hp["n_timesteps"]:  # else save_final
            save_checkpoint(self.model, self.run.out, self.run.algo, self.best)
        self.checkpoint_due = False

    def evaluate(self) -> None:
        """Evaluate now: log ``eval/*``, keep the best model, append to ``evaluations.jsonl``.

        ``eval_episodes`` episodes of ``youbot eval`` (``evaluate.run_episodes``), seeds
        ``EVAL_SEED_BASE + k``: ``eval/mean_return`` is the env's own return, not the residual's
        task reward the agent is trained on (``rollout/ep_rew_mean``).
        """
        run = self.run
        stats = run_episodes(
            self.model, self.sidecar, run.env_id, run.env_kwargs, run.hp["eval_episodes"], EVAL_SEED_BASE
        )
        doc = summarize(stats, "training", "", EVAL_SEED_BASE)
        for name in ("success_rate", "mean_tracking_error", "mean_return"):
            self.logger.record(f"eval/{name}", doc[name])
        self.logger.record("eval/mean_ep_length", doc["mean_episode_length"])
        self.logger.dump(self.num_timesteps)
        key = (doc["success_rate"], -doc["mean_tracking_error"])
        if self.best is None or key > self.best:
            self.best = key
            save_atomic(self.model.save, run.out / "best_model.zip")
        append_evaluation(run.out, {"num_timesteps": self.num_timesteps, **doc})


# --- the run ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainResult:
    """What a finished ``train`` reports: the model, its total and this run's steps, the wall time (s)."""

    model: Any
    steps: int
    new_steps: int
    wall: float


def train(run: TrainRun, progress_bar: bool = False) -> TrainResult:
    """Train (or resume) ``run`` to ``hp["n_timesteps"]`` env steps and save its files.

    Args:
        run: from ``plan_run`` (``write_run_files`` written).
        progress_bar: SB3's progress bar (needs tqdm and rich).
    """
    start_checkpoints(run.out, run.start)
    vec_env = make_sb3_vec_env(run.env_id, run.env_kwargs, run.residual, run.hp["n_envs"], run.seed)
    model = load_checkpoint(run, vec_env) if run.resume else build_model(run, vec_env)
    remaining = run.hp["n_timesteps"] - (model.num_timesteps if run.resume else 0)
    start, n0, callback = time.perf_counter(), model.num_timesteps, EvalAndCheckpoint(run)
    try:
        if remaining > 0:
            model.learn(
                remaining,
                callback=callback,
                tb_log_name=run.run_name,
                reset_num_timesteps=not run.resume,
                progress_bar=progress_bar,
            )
    finally:
        vec_env.close()
    wall = time.perf_counter() - start
    save_final(model, run, remaining > 0, callback.best)
    return TrainResult(model, int(model.num_timesteps), int(model.num_timesteps - n0), wall)

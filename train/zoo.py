"""RL Zoo hyperparameter files, generated from ``train/<algo>.yml``: ``python -m train.zoo``.

``train/zoo/<algo>.yml`` holds one mapping per flat-observation id (the ids of the
``YoubotPickAndPlaceEnv`` class; the residual agent needs a flat observation), in RL Zoo's format::

    python -m rl_zoo3.train --algo ppo --env YoubotPickAndPlacePerturbed-v0 --gym-packages youbot_env
        --conf-file train/zoo/ppo.yml   (one line)

Each mapping is ``config.load_hyperparams(algo, env_id, None)`` (``default`` merged with the
id's), translated key by key:

- the SB3 constructor's keys, ``n_timesteps``, ``n_envs`` and ``env_kwargs`` as they are;
- the residual settings (``train.train.residual_settings``) as the keyword arguments of
  ``env_wrapper: agents.residual.ResidualPI``, so RL Zoo trains, evaluates (its
  ``EvalCallback``), tunes and ``rl_zoo3.enjoy``-s the residual agent;
- ``actor_init_scale``, ``init_log_std`` and ``actor_warmup`` as the keyword arguments of
  ``callback: train.zoo.ActorStart``;
- TD3's ``action_noise_sigma`` as RL Zoo's ``noise_type: normal`` and ``noise_std``;
- ``eval_freq``, ``eval_episodes`` and ``checkpoint_freq`` are left out: in RL Zoo they are the
  command-line flags ``--eval-freq``, ``--eval-episodes`` and ``--save-freq``.

RL Zoo builds its envs with SB3's ``make_vec_env`` (one single env per lane, not the batched
engine of ``youbot train``). ``tests/test_zoo.py`` checks that the shipped files equal a fresh
generation and trains, loads and replays a model through ``rl_zoo3`` itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback

from youbot_env.core.atomic import atomic_write_text

from .config import ALGOS, EXTRA_KEYS, apply_overrides, load_hyperparams
from .train import freeze_actor, residual_settings, shrink_actor

ZOO_DIR: Path = Path(__file__).with_name("zoo")
"""The folder of the generated files, ``train/zoo/<algo>.yml``."""
WRAPPER = "agents.residual.ResidualPI"
"""RL Zoo's ``env_wrapper`` of every generated mapping."""
CALLBACK = "train.zoo.ActorStart"
"""RL Zoo's ``callback`` of every generated mapping."""
KEPT_EXTRAS: tuple[str, ...] = ("n_timesteps", "n_envs", "env_kwargs")
"""The ``EXTRA_KEYS`` RL Zoo reads under the same name."""


class ActorStart(BaseCallback):
    """At the start of training: shrink the actor's last layer; freeze the actor for a warm-up.

    As ``youbot train`` does (``train.train.shrink_actor`` and ``freeze_actor``); a model that has
    already trained (RL Zoo's ``--trained-agent``) is not shrunk again.

    Args:
        algo: ``"sac"``, ``"ppo"`` or ``"td3"``.
        actor_init_scale: factor on the actor's output layer weights (1: unchanged).
        init_log_std: SAC's log-std bias, or None.
        actor_warmup: env steps with the actor frozen (0: none).
    """

    def __init__(
        self,
        algo: str,
        actor_init_scale: float = 1.0,
        init_log_std: float | None = None,
        actor_warmup: int = 0,
    ) -> None:
        super().__init__()
        self.algo, self.scale, self.init_log_std = algo, float(actor_init_scale), init_log_std
        self.warmup = int(actor_warmup)

    def _on_training_start(self) -> None:
        if self.num_timesteps == 0:
            shrink_actor(self.model, self.algo, self.scale, self.init_log_std)
        if self.num_timesteps < self.warmup:
            freeze_actor(self.model, self.algo, True)
        else:
            self.warmup = 0

    def _on_step(self) -> bool:
        if self.warmup and self.num_timesteps >= self.warmup:
            freeze_actor(self.model, self.algo, False)
            self.warmup = 0
        return True


def zoo_ids() -> tuple[str, ...]:
    """The ids with a mapping in the Zoo files: those of the flat-observation env class."""
    from youbot_env.envs.registration import ENTRY_POINT, SPECS

    return tuple(env_id for env_id, spec in SPECS.items() if spec["entry_point"] == ENTRY_POINT)


def zoo_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The RL Zoo mapping of ``train/<algo>.yml``'s hyperparameters for ``env_id`` (module docstring).

    Raises:
        ValueError: an unknown algo or a bad value in ``train/<algo>.yml``.
    """
    hp = apply_overrides(load_hyperparams(algo, env_id, None), {})
    out = {k: v for k, v in hp.items() if k not in EXTRA_KEYS or k in KEPT_EXTRAS}
    if not out.get("env_kwargs"):
        out.pop("env_kwargs", None)
    residual = residual_settings(hp, env_id, dict(hp.get("env_kwargs") or {}))
    out["env_wrapper"] = [{WRAPPER: residual}]
    start = {"algo": algo, "actor_init_scale": float(hp.get("actor_init_scale", 1.0))}
    start.update({k: hp[k] for k in ("init_log_std", "actor_warmup") if k in hp})
    out["callback"] = [{CALLBACK: start}]
    if "action_noise_sigma" in hp:
        out["noise_type"], out["noise_std"] = "normal", float(hp["action_noise_sigma"])
    return out


def render(algo: str) -> str:
    """The text of ``train/zoo/<algo>.yml``: a header and one mapping per ``zoo_ids`` id."""
    header = (
        f"# Generated by `python -m train.zoo` from train/{algo}.yml: do not edit (tests/test_zoo.py).\n"
        f"# RL Zoo format: python -m rl_zoo3.train --algo {algo} --env ID --gym-packages youbot_env \\\n"
        f"#     --conf-file train/zoo/{algo}.yml\n"
    )
    table = {env_id: zoo_hyperparams(algo, env_id) for env_id in zoo_ids()}
    return header + yaml.safe_dump(table, sort_keys=False, default_flow_style=None, width=110)


def write_zoo_files(folder: Path = ZOO_DIR) -> list[Path]:
    """Write ``folder/<algo>.yml`` for every algo (each atomically); returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    return [atomic_write_text(folder / f"{algo}.yml", render(algo)) for algo in ALGOS]


def main(argv: list[str] | None = None) -> None:
    """``python -m train.zoo [--out DIR]``: (re)generate the RL Zoo files."""
    parser = argparse.ArgumentParser(prog="python -m train.zoo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ZOO_DIR, help="folder of the files (default: train/zoo)")
    for path in write_zoo_files(parser.parse_args(argv).out):
        print(path)


if __name__ == "__main__":
    main()

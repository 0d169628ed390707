"""Hyperparameters of ``youbot train``: ``train/<algo>.yml``, then ``--config FILE.yml``, then flags.

``train/<algo>.yml`` is laid out like the RL Zoo's files: a ``default`` mapping and one mapping
per env id. ``load_hyperparams`` merges the ``default`` mapping, the env id's, and a
``--config`` file (a flat mapping, or a table in the same layout); ``apply_overrides`` puts the
command-line flags on top. Nested mappings (``policy_kwargs``, ``env_kwargs``) merge key by key.

Example:
    >>> hp = load_hyperparams("ppo", "YoubotPickAndPlacePerturbed-v0", None)
    >>> hp["n_envs"], hp["policy_kwargs"]["net_arch"]
    (256, [64, 64])
    >>> apply_overrides(hp, {"n_envs": 8})["n_envs"]
    8
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

ALGOS: tuple[str, ...] = ("sac", "ppo", "td3")
"""The SB3 algorithms ``youbot train`` offers; each has ``train/<algo>.yml``."""
OFF_POLICY: frozenset[str] = frozenset({"sac", "td3"})
"""The algorithms with a replay buffer (saved beside their checkpoints)."""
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
"""Hyperparameter keys that are not SB3 constructor arguments (see ``train/sac.yml``)."""
COUNTS: tuple[str, ...] = ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq")
"""Hyperparameters that must be integers >= 1 (1 when a file leaves one out)."""


def positive_int(value: Any, name: str) -> int:
    """``value`` as an int; ValueError naming ``name`` unless it is an integer >= 1 (not a bool)."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def load_hyperparams(algo: str, env_id: str, config: Path | None) -> dict[str, Any]:
    """``train/<algo>.yml``'s ``default`` mapping, then its ``env_id`` mapping, then ``config``'s.

    Args:
        algo: one of ``ALGOS``.
        env_id: the env id whose mapping applies (``"module:id"`` is looked up as given).
        config: a YAML file: a flat mapping of hyperparameters, or a table laid out like
            ``train/<algo>.yml`` (top-level ``default`` and/or env-id keys), of which its
            ``default`` and then its ``env_id`` mappings are merged in.

    Raises:
        ValueError: an unknown algo, or a config file that is not a mapping.
        FileNotFoundError: a missing config file.
    """
    import yaml

    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGOS}")
    table = yaml.safe_load(Path(__file__).with_name(f"{algo}.yml").read_text()) or {}
    hp = merge(dict(table.get("default", {})), table.get(env_id, {}))
    if config is None:
        return hp
    if not config.is_file():
        raise FileNotFoundError(f"--config: no such file: {config}")
    extra = yaml.safe_load(config.read_text()) or {}
    if not isinstance(extra, dict):
        raise ValueError(f"--config {config}: expected a mapping of hyperparameters")
    if is_table(extra):
        extra = merge(dict(extra.get("default") or {}), extra.get(env_id) or {})
    return merge(hp, extra)


def apply_overrides(hp: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``hp`` with the non-None ``overrides`` on top, and ``COUNTS`` checked (ValueError naming the key)."""
    out = {**hp, **{k: v for k, v in overrides.items() if v is not None}}
    for key in COUNTS:
        out[key] = positive_int(out.get(key, 1), key)
    return out


def is_table(doc: Mapping[str, Any]) -> bool:
    """True for a file laid out per env id (``default`` or ``Name-vN`` keys holding mappings)."""
    return any(
        isinstance(v, dict) and (k == "default" or re.fullmatch(r"[\w.:/]+-v\d+", str(k)) is not None)
        for k, v in doc.items()
    )


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over``; mappings in both merge key by key (recursively)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


__all__ = [
    "ALGOS",
    "COUNTS",
    "EXTRA_KEYS",
    "OFF_POLICY",
    "apply_overrides",
    "is_table",
    "load_hyperparams",
    "merge",
    "positive_int",
]

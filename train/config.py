"""Hyperparameters of ``youbot train``: ``train/<algo>.yml``, then ``--config FILE.yml``, then flags.

``train/<algo>.yml`` is laid out like the RL Zoo's files: a ``default`` mapping and one mapping
per env id. Nested mappings (``policy_kwargs``, ``env_kwargs``) merge key by key.

Example:
    >>> hp = load_hyperparams("ppo", "YoubotPickAndPlacePerturbed-v0", None)
    >>> hp["n_envs"], hp["policy_kwargs"]["net_arch"]
    (256, [64, 64])
    >>> apply_overrides(hp, {"n_envs": 8})["n_envs"]
    8
"""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from youbot_env.core import validate as checks

ALGOS: tuple[str, ...] = ("sac", "ppo", "td3")
"""The SB3 algorithms ``youbot train`` offers; each has ``train/<algo>.yml``."""
DEFAULT_ALGO = "ppo"
"""The default residual agent: the algorithm whose defaults meet the success and joint-limit
targets over five training seeds (README Results; ``train/sweeps/ppo_seeds.yml``)."""
OFF_POLICY: frozenset[str] = frozenset({"sac", "td3"})
"""The algorithms with a replay buffer (saved beside their checkpoints)."""
COUNTS: tuple[str, ...] = ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq")
"""Hyperparameters that must be integers >= 1 (1 when a file leaves one out)."""
EXTRA_KEYS: frozenset[str] = frozenset(
    {
        *COUNTS,
        "residual_scale",
        "actor_init_scale",
        "init_log_std",
        "action_noise_sigma",
        "env_kwargs",
        "residual_reward",
        "task_weight",
        "actor_warmup",
        "residual_space",
        "residual_task_features",
        "residual_base",
    }
)
"""Hyperparameter keys that are not SB3 constructor arguments (see ``train/sac.yml``)."""
SEED_MAX: int = 2**32 - 1
"""The largest training seed: NumPy's legacy global seed, which SB3 sets, takes 32 bits."""
TRAIN_FLAGS: dict[str, str] = {
    "timesteps": "n_timesteps",
    **{k: k for k in COUNTS[1:]},
    "residual_scale": "residual_scale",
}
"""``youbot train`` flag (argparse dest) -> the hyperparameter it overrides."""


def positive_int(value: Any, name: str) -> int:
    """``value`` as an int; ValueError naming ``name`` unless it is an integer >= 1 (not a bool)."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def algo_class(algo: str) -> Any:
    """The SB3 class of ``algo`` (``"sac"``, ``"ppo"`` or ``"td3"``); imports Stable-Baselines3."""
    import stable_baselines3 as sb3

    return {"sac": sb3.SAC, "ppo": sb3.PPO, "td3": sb3.TD3}[algo]


@functools.lru_cache(maxsize=len(ALGOS))
def _algo_table(algo: str) -> dict[str, Any]:
    """``train/<algo>.yml`` parsed once (PyYAML's pure-Python parser takes ~80 ms a read)."""
    import yaml

    return yaml.safe_load(Path(__file__).with_name(f"{algo}.yml").read_text()) or {}


def load_hyperparams(algo: str, env_id: str, config: Path | None) -> dict[str, Any]:
    """``train/<algo>.yml``'s ``default`` mapping, then its ``env_id`` mapping, then ``config``'s.

    Args:
        algo: one of ``ALGOS``.
        env_id: the env id whose mapping applies (``"module:id"`` is looked up as given).
        config: a YAML file: a flat mapping of hyperparameters, or a table laid out like
            ``train/<algo>.yml`` (top-level ``default`` and/or env-id keys), of which its
            ``default`` and then its ``env_id`` mappings are merged in.

    Raises:
        ValueError: an unknown algo, or a config file that is a folder, empty, not YAML or not a
            mapping (``capstone.arguments.read_mapping``).
        FileNotFoundError: a missing config file.
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGOS}")
    table = copy.deepcopy(_algo_table(algo))
    hp = merge(dict(table.get("default", {})), table.get(env_id, {}))
    if config is None:
        return hp
    from youbot_env.capstone.arguments import read_mapping

    extra = read_mapping(config, "--config")
    if is_table(extra):
        for key in ("default", env_id):
            if not isinstance(extra.get(key) or {}, dict):
                kind = type(extra[key]).__name__
                raise ValueError(f"--config {config}: {key} must be a mapping of hyperparameters, not {kind}")
        extra = merge(dict(extra.get("default") or {}), extra.get(env_id) or {})
    return merge(hp, extra)


def apply_overrides(hp: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``hp`` with the non-None ``overrides`` on top, ``COUNTS`` and the ``EXTRA_KEYS`` values checked.

    Raises:
        TypeError, ValueError: a value of the wrong kind or range; the message names the key.
    """
    out = {**hp, **{k: v for k, v in overrides.items() if v is not None}}
    for key in COUNTS:
        out[key] = positive_int(out.get(key, 1), key)
    check_extras(out)
    return out


def check_extras(hp: Mapping[str, Any]) -> None:
    """Check the values of the ``EXTRA_KEYS`` in ``hp`` (the residual ones with ``ResidualPI``'s check).

    Raises:
        TypeError: a value of the wrong kind (a string for a number...).
        ValueError: a value out of range, naming the key, what came and what is allowed.
    """
    for key, low in (("actor_init_scale", None), ("init_log_std", None), ("action_noise_sigma", 0.0)):
        if key in hp:
            checks.number(hp[key], key, low=low)
    if hp.get("task_weight") is not None:
        checks.number(hp["task_weight"], "task_weight", low=0.0)
    if "residual_task_features" in hp:
        checks.boolean(hp["residual_task_features"], "residual_task_features")
    if "actor_warmup" in hp:
        checks.integer(hp["actor_warmup"], "actor_warmup", low=0)
    if not isinstance(hp.get("env_kwargs") or {}, dict):
        raise TypeError(f"env_kwargs must be a mapping of env arguments, got {hp['env_kwargs']!r}")
    from agents.residual import DEFAULT_RESIDUAL_SCALE, check_residual_args

    scale = hp.get("residual_scale", DEFAULT_RESIDUAL_SCALE)
    scale = checks.number(scale, "residual_scale", low=0.0, open_low=True)
    space = hp.get("residual_space") or "twist"  # empty: the env's control mode, checked with the env
    try:
        check_residual_args(scale, space, space, hp.get("residual_reward", "task"))
    except (TypeError, ValueError) as exc:  # its names are ResidualPI's arguments: say which hyperparameters
        raise ValueError(f"residual_space / residual_reward: {exc}") from None
    check_base(hp.get("residual_base"), hp.get("residual_space"), "residual_base")


def check_base(base: Any, space: Any, name: str) -> None:
    """ValueError naming ``name`` unless ``base`` is None or a ``RESIDUAL_BASES`` name with a twist space."""
    from agents.residual import RESIDUAL_BASES

    if base is None:
        return
    if base not in RESIDUAL_BASES:
        raise ValueError(f"{name} must be one of {RESIDUAL_BASES} or empty (PI), got {base!r}")
    if space != "twist":
        raise ValueError(f"{name} {base!r} needs residual_space twist, got {space!r}")


def check_keys(algo: str, hp: Mapping[str, Any]) -> None:
    """ValueError unless every key of ``hp`` is an ``EXTRA_KEYS`` one or an argument of the SB3 class.

    Imports Stable-Baselines3 (``algo_class``); call it once SB3 is known to be installed.
    """
    import inspect

    taken = {p for p in inspect.signature(algo_class(algo)).parameters if not p.startswith("_")} - {"env"}
    unknown = sorted(set(hp) - taken - EXTRA_KEYS)
    if unknown:
        raise ValueError(
            f"unknown {algo} hyperparameters {unknown}; allowed: the arguments of "
            f"stable_baselines3.{algo.upper()} ({', '.join(sorted(taken))}) and {sorted(EXTRA_KEYS)}"
        )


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

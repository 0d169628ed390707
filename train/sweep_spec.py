"""The spec of a ``youbot sweep``: a YAML file checked into a ``SweepSpec`` before Ray starts.

Every key is checked; a bad one is a ``ValueError`` naming it::

    algo: ppo                              # sac, ppo or td3; default ppo (config.DEFAULT_ALGO)
    env: YoubotPickAndPlacePerturbed-v0    # default (youbot_env.DEFAULT_ID)
    seeds: [0, 1, 2]                       # required: the training seeds
    timesteps: 2000000                     # default: train/<algo>.yml's n_timesteps
    eval: {episodes: 200, seed: 1000}      # the held-out evaluation (these are the defaults)
    cpus_per_trial: 1                      # default 1; torch threads match
    hyperparams: {batch_size: 512}         # fixed overrides over train/<algo>.yml
    grid: {residual_scale: [0.1, 0.2]}     # optional: a grid, crossed with the seeds
    optuna:                                # or optional: Optuna's sampler (not with grid)
      samples: 8                           #   configurations, each trained on every seed
      space: {residual_scale: {loguniform: [0.05, 0.4]}, batch_size: {choice: [256, 1024]}}
    asha: {grace_period: 500000, reduction_factor: 2}   # optional, in env steps
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from youbot_env.capstone.arguments import read_mapping
from youbot_env.core import validate as checks

from .config import (
    ALGOS,
    DEFAULT_ALGO,
    SEED_MAX,
    TRAIN_FLAGS,
    apply_overrides,
    check_keys,
    load_hyperparams,
    positive_int,
)
from .envs import DEFAULT_ID, check_env_id, check_env_kwargs

SPEC_KEYS: frozenset[str] = frozenset(
    {"algo", "env", "seeds", "timesteps", "eval", "cpus_per_trial", "hyperparams", "grid", "optuna", "asha"}
)
"""The keys a sweep spec may hold."""

OPTUNA_KINDS: tuple[str, ...] = ("uniform", "loguniform", "randint", "choice")
"""The Ray Tune domains an ``optuna.space`` entry may name."""

SEED_INDEX = "__trial_index__"
"""The config key ``ray.tune.search.Repeater`` sets: which of the spec's seeds an Optuna trial trains."""


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec: the fields are the module docstring's keys, with the same defaults.

    ``env`` is ``env_id``, ``eval`` is ``eval_episodes`` and ``eval_seed`` (the seed of the first
    held-out episode), ``cpus_per_trial`` is ``cpus``; absent ``optuna`` and ``asha`` are None.
    """

    algo: str
    env_id: str
    seeds: tuple[int, ...]
    timesteps: int | None = None
    eval_episodes: int = 200
    eval_seed: int = 1000
    cpus: int = 1
    hyperparams: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    optuna: dict[str, Any] | None = None
    asha: dict[str, int] | None = None

    def searched(self) -> list[str]:
        """The hyperparameters the sweep varies, sorted."""
        return sorted(self.grid or (self.optuna or {}).get("space", {}))


def load_spec(path: Path) -> SweepSpec:
    """The checked spec of a YAML file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a YAML mapping, an unknown key or a bad value; the message names the key.
    """
    doc = read_mapping(Path(path), "SPEC")
    try:
        return parse_spec(doc)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"SPEC {path}: {exc}") from None


def _mapping(doc: dict[str, Any], key: str, allowed: tuple[str, ...] | None = None) -> dict[str, Any]:
    """``doc[key]`` ({} if absent), checked to be a mapping of only the ``allowed`` keys (None: any)."""
    value = {} if doc.get(key) is None else doc[key]
    if not isinstance(value, dict) or (allowed is not None and set(value) - set(allowed)):
        of = "" if allowed is None else f" of {', '.join(allowed)}"
        raise ValueError(f"{key} must be a mapping{of}, got {value!r}")
    return dict(value)


def parse_spec(doc: dict[str, Any]) -> SweepSpec:
    """Check a spec mapping: keys, seeds, budget, evaluation, search space, scheduler, hyperparameters.

    Raises:
        TypeError, ValueError: the message names the key.
    """
    unknown = sorted(set(doc) - SPEC_KEYS)
    if unknown:
        raise ValueError(f"unknown keys {unknown}; allowed: {sorted(SPEC_KEYS)}")
    if doc.get("algo", DEFAULT_ALGO) not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {doc.get('algo')!r}")
    seeds = doc.get("seeds")
    if not isinstance(seeds, list) or not seeds:
        raise ValueError(f"seeds must be a non-empty list of integers >= 0, got {seeds!r}")
    seeds = [checks.integer(s, "seeds", low=0, high=SEED_MAX) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    ev = _mapping(doc, "eval", ("episodes", "seed"))
    grid = _mapping(doc, "grid")
    for key, values in grid.items():
        if key == "seed" or not isinstance(values, list) or not values:
            raise ValueError(f"grid.{key} must be a non-empty list of values (seeds go in seeds)")
    timesteps = doc.get("timesteps")
    spec = SweepSpec(
        algo=doc.get("algo", DEFAULT_ALGO),
        env_id=str(doc.get("env", DEFAULT_ID)),
        seeds=tuple(seeds),
        timesteps=None if timesteps is None else positive_int(timesteps, "timesteps"),
        eval_episodes=positive_int(ev.get("episodes", SweepSpec.eval_episodes), "eval.episodes"),
        eval_seed=checks.integer(ev.get("seed", SweepSpec.eval_seed), "eval.seed", low=0),
        cpus=positive_int(doc.get("cpus_per_trial", SweepSpec.cpus), "cpus_per_trial"),
        hyperparams=_mapping(doc, "hyperparams"),
        grid=grid,
        optuna=_parse_optuna(doc),
        asha=_parse_asha(doc),
    )
    if spec.grid and spec.optuna:
        raise ValueError("grid and optuna: give one search space, not both")
    space = (spec.optuna or {}).get("space") or {}
    for where, mapping in (("hyperparams", spec.hyperparams), ("grid", spec.grid), ("optuna.space", space)):
        if "n_timesteps" in mapping:  # the trial's budget is spec.timesteps, which would replace it
            raise ValueError(f"{where}.n_timesteps: the budget of a sweep is its key timesteps: N")
    _check_hyperparams(spec)
    return spec


def _parse_optuna(spec: dict[str, Any]) -> dict[str, Any] | None:
    if spec.get("optuna") is None:
        return None
    doc = _mapping(spec, "optuna", ("samples", "space"))
    space = doc.get("space")
    if not isinstance(space, dict) or not space:
        raise ValueError(f"optuna.space must be a non-empty mapping, got {space!r}")
    for key, dom in space.items():
        kind = next(iter(dom)) if isinstance(dom, dict) and len(dom) == 1 else None
        if kind not in OPTUNA_KINDS or not isinstance(dom[kind], list):
            raise ValueError(f"optuna.space.{key} must be one of {OPTUNA_KINDS}: [values], got {dom!r}")
        if kind != "choice" and len(dom[kind]) != 2:
            raise ValueError(f"optuna.space.{key}: {kind} takes [low, high], got {dom[kind]!r}")
    return {"samples": positive_int(doc.get("samples", 1), "optuna.samples"), "space": space}


def _parse_asha(spec: dict[str, Any]) -> dict[str, int] | None:
    if spec.get("asha") is None:
        return None
    doc = _mapping(spec, "asha", ("grace_period", "reduction_factor"))
    return {
        "grace_period": positive_int(doc.get("grace_period", 1), "asha.grace_period"),
        "reduction_factor": checks.integer(doc.get("reduction_factor", 2), "asha.reduction_factor", low=2),
    }


def _check_hyperparams(spec: SweepSpec) -> None:
    """Every configuration's hyperparameters as ``youbot train`` checks them (grid values, Optuna bounds)."""
    check_env_id(spec.env_id, "env")
    base = load_hyperparams(spec.algo, spec.env_id, None)
    candidates = [{}] + [{k: v} for k, vals in spec.grid.items() for v in vals]
    for key, dom in ((spec.optuna or {}).get("space") or {}).items():
        candidates += [{key: v} for v in next(iter(dom.values()))]
    for extra in candidates:
        where = "hyperparams" if not extra else f"{next(iter(extra))}={next(iter(extra.values()))!r}"
        try:
            hp = apply_overrides(base, {**spec.hyperparams, **extra, "n_timesteps": spec.timesteps})
            check_keys(spec.algo, hp)
            check_env_kwargs(spec.env_id, dict(hp.get("env_kwargs") or {}))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


def resolved_hyperparams(spec: SweepSpec) -> dict[str, Any]:
    """``train/<algo>.yml``'s mapping for the spec's id with the spec's fixed ``hyperparams`` on top."""
    return apply_overrides(load_hyperparams(spec.algo, spec.env_id, None), spec.hyperparams)


def trial_seed(spec: SweepSpec, config: dict[str, Any]) -> int:
    """The training seed of a trial's config (``seed``, or the Repeater's index into ``spec.seeds``)."""
    return int(config["seed"]) if "seed" in config else spec.seeds[int(config[SEED_INDEX])]


def trial_overrides(spec: SweepSpec, config: dict[str, Any]) -> dict[str, Any]:
    """The trial's hyperparameter overrides: the spec's fixed ones, its config's, the budget."""
    searched = {k: v for k, v in config.items() if k not in ("seed", SEED_INDEX)}
    return {**spec.hyperparams, **searched, "n_timesteps": spec.timesteps}


def seeds_spec(train_args: argparse.Namespace, seeds: list[int]) -> SweepSpec:
    """The sweep over seeds only of ``youbot train`` arguments: their hyperparameters are its fixed ones.

    ``--torch-threads`` is the CPUs per trial; the held-out evaluation is the spec's default.

    Raises:
        TypeError, ValueError: as ``parse_spec``.
    """
    hp = load_hyperparams(train_args.algo, train_args.env, train_args.config)
    budget = hp.pop("n_timesteps", None)  # the yml's or --config's: the budget unless --timesteps
    flags = {key: getattr(train_args, flag) for flag, key in TRAIN_FLAGS.items() if key != "n_timesteps"}
    hp.update({k: v for k, v in flags.items() if v is not None})
    steps = getattr(train_args, "max_episode_steps", None)
    if steps is not None:
        hp["env_kwargs"] = {**dict(hp.get("env_kwargs") or {}), "max_episode_steps": steps}
    doc = {
        "algo": train_args.algo,
        "env": train_args.env,
        "seeds": list(seeds),
        "hyperparams": hp,
        "timesteps": train_args.timesteps if train_args.timesteps is not None else budget,
        "cpus_per_trial": train_args.torch_threads,
    }
    return parse_spec({k: v for k, v in doc.items() if v is not None})

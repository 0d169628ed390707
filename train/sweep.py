"""``youbot sweep SPEC.yml --out DIR``: many ``youbot train`` runs as the trials of one Ray Tune experiment.

A trial is one ``youbot train`` run (``train.plan_run``, ``write_run_files``, ``train.train``: the
same code path and the same files, in the trial's folder ``DIR/<trial id>_seed<seed>/``, or
``..._idx<i>`` for the i-th seed under Optuna), then the held-out evaluation of its
``best_model.zip`` (``train.evaluate.evaluate``: ``eval.episodes`` episodes from seed
``eval.seed``), written to ``heldout.json``, and, for a trial on another id than the nominal
``YoubotPickAndPlace-v0``, the same episodes on the nominal id (``nominal.json``: does the
residual cost anything where PI already succeeds?). Each trial declares
``cpus_per_trial`` CPUs (``tune.with_resources``) and sets torch's threads to that number. While
it trains, the trial reports each training evaluation (``evaluations.jsonl``: held-out seeds
``EVAL_SEED_BASE + k``) through ``tune.report`` as ``success_rate`` at ``env_steps``, which the
optional ASHA scheduler stops trials on; its last report is the held-out evaluation (a trial ASHA
stopped has none: ``trials.csv`` says ``stopped``).

The spec (YAML; every key is checked before Ray starts, a bad one is a ``ValueError`` naming it)::

    algo: ppo                              # sac, ppo or td3; default ppo (config.DEFAULT_ALGO)
    env: YoubotPickAndPlacePerturbed-v0    # default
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

Ray is ``ray.init(address)``: no address starts Ray in this process; ``auto`` or
``ray://host:port`` joins an existing cluster. The experiment is stored in ``DIR`` itself
(``tune.RunConfig(storage_path=DIR's parent, name=DIR's name)``), so on a cluster ``DIR`` must be a
path every node shares. ``--resume`` is ``tune.Tuner.restore``: finished trials are kept, the
others start again (a trial whose folder holds a ``youbot train`` checkpoint resumes from it, as
``youbot train --resume``). At the end ``DIR`` gets ``trials.csv`` (one row per trial),
``summary.md`` (per configuration over seeds, beside PI on the same episodes: ``pi.json``) and
``success_curves.png``.

Needs the ``sweep`` extra (``ray[tune]``, ``optuna``) and the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from youbot_env.capstone.report import save_png
from youbot_env.core import validate as checks
from youbot_env.core.atomic import atomic_write_text

from .config import ALGOS, DEFAULT_ALGO, apply_overrides, check_keys, load_hyperparams, positive_int

SPEC_KEYS: frozenset[str] = frozenset(
    {"algo", "env", "seeds", "timesteps", "eval", "cpus_per_trial", "hyperparams", "grid", "optuna", "asha"}
)
"""The keys a sweep spec may hold."""
METRIC, TIME_ATTR = "success_rate", "env_steps"
"""What trials report and ASHA stops on (maximised), and its time axis."""
OPTUNA_KINDS: tuple[str, ...] = ("uniform", "loguniform", "randint", "choice")
"""The Ray Tune domains an ``optuna.space`` entry may name."""
CSV_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "status",
    "seed",
    "heldout_success",
    "heldout_successes",
    "heldout_episodes",
    "heldout_ci95_low",
    "heldout_ci95_high",
    "contacts_per_1k_steps",
    "nominal_success",
    "nominal_contacts_per_1k_steps",
    "env_steps",
    "wall_s",
    "node_id",
    "node_ip",
    "host",
    "trial_dir",
    "error",
)
"""The columns of ``trials.csv`` after the hyperparameter ones (``hp.<key>``, one per searched key)."""
SEED_INDEX = "__trial_index__"
"""The config key ``ray.tune.search.Repeater`` sets: which of the spec's seeds an Optuna trial trains."""


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec (see the module docstring).

    Attributes:
        algo: the SB3 algorithm.
        env_id: the Gymnasium id trained and evaluated on.
        seeds: the training seeds.
        timesteps: env steps per trial (None: the yml's).
        eval_episodes: episodes of the held-out evaluation.
        eval_seed: seed of its first episode.
        cpus: CPUs per trial (and torch threads).
        hyperparams: fixed overrides of every trial.
        grid: hyperparameter -> values, crossed with the seeds.
        optuna: ``{"samples": n, "space": {key: {kind: args}}}`` or None.
        asha: ASHA's ``grace_period`` and ``reduction_factor`` (env steps) or None.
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


# --- the spec ---------------------------------------------------------------------------------


def load_spec(path: Path) -> SweepSpec:
    """The checked spec of a YAML file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a YAML mapping, an unknown key or a bad value; the message names the key.
    """
    from youbot_env.capstone.arguments import read_mapping

    doc = read_mapping(Path(path), "SPEC")
    try:
        return parse_spec(doc)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"SPEC {path}: {exc}") from None


def _mapping(doc: dict[str, Any], key: str) -> dict[str, Any]:
    value = doc.get(key) or {}
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a mapping, got {value!r}")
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
    seeds = [checks.integer(s, "seeds", low=0, high=2**32 - 1) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    ev = _mapping(doc, "eval")
    if set(ev) - {"episodes", "seed"}:
        raise ValueError(
            f"eval: unknown keys {sorted(set(ev) - {'episodes', 'seed'})}; allowed: episodes, seed"
        )
    timesteps = doc.get("timesteps")
    spec = SweepSpec(
        algo=doc.get("algo", DEFAULT_ALGO),
        env_id=str(doc.get("env", "YoubotPickAndPlacePerturbed-v0")),
        seeds=tuple(seeds),
        timesteps=None if timesteps is None else positive_int(timesteps, "timesteps"),
        eval_episodes=positive_int(ev.get("episodes", 200), "eval.episodes"),
        eval_seed=checks.integer(ev.get("seed", 1000), "eval.seed", low=0),
        cpus=positive_int(doc.get("cpus_per_trial", 1), "cpus_per_trial"),
        hyperparams=_mapping(doc, "hyperparams"),
        grid=_parse_grid(_mapping(doc, "grid")),
        optuna=_parse_optuna(doc.get("optuna")),
        asha=_parse_asha(doc.get("asha")),
    )
    if spec.grid and spec.optuna:
        raise ValueError("grid and optuna: give one search space, not both")
    _check_hyperparams(spec)
    return spec


def _parse_grid(grid: dict[str, Any]) -> dict[str, list[Any]]:
    for key, values in grid.items():
        if key == "seed" or not isinstance(values, list) or not values:
            raise ValueError(f"grid.{key} must be a non-empty list of values (seeds go in seeds)")
    return grid


def _parse_optuna(doc: Any) -> dict[str, Any] | None:
    if doc is None:
        return None
    if not isinstance(doc, dict) or set(doc) - {"samples", "space"}:
        raise ValueError(f"optuna must be a mapping of samples and space, got {doc!r}")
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


def _parse_asha(doc: Any) -> dict[str, int] | None:
    if doc is None:
        return None
    if not isinstance(doc, dict) or set(doc) - {"grace_period", "reduction_factor"}:
        raise ValueError(f"asha must be a mapping of grace_period and reduction_factor, got {doc!r}")
    return {
        "grace_period": positive_int(doc.get("grace_period", 1), "asha.grace_period"),
        "reduction_factor": checks.integer(doc.get("reduction_factor", 2), "asha.reduction_factor", low=2),
    }


def _check_hyperparams(spec: SweepSpec) -> None:
    """Every configuration's hyperparameters as ``youbot train`` checks them (grid values, Optuna bounds)."""
    from .envs import check_env_id, check_env_kwargs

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


# --- a trial ----------------------------------------------------------------------------------


def trial_seed(spec: SweepSpec, config: dict[str, Any]) -> int:
    """The training seed of a trial's config (``seed``, or the Repeater's index into ``spec.seeds``)."""
    return int(config["seed"]) if "seed" in config else spec.seeds[int(config[SEED_INDEX])]


def trial_overrides(spec: SweepSpec, config: dict[str, Any]) -> dict[str, Any]:
    """The trial's hyperparameter overrides: the spec's fixed ones, its config's, the budget."""
    searched = {k: v for k, v in config.items() if k not in ("seed", SEED_INDEX)}
    return {**spec.hyperparams, **searched, "n_timesteps": spec.timesteps}


def _where() -> dict[str, str]:
    import ray

    return {"node_id": ray.get_runtime_context().get_node_id(), "node_ip": ray.util.get_node_ip_address()}


def run_trial(config: dict[str, Any], spec: SweepSpec, experiment: str) -> None:
    """One Ray Tune trial: a ``youbot train`` run in the trial's folder, then the held-out evaluation.

    The trial's folder is ``experiment/<trial dir name>``, written in place (not Ray's local
    staging copy of it, ``get_trial_dir()``, which Ray copies to the storage path: a copy would
    turn the ``checkpoint`` symlink into a folder and keep removed checkpoints). A folder holding
    a complete ``youbot train`` checkpoint (a trial restarted by ``--resume``) resumes from it.
    Reports each training evaluation while it trains, then the held-out one.
    """
    from ray import tune

    from .evaluate import evaluate
    from .models import require_rl, write_json
    from .train import newest_checkpoint, plan_run, write_run_files

    require_rl(spec.cpus)
    out = Path(experiment) / Path(tune.get_context().get_trial_dir()).name
    seed, overrides = trial_seed(spec, config), trial_overrides(spec, config)
    resume = newest_checkpoint(out) is not None
    run = plan_run(spec.algo, spec.env_id, seed, out, None, overrides, None, resume)
    write_run_files(run, {"sweep": True, "config": config, "seed": seed, "resume": resume})
    where = {**_where(), "host": socket.gethostname()}
    start = time.perf_counter()
    result = _train_reporting(run, where)
    doc, _ = evaluate(str(out / "best_model.zip"), spec.env_id, spec.eval_episodes, spec.eval_seed)
    write_json(out / "heldout.json", doc)
    tune.report(
        {
            **heldout_metrics(doc, result.steps, time.perf_counter() - start),
            **where,
            **nominal_metrics(spec, out),
        }
    )


def heldout_metrics(doc: dict[str, Any], steps: int, wall_s: float) -> dict[str, Any]:
    """The last report of a trial: its held-out evaluation ``doc`` (``train.stats.summarize``)."""
    low, high = doc["success_ci95"]
    return {
        METRIC: doc["success_rate"],
        TIME_ATTR: steps,
        "heldout_successes": doc["successes"],
        "heldout_episodes": doc["episodes"],
        "heldout_ci95_low": low,
        "heldout_ci95_high": high,
        "contacts_per_1k_steps": doc["joint_limit_contacts_per_1k_steps"],
        "wall_s": wall_s,
    }


def nominal_metrics(spec: SweepSpec, out: Path) -> dict[str, Any]:
    """The trial's model on the nominal id, the held-out episodes (``out/nominal.json``); {} on it."""
    from youbot_env.envs.registration import NOMINAL_ID

    from .evaluate import evaluate
    from .models import write_json

    if spec.env_id == NOMINAL_ID:
        return {}
    doc, _ = evaluate(str(out / "best_model.zip"), NOMINAL_ID, spec.eval_episodes, spec.eval_seed)
    write_json(out / "nominal.json", doc)
    return {
        "nominal_success": doc["success_rate"],
        "nominal_contacts_per_1k_steps": doc["joint_limit_contacts_per_1k_steps"],
    }


def _train_reporting(run: Any, where: dict[str, str]) -> Any:
    """``train.train(run)`` in a thread; meanwhile report each new line of ``evaluations.jsonl``."""
    from ray import tune

    from .train import train

    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["result"] = train(run)
        except BaseException as exc:  # re-raised in the trial's thread below
            box["error"] = exc

    worker = threading.Thread(target=target, name="youbot-train", daemon=True)
    worker.start()
    seen = 0
    while True:
        alive = worker.is_alive()  # read before the file: the last lines are read after the end
        lines = _evaluations(run.out)
        for doc in lines[seen:]:
            tune.report({METRIC: doc["success_rate"], TIME_ATTR: int(doc["num_timesteps"]), **where})
        seen = max(seen, len(lines))
        if not alive:
            break
        worker.join(timeout=1.0)
    if "error" in box:
        raise box["error"]
    return box["result"]


def _evaluations(out: Path) -> list[dict[str, Any]]:
    """The documents of ``out/evaluations.jsonl`` (none before the first evaluation)."""
    path = out / "evaluations.jsonl"
    if not path.is_file():
        return []
    return [json.loads(ln) for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]


# --- the experiment ---------------------------------------------------------------------------


def _domain(dom: dict[str, list[Any]]) -> Any:
    from ray import tune

    kind, args = next(iter(dom.items()))
    return tune.choice(args) if kind == "choice" else getattr(tune, kind)(*args)


def tune_setup(spec: SweepSpec) -> tuple[dict[str, Any], Any]:
    """(param_space, ``tune.TuneConfig``): the grid crossed with the seeds, or Optuna repeated per seed."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    scheduler = None
    if spec.asha:
        # max_t one step past the budget: ASHA stops a trial that reaches max_t, and a trial's
        # last training evaluation and its held-out report are both at the budget.
        scheduler = ASHAScheduler(time_attr=TIME_ATTR, max_t=_budget(spec) + 1, **spec.asha)
    common = {"metric": METRIC, "mode": "max", "scheduler": scheduler, "trial_dirname_creator": trial_dirname}
    if spec.optuna is None:
        space = {k: tune.grid_search(v) for k, v in spec.grid.items()}
        return {**space, "seed": tune.grid_search(list(spec.seeds))}, tune.TuneConfig(**common)
    from ray.tune.search import Repeater
    from ray.tune.search.optuna import OptunaSearch

    space = {k: _domain(dom) for k, dom in spec.optuna["space"].items()}
    n = len(spec.seeds)
    search = Repeater(OptunaSearch(), repeat=n)
    return space, tune.TuneConfig(search_alg=search, num_samples=spec.optuna["samples"] * n, **common)


def resolved_hyperparams(spec: SweepSpec) -> dict[str, Any]:
    """``train/<algo>.yml``'s mapping for the spec's id with the spec's fixed ``hyperparams`` on top."""
    return apply_overrides(load_hyperparams(spec.algo, spec.env_id, None), spec.hyperparams)


def _budget(spec: SweepSpec) -> int:
    """A trial's env steps: the spec's ``timesteps`` or the yml's ``n_timesteps``."""
    return spec.timesteps or resolved_hyperparams(spec)["n_timesteps"]


def trial_dirname(trial: Any) -> str:
    """A trial's folder name: its id and seed (``abc12_00000_seed3``)."""
    seed = trial.config.get("seed", trial.config.get(SEED_INDEX, ""))
    return f"{trial.trial_id}_seed{seed}" if "seed" in trial.config else f"{trial.trial_id}_idx{seed}"


def _progress_callback() -> Any:
    """A ``tune.Callback`` printing one line per report and per finished trial (progress as it runs)."""
    from ray import tune

    class Progress(tune.Callback):
        def on_trial_result(
            self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
        ) -> None:
            print(f"[sweep] {trial.trial_id}: {result[TIME_ATTR]} env steps, {METRIC} {result[METRIC]:.3f}")

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            done = sum(t.status == "TERMINATED" or t is trial for t in trials)
            print(f"[sweep] finished {trial.trial_id} ({done}/{len(trials)} trials done)", flush=True)

    return Progress()


def build_tuner(spec: SweepSpec, out: Path, resume: bool) -> Any:
    """The ``tune.Tuner`` of ``spec`` stored in ``out`` (``tune.Tuner.restore`` of it when ``resume``)."""
    from ray import tune

    trainable = tune.with_resources(
        tune.with_parameters(run_trial, spec=spec, experiment=str(out)), {"cpu": spec.cpus}
    )
    if resume:
        return tune.Tuner.restore(str(out), trainable, resume_unfinished=True, resume_errored=True)
    space, tune_config = tune_setup(spec)
    run_config = tune.RunConfig(
        name=out.name, storage_path=str(out.parent), callbacks=[_progress_callback()], verbose=1
    )
    return tune.Tuner(trainable, param_space=space, tune_config=tune_config, run_config=run_config)


def sweep(
    spec: SweepSpec, out: Path, address: str | None = None, resume: bool = False
) -> list[dict[str, Any]]:
    """Run (or resume) the sweep on Ray and write ``trials.csv``, ``summary.md``, ``success_curves.png``.

    Args:
        spec: from ``load_spec``/``parse_spec``.
        out: the experiment's folder.
        address: ``ray.init``'s address (None: start Ray in this process).
        resume: continue the sweep stored in ``out`` (``tune.Tuner.restore``).

    Returns:
        The rows of ``trials.csv``.
    """
    import ray

    out = Path(out).resolve()
    check_out(out, resume)
    started = not ray.is_initialized()
    if started:
        ray.init(address=address)
    try:
        grid = build_tuner(spec, out, resume).fit()
    finally:
        if started:
            ray.shutdown()
    rows = [trial_row(spec, r.config, r.metrics or {}, Path(r.path), r.error) for r in grid]
    rows.sort(key=lambda row: ([row[f"hp.{k}"] for k in spec.searched()], row["seed"], row["trial_id"]))
    write_results(spec, out, rows, pi_baseline(spec, out))
    return rows


def check_out(out: Path, resume: bool) -> None:
    """Check ``--out`` before Ray starts: a sweep to resume, or no sweep yet.

    Raises:
        ValueError: ``out`` is a file, or holds a sweep and ``resume`` is off.
        FileNotFoundError: ``resume`` and no sweep in ``out``.
    """
    from ray import tune

    if out.is_file():
        raise ValueError(f"--out {out} is a file")
    if resume and not tune.Tuner.can_restore(str(out)):
        raise FileNotFoundError(f"--resume: no sweep to resume in {out}")
    if not resume and out.is_dir() and any(out.glob("experiment_state*.json")):
        raise ValueError(f"--out {out} holds a sweep already: --resume it, or choose another folder")


def trial_row(
    spec: SweepSpec, config: dict[str, Any], metrics: dict[str, Any], path: Path, error: Any
) -> dict[str, Any]:
    """A ``trials.csv`` row of a trial: its searched hyperparameters, seed and last report."""
    final = "heldout_episodes" in metrics
    status = "error" if error else ("done" if final else "stopped")
    row: dict[str, Any] = {f"hp.{k}": json.dumps(config.get(k)) for k in spec.searched()}
    row.update({"trial_id": metrics.get("trial_id", path.name.split("_seed")[0]), "status": status})
    row.update({"seed": trial_seed(spec, config), "trial_dir": path.name})
    row["heldout_success"] = metrics.get(METRIC) if final else ""
    row["error"] = " ".join(str(error).split())[:300] if error else ""
    row["env_steps"] = metrics.get(TIME_ATTR, "")
    for key in CSV_COLUMNS:  # the others: the trial's last report
        row.setdefault(key, metrics.get(key, ""))
    return row


def write_results(
    spec: SweepSpec, out: Path, rows: list[dict[str, Any]], pi: dict[str, Any] | None = None
) -> None:
    """``trials.csv``, ``summary.md`` and ``success_curves.png`` in ``out``, each written atomically."""
    columns = [f"hp.{k}" for k in spec.searched()] + list(CSV_COLUMNS)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: row.get(k, "") for k in columns} for row in rows)
    atomic_write_text(out / "trials.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", summary_markdown(spec, rows, pi))
    plot_curves(out / "success_curves.png", spec, rows, out)


# --- results ----------------------------------------------------------------------------------


def _groups(spec: SweepSpec, rows: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The rows per configuration (its searched hyperparameters), in first-seen order."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        label = ", ".join(f"{k}={_short(row[f'hp.{k}'])}" for k in spec.searched()) or "defaults"
        groups.setdefault(label, []).append(row)
    return groups


T975: tuple[float, ...] = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)
"""The 97.5 % quantiles of Student's t with 1-10 degrees of freedom (beyond: ``t975``'s expansion)."""


def t975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` >= 1 degrees of freedom.

    ``T975`` up to 10; beyond, the Cornish-Fisher expansion ``z + (z^3 + z) / 4v + (5z^5 + 16z^3 + 3z)
    / 96v^2`` (z = ``stats.Z95``), within 0.1 % of the exact quantile there.
    """
    from .stats import Z95

    if dof <= len(T975):
        return T975[dof - 1]
    z = Z95
    return z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)


def _short(value: str) -> str:
    """A ``trials.csv`` hyperparameter value (JSON) for a label: a float to 4 significant digits."""
    parsed = json.loads(value) if value else value
    return f"{parsed:.4g}" if isinstance(parsed, float) else value


def seed_interval(values: list[float]) -> tuple[float, float] | None:
    """95 % Student-t interval of the mean of ``values`` (one per seed); None for fewer than 2.

    ``mean -+ t975(n - 1) s / sqrt(n)``, s the sample standard deviation.
    """
    n = len(values)
    if n < 2:
        return None
    mean = sum(values) / n
    s = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = t975(n - 1) * s / math.sqrt(n)
    return mean - half, mean + half


def summary_markdown(spec: SweepSpec, rows: list[dict[str, Any]], pi: dict[str, Any] | None = None) -> str:
    """``summary.md``: per configuration, the held-out success over seeds, then PI's on the same episodes.

    Args:
        spec: the sweep's spec.
        rows: the rows of ``trials.csv``.
        pi: ``pi_baseline``'s documents (env id -> ``summarize`` document); None: no PI row.
    """
    lines = [
        f"# Sweep: {spec.algo} on {spec.env_id}",
        "",
        f"Held-out evaluation: {spec.eval_episodes} episodes from seed {spec.eval_seed}; the interval is "
        "the 95 % Student-t interval of the mean over seeds; nominal: the same episodes on the "
        "nominal id (mean and min over seeds).",
        "",
        "| configuration | seeds done | mean | min | max | 95 % interval | contacts / 1k steps "
        "| nominal mean | nominal min | not done |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_summary_line(label, group) for label, group in _groups(spec, rows).items()]
    if pi:
        lines.append(_pi_line(spec, pi))
    return "\n".join(lines) + "\n"


def _mean(values: list[float]) -> str:
    return f"{sum(values) / len(values):.3f}" if values else "-"


def _floats(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key, "") != ""]


def _summary_line(label: str, group: list[dict[str, Any]]) -> str:
    """One configuration's row of ``summary.md``."""
    done = [r for r in group if r["status"] == "done"]
    rates, nominal = _floats(done, "heldout_success"), _floats(done, "nominal_success")
    cells = ["-"] * 4
    if rates:
        ci = seed_interval(rates)
        cells = [_mean(rates), f"{min(rates):.3f}", f"{max(rates):.3f}"]
        cells.append(f"[{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "- (one seed)")
    cells += [_mean(_floats(done, "contacts_per_1k_steps")), _mean(nominal)]
    cells.append(f"{min(nominal):.3f}" if nominal else "-")
    missing = ", ".join(f"seed {r['seed']} {r['status']}" for r in group if r["status"] != "done") or "-"
    seeds = " ".join(str(r["seed"]) for r in done) or "-"
    return f"| {label} | {seeds} | {' | '.join(cells)} | {missing} |"


def _pi_line(spec: SweepSpec, pi: dict[str, Any]) -> str:
    """The PI row of ``summary.md`` (no training seeds: PI has none)."""
    from youbot_env.envs.registration import NOMINAL_ID

    doc, nominal = pi[spec.env_id], pi.get(NOMINAL_ID)
    rate = f"{doc['success_rate']:.3f}"
    nom = f"{nominal['success_rate']:.3f}" if nominal else "-"
    contacts = f"{doc['joint_limit_contacts_per_1k_steps']:.3f}"
    return f"| PI (no residual) | - | {rate} | {rate} | {rate} | - | {contacts} | {nom} | {nom} | - |"


def pi_baseline(spec: SweepSpec, out: Path) -> dict[str, Any]:
    """PI on the held-out episodes of the trained id and the nominal one: env id -> ``summarize`` document.

    With the trials' env kwargs (``train/<algo>.yml`` and the spec's ``hyperparams``), evaluated
    once by the driver and kept in ``out/pi.json`` (a resumed sweep reads it back).
    """
    from youbot_env.envs.registration import NOMINAL_ID

    from .evaluate import evaluate
    from .models import write_json

    path = out / "pi.json"
    key = {"episodes": spec.eval_episodes, "seed": spec.eval_seed}
    if path.is_file():
        kept = json.loads(path.read_text(encoding="utf-8"))
        if kept.get("eval") == key:
            return kept["docs"]
    kwargs = resolved_hyperparams(spec).get("env_kwargs")
    docs = {
        env: evaluate("pi", env, spec.eval_episodes, spec.eval_seed, kwargs)[0]
        for env in dict.fromkeys((spec.env_id, NOMINAL_ID))
    }
    write_json(path, {"eval": key, "docs": docs})
    return docs


def plot_curves(path: Path, spec: SweepSpec, rows: list[dict[str, Any]], out: Path) -> Path:
    """A PNG of the training evaluations' success rate per configuration: mean over seeds, min-max band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, group in _groups(spec, rows).items():
        curves = [
            {d["num_timesteps"]: d["success_rate"] for d in _evaluations(out / r["trial_dir"])} for r in group
        ]
        steps = sorted(set().union(*curves))
        if not steps:
            continue
        table = np.array([[c.get(s, np.nan) for s in steps] for c in curves])
        (line,) = ax.plot(
            steps, np.nanmean(table, axis=0), marker="o", label=f"{label} ({len(curves)} seeds)"
        )
        ax.fill_between(
            steps, np.nanmin(table, axis=0), np.nanmax(table, axis=0), color=line.get_color(), alpha=0.2
        )
    ax.set(xlabel="env steps", ylabel="held-out success rate (training evaluations)", ylim=(-0.02, 1.02))
    ax.set_title(f"{spec.algo} on {spec.env_id}: mean and min-max over seeds")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return save_png(fig, path)


# --- the command line -------------------------------------------------------------------------


def add_sweep_parser(sub: Any, fmt: type[argparse.HelpFormatter] = argparse.HelpFormatter) -> None:
    """Add ``sweep`` to the ``youbot`` parser's subparsers ``sub``."""
    s = sub.add_parser(
        "sweep",
        help="many youbot train runs (seeds, a grid or Optuna) as Ray Tune trials",
        description="Run the trials of SPEC.yml (see train/sweeps/) on Ray: in this process, or on "
        "an existing cluster with --address. Writes trials.csv, summary.md and success_curves.png "
        "into --out; --resume continues a killed sweep.",
        formatter_class=fmt,
    )
    s.add_argument("spec", type=Path, metavar="SPEC.yml", help="the sweep spec")
    s.add_argument("--out", type=Path, required=True, help="the experiment's folder")
    s.add_argument("--address", help="an existing Ray cluster: auto, or ray://host:port")
    s.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep stored in --out (Tune's state is unpickled: only your own sweeps)",
    )
    s.set_defaults(func=cmd_sweep)


def require_ray() -> None:
    """ValueError saying what to install unless Ray (Tune) and Optuna are installed."""
    import importlib.util

    for mod in ("ray", "optuna"):
        if importlib.util.find_spec(mod) is None:
            raise ValueError(f"youbot sweep needs {mod}: pip install 'youbot-env[sweep]'")


def cmd_sweep(args: argparse.Namespace) -> int:
    """``youbot sweep``: check the spec (one line naming a bad key), then run it on Ray."""
    require_ray()
    spec = load_spec(args.spec)
    rows = sweep(spec, args.out, args.address, args.resume)
    done = sum(r["status"] == "done" for r in rows)
    print(f"{done}/{len(rows)} trials done; wrote {Path(args.out) / 'trials.csv'} and summary.md")
    return 0


def seeds_spec(train_args: argparse.Namespace, seeds: list[int]) -> SweepSpec:
    """The sweep over seeds only of ``youbot train`` arguments (``train/<algo>.yml``, ``--config``, flags).

    The hyperparameters are resolved as ``youbot train`` resolves them (``load_hyperparams`` of
    ``--config``, then the flags; ``--max-episode-steps`` over the env kwargs) and become the
    spec's fixed ones; ``--torch-threads`` is the CPUs per trial; the held-out evaluation is the
    spec's default (200 episodes from seed 1000).

    Raises:
        TypeError, ValueError: as ``parse_spec``.
    """
    from .cli import TRAIN_FLAGS

    hp = load_hyperparams(train_args.algo, train_args.env, train_args.config)
    flags = {key: getattr(train_args, flag) for flag, key in TRAIN_FLAGS.items() if key != "n_timesteps"}
    hp.update({k: v for k, v in flags.items() if v is not None})
    if getattr(train_args, "max_episode_steps", None) is not None:
        hp["env_kwargs"] = {
            **dict(hp.get("env_kwargs") or {}),
            "max_episode_steps": train_args.max_episode_steps,
        }
    doc = {
        "algo": train_args.algo,
        "env": train_args.env,
        "seeds": list(seeds),
        "hyperparams": hp,
        "timesteps": train_args.timesteps,
        "cpus_per_trial": train_args.torch_threads,
    }
    return parse_spec({k: v for k, v in doc.items() if v is not None})


def main(argv: list[str] | None = None) -> int:
    """``python -m train.sweep SPEC.yml --out DIR``: ``youbot sweep`` without the ``youbot`` parser."""
    import sys

    from youbot_env.capstone import arguments

    parser = argparse.ArgumentParser(prog="youbot")
    add_sweep_parser(parser.add_subparsers(required=True))
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    try:
        return cmd_sweep(args)
    except (TypeError, ValueError, FileNotFoundError) as exc:
        return arguments.fail("youbot", exc)


__all__ = [
    "SPEC_KEYS",
    "SweepSpec",
    "add_sweep_parser",
    "check_out",
    "cmd_sweep",
    "load_spec",
    "parse_spec",
    "pi_baseline",
    "require_ray",
    "run_trial",
    "seeds_spec",
    "summary_markdown",
    "sweep",
    "trial_row",
    "write_results",
]

if __name__ == "__main__":
    raise SystemExit(main())

"""``youbot sweep SPEC.yml --out DIR``: many ``youbot train`` runs as the trials of one Ray Tune experiment.

A trial (``run_trial``) is one ``youbot train`` run in ``DIR/<trial id>_seed<seed>/`` (``..._idx<i>``
for the i-th seed under Optuna), then the held-out evaluation of its ``best_model.zip``
(``heldout.json``) and, off the nominal ``YoubotPickAndPlace-v0``, the same episodes on it
(``nominal.json``: does the residual cost anything where PI already succeeds?). It reports each
training evaluation (``evaluations.jsonl``) as ``success_rate`` at ``env_steps``, which the optional
ASHA scheduler stops trials on (a stopped trial has no held-out report: ``trials.csv`` says
``stopped``). The spec is :mod:`train.sweep_spec`'s, the report :mod:`train.sweep_report`'s.

``ray.init(address)``: no address starts Ray in this process; ``auto`` or ``ray://host:port`` joins
a cluster, where ``DIR`` (the experiment's storage) must be a path every node shares. ``--resume``
is ``tune.Tuner.restore``: finished trials are kept, the others start again (from the newest
``youbot train`` checkpoint in their folder; one whose ``heldout.json`` was written reports it).
Needs the ``sweep`` and ``rl`` extras.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

from youbot_env.capstone import arguments
from youbot_env.envs.registration import NOMINAL_ID

from .checkpoints import newest_checkpoint, read_evaluations
from .evaluate import evaluate
from .models import require_rl, write_json
from .run_folder import claim, refuse_previous_run
from .sweep_report import METRIC, TIME_ATTR, baselines_of, trial_row, write_results
from .sweep_spec import SEED_INDEX, SweepSpec, load_spec, resolved_hyperparams, trial_overrides, trial_seed


def run_trial(config: dict[str, Any], spec: SweepSpec, experiment: str) -> None:
    """One Ray Tune trial: a ``youbot train`` run in the trial's folder, then the held-out evaluation.

    The trial's folder is ``experiment/<trial dir name>``, written in place (not Ray's local
    staging copy of it, ``get_trial_dir()``, which Ray copies to the storage path: a copy would
    turn the ``checkpoint`` symlink into a folder and keep removed checkpoints). A folder holding
    a complete ``youbot train`` checkpoint (a trial restarted by ``--resume``) resumes from it; one
    holding ``heldout.json`` (restarted between its evaluation and its report) reports it and
    ``nominal.json`` again, running and writing nothing.
    """
    import ray
    from ray import tune

    from .train import plan_run, write_run_files

    require_rl(spec.cpus)
    out = Path(experiment) / Path(tune.get_context().get_trial_dir()).name
    node = ray.get_runtime_context().get_node_id()
    where = {"node_id": node, "node_ip": ray.util.get_node_ip_address(), "host": socket.gethostname()}
    held = out / "heldout.json"
    if not held.is_file():  # else a trial restarted after its evaluation: reported, not run again
        seed, overrides = trial_seed(spec, config), trial_overrides(spec, config)
        resume = newest_checkpoint(out) is not None
        run = plan_run(spec.algo, spec.env_id, seed, out, None, overrides, None, resume)
        write_run_files(run, {"sweep": True, "config": config, "seed": seed, "resume": resume})
        start = time.perf_counter()
        result = _train_reporting(run, where)
        doc, _ = evaluate(str(out / "best_model.zip"), spec.env_id, spec.eval_episodes, spec.eval_seed)
        write_json(held, {**doc, TIME_ATTR: result.steps, "wall_s": time.perf_counter() - start})
    heldout = heldout_metrics(json.loads(held.read_text(encoding="utf-8")))
    tune.report({**heldout, **where, **nominal_metrics(spec, out)})


def heldout_metrics(doc: dict[str, Any]) -> dict[str, Any]:
    """The last report of a trial: its ``heldout.json`` (``train.stats.summarize``, steps and wall s)."""
    low, high = doc["success_ci95"]
    return {
        METRIC: doc["success_rate"],
        TIME_ATTR: doc[TIME_ATTR],
        "heldout_successes": doc["successes"],
        "heldout_episodes": doc["episodes"],
        "heldout_ci95_low": low,
        "heldout_ci95_high": high,
        "contacts_per_1k_steps": doc["joint_limit_contacts_per_1k_steps"],
        "wall_s": doc["wall_s"],
    }


def nominal_metrics(spec: SweepSpec, out: Path) -> dict[str, Any]:
    """The trial's model on the nominal id, the held-out episodes (``out/nominal.json``); {} on it."""
    if spec.env_id == NOMINAL_ID:
        return {}
    path = out / "nominal.json"
    if not path.is_file():  # a restarted trial keeps the one it wrote
        doc, _ = evaluate(str(out / "best_model.zip"), NOMINAL_ID, spec.eval_episodes, spec.eval_seed)
        write_json(path, doc)
    doc = json.loads(path.read_text(encoding="utf-8"))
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
        lines = read_evaluations(run.out)
        for doc in lines[seen:]:
            tune.report({METRIC: doc["success_rate"], TIME_ATTR: int(doc["num_timesteps"]), **where})
        seen = max(seen, len(lines))
        if not alive:
            break
        worker.join(timeout=1.0)
    if "error" in box:
        raise box["error"]
    return box["result"]


def tune_setup(spec: SweepSpec) -> tuple[dict[str, Any], Any]:
    """(param_space, ``tune.TuneConfig``): the grid crossed with the seeds, or Optuna repeated per seed."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    scheduler = None
    if spec.asha:
        # max_t one step past the budget (a trial's env steps): ASHA stops a trial that reaches
        # max_t, and a trial's last training evaluation and its held-out report are both at the budget.
        budget = spec.timesteps or resolved_hyperparams(spec)["n_timesteps"]
        scheduler = ASHAScheduler(time_attr=TIME_ATTR, max_t=budget + 1, **spec.asha)
    common = {"metric": METRIC, "mode": "max", "scheduler": scheduler, "trial_dirname_creator": trial_dirname}
    if spec.optuna is None:
        space = {k: tune.grid_search(v) for k, v in spec.grid.items()}
        return {**space, "seed": tune.grid_search(list(spec.seeds))}, tune.TuneConfig(**common)
    from ray.tune.search import Repeater
    from ray.tune.search.optuna import OptunaSearch

    space = {}
    for key, dom in spec.optuna["space"].items():
        ((kind, args),) = dom.items()
        space[key] = tune.choice(args) if kind == "choice" else getattr(tune, kind)(*args)
    n = len(spec.seeds)
    search = Repeater(OptunaSearch(), repeat=n)
    return space, tune.TuneConfig(search_alg=search, num_samples=spec.optuna["samples"] * n, **common)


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
    spec: SweepSpec,
    out: Path,
    address: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    what: str = "trials",
) -> list[dict[str, Any]]:
    """Run (or resume) the sweep on Ray, write ``trials.csv``, ``summary.md``, ``success_curves.png``, say so.

    ``out``'s lock (``run_folder.claim``) is held from before Ray starts until the report is written.

    Args:
        spec: from ``load_spec``/``parse_spec``.
        out: the experiment's folder.
        address: ``ray.init``'s address (None: start Ray in this process).
        resume: continue the sweep stored in ``out`` (``tune.Tuner.restore``).
        overwrite: remove the sweep (or run) stored in ``out`` first.
        what: what the printed count of finished trials counts (``"seeds"`` for ``train --seeds``).

    Returns:
        The rows of ``trials.csv``.
    """
    import ray

    out = Path(out).resolve()
    check_out(out, resume, overwrite)
    with claim(out, resume, overwrite):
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
        write_results(spec, out, rows, baselines_of(spec, out))
    done = sum(r["status"] == "done" for r in rows)
    print(f"{done}/{len(rows)} {what} done; wrote {out / 'trials.csv'} and summary.md")
    return rows


def check_out(out: Path, resume: bool, overwrite: bool = False) -> None:
    """Check ``--out`` before Ray starts: a sweep to resume, or no sweep yet (or one to overwrite).

    Raises:
        ValueError: ``out`` is a file, or holds a sweep or a run and neither ``resume`` nor
            ``overwrite`` is given (``run_folder.refuse_previous_run``).
        FileNotFoundError: ``resume`` and no sweep in ``out``.
    """
    from ray import tune

    if out.is_file():
        raise ValueError(f"--out {out} is a file")
    if resume and not tune.Tuner.can_restore(str(out)):
        raise FileNotFoundError(f"--resume: no sweep to resume in {out}")
    refuse_previous_run(out, resume, overwrite)


def add_sweep_parser(sub: Any, fmt: type[argparse.HelpFormatter] = argparse.HelpFormatter) -> None:
    """Add ``sweep`` to the ``youbot`` parser's subparsers ``sub``."""
    s = sub.add_parser(
        "sweep",
        help="many youbot train runs (seeds, a grid or Optuna) as Ray Tune trials",
        description="Run the trials of SPEC.yml (see train/sweeps/) on Ray: in this process, or on "
        "an existing cluster with --address. Writes trials.csv, summary.md and success_curves.png "
        "into --out; --resume continues a killed sweep; a --out that holds a sweep is refused otherwise.",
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
    s.add_argument("--overwrite", action="store_true", help="remove the sweep stored in --out and run anew")
    s.set_defaults(func=cmd_sweep)


def require_ray() -> None:
    """ValueError saying what to install unless Ray (Tune) and Optuna are installed."""
    for mod in ("ray", "optuna"):
        if importlib.util.find_spec(mod) is None:
            raise ValueError(f"youbot sweep needs {mod}: pip install 'youbot-env[sweep]'")


def cmd_sweep(args: argparse.Namespace) -> int:
    """``youbot sweep``: check the spec (one line naming a bad key), then run it on Ray."""
    require_ray()
    sweep(load_spec(args.spec), args.out, args.address, args.resume, args.overwrite)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m train.sweep SPEC.yml --out DIR``: ``youbot sweep`` without the ``youbot`` parser."""
    parser = argparse.ArgumentParser(prog="youbot")
    add_sweep_parser(parser.add_subparsers(required=True))
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    try:
        return cmd_sweep(args)
    except arguments.EXPECTED_ERRORS as exc:  # as the youbot command: write errors included
        return arguments.fail("youbot", exc)


if __name__ == "__main__":
    raise SystemExit(main())

"""The report of a ``youbot sweep``: ``trials.csv``, ``summary.md`` and ``success_curves.png`` in its folder.

A configuration is the set of trials that share the searched hyperparameters (one per seed).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from youbot_env.core.atomic import atomic_write_text
from youbot_env.envs.registration import NOMINAL_ID

from .baselines import SEED_COLUMNS, baseline_lines, hand_baselines, seed_cells, versus_cell
from .checkpoints import read_evaluations
from .plots import plot_curves
from .sweep_spec import SweepSpec, resolved_hyperparams, trial_seed

METRIC, TIME_ATTR = "success_rate", "env_steps"
"""What trials report and ASHA stops on (maximised), and its time axis."""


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
    spec: SweepSpec, out: Path, rows: list[dict[str, Any]], baselines: dict[str, Any] | None = None
) -> None:
    """``trials.csv``, ``summary.md`` and ``success_curves.png`` in ``out``, each written atomically."""
    columns = [f"hp.{k}" for k in spec.searched()] + list(CSV_COLUMNS)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: row.get(k, "") for k in columns} for row in rows)
    atomic_write_text(out / "trials.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", summary_markdown(spec, rows, baselines))
    curves = {label: [_curve(out / r["trial_dir"]) for r in rs] for label, rs in _groups(spec, rows).items()}
    title = f"{spec.algo} on {spec.env_id}: mean and min-max over seeds"
    plot_curves(out / "success_curves.png", curves, title)


def _curve(trial_dir: Path) -> dict[int, float]:
    """A trial's training evaluations: env steps -> success rate."""
    return {d["num_timesteps"]: d["success_rate"] for d in read_evaluations(trial_dir)}


def _groups(spec: SweepSpec, rows: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The rows per configuration (its searched hyperparameters), in first-seen order."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        label = ", ".join(f"{k}={_short(row[f'hp.{k}'])}" for k in spec.searched()) or "defaults"
        groups.setdefault(label, []).append(row)
    return groups


def _short(value: str) -> str:
    """A ``trials.csv`` hyperparameter value (JSON) for a label: a float to 4 significant digits."""
    parsed = json.loads(value) if value else value
    return f"{parsed:.4g}" if isinstance(parsed, float) else value


def summary_markdown(
    spec: SweepSpec, rows: list[dict[str, Any]], baselines: dict[str, Any] | None = None
) -> str:
    """``summary.md``: per configuration, ``baselines.seed_cells`` over seeds, then the hand baselines'.

    Args:
        spec: the sweep's spec.
        rows: the rows of ``trials.csv``.
        baselines: ``baselines_of``'s documents (policy -> env id -> ``summarize`` document); None: no rows.
    """
    lines = [
        f"# Sweep: {spec.algo} on {spec.env_id}",
        "",
        f"Held-out evaluation: {spec.eval_episodes} episodes from seed {spec.eval_seed}. Over seeds: "
        "the interquartile mean and its stratified-bootstrap 95 % interval (train.stats); minus best "
        "hand: the mean over seeds of the success minus the best hand baseline's on the same "
        "episodes (the oracle, which reads the true state, is never that one); nominal: the same "
        "episodes on the nominal id (mean and min over seeds).",
        "",
        f"| configuration | seeds done | {' | '.join(SEED_COLUMNS)} | contacts / 1k steps "
        "| nominal mean | nominal min | not done |",
        "|---" * (len(SEED_COLUMNS) + 6) + "|",
    ]
    groups = _groups(spec, rows).items()
    lines += [_summary_line(label, group, baselines, spec.env_id) for label, group in groups]
    lines += baseline_lines(baselines, spec.env_id, NOMINAL_ID)
    return "\n".join(lines) + "\n"


def _mean(values: list[float]) -> str:
    return f"{sum(values) / len(values):.3f}" if values else "-"


def _floats(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key, "") != ""]


def _summary_line(label: str, group: list[dict[str, Any]], baselines: Any, env_id: str) -> str:
    """One configuration's row of ``summary.md``."""
    done = [r for r in group if r["status"] == "done"]
    rates, nominal = _floats(done, "heldout_success"), _floats(done, "nominal_success")
    cells = [*seed_cells(rates), versus_cell(rates, baselines, env_id)]
    cells += [_mean(_floats(done, "contacts_per_1k_steps")), _mean(nominal)]
    cells.append(f"{min(nominal):.3f}" if nominal else "-")
    missing = ", ".join(f"seed {r['seed']} {r['status']}" for r in group if r["status"] != "done") or "-"
    seeds = " ".join(str(r["seed"]) for r in done) or "-"
    return f"| {label} | {seeds} | {' | '.join(cells)} | {missing} |"


def baselines_of(spec: SweepSpec, out: Path) -> dict[str, Any]:
    """``baselines.hand_baselines`` on the trained and nominal ids, with the trials' env kwargs."""
    kwargs = resolved_hyperparams(spec).get("env_kwargs")
    return hand_baselines(out, (spec.env_id, NOMINAL_ID), spec.eval_episodes, spec.eval_seed, kwargs)

"""The report of a ``youbot sweep``: ``trials.csv``, ``summary.md`` and ``success_curves.png`` in its folder.

``trial_row`` turns a trial's config and last report into a ``trials.csv`` row (``CSV_COLUMNS``);
``summary_markdown`` groups the rows per configuration (its searched hyperparameters) and gives
the held-out success over seeds (mean, min, max, the 95 % Student-t interval,
``stats.seed_interval``), the nominal id's, and PI's on the same episodes (``pi_baseline``, kept
in ``pi.json``); the curves are each trial's training evaluations (``evaluations.jsonl``,
``plots.plot_curves``).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from youbot_env.core.atomic import atomic_write_text
from youbot_env.envs.registration import NOMINAL_ID

from .checkpoints import read_evaluations
from .evaluate import evaluate
from .models import write_json
from .plots import plot_curves
from .stats import seed_interval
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


__all__ = [
    "CSV_COLUMNS",
    "METRIC",
    "TIME_ATTR",
    "pi_baseline",
    "summary_markdown",
    "trial_row",
    "write_results",
]

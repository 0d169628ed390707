"""A sweep's summary cells: each configuration over seeds, and the hand baselines on the same episodes.

Every learned result sits beside what the hand policies (``BASELINES``) get on the same held-out
episodes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .stats import seed_statistics, stratified_bootstrap_ci

BASELINES: dict[str, str] = {
    "pi": "PI (no residual)",
    "camera": "camera (PI + camera correction)",
    "camera_memory": "camera_memory (camera + last-frame memory)",
    "camera_identify": "camera_identify (camera_memory + identified latency)",
    "oracle": "oracle (privileged: the true camera frames)",
}
"""The hand policies of every summary (``agents.HAND_POLICIES`` names) -> their row's label."""
PRIVILEGED: frozenset[str] = frozenset({"oracle"})
"""Baselines that read the true state: shown, never the one a result is compared with."""
SEED_COLUMNS: tuple[str, ...] = ("mean", "IQM", "IQM 95 % interval", "min", "max", "minus best hand")
"""The columns ``seed_cells`` and ``versus_cell`` fill, in order."""


def hand_baselines(
    out: Path, env_ids: tuple[str, ...], episodes: int, seed: int, env_kwargs: dict[str, Any] | None
) -> dict[str, dict[str, Any]]:
    """Each hand policy on the held-out episodes of each env id: name -> env id -> ``summarize`` document.

    Evaluated once with the trials' env kwargs and kept in ``out/<name>.json`` (a resumed sweep
    reads it back when its episodes are the same).

    Args:
        out: the sweep's folder.
        env_ids: the trained id, then the nominal one (once when they are the same).
        episodes: held-out episodes, episode i with seed ``seed + i``.
        seed: the first held-out seed.
        env_kwargs: env arguments of the trials (``train/<algo>.yml`` and the spec's).
    """
    from .evaluate import evaluate
    from .models import write_json

    key = {"episodes": episodes, "seed": seed, "env_ids": list(env_ids), "env_kwargs": env_kwargs or {}}
    docs = {}
    for name in BASELINES:
        path = out / f"{name}.json"
        kept = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        if kept.get("eval") != key:
            envs = dict.fromkeys(env_ids)
            kept = {"eval": key, "docs": {e: evaluate(name, e, episodes, seed, env_kwargs)[0] for e in envs}}
            write_json(path, kept)
        docs[name] = kept["docs"]
    return docs


def seed_cells(rates: list[float]) -> list[str]:
    """The mean, IQM, IQM interval, min and max cells of one configuration's per-seed success rates."""
    if not rates:
        return ["-"] * 5
    d = seed_statistics(rates)
    lo, hi = d["iqm_ci95"]
    interval = f"[{lo:.3f}, {hi:.3f}]" if len(rates) > 1 else "- (one seed)"
    return [f"{d['mean']:.3f}", f"{d['iqm']:.3f}", interval, f"{d['min']:.3f}", f"{d['max']:.3f}"]


def best_hand(baselines: dict[str, dict[str, Any]] | None, env_id: str) -> str | None:
    """The non-privileged baseline with the highest success on ``env_id`` (the first on a tie)."""
    docs = {n: d[env_id] for n, d in (baselines or {}).items() if n not in PRIVILEGED and env_id in d}
    return max(docs, key=lambda n: docs[n]["success_rate"], default=None)


def versus_cell(rates: list[float], baselines: dict[str, dict[str, Any]] | None, env_id: str) -> str:
    """Mean over seeds of (the seed's success - ``best_hand``'s on the same episodes), bootstrap interval."""
    best = best_hand(baselines, env_id)
    if not rates or best is None:
        return "-"
    diffs = [r - baselines[best][env_id]["success_rate"] for r in rates]  # type: ignore[index]
    mean = sum(diffs) / len(diffs)
    if len(diffs) == 1:
        return f"{mean:+.3f}"
    lo, hi = stratified_bootstrap_ci(diffs, np.mean)
    return f"{mean:+.3f} [{lo:+.3f}, {hi:+.3f}]"


def baseline_lines(baselines: dict[str, dict[str, Any]] | None, env_id: str, nominal_id: str) -> list[str]:
    """The hand policies' rows of ``summary.md`` (no training seeds: one value per column).

    Columns as the configurations': seeds done, the ``SEED_COLUMNS``, contacts per 1k steps,
    nominal mean and min, not done.
    """
    lines, best = [], best_hand(baselines, env_id)
    for name, docs in (baselines or {}).items():
        doc, nominal = docs[env_id], docs.get(nominal_id)
        rate = f"{doc['success_rate']:.3f}"
        nom = f"{nominal['success_rate']:.3f}" if nominal else "-"
        versus = versus_cell([doc["success_rate"]], baselines, env_id) if name != best else "-"
        cells = ["-", rate, rate, "-", rate, rate, versus, f"{doc['joint_limit_contacts_per_1k_steps']:.3f}"]
        lines.append(f"| {BASELINES.get(name, name)} | {' | '.join(cells)} | {nom} | {nom} | - |")
    return lines

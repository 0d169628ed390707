"""The figures: the ``youbot eval --compare`` plot and the success curves of ``youbot sweep``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from youbot_env.capstone.report import save_png
from youbot_env.core import validate as checks

from .stats import EpisodeStats, policy_label


def plot_compare(path: Path, docs: list[dict[str, Any]], stats: list[EpisodeStats]) -> Path:
    """Write a PNG: success rates with Wilson 95 % intervals, and per-episode mean |X_err| boxes.

    Args:
        path: the PNG to write (atomically, ``core.atomic``: a killed writer leaves the old file or none).
        docs: one ``summarize`` document per policy.
        stats: the ``EpisodeStats`` of each document, same order.

    Returns:
        ``path``.

    Raises:
        TypeError: ``path`` is not a path.
        ValueError: no documents, not one ``stats`` per document, or ``path`` is a folder or
            lies under a file.
    """
    path = checks.output_path(path, "path")
    if not docs or len(docs) != len(stats):
        raise ValueError(f"plot_compare needs one stats per document, >= 1, got {len(docs)} and {len(stats)}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [policy_label(d["policy"]).replace("/", "/\n") for d in docs]  # two lines: no overlap
    rates = np.array([d["success_rate"] for d in docs])
    ci = np.array([d["success_ci95"] for d in docs])
    x = np.arange(len(docs))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(4 + 2 * len(docs), 4.5))
    ax1.bar(x, rates, yerr=np.abs(ci.T - rates), capsize=6, color="tab:blue")
    ax1.set(xticks=x, xticklabels=labels, ylim=(0, 1.05), ylabel="success rate (95 % Wilson CI)")
    ax1.set_title(f"{docs[0]['env_id']}, {docs[0]['episodes']} episodes")
    ax2.boxplot([s.mean_xerr for s in stats])
    ax2.set_xticks(x + 1, labels)
    ax2.set(ylabel="episode mean |X_err|", title="tracking error")
    fig.tight_layout()
    return save_png(fig, path)


def plot_curves(path: Path, curves: dict[str, list[dict[int, float]]], title: str) -> Path:
    """Write a PNG of success rate against env steps: per label, the mean over its curves and a min-max band.

    Args:
        path: the PNG to write (atomically).
        curves: label -> one curve per seed, each env steps -> success rate (a seed's missing
            steps are left out of that step's mean and band); labels without steps are skipped.
        title: the plot's title.

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, group in curves.items():
        steps = sorted(set().union(*group))
        if not steps:
            continue
        table = np.array([[c.get(s, np.nan) for s in steps] for c in group])
        (line,) = ax.plot(steps, np.nanmean(table, axis=0), marker="o", label=f"{label} ({len(group)} seeds)")
        ax.fill_between(
            steps, np.nanmin(table, axis=0), np.nanmax(table, axis=0), color=line.get_color(), alpha=0.2
        )
    ax.set(xlabel="env steps", ylabel="held-out success rate (training evaluations)", ylim=(-0.02, 1.02))
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return save_png(fig, path)

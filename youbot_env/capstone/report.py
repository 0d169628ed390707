"""Output of a capstone run: the X_err plot and the text log, both written atomically."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.atomic import atomic_path

XERR_LABELS: tuple[str, ...] = (
    "omega_x (rad)", "omega_y (rad)", "omega_z (rad)", "v_x (m)", "v_y (m)", "v_z (m)",
)  # fmt: skip
"""Names and units of the six X_err components, (omega; v) in {e}."""


def plot_xerr(path: str | os.PathLike[str], X_err: NDArray[np.float64], dt: float, title: str) -> Path:
    """Plot the six X_err components against time and save a PNG atomically.

    Args:
        path: output .png path.
        X_err: (M, 6) error twists, (omega; v) in {e}, rad and m.
        dt: time between rows, s.
        title: figure title.

    Returns:
        The written path.

    Raises:
        TypeError: ``path`` is not a path.
        ValueError: ``X_err`` not a finite (M, 6) array, M >= 1; ``dt`` not finite > 0; a bad ``path``.
    """
    path = checks.output_path(path, "path")
    X_err = checks.as_array(X_err, "X_err", (6,))
    if X_err.ndim != 2 or len(X_err) == 0:
        raise ValueError(f"X_err must have shape (M, 6) with M >= 1, got {X_err.shape}")
    dt = checks.positive(dt, "dt")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(X_err)) * dt
    fig, (ax_w, ax_v) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i in range(3):
        ax_w.plot(t, X_err[:, i], label=XERR_LABELS[i])
        ax_v.plot(t, X_err[:, 3 + i], label=XERR_LABELS[3 + i])
    ax_w.set_ylabel("angular error (rad)")
    ax_v.set_ylabel("linear error (m)")
    ax_v.set_xlabel("time (s)")
    for ax in (ax_w, ax_v):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    ax_w.set_title(title)
    fig.tight_layout()
    return save_png(fig, path, dpi=110)


def save_png(fig: Any, path: str | os.PathLike[str], dpi: int = 100) -> str | os.PathLike[str]:
    """Write the matplotlib figure ``fig`` to ``path`` as a PNG, atomically, and close it.

    Returns:
        ``path``.
    """
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path


def format_log(command: str, parameters: Mapping[str, Any], results: Mapping[str, Any]) -> str:
    """Render the run log: the call, every parameter and the results, one ``key: value`` a line."""

    def fmt(v: Any) -> str:
        if isinstance(v, np.ndarray):
            return np.array2string(v, precision=6, separator=", ", max_line_width=10_000)
        return str(v)

    lines = ["# youbot run log", f"command: {command}", "", "[parameters]"]
    lines += [f"{k}: {fmt(v)}" for k, v in parameters.items()]
    lines += ["", "[results]"]
    lines += [f"{k}: {fmt(v)}" for k, v in results.items()]
    return "\n".join(lines) + "\n"

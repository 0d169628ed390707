"""Statistics: per-episode arrays, the Wilson interval, the summary document and its table, seed intervals.

``summarize`` turns ``EpisodeStats`` into the ``EVAL_KEYS`` document that ``youbot eval --json``
writes; ``format_table`` prints documents one row per policy; ``seed_interval`` is the Student-t
interval of a mean over training seeds (``youbot sweep``'s summary).

Example:
    >>> stats = EpisodeStats.of(
    ...     success=[True, False], length=[100, 50], mean_xerr=[0.01, 0.03], max_xerr=[0.1, 0.2],
    ...     grasp_error=[0.004], joint_limit_contacts=[1, 2], ret=[-1.0, -2.0])
    >>> doc = summarize(stats, "pi", "YoubotPickAndPlace-v0", 0)
    >>> doc["successes"], doc["joint_limit_contacts"], doc["joint_limit_contacts_per_1k_steps"]
    (1, 3, 20.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from youbot_env.core import validate as checks

EVAL_KEYS: tuple[str, ...] = (
    "policy",
    "env_id",
    "episodes",
    "seed",
    "successes",
    "success_rate",
    "success_ci95",
    "mean_tracking_error",
    "max_tracking_error",
    "mean_grasp_error",
    "joint_limit_contacts",
    "joint_limit_contacts_per_1k_steps",
    "mean_episode_length",
    "mean_return",
)
"""Keys of the ``youbot eval --json`` document."""
Z95: float = 1.959963984540054
"""The 97.5 % quantile of the standard normal: the z of a two-sided 95 % interval."""


@dataclass(frozen=True)
class EpisodeStats:
    """Per-episode results of an evaluation, one entry per episode (episode i has seed S + i).

    Attributes:
        success: (n,) bool, ``info["is_success"]`` of the episode's last step.
        length: (n,) int, env steps.
        mean_xerr: (n,) mean of |X_err| (2-norm of the 6-vector, rad and m mixed) over the reset
            state and every step.
        max_xerr: (n,) its maximum.
        grasp_error: (k,) m, distance of the seen cube centre from the grasp point when the
            gripper closed, for the k <= n episodes where it closed.
        joint_limit_contacts: (n,) int, ``info["joint_limit_contacts_total"]`` at the end.
        ret: (n,) the sum of the env's rewards (the env's own, whatever reward a residual
            agent was trained on, so policies compare).
    """

    success: NDArray[np.bool_]
    length: NDArray[np.int64]
    mean_xerr: NDArray[np.float64]
    max_xerr: NDArray[np.float64]
    grasp_error: NDArray[np.float64]
    joint_limit_contacts: NDArray[np.int64]
    ret: NDArray[np.float64]

    @classmethod
    def of(cls, **fields: ArrayLike) -> EpisodeStats:
        """Build from array-likes, each converted to its field's dtype.

        Raises:
            TypeError: a field missing or unknown.
            ValueError: a field that is not 1-D, not finite, or whose length is not the number
                of episodes (``grasp_error``: at most that many).
        """
        kinds = {"success": bool, "length": np.int64, "joint_limit_contacts": np.int64}
        names = set(cls.__dataclass_fields__)
        if set(fields) != names:
            raise TypeError(f"EpisodeStats.of needs the fields {sorted(names)}, got {sorted(fields)}")
        arrays = {k: np.asarray(v, dtype=kinds.get(k, np.float64)) for k, v in fields.items()}
        n = arrays["success"].shape[0] if arrays["success"].ndim == 1 else -1
        for k, a in arrays.items():
            if a.ndim != 1 or (a.shape[0] > n if k == "grasp_error" else a.shape[0] != n):
                raise ValueError(f"{k} must be a 1-D array of the {n} episodes' values, got shape {a.shape}")
            if a.dtype == np.float64 and not np.isfinite(a).all():
                raise ValueError(f"{k} must be finite, got {a[~np.isfinite(a)][0]}")
        return cls(**arrays)

    @classmethod
    def concatenate(cls, parts: list[EpisodeStats]) -> EpisodeStats:
        """The episodes of ``parts``, in order."""
        names = cls.__dataclass_fields__
        return cls.of(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names})


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a success probability (95 % by default).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with p = successes / n.

    Args:
        successes: number of successes, 0 <= successes <= n.
        n: number of trials, > 0.
        z: normal quantile.

    Returns:
        (low, high) in [0, 1].

    Raises:
        TypeError: ``successes`` or ``n`` is not an integer, or ``z`` not a number.
        ValueError: n < 1, successes outside [0, n], or z not a finite number > 0.

    Example:
        >>> tuple(round(v, 4) for v in wilson_interval(45, 50))
        (0.7864, 0.9565)
    """
    n = checks.integer(n, "n", low=1)
    successes = checks.integer(successes, "successes", low=0, high=n)
    z = checks.number(z, "z", low=0.0, open_low=True)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # The bounds at p = 0 and p = 1 are exactly 0 and 1; the formula rounds them by an ulp.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def summarize(stats: EpisodeStats, policy: str, env_id: str, seed: int) -> dict[str, Any]:
    """The ``EVAL_KEYS`` document of an evaluation (plain Python numbers, JSON-ready)."""
    n = len(stats.success)
    k = int(stats.success.sum())
    low, high = wilson_interval(k, n)
    contacts = int(stats.joint_limit_contacts.sum())
    return {
        "policy": policy,
        "env_id": env_id,
        "episodes": n,
        "seed": seed,
        "successes": k,
        "success_rate": k / n,
        "success_ci95": [low, high],
        "mean_tracking_error": float(np.mean(stats.mean_xerr)),
        "max_tracking_error": float(np.max(stats.max_xerr)),
        "mean_grasp_error": float(np.mean(stats.grasp_error)) if stats.grasp_error.size else None,
        "joint_limit_contacts": contacts,
        # A policy whose grasps fail ends its episodes early (closing on nothing terminates), so
        # it has fewer steps in which to touch a limit: the rate is the fair comparison.
        "joint_limit_contacts_per_1k_steps": 1000.0 * contacts / max(int(stats.length.sum()), 1),
        "mean_episode_length": float(np.mean(stats.length)),
        "mean_return": float(np.mean(stats.ret)),
    }


T975: tuple[float, ...] = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)
"""The 97.5 % quantiles of Student's t with 1-10 degrees of freedom (beyond: ``t975``'s expansion)."""


def t975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` >= 1 degrees of freedom.

    ``T975`` up to 10; beyond, the Cornish-Fisher expansion ``z + (z^3 + z) / 4v + (5z^5 + 16z^3 + 3z)
    / 96v^2`` (z = ``Z95``), within 0.1 % of the exact quantile there.
    """
    if dof <= len(T975):
        return T975[dof - 1]
    z = Z95
    return z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)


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


def policy_label(policy: str) -> str:
    """A short name of an evaluated policy: ``"pi"``, or the model zip with its folder.

    Example:
        >>> policy_label("agents/models/sac_perturbed/model.zip")
        'sac_perturbed/model.zip'
    """
    if policy == "pi":
        return policy
    path = Path(policy)
    return f"{path.parent.name}/{path.name}" if path.parent.name else path.name


def format_table(docs: list[dict[str, Any]]) -> str:
    """A text table of evaluation documents, one row per policy."""
    head = f"{'policy':<28} {'success':>9} {'95% CI':>15} {'mean|Xerr|':>11} {'max|Xerr|':>10} "
    head += f"{'jl contacts':>11} {'/1k steps':>9} {'length':>8}"
    lines = [head, "-" * len(head)]
    for d in docs:
        lo, hi = d["success_ci95"]
        lines.append(
            f"{policy_label(d['policy']):<28} "
            f"{d['successes']:>4}/{d['episodes']:<4} {f'[{lo:.3f}, {hi:.3f}]':>15} "
            f"{d['mean_tracking_error']:>11.4f} {d['max_tracking_error']:>10.4f} "
            f"{d['joint_limit_contacts']:>11} {d['joint_limit_contacts_per_1k_steps']:>9.3f} "
            f"{d['mean_episode_length']:>8.1f}"
        )
    return "\n".join(lines)


__all__ = [
    "EVAL_KEYS",
    "T975",
    "Z95",
    "EpisodeStats",
    "format_table",
    "policy_label",
    "seed_interval",
    "summarize",
    "t975",
    "wilson_interval",
]

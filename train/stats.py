"""Statistics: per-episode arrays, the Wilson interval, the ``youbot eval --json`` document, seed statistics.

Over training seeds, results are reported as Agarwal et al. (2021, "Deep RL at the Edge of the
Statistical Precipice", the ``rliable`` library) recommend: the interquartile mean and its
stratified-bootstrap interval, rliable's method written here in numpy with a seeded generator
(rliable pulls in ``arch`` and ``scipy`` for one resampling loop).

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
        return cls.of(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in cls.__dataclass_fields__})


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


def iqm(scores: ArrayLike, axis: int | None = None) -> Any:
    """Interquartile mean: the mean of the scores left after cutting ``floor(n / 4)`` from each end.

    rliable's ``IQM`` (``scipy.stats.trim_mean(scores, 0.25)``): robust to one outlying seed, yet
    uses half the runs, where the median uses one.

    Args:
        scores: the scores; ``axis`` None: all of them (rliable flattens runs x tasks).
        axis: the axis of the runs.

    Raises:
        ValueError: no scores.

    Example:
        >>> float(iqm([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0]))  # the mean of 2, 3, 4, 5
        3.5
    """
    a = np.asarray(scores, dtype=np.float64)
    a, axis = (a.ravel(), 0) if axis is None else (a, axis)
    n = a.shape[axis]
    if n == 0:
        raise ValueError("iqm needs at least one score, got none")
    cut = n // 4
    return np.mean(np.sort(a, axis=axis).take(np.arange(cut, n - cut), axis=axis), axis=axis)


def stratified_bootstrap_ci(
    scores: ArrayLike, statistic: Any = iqm, reps: int = 10_000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of ``statistic`` under the stratified bootstrap (rliable's method).

    Each of ``reps`` resamples draws, for every task (column) separately, as many runs as it has
    with replacement, and evaluates ``statistic(resample, axis=1)`` on the flattened runs x tasks;
    the interval is the ``(1 -+ confidence) / 2`` quantiles of those values. One task (1-D scores):
    the plain bootstrap over seeds.

    Args:
        scores: (runs,) or (runs, tasks), e.g. each training seed's held-out success rate.
        statistic: f(x, axis) of (reps, k) arrays, e.g. ``iqm`` or ``np.mean``.
        reps: bootstrap resamples, >= 1.
        confidence: in (0, 1] (1: the range of the resampled values).
        seed: seed of the resampling generator (the interval is reproducible).

    Returns:
        (low, high).

    Raises:
        TypeError: a non-integer ``reps`` or ``seed``.
        ValueError: no runs, ``reps`` < 1, ``confidence`` outside (0, 1].

    Example:
        >>> lo, hi = stratified_bootstrap_ci([0.98, 0.97, 0.97, 0.975, 0.975])
        >>> bool(lo <= 0.974 <= hi)
        True
    """
    checks.integer(reps, "reps", low=1)
    checks.integer(seed, "seed")
    confidence = checks.number(confidence, "confidence", low=0.0, high=1.0, open_low=True)
    a = np.asarray(scores, dtype=np.float64)
    a = a[:, None] if a.ndim == 1 else a
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"scores must be (runs,) or (runs, tasks) with runs >= 1, got shape {a.shape}")
    runs, tasks = a.shape
    rows = np.random.default_rng(seed).integers(0, runs, (reps, runs, tasks))
    values = statistic(a[rows, np.arange(tasks)].reshape(reps, -1), axis=1)
    low, high = np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(low), float(high)


def seed_statistics(scores: ArrayLike, **bootstrap: Any) -> dict[str, Any]:
    """A configuration's scores over seeds, as reported: n, mean, IQM, its 95 % interval, min, max.

    Args:
        scores: (runs,) one score per seed (or (runs, tasks)).
        **bootstrap: ``stratified_bootstrap_ci`` arguments (``reps``, ``confidence``, ``seed``).

    Returns:
        ``{"n", "mean", "iqm", "iqm_ci95", "mean_ci95", "min", "max"}``, plain floats.

    Example:
        >>> d = seed_statistics([0.98, 0.97, 0.97, 0.975, 0.975])
        >>> d["mean"], d["iqm"], d["min"], d["max"]
        (0.974, 0.9733333333333333, 0.97, 0.98)
    """
    a = np.asarray(scores, dtype=np.float64)
    return {
        "n": int(a.shape[0]),
        "mean": float(np.mean(a)),
        "iqm": float(iqm(a)),
        "iqm_ci95": stratified_bootstrap_ci(a, iqm, **bootstrap),
        "mean_ci95": stratified_bootstrap_ci(a, np.mean, **bootstrap),
        "min": float(np.min(a)),
        "max": float(np.max(a)),
    }


def paired_difference(
    a: ArrayLike, b: ArrayLike, reps: int = 10_000, confidence: float = 0.95, seed: int = 0
) -> dict[str, Any]:
    """Success of policy A minus policy B on the same episodes, with a paired interval and test.

    Args:
        a: (n,) bool, A's success on episode i.
        b: (n,) bool, B's success on the same episode i (same seed).
        reps: bootstrap resamples of the episode pairs, so what both policies share cancels out.
        confidence: as ``stratified_bootstrap_ci``.
        seed: as ``stratified_bootstrap_ci``.

    Returns:
        ``{"n", "difference", "ci95", "a_only", "b_only", "mcnemar_p"}``: the difference in
        success rate; its paired-bootstrap interval; the episodes only A / only B won; McNemar's
        exact two-sided p-value, ``min(1, 2 P(X <= min(a_only, b_only)))`` for X ~ Bin(a_only +
        b_only, 1/2) (1.0 with no discordant episode).

    Raises:
        ValueError: arrays that are not 1-D of the same length >= 1.

    Example:
        >>> d = paired_difference([True] * 10, [True] * 4 + [False] * 6)
        >>> d["difference"], d["a_only"], d["b_only"], round(d["mcnemar_p"], 4)
        (0.6, 6, 0, 0.0312)
    """
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.ndim != 1 or x.shape != y.shape or x.size == 0:
        raise ValueError(
            f"a and b must be 1-D success arrays of the same episodes, got shapes {x.shape}, {y.shape}"
        )
    a_only, b_only = int((x & ~y).sum()), int((~x & y).sum())
    k, m = min(a_only, b_only), a_only + b_only
    p = min(1.0, 2 * sum(math.comb(m, i) for i in range(k + 1)) / 2**m) if m else 1.0
    diff = x.astype(np.float64) - y
    return {
        "n": int(x.size),
        "difference": float(diff.mean()),
        "ci95": stratified_bootstrap_ci(diff, np.mean, reps, confidence, seed),
        "a_only": a_only,
        "b_only": b_only,
        "mcnemar_p": p,
    }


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

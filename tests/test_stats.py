"""Results over seeds as the field reports them: IQM, stratified bootstrap, paired comparison."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import trim_mean

from train.stats import iqm, paired_difference, seed_statistics, stratified_bootstrap_ci


def test_iqm_is_the_quarter_trimmed_mean() -> None:
    assert iqm([0, 1, 2, 3, 4, 5, 6, 100]) == 3.5  # the mean of 2, 3, 4, 5
    assert iqm([0.9, 1.0]) == pytest.approx(0.95)  # fewer than 4: nothing cut
    assert iqm([1.0, 0.2, 0.97, 0.96, 0.98]) == pytest.approx((0.96 + 0.97 + 0.98) / 3)
    x = np.random.default_rng(3).normal(size=(7, 3))
    assert iqm(x) == pytest.approx(trim_mean(x, 0.25, axis=None))  # rliable's aggregate_iqm
    np.testing.assert_allclose(iqm(x, axis=0), trim_mean(x, 0.25, axis=0))
    with pytest.raises(ValueError, match="iqm needs at least one score"):
        iqm([])


def test_bootstrap_interval_holds_the_mean_and_is_reproducible() -> None:
    x = np.random.default_rng(0).normal(0.5, 0.1, 400)
    lo, hi = stratified_bootstrap_ci(x, np.mean)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(2 * 1.96 * 0.1 / 20, rel=0.15)
    assert stratified_bootstrap_ci(x, np.mean) == (lo, hi)  # seeded
    assert stratified_bootstrap_ci([0.97] * 5) == pytest.approx((0.97, 0.97))
    # Stratified: each task keeps its own runs, so two constant tasks give a mean of exactly 0.5.
    two_tasks = np.array([[0.0, 1.0]] * 6)
    assert stratified_bootstrap_ci(two_tasks, np.mean, reps=500) == (0.5, 0.5)
    # ... and resamples each task's runs on their own, not whole runs: every run below scores 0.5
    # on average (resampling runs would give exactly 0.5), while each task's runs vary.
    crossed = np.array([[0.0, 1.0], [1.0, 0.0]] * 6)
    lo, hi = stratified_bootstrap_ci(crossed, np.mean, reps=2000)
    assert lo < 0.45 and hi > 0.55
    with pytest.raises(ValueError, match="confidence must be a finite number in"):
        stratified_bootstrap_ci(x, confidence=1.5)
    with pytest.raises(ValueError, match="scores must be"):
        stratified_bootstrap_ci([])


def test_seed_statistics_of_five_seeds() -> None:
    d = seed_statistics([0.98, 0.97, 0.97, 0.975, 0.975])
    assert (d["n"], d["min"], d["max"]) == (5, 0.97, 0.98)
    assert d["mean"] == pytest.approx(0.974) and d["iqm"] == pytest.approx(0.97333333)
    lo, hi = d["iqm_ci95"]
    assert 0.97 <= lo <= d["iqm"] <= hi <= 0.98


def test_paired_difference_where_the_answer_is_obvious() -> None:
    d = paired_difference([True] * 10, [True] * 4 + [False] * 6)
    assert (d["difference"], d["a_only"], d["b_only"]) == (0.6, 6, 0)
    assert d["mcnemar_p"] == pytest.approx(2 / 2**6)
    same = paired_difference([True, False, True], [True, False, True])
    assert (same["difference"], same["ci95"], same["mcnemar_p"]) == (0.0, (0.0, 0.0), 1.0)
    # 198 vs 96 of 200, B's wins a subset of A's: the paired interval is far from 0.
    a, b = np.ones(200, bool), np.arange(200) < 96
    a[:2] = False
    far = paired_difference(a, b)
    assert far["difference"] == pytest.approx(0.51) and far["ci95"][0] > 0.4 and far["mcnemar_p"] < 1e-25
    with pytest.raises(ValueError, match="a and b must be 1-D success arrays of the same episodes"):
        paired_difference([True], [True, False])

"""Estimators and stratified bootstrap intervals, checked against hand computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sstats

from gabril_bench.stats import bootstrap as bs


def test_point_estimates_match_the_definitions():
    m = np.array([[1.0, 10.0, 3.0], [2.0, 20.0, 5.0], [3.0, 30.0, 4.0], [4.0, 40.0, 8.0]])  # (runs, tasks)
    assert bs.aggregate_mean(m) == pytest.approx(np.mean(m.mean(axis=0)))
    assert bs.aggregate_median(m) == pytest.approx(np.median(m.mean(axis=0)))
    assert bs.aggregate_iqm(m) == pytest.approx(sstats.trim_mean(m.ravel(), 0.25))
    # IQM by hand: sorted 12 values, drop 3 each side, mean of the middle 6
    assert bs.aggregate_iqm(m) == pytest.approx(np.sort(m.ravel())[3:9].mean())
    assert bs.optimality_gap(np.array([[0.5, 2.0], [0.0, 1.0]])) == pytest.approx(1 - np.mean([0.5, 1, 0, 1]))
    # ragged tasks: per-task arrays of different lengths
    ragged = [np.array([1.0, 2.0]), np.array([10.0, 20.0, 30.0])]
    assert bs.aggregate_mean(ragged) == pytest.approx((1.5 + 20) / 2)


def test_probability_of_improvement_is_mann_whitney_per_task_averaged():
    x = [np.array([1.0, 2.0, 3.0]), np.array([5.0, 5.0])]
    y = [np.array([0.0, 2.0]), np.array([5.0, 5.0])]
    # task 1: pairs (1>0, 1<2, 2>0, 2=2, 3>0, 3>2) -> (4 + 0.5)/6 ; task 2: all ties -> 0.5
    assert bs.probability_of_improvement(x, y) == pytest.approx(((4.5 / 6) + 0.5) / 2)
    u = sstats.mannwhitneyu(x[0], y[0], alternative="greater").statistic / 6
    assert bs._pairwise_greater(x[0], y[0]) == pytest.approx(u)
    iv = bs.probability_of_improvement_interval([np.arange(5.0) + 10], [np.arange(5.0)], reps=200)
    assert iv.point == iv.low == iv.high == 1.0  # dominated in every resample
    with pytest.raises(ValueError, match="align them"):
        bs.probability_of_improvement(x, y[:1])


def test_bootstrap_is_stratified_reproducible_and_brackets_the_point():
    rng = np.random.default_rng(1)
    tasks = [rng.normal(loc, 1.0, size=8) for loc in (0.0, 5.0, 10.0)]
    a = bs.interval_estimates(tasks, reps=500, seed=3)
    b = bs.interval_estimates(tasks, reps=500, seed=3)
    assert a == b  # fixed seed, same intervals
    for iv in a.values():
        assert iv.low <= iv.point <= iv.high
    # stratified: constant tasks never mix, so the mean's interval is degenerate
    const = [np.full(4, 1.0), np.full(6, 3.0)]
    iv = bs.interval_estimates(const, reps=300)["mean"]
    assert iv.low == iv.point == iv.high == 2.0
    # the vectorised bootstrap equals the generic loop with the same generator draws
    loop = bs.bootstrap_statistic(tasks, bs.aggregate_iqm, reps=300, seed=7)
    vec = bs.interval_estimates(tasks, reps=300, seed=7)["iqm"]
    assert (loop.low, loop.high) == pytest.approx((vec.low, vec.high))
    # more seeds, narrower interval
    wide = bs.interval_estimates([rng.normal(0, 1, 3)], reps=1000)["mean"]
    narrow = bs.interval_estimates([rng.normal(0, 1, 300)], reps=1000)["mean"]
    assert narrow.high - narrow.low < wide.high - wide.low


def test_performance_profile_and_band():
    tasks = [np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 1.0, 1.0, 1.0])]
    taus = [-1.0, 0.5, 1.5, 5.0]
    prof = bs.performance_profile(tasks, taus)
    assert prof == pytest.approx([1.0, (0.75 + 1.0) / 2, (0.5 + 0.0) / 2, 0.0])
    p, lo, hi = bs.performance_profile_interval(tasks, taus, reps=300)
    assert np.all(lo <= p + 1e-12) and np.all(p <= hi + 1e-12) and np.all(np.diff(p) <= 0)


def test_difference_standard_error():
    a, b = np.array([1.0, 3.0]), np.array([2.0, 4.0, 6.0])
    sp2 = (((a - a.mean()) ** 2).sum() + ((b - b.mean()) ** 2).sum()) / 3
    assert bs.difference_standard_error(a, b) == pytest.approx(np.sqrt(sp2 * (1 / 2 + 1 / 3)))
    assert bs.difference_standard_error([1.0], [2.0]) == 0.0


def test_empty_tasks_are_an_error():
    with pytest.raises(ValueError, match="no finite scores"):
        bs.aggregate_mean([np.array([np.nan])])

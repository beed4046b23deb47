"""Cross-check of gabril_bench.stats against rliable (run in the optional ``tox -e rliable`` environment).

rliable needs arch<8, which does not import under pandas 3, so it is not a dependency; without it these
tests are skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from gabril_bench.stats import bootstrap as bs

rly = pytest.importorskip("rliable.library")
metrics = pytest.importorskip("rliable.metrics")


@pytest.fixture
def scores():
    rng = np.random.default_rng(0)
    return {"a": rng.gamma(2.0, 0.5, size=(8, 6)), "b": rng.gamma(2.5, 0.5, size=(8, 6))}


def test_point_estimates_equal_rliables(scores):
    for m in scores.values():
        assert bs.aggregate_mean(m) == pytest.approx(metrics.aggregate_mean(m))
        assert bs.aggregate_median(m) == pytest.approx(metrics.aggregate_median(m))
        assert bs.aggregate_iqm(m) == pytest.approx(metrics.aggregate_iqm(m))
        assert bs.optimality_gap(m) == pytest.approx(metrics.aggregate_optimality_gap(m))
    assert bs.probability_of_improvement(scores["b"], scores["a"]) == pytest.approx(
        metrics.probability_of_improvement(scores["b"], scores["a"]))


def test_intervals_agree_with_rliables_stratified_bootstrap(scores):
    func = lambda x: np.array([metrics.aggregate_mean(x), metrics.aggregate_median(x),  # noqa: E731
                               metrics.aggregate_iqm(x), metrics.aggregate_optimality_gap(x)])
    _, cis = rly.get_interval_estimates(scores, func, reps=4000, random_state=np.random.RandomState(0))
    for name, m in scores.items():
        ours = bs.interval_estimates(m, reps=4000, seed=0)
        for j, key in enumerate(("mean", "median", "iqm", "optimality_gap")):
            lo, hi = cis[name][0][j], cis[name][1][j]
            width = hi - lo
            assert ours[key].low == pytest.approx(lo, abs=0.1 * width)
            assert ours[key].high == pytest.approx(hi, abs=0.1 * width)


def test_probability_of_improvement_interval_agrees(scores):
    pair = {"b_a": (scores["b"], scores["a"])}
    _, cis = rly.get_interval_estimates(pair, metrics.probability_of_improvement, reps=2000,
                                        random_state=np.random.RandomState(0))
    ours = bs.probability_of_improvement_interval(scores["b"], scores["a"], reps=2000, seed=0)
    lo, hi = np.ravel(cis["b_a"])[:2]
    assert ours.low == pytest.approx(lo, abs=0.1 * (hi - lo)) and ours.high == pytest.approx(hi, abs=0.1 * (hi - lo))


def test_performance_profiles_agree(scores):
    taus = np.linspace(0, 3, 13)
    profiles, cis = rly.create_performance_profile(scores, taus, reps=2000)
    for name, m in scores.items():
        p, lo, hi = bs.performance_profile_interval(m, taus, reps=2000, seed=0)
        assert p == pytest.approx(profiles[name])
        assert lo == pytest.approx(cis[name][0], abs=0.08) and hi == pytest.approx(cis[name][1], abs=0.08)

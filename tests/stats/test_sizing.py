"""The seed/episode sizing of a comparison: the variance components are recovered from simulated rows,
and the seeds needed follow the variance formula."""

import math

import numpy as np
import pandas as pd
import pytest

from gabril_bench.stats.sizing import Spread, seeds_needed, spread_components


def _rows(seed_sd: float, episode_sd: float, seeds: int, episodes: int, mean: float = 100.0, rng_seed: int = 0):
    rng = np.random.default_rng(rng_seed)
    out = []
    for s in range(seeds):
        policy_mean = mean + rng.normal(0, seed_sd)
        out += [{"train_seed": s, "score": policy_mean + rng.normal(0, episode_sd)} for _ in range(episodes)]
    return pd.DataFrame(out)


def test_components_recovered_from_many_seeds():
    spread = spread_components(_rows(seed_sd=20.0, episode_sd=50.0, seeds=400, episodes=30))
    assert spread.seed_sd == pytest.approx(20.0, rel=0.15)
    assert spread.episode_sd == pytest.approx(50.0, rel=0.05)
    assert spread.seeds == 400 and spread.episodes_per_seed == 30


def test_episode_noise_alone_gives_no_seed_component():
    # Seeds identical: the seed means vary only by their episode noise, which is not a seed effect.
    spread = spread_components(_rows(seed_sd=0.0, episode_sd=50.0, seeds=300, episodes=8))
    assert spread.seed_sd < 0.25 * spread.episode_sd


def test_seeds_needed_matches_the_formula():
    spread = Spread(mean=100.0, seed_sd=30.0, episode_sd=40.0, seeds=3, episodes_per_seed=8)
    # 20 % of 100 at two standard errors of a difference: sd of one method's score <= 20 / (2 sqrt 2).
    target = 20.0 / (2 * math.sqrt(2))
    n = seeds_needed(spread, episodes=8)
    assert spread.score_sd(n, 8) <= target < spread.score_sd(n - 1, 8)
    # More episodes help only the episode term: with no seed noise they can replace seeds.
    episodic = Spread(mean=100.0, seed_sd=0.0, episode_sd=40.0, seeds=3, episodes_per_seed=8)
    assert seeds_needed(episodic, episodes=64) < seeds_needed(episodic, episodes=8)
    assert seeds_needed(spread, episodes=64) >= math.ceil(30.0 ** 2 / target ** 2)


def test_unusable_input_is_refused():
    with pytest.raises(ValueError, match="at least 2 seeds"):
        spread_components(_rows(10.0, 10.0, seeds=1, episodes=8))
    assert seeds_needed(Spread(0.0, 1.0, 1.0, 3, 8), episodes=8) is None


def test_seeds_for_sd_is_the_same_formula_on_a_measured_spread():
    from gabril_bench.stats.sizing import seeds_for_sd

    # n = 2 (z sd / (d mean))^2 = 2 (2 * 25 / 20)^2 = 12.5, rounded up
    assert seeds_for_sd(100.0, 25.0) == 13
    spread = Spread(mean=100.0, seed_sd=25.0, episode_sd=0.0, seeds=3, episodes_per_seed=8)
    assert seeds_for_sd(100.0, 25.0) == seeds_needed(spread, episodes=8)
    assert seeds_for_sd(0.0, 30.0) is None and seeds_for_sd(100.0, 1e4, max_seeds=10) is None

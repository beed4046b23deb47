"""How many training seeds and evaluation episodes a comparison needs, from a measured spread.

A method's score on a task is the mean over its training seeds of each seed's mean episode score. Two
sources of noise enter it: the training seed (policies trained from different seeds differ) and the
evaluation episodes (one policy scores differently on differently seeded episodes). With ``S`` seeds of
``E`` episodes each, the variance of the method's score is ``sigma_seed^2 / S + sigma_episode^2 / (S E)``:
more episodes only shrink the second term, more seeds shrink both. :func:`spread_components` estimates
the two from per-episode rows (one-way random-effects ANOVA, the method-of-moments estimator), and
:func:`seeds_needed` gives the smallest ``S`` at a given ``E`` for which a relative difference between two
methods with that spread is ``z`` standard errors of the difference of their scores.

Light module: numpy and pandas only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd


@dataclass(frozen=True)
class Spread:
    """The two noise components of a score, in score units, and the mean they belong to."""

    mean: float
    seed_sd: float  # between training seeds, with the episode noise of their means removed
    episode_sd: float  # between the evaluation episodes of one policy
    seeds: int
    episodes_per_seed: float

    def score_sd(self, seeds: int, episodes: int) -> float:
        """Standard deviation of a method's score (mean over ``seeds`` seeds of ``episodes`` episodes)."""
        return math.sqrt(self.seed_sd ** 2 / seeds + self.episode_sd ** 2 / (seeds * episodes))


def spread_components(rows: pd.DataFrame, seed_col: str = "train_seed", score_col: str = "score") -> Spread:
    """The seed and episode components of the spread of ``rows`` (one task, method and checkpoint).

    Needs at least two seeds, each with at least two episodes; the seed component is clipped at 0 when the
    seed means vary less than their episode noise alone predicts.
    """
    groups = rows.groupby(seed_col)[score_col]
    counts = groups.size()
    if len(counts) < 2 or counts.min() < 2:
        raise ValueError(f"need at least 2 seeds of at least 2 episodes each, got episode counts {counts.tolist()}")
    within = float(groups.var(ddof=1).mean())
    per_seed = groups.mean()
    n = float(counts.mean())
    between = float(per_seed.var(ddof=1))
    seed_var = max(between - within / n, 0.0)
    return Spread(mean=float(per_seed.mean()), seed_sd=math.sqrt(seed_var), episode_sd=math.sqrt(within),
                  seeds=int(len(counts)), episodes_per_seed=n)


def seeds_needed(spread: Spread, episodes: int, difference: float = 0.2, z: float = 2.0,
                 max_seeds: int = 1000) -> int | None:
    """Smallest number of seeds per method, at ``episodes`` evaluation episodes per seed, for which a
    ``difference`` (a fraction of ``spread.mean``) between two methods with this spread is ``z`` standard
    errors of the difference of their scores; ``None`` above ``max_seeds`` or when the mean is not positive.
    """
    per_seed_var = spread.seed_sd ** 2 + spread.episode_sd ** 2 / episodes
    return _seeds_for_variance(spread.mean, per_seed_var, difference, z, max_seeds)


def seeds_for_sd(mean: float, per_seed_sd: float, difference: float = 0.2, z: float = 2.0,
                 max_seeds: int | None = None) -> int | None:
    """Smallest number of seeds per method for which a ``difference`` (a fraction of ``mean``) between two
    methods whose seed scores have standard deviation ``per_seed_sd`` is ``z`` standard errors of the
    difference of their means: ``n = 2 (z sd / (difference mean))^2``. ``None`` when the mean is not positive
    or above ``max_seeds``.
    """
    return _seeds_for_variance(mean, per_seed_sd ** 2, difference, z, max_seeds)


def _seeds_for_variance(mean: float, per_seed_var: float, difference: float, z: float,
                        max_seeds: int | None) -> int | None:
    if mean <= 0:
        return None
    target_sd = difference * mean / (z * math.sqrt(2.0))
    seeds = max(math.ceil(per_seed_var / target_sd ** 2), 1)
    return seeds if max_seeds is None or seeds <= max_seeds else None

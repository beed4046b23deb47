"""Estimators and stratified bootstrap intervals over runs (training seeds) within tasks.

Scores are given per task as 1-D arrays of per-seed scores (``list[np.ndarray]``, one entry per task;
seed counts may differ between tasks), or as a ``(runs, tasks)`` matrix as in rliable. One "run" is one
training seed whose evaluation episodes were averaged first: evaluation episodes are never resampled
(that would make the intervals far too narrow).

Definitions (identical to rliable's when every task has the same number of runs):

* mean: mean over tasks of the per-task mean over runs;
* median: median over tasks of the per-task mean over runs;
* IQM: the 25% trimmed mean of all runs of all tasks pooled;
* optimality gap(gamma=1): ``gamma - mean(min(score, gamma))`` over all runs pooled;
* probability of improvement P(X > Y): per task the Mann-Whitney U statistic of X's runs against Y's
  (ties count 1/2) divided by ``n_x * n_y``; averaged over tasks;
* performance profile at tau: per task the fraction of runs scoring above tau, averaged over tasks
  (rliable pools the runs; the two agree when seed counts are equal).

Intervals: percentile intervals of the statistic over ``reps`` stratified bootstrap resamples, where each
task's runs are resampled with replacement within that task (for P(X > Y), X's and Y's runs
independently). The generator is ``numpy.random.default_rng(seed)``, so a table is reproducible from its
stated seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as _sstats

DEFAULT_REPS = 2000
DEFAULT_SEED = 0
DEFAULT_CI = 0.95

TaskScores = Sequence[np.ndarray]


def as_tasks(scores: np.ndarray | TaskScores) -> list[np.ndarray]:
    """A ``(runs, tasks)`` matrix or a list of per-task arrays -> list of 1-D float arrays (NaNs dropped)."""
    if isinstance(scores, np.ndarray) and scores.ndim == 2:
        tasks = [scores[:, t] for t in range(scores.shape[1])]
    else:
        tasks = list(scores)
    out = []
    for t in tasks:
        arr = np.asarray(t, dtype=float).ravel()
        arr = arr[~np.isnan(arr)]
        if arr.size == 0:
            raise ValueError("a task has no finite scores; drop it before aggregating")
        out.append(arr)
    if not out:
        raise ValueError("no tasks to aggregate")
    return out


# ------------------------------------------------------------------------------- point estimates
def aggregate_mean(tasks: np.ndarray | TaskScores) -> float:
    return float(np.mean([t.mean() for t in as_tasks(tasks)]))


def aggregate_median(tasks: np.ndarray | TaskScores) -> float:
    return float(np.median([t.mean() for t in as_tasks(tasks)]))


def aggregate_iqm(tasks: np.ndarray | TaskScores) -> float:
    return float(_sstats.trim_mean(np.concatenate(as_tasks(tasks)), proportiontocut=0.25))


def optimality_gap(tasks: np.ndarray | TaskScores, gamma: float = 1.0) -> float:
    pooled = np.concatenate(as_tasks(tasks))
    return float(gamma - np.mean(np.minimum(pooled, gamma)))


def _pairwise_greater(x: np.ndarray, y: np.ndarray) -> float:
    """U/(n_x n_y): P(x > y) + P(x == y)/2 over all pairs."""
    diff = x[:, None] - y[None, :]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / diff.size)


def probability_of_improvement(x_tasks: np.ndarray | TaskScores, y_tasks: np.ndarray | TaskScores) -> float:
    """P(X > Y) averaged over tasks (the two lists are aligned by task)."""
    xs, ys = as_tasks(x_tasks), as_tasks(y_tasks)
    if len(xs) != len(ys):
        raise ValueError(f"X has {len(xs)} tasks, Y has {len(ys)}: align them by task first")
    return float(np.mean([_pairwise_greater(x, y) for x, y in zip(xs, ys)]))


def performance_profile(tasks: np.ndarray | TaskScores, taus: Sequence[float]) -> np.ndarray:
    """Fraction of runs above each tau (per task, then averaged over tasks)."""
    taus = np.asarray(taus, dtype=float)
    return np.mean([(t[:, None] > taus[None, :]).mean(axis=0) for t in as_tasks(tasks)], axis=0)


ESTIMATORS: dict[str, Callable[[TaskScores], float]] = {
    "mean": aggregate_mean, "median": aggregate_median, "iqm": aggregate_iqm, "optimality_gap": optimality_gap,
}


# ------------------------------------------------------------------------------------- bootstrap
def _resample(tasks: list[np.ndarray], reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Per task a ``(reps, n_t)`` array of runs drawn with replacement within the task."""
    return [t[rng.integers(0, t.size, size=(reps, t.size))] for t in tasks]


def _vector_stats(samples: list[np.ndarray], gamma: float = 1.0) -> dict[str, np.ndarray]:
    """Every estimator for every resample at once (each value: shape ``(reps,)``)."""
    task_means = np.stack([s.mean(axis=1) for s in samples], axis=1)  # (reps, T)
    pooled = np.concatenate(samples, axis=1)  # (reps, sum n_t)
    return {
        "mean": task_means.mean(axis=1),
        "median": np.median(task_means, axis=1),
        "iqm": _sstats.trim_mean(pooled, proportiontocut=0.25, axis=1),
        "optimality_gap": gamma - np.minimum(pooled, gamma).mean(axis=1),
    }


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap percentile interval."""

    point: float
    low: float
    high: float

    def fmt(self, pct: bool = False, digits: int = 2) -> str:
        if np.isnan(self.point):
            return "-"
        if pct:
            return f"{100 * self.point:.1f}% [{100 * self.low:.1f}, {100 * self.high:.1f}]"
        return f"{self.point:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def _interval(point: float, boot: np.ndarray, ci: float) -> Interval:
    alpha = 100 * (1 - ci) / 2
    lo, hi = np.percentile(boot, [alpha, 100 - alpha])
    return Interval(float(point), float(lo), float(hi))


def interval_estimates(tasks: np.ndarray | TaskScores, *, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED,
                       ci: float = DEFAULT_CI, gamma: float = 1.0) -> dict[str, Interval]:
    """Mean, median, IQM and optimality gap, each with its stratified bootstrap interval."""
    tasks = as_tasks(tasks)
    rng = np.random.default_rng(seed)
    boot = _vector_stats(_resample(tasks, reps, rng), gamma)
    points = {"mean": aggregate_mean(tasks), "median": aggregate_median(tasks), "iqm": aggregate_iqm(tasks),
              "optimality_gap": optimality_gap(tasks, gamma)}
    return {name: _interval(points[name], boot[name], ci) for name in points}


def bootstrap_statistic(tasks: np.ndarray | TaskScores, func: Callable[[list[np.ndarray]], float], *,
                        reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED, ci: float = DEFAULT_CI) -> Interval:
    """Any statistic of the per-task arrays, with a stratified bootstrap interval (loops over resamples)."""
    tasks = as_tasks(tasks)
    rng = np.random.default_rng(seed)
    samples = _resample(tasks, reps, rng)
    boot = np.array([func([s[r] for s in samples]) for r in range(reps)])
    return _interval(func(tasks), boot, ci)


def probability_of_improvement_interval(x_tasks: np.ndarray | TaskScores, y_tasks: np.ndarray | TaskScores, *,
                                        reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED,
                                        ci: float = DEFAULT_CI) -> Interval:
    """P(X > Y) with an interval from resampling X's and Y's runs independently within each task."""
    xs, ys = as_tasks(x_tasks), as_tasks(y_tasks)
    if len(xs) != len(ys):
        raise ValueError(f"X has {len(xs)} tasks, Y has {len(ys)}: align them by task first")
    rng = np.random.default_rng(seed)
    bx, by = _resample(xs, reps, rng), _resample(ys, reps, rng)
    per_task = []
    for x, y in zip(bx, by):  # (reps, n_x) vs (reps, n_y)
        diff = x[:, :, None] - y[:, None, :]
        per_task.append(((diff > 0).sum(axis=(1, 2)) + 0.5 * (diff == 0).sum(axis=(1, 2))) / diff[0].size)
    boot = np.mean(per_task, axis=0)
    return _interval(probability_of_improvement(xs, ys), boot, ci)


def performance_profile_interval(tasks: np.ndarray | TaskScores, taus: Sequence[float], *,
                                 reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED, ci: float = DEFAULT_CI
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(profile, low, high) over ``taus``, the band from the stratified bootstrap."""
    tasks = as_tasks(tasks)
    taus = np.asarray(taus, dtype=float)
    rng = np.random.default_rng(seed)
    samples = _resample(tasks, reps, rng)
    boot = np.mean([(s[:, :, None] > taus[None, None, :]).mean(axis=1) for s in samples], axis=0)  # (reps, n_tau)
    alpha = 100 * (1 - ci) / 2
    lo, hi = np.percentile(boot, [alpha, 100 - alpha], axis=0)
    return performance_profile(tasks, taus), lo, hi


def difference_standard_error(a: Sequence[float], b: Sequence[float]) -> float:
    """Standard error of ``mean(a) - mean(b)`` from the two samples' pooled (ddof=1) variance.

    ``sqrt(s_p^2 (1/n_a + 1/n_b))``; 0 when neither sample has two runs (nothing to estimate the spread from).
    """
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    dof = a.size + b.size - 2
    if a.size == 0 or b.size == 0 or dof <= 0:
        return 0.0
    ss = ((a - a.mean()) ** 2).sum() + ((b - b.mean()) ** 2).sum()
    return float(np.sqrt(ss / dof * (1 / a.size + 1 / b.size)))

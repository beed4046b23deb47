"""From per-episode rows to the aggregate table: seeds as the unit, normalisations, left-out tasks."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gabril_bench.stats.aggregate import aggregate_tables, normalise, render_stats, seed_scores
from gabril_bench.stats.reference import REFERENCE_SCORES, human_normalised


def rows(spec: dict[tuple[str, str], list[list[float]]], variant: str = "confounded") -> pd.DataFrame:
    """{(game, method): [[episode scores of seed 0], [.. seed 1], ...]} -> per-episode rows."""
    out = []
    for (game, method), seeds in spec.items():
        for s, eps in enumerate(seeds):
            for e, score in enumerate(eps):
                out.append({"cell": f"{game}-{method}-{s}", "task": f"{game}-{variant}-v0", "domain": "atari",
                            "game": game, "variant": variant, "method": method, "params_hash": method,
                            "params": json.dumps({}), "budget": "smoke", "train_seed": s, "episode": e,
                            "eval_seed": s + 1000 * e, "score": float(score), "length": 10,
                            "data_source": "test", "extra": "{}"})
    return pd.DataFrame(out)


def test_episodes_are_averaged_within_a_seed_first():
    df = rows({("Alien", "bc"): [[0, 10, 20], [100]]})
    seeds = seed_scores(df)
    assert seeds["score"].tolist() == [10.0, 100.0] and seeds["episodes"].tolist() == [3, 1]


def test_bc_and_human_normalisation():
    df = rows({("Alien", "bc"): [[100], [300]], ("Alien", "gabril"): [[400], [400]],
               ("Breakout", "bc"): [[0], [0]], ("Breakout", "gabril"): [[5], [5]]})
    seeds = seed_scores(df)
    bc, notes = normalise(seeds, "bc")
    assert set(bc["game"]) == {"Alien"} and any("Breakout" in n and "Score(BC) = 0" in n for n in notes)
    alien = bc[bc["column"] == "gabril"]["norm"].tolist()
    assert alien == [2.0, 2.0]  # 400 / mean(100, 300)
    assert bc[bc["column"] == "bc"]["norm"].mean() == pytest.approx(1.0)
    human, _ = normalise(seeds, "human")
    r, h = REFERENCE_SCORES["Alien"]
    assert human[(human["game"] == "Alien") & (human["column"] == "gabril")]["norm"].iloc[0] == pytest.approx(
        (400 - r) / (h - r))
    assert human_normalised("Breakout", 1.7) == 0.0 and np.isnan(human_normalised("Pong", 3))
    assert len(REFERENCE_SCORES) == 15


def test_aggregate_table_states_seeds_checkpoint_and_interval_method():
    rng = np.random.default_rng(0)
    spec = {}
    for game in ("Alien", "Seaquest", "Qbert"):
        spec[(game, "bc")] = [[100 + rng.normal(0, 10)] for _ in range(5)]
        spec[(game, "gabril")] = [[150 + rng.normal(0, 10)] for _ in range(5)]
    df = rows(spec)
    tables = aggregate_tables(df, reps=300, seed=1)
    assert [t.normalisation for t in tables] == ["bc", "human"]
    bc_table = tables[0]
    gab = next(r for r in bc_table.rows if r.method == "gabril")
    assert gab.tasks == 3 and gab.seeds == [5]
    assert gab.stats["mean"].point == pytest.approx(1.5, abs=0.1) and gab.poi.point == 1.0
    text = render_stats(df, reps=300, seed=1)
    for phrase in ("training seeds per task: [5]", "checkpoint: final epoch", "percentile stratified bootstrap",
                   "300 resamples", "seed 1", "IQM", "Optimality gap", "P(>BC)"):
        assert phrase in text
    assert render_stats(df, reps=300, seed=1) == text  # reproducible
    csv = render_stats(df, reps=300, seed=1, fmt="csv")
    assert csv.splitlines()[0].startswith("table,method,tasks,seeds,mean,mean_lo,mean_hi")

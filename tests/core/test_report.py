"""Report tables computed by hand from per-episode rows."""

import json

import numpy as np
import pandas as pd
import pytest

from gabril_bench.errors import ConfigError
from gabril_bench.report.driving import driving_summary, render_driving_report
from gabril_bench.report.tables import (
    abc_summary,
    abc_table,
    completeness_problems,
    render_variant,
    score_table,
)


def _rows(spec):
    rows = []
    for (variant, game, method, seed), scores in spec.items():
        for e, s in enumerate(scores):
            rows.append({"cell": f"{variant}{game}{method}{seed}", "task": f"{game}-{variant}-v0", "domain": "atari",
                         "game": game, "variant": variant, "method": method, "params_hash": method,
                         "params": "{}", "budget": "smoke", "train_seed": seed, "episode": e, "eval_seed": seed + 1000 * e,
                         "score": float(s), "length": 10, "data_source": "synthetic", "extra": "{}"})
    return pd.DataFrame(rows)


def test_scores_are_means_of_seed_means_and_abc_ratio_of_means():
    df = _rows({
        ("normal", "A", "bc", 0): [10, 20], ("normal", "A", "bc", 1): [30, 30, 30, 30],
        ("normal", "A", "gabril", 0): [40, 40], ("normal", "A", "gabril", 1): [20, 20, 20, 20],
        ("normal", "B", "bc", 0): [100, 100], ("normal", "B", "bc", 1): [100, 100],
        ("normal", "B", "gabril", 0): [50, 50], ("normal", "B", "gabril", 1): [50, 50],
        ("normal", "C", "bc", 0): [4, 4], ("normal", "C", "bc", 1): [4, 4],
        ("normal", "C", "gabril", 0): [6, 6], ("normal", "C", "gabril", 1): [6, 6],
    })
    scores = score_table(df)
    # A: BC = mean(15, 30) = 22.5 (not the pooled episode mean 25); GABRIL = 30
    assert scores.mean.loc[("normal", "A"), "bc"] == pytest.approx(22.5)
    abc = abc_table(scores)
    assert abc.loc[("normal", "A"), "gabril"] == pytest.approx((30 - 22.5) / 22.5)
    assert abc.loc[("normal", "B"), "gabril"] == pytest.approx(-0.5)
    assert abc.loc[("normal", "C"), "gabril"] == pytest.approx(0.5)
    summary = abc_summary(abc)
    expected = [(30 - 22.5) / 22.5, -0.5, 0.5]
    assert summary.loc[("normal", "Mean ABC"), "gabril"] == pytest.approx(np.mean(expected))
    assert summary.loc[("normal", "Median ABC"), "gabril"] == pytest.approx(np.median(expected))
    md = render_variant(scores, abc, "normal")
    assert "| A | 22.5 | 30.0 |" in md and "Mean ABC" in md
    latex = render_variant(scores, abc, "normal", fmt="latex")
    assert "\\midrule" in latex and "\\%" in latex


def test_incomplete_aggregates_are_detected():
    df = _rows({("normal", "A", "bc", 0): [1], ("normal", "A", "gabril", 0): [2], ("normal", "B", "bc", 0): [3]})
    problems = completeness_problems(score_table(df))
    assert any("gabril: no results for normal/B" in p for p in problems)


def test_a_method_absent_from_a_whole_variant_is_not_a_gap_and_gets_no_column():
    """The quickstart's grid: BC on both variants, GABRIL on the confounded one only."""
    df = _rows({("normal", "A", "bc", 0): [1], ("confounded", "A", "bc", 0): [2],
                ("confounded", "A", "gabril", 0): [3], ("confounded", "B", "bc", 0): [4]})
    scores = score_table(df)
    problems = completeness_problems(scores)
    assert problems == ["gabril: no results for confounded/B"]  # normal/A and normal/B are not gaps
    abc = abc_table(scores)
    normal = render_variant(scores, abc, "normal")
    assert "GABRIL" not in normal and "| A | 1.0 |" in normal
    assert "GABRIL" in render_variant(scores, abc, "confounded")


def test_paper_reference_columns_shown_beside():
    df = _rows({("normal", "Alien", "bc", 0): [1000], ("normal", "Alien", "gabril", 0): [1500]})
    scores = score_table(df)
    md = render_variant(scores, abc_table(scores), "normal", compare_paper=True)
    assert "(1395.1)" in md and "(1576.2)" in md and "(13.0%)" in md


def test_abc_needs_bc():
    df = _rows({("normal", "A", "gabril", 0): [1]})
    with pytest.raises(ConfigError, match="bc"):
        abc_table(score_table(df))


def test_driving_summary_and_improvement_over_bc():
    rows = []
    for method, scores in (("bc", [[50, 70], [60, 60]]), ("gabril", [[80, 80], [70, 90]])):
        for seed, runs in enumerate(scores):
            for e, s in enumerate(runs):
                rows.append({"cell": f"{method}{seed}", "task": "t", "domain": "driving", "game": "merge", "variant": "seen",
                             "method": method, "params_hash": method, "params": "{}", "budget": "smoke", "train_seed": seed,
                             "episode": e, "eval_seed": 400 + e, "score": float(s), "length": 5, "data_source": "synthetic",
                             "extra": json.dumps({"route_completion": 100.0, "infractions": {"collisions_vehicle": e}})})
    df = pd.DataFrame(rows)
    s = driving_summary(df).set_index("method")
    assert s.loc["bc", "driving_score"] == pytest.approx(60)
    assert s.loc["gabril", "driving_score"] == pytest.approx(80)
    assert s.loc["gabril", "vs_bc_pct"] == pytest.approx(100 * 20 / 60)
    assert s.loc["bc", "inf/collisions_vehicle"] == pytest.approx(0.5)
    assert "Driving, seen routes" in render_driving_report(df)


def test_driving_report_keeps_tasks_apart():
    """Two driving tasks in one store get a table each; their scores are not averaged into one row."""
    rows = []
    for task, score in (("driving-seen-highway-v0", 80.0), ("driving-seen-intersection-v0", 20.0)):
        for seed in (0, 1):
            rows.append({"cell": f"{task}{seed}", "task": task, "domain": "driving", "game": task.split("-")[2],
                         "variant": "seen", "method": "bc", "params_hash": "bc", "params": "{}", "budget": "smoke",
                         "train_seed": seed, "episode": 0, "eval_seed": 400, "score": score + seed, "length": 5,
                         "data_source": "synthetic", "extra": json.dumps({"route_completion": 100.0})})
    text = render_driving_report(pd.DataFrame(rows))
    assert "## Driving, seen routes: driving-seen-highway-v0" in text
    assert "## Driving, seen routes: driving-seen-intersection-v0" in text
    assert "80.5" in text and "20.5" in text and "50.5" not in text


def test_single_setting_column_names_the_changed_parameters():
    """A grid with one non-default setting of a method still names it: gabril[lam=2.0], not gabril."""
    import pandas as pd

    from gabril_bench.stats.columns import method_columns

    df = pd.DataFrame([
        {"method": "gabril", "params_hash": "a", "params": json.dumps({"lam": 2.0, "beta": 50.0, "target": "teacher",
                                                                        "distance": "mse", "norm": "max"}),
         "domain": "atari"},
        {"method": "gabril", "params_hash": "b", "params": json.dumps({"lam": 10.0, "beta": 50.0, "target": "reg",
                                                                        "distance": "mse", "norm": "minmax"}),
         "domain": "driving"},  # the driving defaults (the official CARLA command): no parameter differs
        {"method": "bc", "params_hash": "c", "params": "{}", "domain": "atari"},
        {"method": "not-registered", "params_hash": "d", "params": json.dumps({"w": 3}), "domain": "atari"},
    ])
    assert method_columns(df).tolist() == ["gabril[lam=2.0]", "gabril", "bc", "not-registered"]

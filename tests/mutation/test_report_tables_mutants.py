"""Report-table tests written for mutants of ``gabril_bench/report/tables.py`` that survived (docs/conventions.md)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gabril_bench.report.tables import (
    abc_table,
    completeness_problems,
    marker,
    render_variant,
    score_table,
)
from gabril_bench.stats.columns import method_columns


def _rows(spec, params=None):
    """``{(variant, game, method, seed): scores}`` -> report rows; ``params`` maps method -> params dict."""
    rows = []
    for (variant, game, method, seed), scores in spec.items():
        p = (params or {}).get(method, {})
        for e, s in enumerate(scores):
            rows.append({"cell": f"{variant}{game}{method}{seed}", "task": f"{game}-{variant}-v0", "domain": "atari",
                         "game": game, "variant": variant, "method": method.split("@")[0],
                         "params_hash": method, "params": json.dumps(p), "budget": "smoke", "train_seed": seed,
                         "episode": e, "eval_seed": seed, "score": float(s), "length": 10, "data_source": "synthetic",
                         "extra": "{}"})
    return pd.DataFrame(rows)


def test_seed_std_is_the_sample_std_over_seed_means():
    df = _rows({("normal", "A", "bc", 0): [10, 20], ("normal", "A", "bc", 1): [30], ("normal", "A", "bc", 2): [60]})
    scores = score_table(df)
    assert scores.seed_std.loc[("normal", "A"), "bc"] == pytest.approx(np.std([15, 30, 60], ddof=1))


def test_abc_rows_are_rendered_as_percentages():
    df = _rows({("normal", "A", "bc", 0): [20], ("normal", "A", "gabril", 0): [25],
                ("normal", "B", "bc", 0): [10], ("normal", "B", "gabril", 0): [11]})
    scores = score_table(df)
    md = render_variant(scores, abc_table(scores), "normal")
    # per game ABC 0.25 and 0.10: mean 17.5 %, median 17.5 %
    assert "| Mean ABC | 0.0% | 17.5% |" in md and "| Median ABC | 0.0% | 17.5% |" in md


def test_complete_grid_has_no_problems():
    df = _rows({("normal", "A", "bc", 0): [1, 2], ("normal", "A", "gabril", 0): [3, 4],
                ("normal", "A", "bc", 1): [1, 2], ("normal", "A", "gabril", 1): [3, 4]})
    assert completeness_problems(score_table(df)) == []


def test_paper_values_only_when_asked():
    df = _rows({("normal", "Alien", "bc", 0): [1000], ("normal", "Alien", "gabril", 0): [1500]})
    scores = score_table(df)
    md = render_variant(scores, abc_table(scores), "normal")
    assert "(" not in md
    # asked, but for a game the paper does not have: no reference value, no error
    other = score_table(_rows({("normal", "A", "bc", 0): [1000], ("normal", "A", "gabril", 0): [1500]}))
    assert "| A | 1000.0 | 1500.0 |" in render_variant(other, abc_table(other), "normal", compare_paper=True)


def test_abc_is_defined_when_bc_scores_exactly_one():
    scores = score_table(_rows({("normal", "A", "bc", 0): [1], ("normal", "A", "gabril", 0): [3]}))
    assert abc_table(scores).loc[("normal", "A"), "gabril"] == pytest.approx(2.0)


def test_marker_per_format():
    assert marker("markdown") == "†" and marker("csv") == "†" and marker("latex") == "$^\\dagger$"


def test_method_columns_name_the_parameters_that_differ_from_the_defaults():
    one = _rows({("normal", "A", "gabril", 0): [1]}, params={"gabril": {"lam": 1.0}})
    # a single setting is named by what differs from the method's defaults (lam 10), as several settings are
    assert method_columns(one).tolist() == ["gabril[lam=1.0]"]
    default = _rows({("normal", "A", "gabril", 0): [1]}, params={"gabril": {"lam": 10.0}})
    assert method_columns(default).tolist() == ["gabril"]  # the default setting keeps the plain name
    two = _rows({("normal", "A", "gabril@1", 0): [1], ("normal", "A", "gabril@100", 0): [2]},
                params={"gabril@1": {"lam": 1.0}, "gabril@100": {"lam": 100.0}})
    assert method_columns(two).tolist() == ["gabril[lam=1.0]", "gabril[lam=100.0]"]

"""Two tasks that would share one table cell are refused, not averaged; a gaze variant gets its own column."""

from __future__ import annotations

import pandas as pd
import pytest
from _report_fakes import fake_store

from gabril_bench.cli.report import build_report
from gabril_bench.errors import ConfigError


def test_a_task_and_its_randomness_twin_in_one_store_are_refused(tmp_path):
    store = fake_store(tmp_path / "s", {("MsPacman-confounded-v0", "bc"): [[100, 120]],
                                        ("MsPacman-confounded-rand0.25-v0", "bc"): [[600, 640]]})
    with pytest.raises(ConfigError, match="share one table cell .*MsPacman-confounded-rand0.25-v0, "
                                          "MsPacman-confounded-v0.*separate stores"):
        build_report(store, random_reference=False)


def test_a_gaze_variant_is_a_column_beside_the_plain_task_and_shares_its_bc(tmp_path):
    store = fake_store(tmp_path / "s", {("MsPacman-confounded-v0", "bc"): [[100, 100]],
                                        ("MsPacman-confounded-v0", "gabril"): [[150, 150]],
                                        ("MsPacman-confounded-shiftgaze+8-v0", "gabril"): [[120, 120]]})
    md = build_report(store, random_reference=False)
    header = next(line for line in md.splitlines() if line.startswith("| Environment"))
    assert "GABRIL@gaze=shift:+8" in header
    row = next(line for line in md.splitlines() if line.startswith("| MsPacman"))
    assert "150.0" in row and "120.0" in row  # one row, both columns, not an average of 135
    abc = next(line for line in md.splitlines() if line.startswith("| Mean ABC"))
    assert abc.endswith("| 50.0% | 20.0% |")  # the variant's ABC against the plain task's BC: (120 - 100) / 100


def test_the_statistics_refuse_the_merge_too(tmp_path):
    from gabril_bench.stats.aggregate import seed_scores

    store = fake_store(tmp_path / "s", {("MsPacman-confounded-v0", "bc"): [[100, 120]],
                                        ("MsPacman-confounded-rand0.25-v0", "bc"): [[600, 640]]})
    rows = pd.concat([store.read_episodes(key) for key in store.keys()], ignore_index=True)
    with pytest.raises(ConfigError, match="share one table cell"):
        seed_scores(rows)

"""The report's scores and Mean/Median ABC equal an independent recomputation from the episode rows."""

from __future__ import annotations

from _abc_check import expected_table, parse_csv_report
from _report_fakes import fake_store

from gabril_bench.cli.report import build_report


def test_csv_report_matches_a_recomputation_from_the_episode_rows(tmp_path):
    # 3 games x 2 seeds x 2 episodes, no constant scores (those would be marked degenerate)
    spec = {
        ("Alien-normal-v0", "bc"): [[100, 300], [190, 210]],
        ("Alien-normal-v0", "gabril"): [[400, 380], [150, 170]],
        ("Breakout-normal-v0", "bc"): [[4, 6], [5, 9]],
        ("Breakout-normal-v0", "gabril"): [[3, 3], [2, 8]],
        ("Qbert-normal-v0", "bc"): [[250, 275], [300, 325]],
        ("Qbert-normal-v0", "gabril"): [[500, 600], [700, 425]],
    }
    store = fake_store(tmp_path / "s", spec)
    text = build_report(store, fmt="csv", random_reference=False)
    (table,) = parse_csv_report(text)
    assert table[0] == ["Environment", "BC", "GABRIL"]
    expected = expected_table(store.collect(), "normal", {"BC": "bc", "GABRIL": "gabril"})
    assert table[1:] == expected
    # the numbers are not trivial: BC's ABC is 0 and GABRIL's differs across games
    assert table[-2][1] == "0.0%" and table[-2][2] not in ("0.0%", "-")

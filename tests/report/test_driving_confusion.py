"""The causal-confusion table puts each confounded driving task beside its normal task, computed by hand."""

import json

import pandas as pd
import pytest

from gabril_bench.report.driving_confusion import confusion_pairs, normal_task_of, render_confusion_table


def _rows(spec):
    """spec: {(task, method): [[runs of seed 0], [runs of seed 1], ...]}"""
    rows = []
    for (task, method), seeds in spec.items():
        for seed, runs in enumerate(seeds):
            for e, s in enumerate(runs):
                rows.append({"cell": f"{task}{method}{seed}", "task": task, "domain": "driving",
                             "game": task.split("-")[2], "variant": "seen", "method": method, "params_hash": method,
                             "params": "{}", "budget": "quick", "train_seed": seed, "episode": e,
                             "eval_seed": 400 + seed + e, "score": float(s), "length": 5, "data_source": "synthetic",
                             "extra": json.dumps({"route_completion": 100.0})})
    return pd.DataFrame(rows)


def test_pairs_are_found_by_name_and_only_when_both_are_present():
    assert normal_task_of("driving-seen-merge-confounded-v0") == "driving-seen-merge-v0"
    assert normal_task_of("driving-seen-merge-v0") is None
    tasks = ["driving-seen-merge-v0", "driving-seen-merge-confounded-v0", "driving-seen-highway-confounded-v0"]
    assert confusion_pairs(tasks) == [("driving-seen-merge-v0", "driving-seen-merge-confounded-v0")]


def test_table_gives_each_frame_kind_its_seed_mean_and_bc_change():
    df = _rows({("driving-seen-merge-v0", "bc"): [[40, 60], [20, 40]],  # seed means 50, 30: 40 ± 14.1
                ("driving-seen-merge-confounded-v0", "bc"): [[10, 20], [30, 40]],  # 15, 35: 25 ± 14.1
                ("driving-seen-merge-confounded-v0", "gabril"): [[90, 90], [70, 70]]})  # 90, 70: 80 ± 14.1
    text = render_confusion_table(df)
    assert "| BC, normal | BC, confounded | GABRIL, confounded | BC: confounded - normal |" in text
    row = next(line for line in text.splitlines() if line.startswith("| driving-seen-merge |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "seen"
    assert cells[2] == "40.0 ± 14.1 (2)"
    assert cells[3] == "25.0 ± 14.1 (2)"
    assert cells[4] == "80.0 ± 14.1 (2)"
    assert cells[5] == "-15.0"
    # GABRIL has no normal-frame cells: no empty column for it
    assert "GABRIL, normal" not in text


def test_no_table_without_a_pair():
    df = _rows({("driving-seen-merge-confounded-v0", "bc"): [[10, 20]],
                ("driving-seen-highway-v0", "bc"): [[10, 20]]})
    assert render_confusion_table(df) == ""


def test_latex_and_csv_render_the_same_rows():
    df = _rows({("driving-seen-merge-v0", "bc"): [[40, 60], [20, 40]],
                ("driving-seen-merge-confounded-v0", "bc"): [[10, 20], [30, 40]]})
    latex = render_confusion_table(df, fmt="latex")
    assert "40.0 $\\pm$ 14.1 (2)" in latex and "±" not in latex
    csv_text = render_confusion_table(df, fmt="csv")
    assert csv_text.splitlines()[0].startswith("Scenario,Split,\"BC, normal\"")
    assert "-15.0" in csv_text


@pytest.mark.parametrize("stats", [False, True])
def test_the_store_report_appends_it(monkeypatch, stats):
    """The store report (`gabril-bench report`) prints the table after the per-task tables."""
    from gabril_bench.cli import report as report_cli

    df = _rows({("driving-seen-merge-v0", "bc"): [[40, 60], [20, 40]],
                ("driving-seen-merge-confounded-v0", "bc"): [[10, 20], [30, 40]]})
    monkeypatch.setattr(report_cli, "_report_rows", lambda store, keys, choice=None: (df, 0, "", []))
    text = report_cli.build_report(None, stats=stats, bootstrap_reps=50)
    assert text.index("## Driving, seen routes: driving-seen-merge-v0") < text.index("causal confusion")
    assert "| driving-seen-merge | seen | 40.0 ± 14.1 (2) | 25.0 ± 14.1 (2) | -15.0 |" in text

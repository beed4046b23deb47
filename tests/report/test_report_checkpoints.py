"""``report --checkpoints last:K``: a cell's score as the mean over its last K evaluated checkpoints."""

from __future__ import annotations

import json

import pytest
from _report_fakes import add_cell

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.report.checkpoints import CheckpointChoice, late_checkpoint_rows, parse_checkpoints
from gabril_bench.runner.intermediate import INTERMEDIATE_FILE
from gabril_bench.runner.store import ResultStore

TASK = "MsPacman-confounded-v0"
FINAL = 17  # the quick budget's epochs


def _cell(store, method, seed, final, by_epoch):
    """A done ``quick`` cell with final episode scores ``final`` and intermediate ones {epoch: scores}."""
    key = add_cell(store, TASK, method, seed, final, budget="quick")
    base = store.read_episodes(key)
    parts = []
    for epoch, scores in by_epoch.items():
        rows = base.copy()
        rows["score"] = [float(s) for s in scores]
        rows["epoch"] = epoch
        rows["params"] = ""  # written empty, read back from CSV as NaN: the final rows' value must win
        parts.append(rows)
    if parts:
        import pandas as pd

        pd.concat(parts).to_csv(store.cell_dir(key) / INTERMEDIATE_FILE, index=False)
    return key


def _store(tmp_path):
    store = ResultStore(tmp_path / "store")
    for seed in (0, 1):
        _cell(store, "bc", seed, (100, 100), {4: (1, 1), 8: (50, 70), 12: (90, 110)})
        _cell(store, "gabril", seed, (200, 200), {4: (2, 2), 8: (150, 150), 12: (160, 180)})
    return store


def test_parse_accepts_final_and_last_k_and_names_the_fix_otherwise():
    assert parse_checkpoints("final") == CheckpointChoice(1) and parse_checkpoints("last:3").last == 3
    for bad in ("last", "last:0", "last:x", "3", "first:2"):
        with pytest.raises(ConfigError, match="expected 'final'.*'last:K'"):
            parse_checkpoints(bad)


def test_last_three_averages_the_final_and_the_two_before_it(tmp_path):
    store = _store(tmp_path)
    rows, epochs = late_checkpoint_rows(store, store.collect(), parse_checkpoints("last:3"))
    assert epochs == [8, 12, FINAL]  # epoch 4 is left out
    bc = rows[rows["method"] == "bc"]
    assert bc["score"].mean() == pytest.approx((60 + 100 + 100) / 3)
    assert rows["params"].isna().sum() == 0 and len(rows) == 2 * 2 * 3 * 2
    assert list(rows.columns) == list(store.collect().columns)
    # final: the rows are the store's own, unchanged
    same, none = late_checkpoint_rows(store, store.collect(), parse_checkpoints("final"))
    assert none == [] and same["score"].mean() == pytest.approx(150.0)


def test_the_score_table_and_json_use_the_chosen_checkpoints(tmp_path, capsys):
    store = _store(tmp_path)
    assert main(["report", str(store.root), "--checkpoints", "last:2", "--no-random"]) == 0
    out = capsys.readouterr().out
    assert "last 2 evaluated checkpoints (epochs 12, 17)" in out
    assert "evaluation episodes per seed: [2]" in out
    assert "| MsPacman | 100.0 | 185.0 |" in out  # final alone: 100.0 and 200.0
    assert main(["report", str(store.root), "--checkpoints", "last:2", "--no-random", "--stats"]) == 0
    stats = capsys.readouterr().out.split("## Aggregate statistics")[1]
    assert "checkpoint: final epoch" not in stats and "last 2 evaluated checkpoints" in stats
    assert "| GABRIL | 1 | 2 | 185.0% [185.0, 185.0]" in stats
    assert main(["report", str(store.root), "--checkpoints", "last:2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    groups = {g["method"]: g["score"] for g in data["groups"]}
    assert groups == {"bc": pytest.approx(100.0), "gabril": pytest.approx(185.0)}
    assert data["checkpoint_epochs"] == [12, FINAL]


def test_a_cell_without_enough_checkpoints_is_refused_with_the_fix(tmp_path, capsys):
    store = _store(tmp_path)
    _cell(store, "gabril", 2, (300, 300), {})
    assert main(["report", str(store.root), "--checkpoints", "last:3", "--no-random", "--allow-incomplete"]) == 2
    err = capsys.readouterr().err
    assert "1 cell evaluated fewer than 3 checkpoints" in err and "seed 2 (checkpoints at epochs [17])" in err
    assert "--eval-every" in err and "--checkpoints final" in err


def test_other_metrics_refuse_the_option(tmp_path, capsys):
    store = _store(tmp_path)
    assert main(["report", str(store.root), "--checkpoints", "last:2", "--metrics", "regime"]) == 2
    assert "--checkpoints applies to the score tables only" in capsys.readouterr().err

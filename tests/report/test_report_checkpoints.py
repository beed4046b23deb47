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
        _cell(store, "bc", seed, (90, 110), {4: (1, 2), 8: (50, 70), 12: (90, 110)})
        _cell(store, "gabril", seed, (190, 210), {4: (2, 3), 8: (150, 150), 12: (160, 180)})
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
    assert list(rows.columns) == [*store.collect().columns, "checkpoint_epoch"]
    assert sorted(rows["checkpoint_epoch"].unique()) == [8, 12, FINAL]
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


def test_a_flag_at_any_averaged_checkpoint_is_the_cells(tmp_path):
    from gabril_bench.stats.degenerate import flag_cells

    store = _store(tmp_path)
    method_of = {key: store.read_spec(key)["method"] for key in store.iter_done()}

    def flags_by_method(text: str) -> dict[str, set[str]]:
        rows, _ = late_checkpoint_rows(store, store.collect(), parse_checkpoints(text))
        out: dict[str, set[str]] = {"bc": set(), "gabril": set()}
        for key, flags in flag_cells(rows).items():
            out[method_of[key]].update(flags)
        return out

    # gabril scored 150 on every episode at epoch 8: inside last:3, outside last:2
    assert flags_by_method("last:3") == {"bc": set(), "gabril": {"constant-score"}}
    assert flags_by_method("last:2") == {"bc": set(), "gabril": set()}


def test_the_regime_report_adds_a_row_over_the_last_k(tmp_path, capsys):
    store = ResultStore(tmp_path / "store")
    for seed in (0, 1):
        add_cell(store, "MsPacman-normal-v0", "bc", seed, (900, 1100), budget="quick")
        _cell(store, "bc", seed, (600, 800), {12: (300, 500)})
    normal = [k for k in store.iter_done() if store.read_spec(k)["task"] == "MsPacman-normal-v0"]
    for key in normal:  # the normal cells' epoch-12 checkpoint
        rows = store.read_episodes(key).copy()
        rows["score"], rows["epoch"] = [950.0, 1050.0], 12
        rows.to_csv(store.cell_dir(key) / INTERMEDIATE_FILE, index=False)
    assert main(["report", str(store.root), "--metrics", "regime", "--checkpoints", "last:2", "--no-random"]) == 0
    out = capsys.readouterr().out
    late = [line for line in out.splitlines() if "last 2 (12-17)" in line]
    assert len(late) == 1 and "| 1000.0 ± 0.0 (2) | 550.0 ± 0.0 (2) | 0.55 |" in late[0]
    assert "| 17 | 1000.0 ± 0.0 (2) | 700.0 ± 0.0 (2) | 0.70 |" in out


def test_a_cell_without_enough_checkpoints_is_refused_with_the_fix(tmp_path, capsys):
    store = _store(tmp_path)
    _cell(store, "gabril", 2, (300, 300), {})
    assert main(["report", str(store.root), "--checkpoints", "last:3", "--no-random", "--allow-incomplete"]) == 2
    err = capsys.readouterr().err
    assert "1 cell evaluated fewer than 3 checkpoints" in err and "seed 2 (checkpoints at epochs [17])" in err
    assert "--eval-every" in err and "--checkpoints final" in err


def test_other_metrics_refuse_the_option(tmp_path, capsys):
    store = _store(tmp_path)
    assert main(["report", str(store.root), "--checkpoints", "last:2", "--metrics", "validation"]) == 2
    assert "--checkpoints applies to the score tables and --metrics regime only" in capsys.readouterr().err

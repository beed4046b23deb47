"""``report --metrics regime``: BC normal against BC confounded per game and checkpoint, against the paper."""

from __future__ import annotations

import pandas as pd
import pytest
from _report_fakes import add_cell

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.report.regime import paper_ratios, regime_rows, regime_table, render_regime
from gabril_bench.runner.intermediate import INTERMEDIATE_FILE
from gabril_bench.runner.store import ResultStore

NORMAL, CONFOUNDED = "MsPacman-normal-v0", "MsPacman-confounded-v0"
FINAL = 17  # the quick budget's epochs: the final checkpoint's epoch


def _cell(store, task, seed, scores, *, val_acc=0.70, copy_acc=0.86, method="bc", inter=None):
    """A done cell at ``quick`` with a training log (held-out accuracy and copy ceiling at epochs 8 and 17)
    and, if given, intermediate scores at epoch 8."""
    key = add_cell(store, task, method, seed, scores, budget="quick")
    log = pd.DataFrame({"epoch": [8, FINAL], "val_acc": [val_acc, val_acc], "val_copy_acc": [copy_acc, copy_acc]})
    log.to_csv(store.cell_dir(key) / "train_log.csv", index=False)
    if inter is not None:
        rows = store.read_episodes(key).copy()
        rows["score"] = [float(s) for s in inter]
        rows["epoch"] = 8
        rows.to_csv(store.cell_dir(key) / INTERMEDIATE_FILE, index=False)
    return key


def _store(tmp_path, conf_scores=((700, 800), (760, 740)), **conf_kw):
    store = ResultStore(tmp_path / "store")
    for seed, scores in enumerate(((1000, 1100), (900, 1000))):
        _cell(store, NORMAL, seed, scores, inter=(500, 520))
    for seed, scores in enumerate(conf_scores):
        _cell(store, CONFOUNDED, seed, scores, inter=(60, 60), **conf_kw)
    return store


def test_the_ratio_per_checkpoint_beside_the_paper(tmp_path):
    store = _store(tmp_path)
    table = regime_table(regime_rows(store), {"MsPacman": (368.0, 16)})
    assert list(table["epoch"]) == [8, FINAL]
    final = table[table["epoch"] == FINAL].iloc[0]
    assert final["normal_mean"] == pytest.approx(1000.0) and final["confounded_mean"] == pytest.approx(750.0)
    assert final["ratio"] == pytest.approx(0.75) and final["paper_ratio"] == pytest.approx(paper_ratios()["MsPacman"])
    assert abs(final["paper_ratio"] - 0.73) < 0.01
    assert final["normal_seeds"] == final["confounded_seeds"] == 2
    assert final["in_regime"] == "yes"
    # epoch 8: confounded BC scores 60 on every episode (a lock) and falls below random play
    early = table[table["epoch"] == 8].iloc[0]
    assert early["confounded_flags"] == ["constant-score"] and early["in_regime"] == "no"


def test_each_condition_of_the_regime_can_fail(tmp_path):
    random = {"MsPacman": (368.0, 16)}
    # the ratio far below the paper's
    low = regime_table(regime_rows(_store(tmp_path / "a", conf_scores=((100, 120), (110, 130)))), random)
    assert low.iloc[-1]["in_regime"] == "no"
    # above the paper's band too
    high = regime_table(regime_rows(_store(tmp_path / "b", conf_scores=((990, 1010), (1000, 1005)))), random)
    assert high.iloc[-1]["ratio"] > 0.88 and high.iloc[-1]["in_regime"] == "no"
    # in the band but below random play
    below = regime_table(regime_rows(_store(tmp_path / "c")), {"MsPacman": (800.0, 16)})
    assert below.iloc[-1]["in_regime"] == "no"
    # in the band, above random, but the held-out accuracy pinned at the copy ceiling
    pinned = regime_table(regime_rows(_store(tmp_path / "d", val_acc=0.85, copy_acc=0.86)), random)
    assert pinned.iloc[-1]["in_regime"] == "no"
    # random play unknown: not a yes
    unknown = regime_table(regime_rows(_store(tmp_path / "e")), {})
    assert unknown.iloc[-1]["in_regime"] == "?"


def test_only_bc_is_read_and_the_others_are_counted(tmp_path):
    store = _store(tmp_path)
    _cell(store, CONFOUNDED, 0, (5000, 5000), method="gabril")
    rows = regime_rows(store)
    assert set(rows["method"]) == {"bc"} and rows.attrs["other_methods"] == 1
    text = render_regime(store, with_random=False)
    assert "1 cells of other methods left out" in text and "5000" not in text


def test_one_variant_alone_or_no_bc_is_a_clear_error(tmp_path):
    store = ResultStore(tmp_path / "one")
    _cell(store, NORMAL, 0, (1000, 1100))
    with pytest.raises(ConfigError, match="only one variant"):
        render_regime(store, with_random=False)
    empty = ResultStore(tmp_path / "none")
    _cell(empty, CONFOUNDED, 0, (10, 20), method="gabril")
    with pytest.raises(ConfigError, match="no BC cells"):
        render_regime(empty, with_random=False)


def test_the_command_line_prints_it_and_writes_its_files(tmp_path, capsys):
    store = _store(tmp_path)
    out = tmp_path / "out"
    assert main(["report", str(store.root), "--metrics", "regime", "--no-random", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "The paper's regime" in text and "| MsPacman | quick |" in text and "0.75" in text
    assert {p.name for p in out.iterdir()} == {"regime.md", "regime.csv", "regime.tex", "regime.json"}
    csv = pd.read_csv(out / "regime.csv")
    assert list(csv["epoch"]) == [8, FINAL] and csv["ratio"].iloc[-1] == pytest.approx(0.75)


def test_the_ratio_interval_comes_from_the_seeds_and_says_whether_they_settle_the_band():
    import math

    import numpy as np

    from gabril_bench.report.regime import _band, ratio_interval

    tight = [np.array([1000.0, 1010.0, 990.0]), np.array([730.0, 735.0, 725.0])]
    low, high = ratio_interval(tight)
    assert low <= 0.73 <= high and high - low < 0.05
    wide = [np.array([600.0, 1400.0, 1000.0]), np.array([200.0, 1300.0, 700.0])]
    wlow, whigh = ratio_interval(wide)
    assert whigh - wlow > 0.5  # the seeds' spread, not the episodes', makes the interval
    assert math.isnan(ratio_interval([np.array([1000.0]), np.array([700.0, 710.0])])[0])  # one seed: no interval
    paper = 0.73
    assert _band({"ratio_low": low, "ratio_high": high, "paper_ratio": paper}) == "inside"
    assert _band({"ratio_low": wlow, "ratio_high": whigh, "paper_ratio": paper}) == "overlaps"
    assert _band({"ratio_low": 0.1, "ratio_high": 0.3, "paper_ratio": paper}) == "outside"
    assert _band({"ratio_low": math.nan, "ratio_high": math.nan, "paper_ratio": paper}) == "-"


def test_the_report_shows_the_interval_column(tmp_path):
    store = _store(tmp_path)
    table = regime_table(regime_rows(store), {"MsPacman": (368.0, 16)})
    final = table.iloc[-1]
    assert final["ratio_low"] <= final["ratio"] <= final["ratio_high"]
    assert final["band"] in {"inside", "overlaps"}
    text = render_regime(store, with_random=False)
    assert "ratio 90 % CI (band)" in text and f"({final['band']})" in text

"""`gabril-bench report --metrics validation`: mean ± sd over seeds of the final held-out metrics."""

from __future__ import annotations

import csv
import io
import math

import pytest
from _report_fakes import add_cell

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.report.validation import render_validation, validation_rows, validation_table
from gabril_bench.runner.store import ResultStore

TASK = "Breakout-confounded-v0"


def _val(acc, ce=1.0, align=0.1):
    return {"val_acc": acc, "val_ce": ce, "val_majority_acc": 0.3, "val_gaze_alignment": align, "val_gaze_kl": 0.5}


def test_mean_and_sd_over_seeds_from_status_or_train_log(tmp_path, capsys):
    store = ResultStore(tmp_path / "store")
    for seed, acc in enumerate([0.5, 0.7]):
        key = add_cell(store, TASK, "bc", seed, [1.0])
        store.write_status(key, validation=_val(acc, align=None if seed else 0.2))  # null: not computable
    # a cell from before status.json carried validation: read from its train_log.csv
    key = add_cell(store, TASK, "gabril", 0, [1.0])
    (store.cell_dir(key) / "train_log.csv").write_text(
        "epoch,lr,loss,val_ce,val_acc,val_majority_acc,val_gaze_alignment,val_gaze_kl\n"
        "1,0.1,2,9,0.1,0.3,0.0,1\n2,0.1,1,0.9,0.4,0.3,0.25,0.6\n")
    add_cell(store, TASK, "gril", 0, [1.0])  # no validation anywhere: left out, counted
    rows = validation_rows(store)
    assert rows.attrs["missing"] == 1 and len(rows) == 3
    table = validation_table(rows).set_index("method")
    assert table.loc["bc", "seeds"] == 2
    assert table.loc["bc", "val_acc_mean"] == pytest.approx(0.6)
    assert table.loc["bc", "val_acc_sd"] == pytest.approx(0.1414213, rel=1e-5)  # sample sd of 0.5, 0.7
    assert table.loc["bc", "val_gaze_alignment_mean"] == pytest.approx(0.2)  # the null is left out
    assert table.loc["gabril", "val_acc_mean"] == pytest.approx(0.4)  # the last epoch's row
    assert math.isnan(table.loc["gabril", "val_acc_sd"])
    md = render_validation(store)
    bc_line = next(line for line in md.splitlines() if "| BC |" in line)
    assert "0.600 ± 0.141" in bc_line and "| 2 |" in bc_line
    assert md.index("| BC |") < md.index("| GABRIL |")  # paper order
    assert "1 done cells without validation metrics" in md
    parsed = list(csv.DictReader(io.StringIO(render_validation(store, fmt="csv"))))
    assert {r["method"] for r in parsed} == {"bc", "gabril"} and "val_action_mse_mean" not in parsed[0]
    assert "$\\pm$" in render_validation(store, fmt="latex")
    capsys.readouterr()
    assert main(["report", str(store.root), "--metrics", "validation", "--out", str(tmp_path / "out")]) == 0
    assert "| GABRIL |" in capsys.readouterr().out
    assert (tmp_path / "out" / "validation.csv").is_file() and (tmp_path / "out" / "validation.tex").is_file()


def test_a_store_without_validation_metrics_says_how_to_get_them(tmp_path):
    store = ResultStore(tmp_path / "store")
    add_cell(store, TASK, "bc", 0, [1.0])
    with pytest.raises(ConfigError, match="trained before validation metrics were logged"):
        render_validation(store)
    with pytest.raises(ConfigError, match="unknown format"):
        render_validation(store, fmt="html")


def test_driving_gets_its_own_section_with_action_mse(tmp_path):
    store = ResultStore(tmp_path / "store")
    key = add_cell(store, "driving-seen-merge-v0", "bc", 0, [50.0])
    store.write_status(key, validation={"val_action_mse": 0.25, "val_act_mse": 0.26, "val_mean_action_mse": 0.5,
                                        "val_gaze_alignment": 0.3, "val_gaze_kl": 0.4})
    key = add_cell(store, TASK, "bc", 0, [1.0])
    store.write_status(key, validation=_val(0.5))
    md = render_validation(store)
    assert "## Held-out validation, atari" in md and "## Held-out validation, driving" in md
    driving = md[md.index("## Held-out validation, driving"):]
    assert "val action MSE" in driving and "val CE" not in driving and "| 0.250 | 0.260 | 0.500 | 0.300 |" in driving

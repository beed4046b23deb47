"""`report --metrics validation` shows the gaze predictor's held-out CC / KL / epochs, and flags undertrained ones."""

from __future__ import annotations

import csv
import io

from _report_fakes import add_cell

from gabril_bench.cli.main import main
from gabril_bench.report.validation import render_validation
from gabril_bench.runner.store import ResultStore

TASK = "Breakout-confounded-v0"
UNDERTRAINED_MARK = "†"


def _val(**predictor):
    return {"val_acc": 0.5, "val_ce": 1.0, "val_majority_acc": 0.3, "val_gaze_alignment": 0.1, "val_gaze_kl": 0.5,
            **predictor}


def _store(tmp_path):
    store = ResultStore(tmp_path / "store")
    store.write_status(add_cell(store, TASK, "bc", 0, [1.0]), validation=_val())
    for seed in (0, 1):  # one seed-1 predictor serves both policy seeds
        key = add_cell(store, TASK, "gabril", seed, [1.0])
        store.write_status(key, validation=_val(predictor_val_cc=0.62, predictor_val_kl=0.81, predictor_epochs=1000))
    key = add_cell(store, TASK, "agil", 0, [1.0])
    store.write_status(key, validation=_val(predictor_val_cc=0.21, predictor_val_kl=2.5, predictor_epochs=6))
    return store


def test_the_predictor_columns_and_the_undertrained_flag(tmp_path, capsys):
    store = _store(tmp_path)
    md = render_validation(store)
    assert "predictor CC | predictor KL | predictor epochs |" in md
    lines = {name: next(line for line in md.splitlines() if line.startswith(f"| {TASK} | {name}"))
             for name in ("BC", "GABRIL", "AGIL")}
    assert lines["BC"].endswith("| - | - | - |")  # BC trains no predictor
    assert "| 0.620 | 0.810 | 1000 |" in lines["GABRIL"] and UNDERTRAINED_MARK not in lines["GABRIL"]
    assert f"AGIL {UNDERTRAINED_MARK}" in lines["AGIL"] and "| 0.210 | 2.500 | 6 |" in lines["AGIL"]
    assert "still rose by more than 0.01" in md and "fewer than 10% of the official epochs" in md  # the rule
    assert "CC is below 0.45" in md
    assert f"{UNDERTRAINED_MARK} {TASK} / AGIL: 6 of the official 1000 epochs; held-out CC 0.21 < 0.45" in md
    rows = {r["method"]: r for r in csv.DictReader(io.StringIO(render_validation(store, fmt="csv")))}
    assert float(rows["gabril"]["predictor_val_cc_mean"]) == 0.62 and rows["gabril"]["predictor_flag"] == ""
    assert rows["agil"]["predictor_flag"] and float(rows["agil"]["predictor_epochs_mean"]) == 6
    assert "\\dag" in render_validation(store, fmt="latex")
    capsys.readouterr()
    assert main(["report", str(store.root), "--metrics", "validation"]) == 0
    assert "predictor CC" in capsys.readouterr().out


def test_no_predictor_columns_without_a_predictor(tmp_path):
    store = ResultStore(tmp_path / "store")
    store.write_status(add_cell(store, TASK, "bc", 0, [1.0]), validation=_val())
    md = render_validation(store)
    assert "predictor" not in md
    assert "predictor" not in render_validation(store, fmt="csv")


def test_the_vqvae_column_and_the_diverged_flag(tmp_path):
    store = ResultStore(tmp_path / "store")
    store.write_status(add_cell(store, TASK, "bc", 0, [1.0]), validation=_val())
    store.write_status(add_cell(store, TASK, "oreo", 0, [1.0]), validation=_val(vqvae_val_loss=0.29))
    store.write_status(add_cell(store, "Breakout-normal-v0", "oreo", 0, [1.0]), validation=_val(vqvae_val_loss=935.8))
    md = render_validation(store)
    assert "| VQ-VAE held-out loss |" in md
    lines = {line.split(" | ")[0][2:]: line for line in md.splitlines() if line.startswith("| Breakout-")
             and "OREO" in line}
    assert "OREO ‡" not in lines[TASK] and lines[TASK].endswith("| 0.290 |")
    assert "OREO ‡" in lines["Breakout-normal-v0"] and lines["Breakout-normal-v0"].endswith("| 935.800 |")
    assert "‡ Breakout-normal-v0 / OREO: VQ-VAE held-out loss 936 >= 1 (the mean frame's)" in md
    rows = {(r["task"], r["method"]): r for r in csv.DictReader(io.StringIO(render_validation(store, fmt="csv")))}
    assert rows[("Breakout-normal-v0", "oreo")]["vqvae_flag"] and not rows[(TASK, "oreo")]["vqvae_flag"]
    assert "\\ddag" in render_validation(store, fmt="latex")
    bc_only = ResultStore(tmp_path / "bc")
    bc_only.write_status(add_cell(bc_only, TASK, "bc", 0, [1.0]), validation=_val())
    assert "VQ-VAE" not in render_validation(bc_only)


"""The report header states GABRIL's gaze target and lambda (they differ between the official code and the paper)."""

from __future__ import annotations

from _report_fakes import add_cell, fake_store

from gabril_bench import registry
from gabril_bench.cli.report import build_report
from gabril_bench.runner.store import ResultStore


def test_atari_header_names_the_target_and_lambda(tmp_path):
    store = fake_store(tmp_path / "s", {("Alien-normal-v0", "bc"): [[100, 120]],
                                        ("Alien-normal-v0", "gabril"): [[130, 150]],
                                        ("Alien-normal-v0", "gmd+gabril"): [[110, 140]]})
    md = build_report(store, random_reference=False)
    assert ("gaze regulariser: gabril: target teacher (the gaze predictor's masks on every frame), lambda 10; "
            "gmd+gabril: target teacher (the gaze predictor's masks on every frame), lambda 10, GMD masks "
            "predicted") in md
    assert "checkpoint: final epoch" in md


def test_header_shows_a_non_default_target(tmp_path):
    store = ResultStore(tmp_path / "s")
    params = registry.methods.get("gabril").params.resolve({"preset": "reg", "lam": 1}, domain="atari").canonical()
    add_cell(store, "Alien-normal-v0", "bc", 0, [100, 120])
    add_cell(store, "Alien-normal-v0", "gabril", 0, [130, 150], params=params)
    assert "gabril: target reg (human gaze masks), lambda 1" in build_report(store, random_reference=False)


def test_driving_header_names_lambda_10_by_default(tmp_path):
    task = next(t.name for t in registry.tasks.all() if t.domain == "driving")
    store = ResultStore(tmp_path / "s")
    add_cell(store, task, "bc", 0, [50.0, 40.0])
    add_cell(store, task, "gabril", 0, [55.0, 45.0])
    md = build_report(store, random_reference=False)
    assert "driving gaze regulariser: gabril: target reg (human gaze masks), lambda 10" in md


def test_budget_line_says_when_cells_trained_another_precision_than_the_budget(tmp_path):
    """A bf16 budget trains fp32 on CPUs without native bf16 kernels; the report says what the cells ran."""
    store = ResultStore(tmp_path / "s")
    keys = [add_cell(store, "Alien-normal-v0", m, 0, [100, 120], budget="quick") for m in ("bc", "gabril")]
    assert "bf16 autocast)" in build_report(store, random_reference=False)  # no precision_used recorded: as before
    for key in keys:
        store.write_status(key, state="done", attempts=1, finished=0.0, precision="bf16", precision_used="fp32")
    md = build_report(store, random_reference=False)
    assert "bf16 autocast) -- trained fp32 in 2 of 2 cells (no native bf16 kernels on that CPU)" in md
    store.write_status(keys[0], state="done", attempts=1, finished=0.0, precision="bf16", precision_used="bf16")
    assert "trained fp32 in 1 of 2 cells" in build_report(store, random_reference=False)

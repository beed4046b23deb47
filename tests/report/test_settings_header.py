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

"""Proof that the CI regression gate of docs/ci-recipe.md catches regressions (and passes honest reruns).

Every test runs the recipe's grid cell(s) through the real CLI (``gabril-bench run --tasks ci --budget ci``)
with a plugin method, then ``gabril-bench check --against`` the committed baseline
``tests/fixtures/ci-gate-baseline.json`` (made from the honest plugins by ``scripts/make_ci_baseline.py``).
The broken versions are in :mod:`gabril_bench.testing.broken_methods`. Each regression must fail, and on
the signal that is meant to catch it; the honest methods must pass, whatever the torch thread count.

The default run uses training seed 0 of the baseline's three (the check's tolerance accounts for it) and
keeps one honest pass and one regression per kind of signal (actions, gaze); the slow run (``pytest -m slow``)
adds the other regressions, the honest gaze method, the thread-count check and the recipe's full 3-seed grid.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing.broken_methods import register_gate_plugin

BASELINE = Path(__file__).resolve().parents[1] / "fixtures" / "ci-gate-baseline.json"
BROKEN = "gabril_bench.testing.broken_methods"


@pytest.fixture(autouse=True)
def _fresh_registry():
    registry.reset_all()
    yield
    registry.reset_all()


def _run(store: Path, method: str, seeds: str = "0", *extra: str) -> None:
    code = main(["run", "--tasks", "ci", "--methods", method, "--budget", "ci", "--seeds", seeds,
                 "--store", str(store), "--quiet", "--no-report", *extra])
    assert code == 0, f"the grid of {method} failed to run"


def _check(store: Path, method: str, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["check", "--against", str(BASELINE), "--store", str(store), "--methods", method])
    return code, capsys.readouterr().out


def _failed_signals(out: str) -> set[str]:
    return {line.split()[3] for line in out.splitlines() if line.startswith("FAIL")}


def test_the_baseline_is_the_recipes_grid():
    blob = json.loads(BASELINE.read_text())
    rows = blob["rows"]
    assert {r["method"] for r in rows} == {"gate-bc", "gate-gabril"}
    assert {r["task"] for r in rows} == {"Breakout-normal-v0"} and {r["budget"] for r in rows} == {"ci"}
    assert sorted({r["train_seed"] for r in rows}) == [0, 1, 2]
    bc = [r for r in rows if r["method"] == "gate-bc"]
    gabril = [r for r in rows if r["method"] == "gate-gabril"]
    # what makes the gate able to tell: BC learns far above the majority action, GABRIL aligns with gaze
    assert min(r["val_acc"] for r in bc) > 0.5
    assert min(r["val_gaze_alignment"] for r in gabril) > max(r["val_gaze_alignment"] for r in bc) + 0.15


def test_an_unchanged_method_passes(tmp_path, capsys):
    register_gate_plugin("gate-bc")
    _run(tmp_path / "s", "gate-bc")
    code, out = _check(tmp_path / "s", "gate-bc", capsys)
    assert code == 0, out
    assert {"score", "val_acc", "val_ce", "val_act_acc"} <= {line.split()[3] for line in out.splitlines()
                                                            if line.startswith("ok")}


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_an_unchanged_gaze_method_passes(tmp_path, capsys):
    register_gate_plugin("gate-gabril")
    _run(tmp_path / "s", "gate-gabril")
    code, out = _check(tmp_path / "s", "gate-gabril", capsys)
    assert code == 0, out
    assert any(line.startswith("ok") and " val_gaze_alignment " in line for line in out.splitlines())


@pytest.mark.parametrize("plugin,broken,caught_by", [
    ("gate-bc", "ConstantActBC", {"val_act_acc"}),
    pytest.param("gate-bc", "RandomActBC", {"val_act_acc"}, marks=pytest.mark.slow),  # same signal as above
    pytest.param("gate-bc", "LabelBlindBC", {"val_acc", "val_ce"}, marks=pytest.mark.slow),
    ("gate-gabril", "UnregularisedGabril", {"val_gaze_alignment"}),
])
def test_a_broken_method_fails_on_its_signal(tmp_path, capsys, plugin, broken, caught_by):
    register_gate_plugin(plugin, f"{BROKEN}:{broken}")
    _run(tmp_path / "s", plugin)
    code, out = _check(tmp_path / "s", plugin, capsys)
    assert code == 1, out
    assert caught_by <= _failed_signals(out), out
    assert "result: FAILED" in out and all(s in out.splitlines()[-1] for s in caught_by)


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_a_learning_rate_100x_too_high_fails(tmp_path, capsys, monkeypatch):
    from gabril_bench.training import budgets

    atari = budgets.DOMAIN_OPTIM["atari"]
    monkeypatch.setitem(budgets.DOMAIN_OPTIM, "atari", dataclasses.replace(atari, lr=100 * atari.lr))
    register_gate_plugin("gate-bc")
    main(["run", "--tasks", "ci", "--methods", "gate-bc", "--budget", "ci", "--seeds", "0",
          "--store", str(tmp_path / "s"), "--quiet", "--no-report"])  # may fail its cell (non-finite loss)
    code, out = _check(tmp_path / "s", "gate-bc", capsys)
    assert code == 1, out
    failed = _failed_signals(out)
    cell_failed = not ResultStore(tmp_path / "s").collect().shape[0]
    assert cell_failed or {"val_acc", "val_ce"} & failed, out


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_the_thread_count_does_not_change_the_result(tmp_path, capsys):
    """The ci budget pins one torch thread per cell: the same cell under 1 and 2 ambient threads is bitwise equal."""
    register_gate_plugin("gate-bc")
    before = torch.get_num_threads()
    signals = []
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            store = tmp_path / f"t{threads}"
            _run(store, "gate-bc", "0", "--epochs", "1")  # one epoch: the mechanism, cheaply
            assert torch.get_num_threads() == threads  # restored after the cell
            s = ResultStore(store)
            (key,) = list(s.iter_done())
            signals.append((s.read_status(key)["validation"], s.read_episodes(key)["score"].tolist()))
    finally:
        torch.set_num_threads(before)
    assert signals[0] == signals[1]


# ------------------------------------------------------------------------- slow: the recipe's full grid
@pytest.mark.slow
def test_five_reruns_of_the_full_grid_pass(tmp_path, capsys):
    for plugin in ("gate-bc", "gate-gabril"):
        register_gate_plugin(plugin)
    for rerun in range(5):
        store = tmp_path / f"r{rerun}"
        _run(store, "gate-bc,gate-gabril", "0-2")
        capsys.readouterr()
        code = main(["check", "--against", str(BASELINE), "--store", str(store)])
        assert code == 0, capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("threads", [1, 2])
def test_the_full_grid_passes_at_any_thread_count(tmp_path, capsys, threads):
    register_gate_plugin("gate-bc")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(threads)
        _run(tmp_path / "s", "gate-bc", "0-2")
    finally:
        torch.set_num_threads(before)
    code, out = _check(tmp_path / "s", "gate-bc", capsys)
    assert code == 0, out

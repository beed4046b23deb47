"""Plans learn from the cells that finished here: actual over estimated seconds, per domain and budget."""

from __future__ import annotations

import json

import pytest

from gabril_bench.runner.estimate import (
    KEPT_CELL_RATIOS,
    MIN_LEARNING_SECONDS,
    cache_file,
    estimate_plan,
    finished_cell_correction,
    record_finished_cell,
)
from gabril_bench.runner.estimate import oversubscribed as REAL_GUARD
from gabril_bench.runner.grid import expand_grid


@pytest.fixture(autouse=True)
def _own_costs(tmp_path, monkeypatch):
    """Each test its own costs.json (the session's shared data root may hold other tests' finished cells), on a
    machine taken as quiet (the load guard has its own test)."""
    from gabril_bench.runner import estimate

    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(estimate, "oversubscribed", lambda: False)


def test_a_cell_timed_on_an_oversubscribed_machine_teaches_nothing(monkeypatch):
    import os

    from gabril_bench.runner import estimate

    monkeypatch.setattr(estimate, "oversubscribed", REAL_GUARD)  # the real guard, on a faked load average
    cores = os.cpu_count() or 1
    monkeypatch.setattr(os, "getloadavg", lambda: (cores * 2.0, 0.0, 0.0))
    assert estimate.oversubscribed()
    record_finished_cell("atari", "quick", 100.0, 300.0)
    assert finished_cell_correction("atari", "quick") is None
    monkeypatch.setattr(os, "getloadavg", lambda: (float(cores), 0.0, 0.0))  # a run's own workers, one per core
    assert not estimate.oversubscribed()
    record_finished_cell("atari", "quick", 100.0, 120.0)
    assert finished_cell_correction("atari", "quick") == (pytest.approx(1.2), 1)


def test_the_median_of_the_recent_finished_cells_is_kept_per_domain_and_budget():
    assert finished_cell_correction("atari", "quick") is None
    for actual in (120.0, 150.0, 130.0):
        record_finished_cell("atari", "quick", 100.0, actual)
    record_finished_cell("atari", "quick", MIN_LEARNING_SECONDS / 2, 1e6)  # too small a cell to teach anything
    assert finished_cell_correction("atari", "quick") == (pytest.approx(1.3), 3)
    assert finished_cell_correction("atari", "paper-cpu") is None and finished_cell_correction("driving", "quick") is None
    for _ in range(KEPT_CELL_RATIOS + 5):
        record_finished_cell("atari", "quick", 100.0, 200.0)
    assert finished_cell_correction("atari", "quick") == (pytest.approx(2.0), KEPT_CELL_RATIOS)


def test_a_plan_multiplies_by_it_and_says_so():
    cells = expand_grid("Seaquest-confounded-v0", "bc", "0-1", "quick")
    before = estimate_plan(cells, data_root=None, threads=1)
    assert not any("finished here" in n for n in before.notes)
    record_finished_cell("atari", "quick", 100.0, 125.0)
    after = estimate_plan(cells, data_root=None, threads=1)
    assert after.seconds == pytest.approx(before.seconds * 1.25)
    assert any("corrected by the cells finished here (quick: x1.25 from 1 cell)" in n for n in after.notes)
    other = estimate_plan(expand_grid("Seaquest-confounded-v0", "bc", "0", "starter"), data_root=None, threads=1)
    assert not any("finished here" in n for n in other.notes)  # another budget learns on its own


def test_a_damaged_cache_teaches_nothing_and_breaks_nothing():
    path = cache_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("{not json")
    record_finished_cell("atari", "quick", 100.0, 130.0)  # best effort: no exception
    assert finished_cell_correction("atari", "quick") is None
    path.write_text(json.dumps([1, 2, 3]))
    record_finished_cell("atari", "quick", 100.0, 130.0)
    assert finished_cell_correction("atari", "quick") == (pytest.approx(1.3), 1)


def test_a_cell_that_runs_whole_teaches_the_next_plan(tmp_path, monkeypatch):
    from gabril_bench.cli.main import main
    from gabril_bench.runner import estimate
    from gabril_bench.testing.datasets import write_random_play_dataset

    monkeypatch.setattr(estimate, "MIN_LEARNING_SECONDS", 0.0)  # a smoke cell is too small to teach, normally
    data = tmp_path / "demos"
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    assert main(["run", "--tasks", "Breakout-normal-v0", "--methods", "bc", "--seeds", "0", "--budget", "smoke",
                 "--data-root", str(data), "--store", str(tmp_path / "s"), "--quiet", "--no-report"]) == 0
    learned = finished_cell_correction("atari", "smoke")
    assert learned is not None and learned[1] == 1 and learned[0] > 0

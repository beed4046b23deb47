"""Plans learn from the cells that finished here: actual over estimated seconds, per domain, budget and method."""

from __future__ import annotations

import json

import pytest

from gabril_bench.runner import cost_table
from gabril_bench.runner.estimate import (
    KEPT_CELL_RATIOS,
    MIN_LEARNING_SECONDS,
    cache_file,
    estimate_plan,
    finished_cell_correction,
    method_setting,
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
    assert any("corrected by the cells finished here (quick bc: x1.25 from 1 cell)" in n for n in after.notes)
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


def plan(methods: str):
    """The estimate of one Seaquest cell per method of ``methods`` at the quick budget."""
    return estimate_plan(expand_grid("Seaquest-confounded-v0", methods, "0", "quick"), data_root=None, threads=1)


def test_each_method_learns_its_own_ratio(monkeypatch):
    monkeypatch.setattr(cost_table, "METHOD_CELL_FACTORS", {"atari": {}})
    bc, gril = plan("bc").seconds, plan("gril").seconds
    assert bc == pytest.approx(gril)  # nothing known of GRIL yet: a BC-equivalent floor
    assert any("gril: counted as BC" in n for n in plan("bc,gril").notes)
    record_finished_cell("atari", "quick", 100.0, 120.0, method="bc")
    record_finished_cell("atari", "quick", 100.0, 300.0, method="gril")
    assert plan("bc").seconds == pytest.approx(bc * 1.2)
    assert plan("gril").seconds == pytest.approx(gril * 3.0)  # its own cells, not BC's
    assert plan("bc,gril").seconds == pytest.approx(bc * 1.2 + gril * 3.0)
    notes = plan("bc,gril").notes
    assert any("quick bc: x1.20 from 1 cell, quick gril: x3.00 from 1 cell" in n for n in notes)
    assert not any("counted as BC" in n for n in notes)
    assert finished_cell_correction("atari", "quick", method="agil") is None


def test_a_method_with_no_cell_here_takes_bcs_ratio_times_its_shipped_cost(monkeypatch):
    monkeypatch.setattr(cost_table, "METHOD_CELL_FACTORS", {"atari": {"agil": 1.5}})
    # the cells alone: AGIL's gaze predictor costs nothing here (tests/runner/test_pretrain_estimate.py counts it)
    monkeypatch.setattr(cost_table, "PRETRAIN_SAMPLE_FACTORS", {"gaze_predictor": 0.0, "vqvae": 0.0})
    bc = plan("bc").seconds
    assert plan("agil").seconds == pytest.approx(bc * 1.5)
    assert any("agil: BC's cost times the shipped cost relative to BC" in n for n in plan("agil").notes)
    record_finished_cell("atari", "quick", 100.0, 120.0, method="bc")
    assert plan("agil").seconds == pytest.approx(bc * 1.2 * 1.5)
    record_finished_cell("atari", "quick", 100.0, 110.0, method="agil")  # its own cell wins over the table
    assert plan("agil").seconds == pytest.approx(bc * 1.1)


def test_every_shipped_method_factor_names_a_registered_method_setting():
    from gabril_bench import registry

    known = set(registry.methods.names())
    for domain, table in cost_table.METHOD_CELL_FACTORS.items():
        assert domain in ("atari", "driving")
        assert {s.split("[")[0] for s in table} <= known, set(table) - known
        assert all(f > 0 for f in table.values())
        for setting in table:  # each key is what method_setting names a cell of that setting
            if "[" in setting:
                base, params = setting.rstrip("]").split("[")
                overrides = dict(p.split("=") for p in params.split(","))
                resolved = registry.methods.get(base).params.resolve(overrides, domain=domain).canonical()
                assert method_setting(base, resolved, domain) == setting


def test_a_methods_settings_keep_their_own_ratios(monkeypatch):
    """GABRIL at its default target and at ``target=reg`` differ in cost: each plan uses its own setting's
    shipped factor and learned ratio, and a setting with neither takes its method's."""
    monkeypatch.setattr(cost_table, "PRETRAIN_SAMPLE_FACTORS", {"gaze_predictor": 0.0, "vqvae": 0.0})
    monkeypatch.setattr(cost_table, "METHOD_CELL_FACTORS", {"atari": {"gabril": 1.5, "gabril[target=reg]": 2.0}})
    bc, teacher, reg = plan("bc").seconds, plan("gabril").seconds, plan("gabril[preset=reg]").seconds
    assert teacher == pytest.approx(bc * 1.5) and reg == pytest.approx(bc * 2.0)
    other = plan("gabril[lam=5]")  # a setting with no factor of its own: its method's
    assert other.seconds == pytest.approx(bc * 1.5)
    record_finished_cell("atari", "quick", 100.0, 300.0, method="gabril[target=reg]")
    assert plan("gabril[preset=reg]").seconds == pytest.approx(bc * 3.0)
    assert plan("gabril").seconds == pytest.approx(teacher)  # the default setting learned nothing
    record_finished_cell("atari", "quick", 100.0, 110.0, method="gabril")
    assert plan("gabril[lam=5]").seconds == pytest.approx(bc * 1.1)  # its method's learned ratio
    assert any("gabril[target=reg]: x3.00 from 1 cell" in n for n in plan("gabril[preset=reg]").notes)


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
    assert finished_cell_correction("atari", "smoke", method="agil") is None
    # a method that pretrains a gaze predictor teaches its own ratio (its pretraining is not in the cell's time)
    assert main(["run", "--tasks", "Breakout-normal-v0", "--methods", "agil", "--seeds", "0", "--budget", "smoke",
                 "--data-root", str(data), "--store", str(tmp_path / "s"), "--quiet", "--no-report"]) == 0
    agil = finished_cell_correction("atari", "smoke", method="agil")
    assert agil is not None and agil[1] == 1 and agil[0] > 0
    assert finished_cell_correction("atari", "smoke")[1] == 1  # BC's own ratio is untouched

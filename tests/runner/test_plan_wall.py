"""The plan's wall time: cells handed out in plan order to the first free worker, after the pretraining."""

from __future__ import annotations

import pytest

from gabril_bench.runner.estimate import PlanEstimate, estimate_plan
from gabril_bench.runner.grid import expand_grid


def test_three_equal_cells_on_two_workers_take_two_rounds():
    est = PlanEstimate(3, 300.0, [], cell_seconds=[100.0, 100.0, 100.0])
    assert est.wall_seconds(2) == pytest.approx(200.0)  # not 150: a cell does not split across workers
    assert est.wall_seconds(1) == pytest.approx(300.0) and est.wall_seconds(3) == pytest.approx(100.0)


def test_one_artefact_holds_every_worker_and_several_build_side_by_side():
    one = PlanEstimate(2, 240.0, [], cell_seconds=[100.0, 100.0], pretrain_seconds=40.0, pretrain_artefacts=1)
    assert one.wall_seconds(2) == pytest.approx(140.0)  # the second cell waits for the predictor
    two = PlanEstimate(2, 280.0, [], cell_seconds=[100.0, 100.0], pretrain_seconds=80.0, pretrain_artefacts=2)
    assert two.wall_seconds(2) == pytest.approx(140.0) and two.wall_seconds(1) == pytest.approx(280.0)


def test_a_plan_fills_in_each_cells_seconds(tmp_path, monkeypatch):
    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))  # shipped costs only
    est = estimate_plan(expand_grid("Seaquest-confounded-v0", "bc,agil", "0-1", "quick"), data_root=None, threads=1)
    assert len(est.cell_seconds) == 4 and est.pretrain_artefacts == 1
    assert sum(est.cell_seconds) + est.pretrain_seconds == pytest.approx(est.seconds)
    assert est.wall_seconds(2) > est.seconds / 2  # the predictor is built while the other worker waits

"""A plan counts the gaze predictors and VQ-VAEs its cells would train: once per artefact, not per cell, and
not at all where the store already holds it."""

from __future__ import annotations

import json
import math

import pytest

from gabril_bench.pretrain.identity import GAZE_PREDICTOR, VQVAE
from gabril_bench.runner import cost_table
from gabril_bench.runner.estimate import Costs, estimate_plan, seconds_per_sample
from gabril_bench.runner.grid import expand_grid
from gabril_bench.runner.pretrain_estimate import artefacts_to_train

TASK = "Seaquest-confounded-v0"


@pytest.fixture(autouse=True)
def _own_costs(tmp_path, monkeypatch):
    """Shipped costs only (no cached measurement of this machine), and no learned correction."""
    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))


def cells(methods: str, seeds: str = "0", tasks: str = TASK):
    return expand_grid(tasks, methods, seeds, "quick")


def pretraining(methods: str, seeds: str = "0", store=None, tasks: str = TASK):
    """What the plan of ``methods`` would pretrain, priced as the plan prices it."""
    est = artefacts_to_train(cells(methods, seeds, tasks), data_root=None, store_root=store)
    with_pretraining = estimate_plan(cells(methods, seeds, tasks), data_root=None, threads=1, store_root=store)
    est.seconds = with_pretraining.seconds - cells_only(methods, seeds, tasks)
    return est


def cells_only(methods: str, seeds: str, tasks: str) -> float:
    """The plan's seconds with pretraining priced at nothing."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cost_table, "PRETRAIN_SAMPLE_FACTORS", {"gaze_predictor": 0.0, "vqvae": 0.0})
        return estimate_plan(cells(methods, seeds, tasks), data_root=None, threads=1).seconds


def one_artefact_seconds(kind: str) -> float:
    """By hand: the quick budget pretrains for 6 epochs of batch 64 on 95 % of 6 episodes x 1000 steps."""
    per_sample = seconds_per_sample((1, 84, 84), "atari", "fp32", 1, "cpu", Costs())
    return 6 * math.ceil(0.95 * 6 * 1000 / 64) * 64 * per_sample * cost_table.PRETRAIN_SAMPLE_FACTORS[kind]


def test_bc_pretrains_nothing_and_says_nothing():
    est = pretraining("bc")
    assert est.seconds == 0 and est.note(str) is None
    assert not any("pretraining" in n for n in estimate_plan(cells("bc"), data_root=None, threads=1).notes)


def test_each_artefact_is_counted_once_however_many_cells_share_it():
    agil = pretraining("agil")
    assert agil.to_train == {GAZE_PREDICTOR: 1}
    assert agil.seconds == pytest.approx(one_artefact_seconds(GAZE_PREDICTOR))
    # three seeds and a second method on the same data share that one predictor
    shared = pretraining("agil,gmd", seeds="0-2")
    assert shared.to_train == {GAZE_PREDICTOR: 1} and shared.seconds == pytest.approx(agil.seconds)
    both = pretraining("oreo+gabril")
    assert both.to_train == {GAZE_PREDICTOR: 1, VQVAE: 1}
    assert both.seconds == pytest.approx(one_artefact_seconds(GAZE_PREDICTOR) + one_artefact_seconds(VQVAE))
    assert pretraining("gabril[preset=reg]").to_train == {}  # human masks: no predictor to train
    # each task's data has its own artefact
    two_tasks = pretraining("agil", tasks=f"{TASK},Seaquest-normal-v0")
    assert two_tasks.to_train == {GAZE_PREDICTOR: 2}


def test_the_plan_adds_the_pretraining_and_names_it():
    cell_only = estimate_plan(cells("bc"), data_root=None, threads=1).seconds * cost_table.METHOD_CELL_FACTORS[
        "atari"]["agil"]
    est = estimate_plan(cells("agil"), data_root=None, threads=1)
    assert est.seconds == pytest.approx(cell_only + one_artefact_seconds(GAZE_PREDICTOR))
    assert any(n.startswith("includes pretraining 1 gaze predictor (about ") for n in est.notes), est.notes


def test_an_artefact_the_store_holds_done_is_not_counted_again(tmp_path):
    from gabril_bench.pretrain.identity import artefact_identity, artefact_key
    from gabril_bench.registry import tasks as task_registry
    from gabril_bench.runner.data_request import data_request_for

    (cell,) = cells("agil")
    task = task_registry.get(TASK).load(cell.resolved_budget)
    request = data_request_for(task_registry.get(TASK), cell.resolved_budget, None)

    demo = task.load_demos(request, progress=False)  # the key a run computes, from the loaded data
    key = artefact_key(artefact_identity(GAZE_PREDICTOR, task=task, demo=demo, info=task.info(),
                                         budget=cell.resolved_budget, request=request))
    folder = tmp_path / "store" / "artefacts" / GAZE_PREDICTOR / key
    folder.mkdir(parents=True)
    (folder / "status.json").write_text(json.dumps({"state": "training"}))  # half-built: still to pay for
    assert pretraining("agil", store=tmp_path / "store").to_train == {GAZE_PREDICTOR: 1}
    (folder / "status.json").write_text(json.dumps({"state": "done"}))
    held = pretraining("agil,oreo+gabril", store=tmp_path / "store")
    assert held.to_train == {VQVAE: 1} and held.present == 1
    assert held.seconds == pytest.approx(one_artefact_seconds(VQVAE))
    assert held.note(lambda s: f"{s:.0f} s").endswith("; 1 already trained in the store")

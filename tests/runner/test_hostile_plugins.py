"""Plugins that break the rules fail loudly: in the conformance kit and in a real run (issue 12 items 8-10).

* ``gaze-thief`` keeps a module-level reference to its training data and plays from human gaze in ``act``;
* ``batch-coupled`` subtracts the batch mean from its output, so an episode's actions depend on its batch;
* ``nan-weights`` ends training with an infinite parameter while every loss is finite.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _runner_helpers import grid_args

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing import check_method

FIXTURES = Path(__file__).parents[1] / "fixtures"


@pytest.fixture
def hostile(monkeypatch):
    monkeypatch.syspath_prepend(str(FIXTURES))
    import faulty_methods

    for spec in faulty_methods.HOSTILE_SPECS:
        registry.methods.register(spec)
    yield faulty_methods
    registry.reset_all()


def test_the_kit_fails_a_method_that_reads_human_gaze_at_test_time(hostile):
    with pytest.raises(AssertionError, match="gaze-thief: act.. read human gaze of its training data at test time"):
        check_method("gaze-thief", steps=2, batch_size=8)


def test_without_the_poisoning_the_gaze_thief_would_pass(hostile, monkeypatch):
    """The kit's check is what catches it: with the engine's poisoning disabled the method looks fine."""
    from gabril_bench.training.data import TrainingData

    monkeypatch.setattr(TrainingData, "poison_gaze", lambda self: None)
    assert "no human gaze at test time" in check_method("gaze-thief", steps=2, batch_size=8).checks


def test_the_kit_fails_a_method_whose_actions_depend_on_the_batch(hostile):
    with pytest.raises(AssertionError, match="batch-coupled: the policy output for a sample differs between a batch"):
        check_method("batch-coupled", steps=2, batch_size=8)


def test_poisoned_gaze_raises_on_every_read():
    import torch

    from gabril_bench.method import Batch
    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import GazeAtTestTimeError, build_training_data

    data = build_training_data(tiny_demo(), tiny_info(), seed=0)
    kept = data.gaze_xy  # a reference a method could have kept to the tensor itself
    data.mask_frames()
    data.poison_gaze()
    assert data.gaze_poisoned and kept.numel() == 0  # the tensor object itself is emptied
    idx = torch.arange(4)
    for read in (lambda: data.gaze_xy[idx], lambda: data.gaze_valid.sum(), lambda: data.gaze_masks(idx),
                 lambda: data.frame_masks([0, 1]), lambda: Batch(data, idx, data.obs_uint8(idx), {}).gaze_xy,
                 lambda: torch.as_tensor(data.frame_gaze_xy), lambda: data.frame_gaze_valid[0]):
        with pytest.raises(GazeAtTestTimeError, match="read after training"):
            read()
    assert data.obs_uint8(idx).shape[0] == 4  # observations stay: only human gaze goes


def test_a_real_run_fails_the_gaze_thief_at_evaluation_and_non_finite_weights(tmp_path, smoke_data, hostile):
    store = ResultStore(tmp_path / "store")
    args = grid_args(store.root, smoke_data, "Breakout-normal-v0", "gaze-thief,nan-weights,bc", "0", "--no-report")
    assert main(args) == 1
    by_method = {store.read_spec(k)["method"]: k for k in store.keys()}
    thief = store.read_status(by_method["gaze-thief"])
    assert store.state(by_method["gaze-thief"]) == "failed"
    assert thief["error"].startswith("GazeAtTestTimeError: human gaze (gaze_xy) of the training data was read")
    assert store.policy_path(by_method["gaze-thief"]).is_file()  # trained fine: it failed when it played
    nan = store.read_status(by_method["nan-weights"])
    assert store.state(by_method["nan-weights"]) == "failed"
    assert nan["error"].startswith("NonFiniteWeightsError: training ended with 3 non-finite values in parameter 'unused'")
    assert not store.policy_path(by_method["nan-weights"]).exists()  # no policy from non-finite weights
    assert store.state(by_method["bc"]) == "done"  # the grid goes on

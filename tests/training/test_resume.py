"""Per-epoch training state: a run interrupted after any epoch and resumed equals an uninterrupted run."""

from __future__ import annotations

import csv
import dataclasses

import pytest
import torch

from gabril_bench import registry
from gabril_bench.method import Artefacts
from gabril_bench.testing import tiny_demo, tiny_info
from gabril_bench.training.budgets import OptimConfig, get_budget
from gabril_bench.training.data import build_training_data
from gabril_bench.training.engine import train_method
from gabril_bench.training.train_state import read_summary

EPOCHS = 4
OPTIM = OptimConfig(lr=1e-3, batch_size=16, lr_step_epochs=1)  # StepLR every epoch: its state matters
BUDGET = dataclasses.replace(get_budget("smoke"), epochs=EPOCHS, max_updates_per_epoch=None)


class Interrupted(Exception):
    pass


class ConstantGazePredictor(torch.nn.Module):
    """Stands in for a pretrained gaze predictor (GMD needs one): a fixed centre blob."""

    def __init__(self):
        super().__init__()
        self.anchor = torch.nn.Parameter(torch.zeros(()), requires_grad=False)  # gives it a device

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        yy = torch.linspace(-1, 1, h).view(h, 1)
        xx = torch.linspace(-1, 1, w).view(1, w)
        return torch.exp(-(yy ** 2 + xx ** 2) / 0.1).expand(x.shape[0], x.shape[1], h, w).contiguous()


def _setup(name: str, seed: int = 3):
    info = tiny_info("atari", num_actions=4)
    demo = tiny_demo("atari", num_actions=4)
    data = build_training_data(demo, info, seed=seed)
    spec = registry.methods.get(name)
    artefacts = Artefacts(gaze_predictor=ConstantGazePredictor()) if name == "gmd" else None
    torch.manual_seed(seed)
    method = spec.load()(spec.params.resolve({}, domain="atari"), info, artefacts)
    return method, data


def _train(name, tmp_path, *, stop_after: int | None = None, tag: str = "cell-a", log_name="log.csv"):
    method, data = _setup(name)

    def on_epoch(epoch, logs):
        if stop_after is not None and epoch == stop_after:
            raise Interrupted

    result = train_method(method, data, optim=OPTIM, budget=BUDGET, seed=3, device=torch.device("cpu"),
                          progress=False, log_path=tmp_path / log_name, on_epoch=on_epoch,
                          state_path=tmp_path / "train_state.pt", state_tag=tag)
    return method, result


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("name", ["bc", "gmd"])  # gmd: dropout draws from the global RNG, which must resume too
@pytest.mark.parametrize("stop_after", [1, 3])
def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, name, stop_after):
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    ref_dir.mkdir()
    run_dir.mkdir()
    reference, ref_result = _train(name, ref_dir)
    with pytest.raises(Interrupted):
        _train(name, run_dir, stop_after=stop_after)
    assert read_summary(run_dir / "train_state.pt")["epoch"] == stop_after
    resumed, result = _train(name, run_dir)
    assert result.resumed_from_epoch == stop_after and ref_result.resumed_from_epoch == 0
    assert result.updates == ref_result.updates
    ref_state, state = reference.state_dict(), resumed.state_dict()
    assert ref_state.keys() == state.keys()
    for key in ref_state:
        assert torch.equal(ref_state[key], state[key]), key
    # the per-epoch log is whole again: the resumed rows continue the kept ones
    ref_rows, rows = _rows(ref_dir / "log.csv"), _rows(run_dir / "log.csv")
    assert [r["epoch"] for r in rows] == [str(e) for e in range(1, EPOCHS + 1)]
    assert rows == ref_rows


def test_a_state_from_another_run_is_ignored(tmp_path):
    with pytest.raises(Interrupted):
        _train("bc", tmp_path, stop_after=2, tag="cell-a")
    with pytest.warns(UserWarning, match="belongs to another run"):
        _, result = _train("bc", tmp_path, tag="cell-b")
    assert result.resumed_from_epoch == 0
    assert read_summary(tmp_path / "train_state.pt")["tag"] == "cell-b"


def test_an_unreadable_state_is_ignored_not_half_loaded(tmp_path):
    (tmp_path / "train_state.pt").write_bytes(b"not a torch file")
    with pytest.warns(UserWarning, match="unreadable training state"):
        _, result = _train("bc", tmp_path)
    assert result.resumed_from_epoch == 0 and result.updates > 0


def test_a_finished_state_resumes_straight_past_training(tmp_path):
    trained, first = _train("bc", tmp_path)
    again, second = _train("bc", tmp_path)
    assert second.resumed_from_epoch == EPOCHS and second.updates == first.updates
    for key, value in trained.state_dict().items():
        assert torch.equal(value, again.state_dict()[key])


@pytest.mark.parametrize("damage", ["garbage"] + [pytest.param(d, marks=pytest.mark.slow)  # one in the default run
                                    for d in ("missing", "cut-short", "summary-garbage")])
def test_a_damaged_log_or_summary_beside_a_saved_state_still_gives_the_uninterrupted_result(tmp_path, damage):
    """Corruption of an unfinished cell's files (issue 12): the log must hold the saved epochs, else the run
    starts over (it used to die on a garbage log, or resume with rows missing); the result equals an
    uninterrupted run's, weights and log alike."""
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    ref_dir.mkdir()
    run_dir.mkdir()
    reference, _ = _train("bc", ref_dir)
    with pytest.raises(Interrupted):
        _train("bc", run_dir, stop_after=2)
    log = run_dir / "log.csv"
    if damage == "garbage":
        log.write_bytes(b"\x00\xff epoch,lr\nnot,a,number\n")
    elif damage == "missing":
        log.unlink()
    elif damage == "cut-short":
        log.write_text("".join(log.read_text().splitlines(keepends=True)[:2]))  # header + epoch 1 only
    else:
        (run_dir / "train_state.json").write_bytes(b"{torn")
    if damage == "summary-garbage":  # the summary is for status lines only: the resume is unaffected
        resumed, result = _train("bc", run_dir)
        assert result.resumed_from_epoch == 2
    else:
        with pytest.warns(UserWarning, match="training from scratch"):
            resumed, result = _train("bc", run_dir)
        assert result.resumed_from_epoch == 0
    for key, value in reference.state_dict().items():
        assert torch.equal(value, resumed.state_dict()[key]), key
    assert _rows(log) == _rows(ref_dir / "log.csv")

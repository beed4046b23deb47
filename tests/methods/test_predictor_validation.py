"""The gaze predictor's held-out validation: the metrics, the per-epoch curve, what a cell records, the flag."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from gabril_bench.gaze.alignment import alignment
from gabril_bench.pretrain import artefacts as art
from gabril_bench.pretrain.fit import FitConfig
from gabril_bench.pretrain.heldout import CURVE_COLUMNS, CURVE_FILE, HeldOutGaze, saliency_metrics
from gabril_bench.pretrain.predictor import GazePredictor, train_gaze_predictor
from gabril_bench.pretrain.quality import (
    CELL_CURVE_FILE,
    cell_predictor_fields,
    cell_vqvae_fields,
    last_cc_gain,
    undertrained,
    vqvae_diverged,
)
from gabril_bench.registry import MethodRequirements
from gabril_bench.training.budgets import Budget


def _blob(h=12, w=14, y=4.0, x=6.0, sigma=2.0):
    yy, xx = np.mgrid[0:h, 0:w]
    return torch.from_numpy(np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / (2 * sigma ** 2)).astype(np.float32))


def test_identical_maps_give_kl_0_and_cc_1():
    g = torch.stack([_blob(), _blob(y=8, x=3)])
    cc, kl = saliency_metrics(g.clone(), g)
    torch.testing.assert_close(cc, torch.ones(2, dtype=torch.float64))
    torch.testing.assert_close(kl, torch.zeros(2, dtype=torch.float64), atol=1e-9, rtol=0)


def test_metrics_agree_with_explains_alignment_and_a_flat_map_scores_cc_0():
    rng = np.random.default_rng(0)
    pred = torch.from_numpy(rng.random((3, 12, 14)).astype(np.float32))
    gaze = torch.stack([_blob(), _blob(y=2, x=11), _blob(y=9, x=9, sigma=3)])
    cc, kl = saliency_metrics(pred, gaze)
    for i in range(3):
        ref = alignment(pred[i].numpy(), gaze[i].numpy())
        assert cc[i].item() == pytest.approx(ref["pearson"], abs=1e-6)
        assert kl[i].item() == pytest.approx(ref["kl_gaze_attention"], rel=1e-5)
    assert (kl > 0).all()
    flat_cc, flat_kl = saliency_metrics(torch.zeros(1, 12, 14), gaze[:1])  # a predictor clamped to 0 everywhere
    assert flat_cc.item() == 0.0 and math.isfinite(flat_kl.item()) and flat_kl.item() > 0
    # the far-off blob correlates worse than the blob itself
    assert saliency_metrics(gaze[1:2], gaze[:1])[0].item() < 0.1
    with pytest.raises(ValueError, match="one shape"):
        saliency_metrics(torch.zeros(1, 3, 3), torch.zeros(1, 3, 4))


def test_the_curve_has_one_row_per_epoch_with_finite_kl_and_cc(tiny_atari, tmp_path):
    info, demo, _ = tiny_atari
    data = art._slice_data(art.GAZE_PREDICTOR, demo, info, demo.num_episodes)
    cfg = FitConfig(epochs=2, lr=1e-3, batch_size=16, lr_step_epochs=0, max_updates_per_epoch=1, seed=1)
    start = float(data.gaze_masks(data.train_idx).mean())
    _, logs = train_gaze_predictor(data, cfg, output_bias=start, curve_path=tmp_path / CURVE_FILE)
    with open(tmp_path / CURVE_FILE, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert tuple(rows[0]) == CURVE_COLUMNS
    for r in rows:
        for key in ("train_loss", "val_mse", "val_kl", "val_cc"):
            assert math.isfinite(float(r[key])), (key, r)
        assert int(r["val_frames"]) > 0
    assert logs["epochs"] == 2 and logs["val_cc"] == pytest.approx(float(rows[-1]["val_cc"]))
    assert logs["val_kl"] == pytest.approx(float(rows[-1]["val_kl"]))


@pytest.mark.slow
def test_a_few_epochs_raise_the_held_out_cc_above_init():
    """The tiny demo draws a bright square where the gaze is: a few epochs learn to look there."""
    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import build_training_data
    from gabril_bench.training.engine import seed_everything

    info = replace(tiny_info("atari"), val_ratio=0.75)  # more held-out frames than the official 5 %
    data = build_training_data(tiny_demo("atari", num_actions=info.num_actions), info, seed=1)
    start = float(data.gaze_masks(data.train_idx).mean())
    seed_everything(1)
    init = GazePredictor(1)
    with torch.no_grad():
        init.decoder.up[-1].bias.fill_(start)  # as train_gaze_predictor's output_bias: not clamped flat
    inputs = lambda idx: data.obs_uint8(idx).float().div_(255.0)  # noqa: E731
    before = HeldOutGaze(data).evaluate(init, inputs)
    cfg = FitConfig(epochs=4, lr=1e-3, batch_size=16, lr_step_epochs=0, max_updates_per_epoch=4, seed=1)
    _, logs = train_gaze_predictor(data, cfg, output_bias=start)
    assert logs["val_cc"] > before["val_cc"] + 0.1 and logs["val_kl"] < before["val_kl"]


TINY = Budget("tiny", epochs=1, max_updates_per_epoch=1, eval_episodes=1, eval_max_steps=10, batch_size=8,
              predictor_epochs=2, vqvae_epochs=1, pretrain_max_updates_per_epoch=1)


class _FakeTask:
    def artefact_scope(self):
        return "Tiny", "normal"

    def data_identity(self, request):
        return {"source": "synthetic", "num_episodes": request.num_episodes, "gaze_fraction": request.gaze_fraction}


def test_a_cell_records_its_predictors_validation_and_curve(tiny_atari, tmp_path):
    info, demo, _ = tiny_atari
    store = SimpleNamespace(artefacts_dir=tmp_path / "artefacts")
    ctx = dict(task=_FakeTask(), demo=demo, info=info, budget=TINY,
               request=SimpleNamespace(gaze_fraction=1.0, num_episodes=demo.num_episodes))
    out = art.build_artefacts(MethodRequirements(gaze_predictor=True), store=store, device="cpu", progress=False,
                              **ctx)
    (folder,) = list((tmp_path / "artefacts" / "gaze_predictor").iterdir())
    status = json.loads((folder / "status.json").read_text())
    assert status["epochs"] == 2 and math.isfinite(status["val_cc"]) and math.isfinite(status["val_kl"])
    cell_dir = tmp_path / "cell"
    cell_dir.mkdir()
    fields = cell_predictor_fields(out.extra, cell_dir)
    curve = list(csv.DictReader(open(folder / CURVE_FILE)))
    assert fields == {"predictor_val_kl": pytest.approx(status["val_kl"]),
                      "predictor_val_cc": pytest.approx(status["val_cc"]), "predictor_epochs": 2,
                      "predictor_cc_gain": pytest.approx(float(curve[1]["val_cc"]) - float(curve[0]["val_cc"]))}
    assert (cell_dir / CELL_CURVE_FILE).read_bytes() == (folder / CURVE_FILE).read_bytes()
    assert cell_predictor_fields({}, cell_dir) == {}  # a method without a predictor records nothing


def test_the_undertrained_rule():
    assert undertrained(0.7, 1000) is None
    assert undertrained(0.7, 100) is None and "99 of the official 1000" in undertrained(0.7, 99)
    assert "CC 0.30 < 0.45" in undertrained(0.3, 1000)
    assert undertrained(0.7, 50, "driving") is None and undertrained(0.7, 49, "driving")
    assert undertrained(None, 1000) is None and undertrained(float("nan"), 6)  # unknown CC: epochs decide


def test_a_measured_curve_decides_instead_of_the_epoch_count():
    # 6 epochs whose CC has flattened are not undertrained; a long schedule still climbing is.
    assert undertrained(0.91, 6, cc_gain=0.006) is None
    assert "still rising (+0.020" in undertrained(0.91, 1000, cc_gain=0.02)
    assert "CC 0.30 < 0.45" in undertrained(0.3, 6, cc_gain=0.0)  # the CC floor holds whatever the curve
    assert "6 of the official 1000" in undertrained(0.91, 6, cc_gain=float("nan"))  # no curve: the epochs


def test_last_cc_gain_reads_the_curve(tmp_path):
    path = tmp_path / CURVE_FILE
    path.write_text("epoch,train_loss,val_mse,val_kl,val_cc,val_frames\n1,0.1,0.1,0.2,0.85,291\n"
                    "2,0.05,0.05,0.1,0.88,291\n")
    assert last_cc_gain(path) == pytest.approx(0.03)
    path.write_text("epoch,train_loss,val_mse,val_kl,val_cc,val_frames\n1,0.1,0.1,0.2,0.85,291\n")
    assert last_cc_gain(path) is None  # one epoch: nothing to compare
    assert last_cc_gain(tmp_path / "missing.csv") is None


def test_a_cell_records_its_vqvaes_held_out_loss(tiny_atari, tmp_path):
    info, demo, _ = tiny_atari
    store = SimpleNamespace(artefacts_dir=tmp_path / "artefacts")
    ctx = dict(task=_FakeTask(), demo=demo, info=info, budget=TINY,
               request=SimpleNamespace(gaze_fraction=1.0, num_episodes=demo.num_episodes))
    out = art.build_artefacts(MethodRequirements(vqvae=True), store=store, device="cpu", progress=False, **ctx)
    (folder,) = list((tmp_path / "artefacts" / "vqvae").iterdir())
    status = json.loads((folder / "status.json").read_text())
    assert cell_vqvae_fields(out.extra) == {"vqvae_val_loss": pytest.approx(status["val_loss"])}
    assert cell_vqvae_fields({}) == {}


def test_the_diverged_vqvae_rule():
    assert vqvae_diverged(0.29) is None and vqvae_diverged(None) is None and vqvae_diverged(float("nan")) is None
    assert vqvae_diverged(935.8) == "VQ-VAE held-out loss 936 >= 1 (the mean frame's)"
    assert vqvae_diverged(1.0) is not None  # no better than the mean frame


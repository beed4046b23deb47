"""CGL: INTER_AREA resize, KL(gaze || prediction) direction, (1-alpha)/alpha weights, the gabril-kl mode."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from gabril_bench_methods.cgl.model import area_resize, coverage_kl
from methods_testlib import build, make_batch

from gabril_bench.nets.attention import gaze_regularizer


@pytest.mark.parametrize("src,dst", [((84, 84), (8, 8)), ((180, 320), (20, 38))])
def test_area_resize_matches_cv2_inter_area(src, dst):
    cv2 = pytest.importorskip("cv2")
    x = np.random.default_rng(0).random(src).astype(np.float32)
    ref = cv2.resize(x, (dst[1], dst[0]), interpolation=cv2.INTER_AREA)
    ours = area_resize(torch.from_numpy(x)[None, None], dst)[0, 0].numpy()
    np.testing.assert_allclose(ours, ref, atol=1e-6)


def test_kl_is_gaze_given_prediction():
    gaze = torch.tensor([[0.5, 0.5, 0.0, 0.0]])
    pred = torch.full((1, 4), 0.25)
    assert coverage_kl(gaze, pred).item() == pytest.approx(math.log(2), abs=1e-6)
    # the reverse direction would be ~log(0.25/eps) per empty cell: far larger
    assert coverage_kl(pred, gaze).item() > 10


def test_saran_loss_weights_and_valid_samples(tiny_atari):
    info, _, data = tiny_atari
    m = build("cgl", info)
    assert m.params.alpha == 0.01 and m.params.mode == "saran"
    idx = torch.arange(8)
    batch = make_batch(data, idx)
    valid = data.gaze_valid[idx]
    assert 0 < int(valid.sum()) < len(idx)
    loss = m.loss(batch).loss
    with torch.no_grad():
        z = m.encoder(batch.obs)
        ce = F.cross_entropy(m.head(z), batch.actions)
        g = data.gaze_masks(idx, current_only=True)[valid]
        t = area_resize(g, (8, 8))
        t = (t.flatten(1) / t.flatten(1).sum(1, keepdim=True)).clamp(2.2204e-16, 1)
        p = torch.softmax(m.attention_head(z[valid]).flatten(1), 1).clamp(2.2204e-16, 1)
        kl = (t * torch.log(t / p)).sum(1).mean()
    torch.testing.assert_close(loss.detach(), 0.99 * ce + 0.01 * kl, rtol=1e-5, atol=1e-6)


def test_gabril_kl_mode_is_gabrils_regulariser_with_kl(tiny_atari):
    info, _, data = tiny_atari
    m = build("cgl", info, mode="gabril-kl")
    assert not hasattr(m, "attention_head")
    idx = torch.arange(8)
    batch = make_batch(data, idx)
    loss = m.loss(batch).loss
    with torch.no_grad():
        z = m.encoder(batch.obs)
        ce = F.cross_entropy(m.head(z), batch.actions)
        reg = gaze_regularizer(z, data.gaze_masks(idx, current_only=True), data.gaze_valid[idx], distance="kl")
    torch.testing.assert_close(loss.detach(), ce + 10.0 * reg)

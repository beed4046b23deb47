"""GMD: batch-wide min-max by default, keep map 0.7 K + 0.3, no 1/keep rescaling, z*K at eval, predictor online."""

import pytest
import torch
from methods_testlib import StubPredictor, build, make_batch

from gabril_bench.method import Artefacts
from gabril_bench.nets.dropout import apply_gmd, gmd_keep_map


def _two_masks():
    a = torch.full((1, 1, 8, 8), 0.5)
    a[0, 0, 0, 0] = 0.0  # sample A spans [0, 0.5]
    b = torch.zeros(1, 1, 8, 8)
    b[0, 0, 4:, :] = 1.0  # sample B spans [0, 1]
    return torch.cat([a, b])


def test_keep_map_normalises_over_the_whole_batch_by_default():
    keep = gmd_keep_map(_two_masks(), (8, 8))  # same size: bicubic is the identity
    assert keep[0, 0, 1, 1].item() == pytest.approx(0.7 * 0.5 + 0.3)  # batch max is B's 1.0
    assert keep[0, 0, 0, 0].item() == pytest.approx(0.3)
    assert keep.amax().item() == pytest.approx(1.0) and keep.amin().item() == pytest.approx(0.3)


def test_keep_map_per_sample_option():
    keep = gmd_keep_map(_two_masks(), (8, 8), normalize="per-sample")
    assert keep[0, 0, 1, 1].item() == pytest.approx(1.0)  # A's own max
    assert keep[1, 0, 5, 5].item() == pytest.approx(1.0)


def test_keep_map_resizes_bicubic_without_antialias():
    g = torch.rand(3, 1, 84, 84)
    keep = gmd_keep_map(g, (8, 8))
    k = torch.nn.functional.interpolate(g, size=(8, 8), mode="bicubic", align_corners=False)
    k = (k - k.min()) / (k.max() - k.min())
    torch.testing.assert_close(keep, 0.7 * k + 0.3)


def test_constant_mask_keeps_everything_instead_of_nan():
    keep = gmd_keep_map(torch.zeros(2, 1, 84, 84), (8, 8))
    assert torch.equal(keep, torch.ones_like(keep))


def test_training_drop_is_binary_without_rescaling_and_shared_across_channels():
    torch.manual_seed(0)
    keep = torch.full((64, 1, 8, 8), 0.3)
    z = torch.ones(64, 16, 8, 8)
    out = apply_gmd(z, keep, training=True)
    assert set(out.unique().tolist()) <= {0.0, 1.0}  # no 1/keep factor
    assert torch.equal(out, out[:, :1].expand_as(out))  # one uniform map per sample
    assert out[:, 0].mean().item() == pytest.approx(0.3, abs=0.03)
    assert torch.equal(apply_gmd(z, torch.ones_like(keep), training=True), z)


def test_eval_multiplies_by_keep_map():
    keep = torch.rand(2, 1, 8, 8)
    z = torch.randn(2, 4, 8, 8)
    torch.testing.assert_close(apply_gmd(z, keep, training=False), z * keep)


def test_gmd_method_uses_precomputed_masks_in_training_and_the_predictor_at_test(tiny_atari):
    info, _, data = tiny_atari
    pred = StubPredictor()
    m = build("gmd", info, Artefacts(gaze_predictor=pred))
    extras = m.prepare(data)
    assert extras["pred_masks"].dtype == torch.float16 and extras["pred_masks"].shape == (data.num_samples, 1, 84, 84)
    calls = pred.calls
    m.train()
    batch = make_batch(data, torch.arange(6), extras)
    m.loss(batch)
    assert pred.calls == calls  # training reads the precomputed masks
    m.eval()
    obs = batch.obs
    with torch.no_grad():
        feats = m.features(obs)
        z = m.encoder(obs)
        # evaluation normalises per sample, as the official batch-1 evaluator does
        keep = gmd_keep_map(pred(obs)[:, -1:], (8, 8), normalize="per-sample")
    assert pred.calls > calls
    torch.testing.assert_close(feats, z * keep)


def test_igmd_applies_after_conv1_and_conv2(tiny_atari):
    info, _, data = tiny_atari
    pred = StubPredictor()
    m = build("gmd", info, Artefacts(gaze_predictor=pred), placement="encoder")
    m.eval()
    obs = make_batch(data, torch.arange(3)).obs
    shapes = []

    def spy(x, layer):
        shapes.append((layer, tuple(x.shape[-2:])))
        return x

    with torch.no_grad():
        mask = pred(obs)[:, -1:]
        ref_hooked = m.encoder(obs, hook=lambda x, _l: x * gmd_keep_map(mask, tuple(x.shape[-2:]),
                                                                               normalize="per-sample"))
        m.encoder(obs, hook=spy)
        torch.testing.assert_close(m.features(obs), ref_hooked)
    assert shapes == [(1, (42, 42)), (2, (21, 21))]

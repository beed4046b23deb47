"""ViSaRL and AGIL: predicted masks precomputed for training, the predictor run online inside act."""

import torch

from gabril_bench.method import Artefacts

from methods_testlib import StubPredictor, build, make_batch


def test_visarl_concatenates_masks_and_runs_the_predictor_at_test(tiny_atari):
    info, _, data = tiny_atari
    pred = StubPredictor()
    m = build("visarl", info, Artefacts(gaze_predictor=pred))
    assert m.encoder.conv1.in_channels == 2 * info.obs_shape[0]
    extras = m.prepare(data)
    assert extras["pred_masks"].shape == (data.num_samples, 1, 84, 84)
    calls = pred.calls
    m.train()
    m.loss(make_batch(data, torch.arange(4), extras))
    assert pred.calls == calls  # training uses the precomputed masks
    m.eval()
    obs = make_batch(data, torch.arange(4)).obs
    with torch.no_grad():
        act = m.act(obs)
        assert pred.calls > calls
        ref = m.head(m.encoder(torch.cat([obs, pred(obs)], 1))).argmax(1)
    assert torch.equal(act, ref)
    # a different predictor output changes the logits: the online mask really enters the policy
    with torch.no_grad():
        before = m(obs)
        pred.scale.fill_(0.0)
        assert not torch.allclose(m(obs), before)


def test_agil_averages_two_encoders_on_image_and_masked_image(tiny_atari):
    info, _, data = tiny_atari
    pred = StubPredictor()
    m = build("agil", info, Artefacts(gaze_predictor=pred))
    assert m.encoder_agil is not m.encoder
    assert not torch.equal(m.encoder.conv1.weight, m.encoder_agil.conv1.weight)
    m.eval()
    obs = make_batch(data, torch.arange(4)).obs
    calls = pred.calls
    with torch.no_grad():
        z = m.features(obs)
        assert pred.calls > calls
        g = pred(obs)
        torch.testing.assert_close(z, (m.encoder(obs) + m.encoder_agil(obs * g)) / 2)
    extras = m.prepare(data)
    m.train()
    calls = pred.calls
    out = m.loss(make_batch(data, torch.arange(4), extras))
    assert pred.calls == calls and torch.isfinite(out.loss)

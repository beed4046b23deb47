"""ViSaRL and AGIL: predicted masks precomputed for training, the predictor run online inside act."""

import torch
from methods_testlib import StubPredictor, build, make_batch

from gabril_bench.method import Artefacts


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


def test_visarl_and_agil_with_a_frame_stack_use_one_mask_per_frame():
    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import build_training_data

    info = tiny_info("atari", stack=2)
    data = build_training_data(tiny_demo("atari", episodes=1, length=10), info, seed=0)
    pred = StubPredictor()
    v = build("visarl", info, Artefacts(gaze_predictor=pred))
    assert v.encoder.conv1.in_channels == 4
    assert v.prepare(data)["pred_masks"].shape == (data.num_samples, 2, 84, 84)
    a = build("agil", info, Artefacts(gaze_predictor=pred)).eval()
    obs = make_batch(data, torch.arange(2)).obs
    with torch.no_grad():
        assert v.eval().act(obs).shape == (2,)
        torch.testing.assert_close(a.features(obs), (a.encoder(obs) + a.encoder_agil(obs * pred(obs))) / 2)

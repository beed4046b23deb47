"""OREO: code-shared keep bits, 1/(1-p) rescaling, K copies with repeated actions, VQ-VAE init, unmasked eval."""

import pytest
import torch
import torch.nn.functional as F
from methods_testlib import build, make_batch

from gabril_bench.method import Artefacts
from gabril_bench.nets.dropout import apply_oreo, oreo_position_mask
from gabril_bench.pretrain.vqvae import VQVAE, compute_codes


def test_positions_sharing_a_code_drop_together():
    torch.manual_seed(0)
    codes = torch.tensor([[3, 3, 7, 7], [1, 2, 1, 2]])
    mask = oreo_position_mask(codes, (2, 2), num_codes=8, num_masks=50, prob=0.5).view(50, 2, 4)
    assert torch.equal(mask[:, 0, 0], mask[:, 0, 1]) and torch.equal(mask[:, 0, 2], mask[:, 0, 3])
    assert torch.equal(mask[:, 1, 0], mask[:, 1, 2]) and torch.equal(mask[:, 1, 1], mask[:, 1, 3])
    assert set(mask.unique().tolist()) == {0.0, 1.0}


def test_keep_probability_is_one_minus_p():
    torch.manual_seed(1)
    codes = torch.arange(64).repeat(200, 1) % 512
    mask = oreo_position_mask(codes, (8, 8), num_masks=5, prob=0.3)
    assert mask.shape == (1000, 1, 8, 8)
    assert mask.mean().item() == pytest.approx(0.7, abs=0.01)


def test_masked_copies_are_rescaled_by_one_over_one_minus_p():
    z = torch.ones(2, 3, 2, 2)
    mask = torch.tensor([1.0, 0.0]).view(2, 1, 1, 1).repeat(2, 1, 2, 2)  # copy-major rows of 2 copies x 2 samples
    out = apply_oreo(z, mask, num_masks=2, prob=0.5)
    assert out.shape == (4, 3, 2, 2)
    assert out[0].unique().tolist() == [2.0] and out[1].unique().tolist() == [0.0]


@pytest.fixture(scope="module")
def oreo_setup(tiny_atari):
    info, _, data = tiny_atari
    torch.manual_seed(3)
    vq = VQVAE(1).eval()
    return info, data, vq


def test_encoder_starts_from_the_vqvae_encoder_and_codes_are_precomputed(oreo_setup):
    info, data, vq = oreo_setup
    m = build("oreo", info, Artefacts(vqvae=vq))
    for k, v in vq.encoder.state_dict().items():
        assert torch.equal(m.encoder.state_dict()[k], v), k
    extras = m.prepare(data)
    assert extras["codes"].shape == (data.num_samples, 64)
    assert torch.equal(extras["codes"], compute_codes(vq, data))


def test_loss_is_ce_over_k_copies_with_repeated_actions(oreo_setup):
    info, data, vq = oreo_setup
    m = build("oreo", info, Artefacts(vqvae=vq))
    extras = m.prepare(data)
    batch = make_batch(data, torch.arange(6), extras)
    m.train()
    torch.manual_seed(11)
    loss = m.loss(batch).loss
    torch.manual_seed(11)
    z = m.encoder(batch.obs)
    mask = oreo_position_mask(batch.extras["codes"], (8, 8), num_masks=5, prob=0.5)
    logits = m.head(z.repeat(5, 1, 1, 1) * mask / 0.5)
    expected = F.cross_entropy(logits, batch.actions.repeat(5))
    torch.testing.assert_close(loss, expected)
    # without the rescaling, or with actions in the wrong order, the loss differs
    assert not torch.allclose(F.cross_entropy(m.head(z.repeat(5, 1, 1, 1) * mask), batch.actions.repeat(5)), loss)
    assert not torch.allclose(F.cross_entropy(logits, batch.actions.repeat_interleave(5)), loss)


def test_eval_uses_the_unmasked_latent(oreo_setup):
    info, data, vq = oreo_setup
    m = build("oreo", info, Artefacts(vqvae=vq)).eval()
    obs = make_batch(data, torch.arange(4)).obs
    with torch.no_grad():
        assert torch.equal(m.act(obs), m.head(m.encoder(obs)).argmax(1))

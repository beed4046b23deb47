"""Contrastive: scipy-exact blur (stack axis included), triplet distances and margin, valid samples only."""

import numpy as np
import pytest
import scipy.ndimage as ndi
import torch
import torch.nn.functional as F
from gabril_bench_methods.contrastive.model import gaussian_blur_uint8, triplet_images, triplet_loss
from methods_testlib import build, make_batch


@pytest.mark.parametrize("shape", [(1, 84, 84), (2, 84, 84), (3, 20, 30), (2, 180, 320)])
def test_blur_matches_scipy_gaussian_filter_on_uint8(shape):
    rng = np.random.default_rng(sum(shape))
    x = rng.integers(0, 256, size=(3, *shape), dtype=np.uint8)
    x[:, :, :10, :10] = 255  # saturated flat region (uint8 truncation at the top)
    ref = np.stack([ndi.gaussian_filter(s, 3) for s in x])  # all axes, the official call
    ours = gaussian_blur_uint8(torch.from_numpy(x), 3.0).numpy()
    diff = np.abs(ref.astype(int) - ours.astype(int))
    assert diff.max() <= 1
    assert (diff == 0).mean() > 0.9999
    if shape == (1, 84, 84):
        assert np.array_equal(ref, ours)  # the Atari case is bitwise exact


def test_blur_without_stack_axis_matches_spatial_scipy_filter():
    rng = np.random.default_rng(5)
    x = rng.integers(0, 256, size=(2, 2, 84, 84), dtype=np.uint8)
    ref = np.stack([ndi.gaussian_filter(s, 3, axes=(1, 2)) for s in x])
    ours = gaussian_blur_uint8(torch.from_numpy(x), 3.0, stack_axis=False).numpy()
    assert (ref == ours).mean() > 0.9999
    with_stack = gaussian_blur_uint8(torch.from_numpy(x), 3.0).numpy()
    assert (with_stack != ours).mean() > 0.1  # k=2: the faithful blur mixes the two frames


def test_triplet_images_blur_outside_and_inside_gaze():
    obs = torch.tensor([[[[0.2, 0.4]]]])
    blurred = torch.tensor([[[[255, 0]]]], dtype=torch.uint8)
    g = torch.tensor([[[[1.0, 0.0]]]])
    pos, neg = triplet_images(obs, blurred, g)
    assert pos.flatten().tolist() == pytest.approx([0.2, 0.0])  # gaze pixel sharp, the other blurred
    assert neg.flatten().tolist() == pytest.approx([1.0, 0.4])  # gaze pixel blurred, the other sharp


def test_triplet_loss_distances_and_margin():
    z = torch.zeros(2, 1, 2, 1)
    z_pos = torch.ones(2, 1, 2, 1)  # d+ = 2
    z_neg = torch.full((2, 1, 2, 1), 2.0)  # d- = 8
    assert triplet_loss(z, z_pos, z_neg, 0.0).item() == 0.0
    assert triplet_loss(z, z_neg, z_pos, 0.0).item() == pytest.approx(6.0)
    assert triplet_loss(z, z_pos, z_neg, 10.0).item() == pytest.approx(4.0)


def test_margin_defaults_per_domain():
    from gabril_bench_methods.contrastive import ContrastiveParams

    assert ContrastiveParams.resolve({}, domain="atari").margin == 0.0
    assert ContrastiveParams.resolve({}, domain="driving").margin == 10.0


def test_loss_uses_real_masks_on_valid_samples_only(tiny_atari):
    info, _, data = tiny_atari
    m = build("contrastive", info, lam=1.0, margin=5.0)
    idx = torch.arange(8)
    batch = make_batch(data, idx)
    valid = data.gaze_valid[idx].clone()
    assert 0 < int(valid.sum()) < len(idx)
    out = m.loss(batch).loss
    # Direct transcription: scipy blur of each valid sample's uint8 stack, real masks, three encoder passes.
    obs_u8 = data.obs_uint8(idx)[valid]
    blurred = torch.from_numpy(np.stack([ndi.gaussian_filter(s, 3) for s in obs_u8.numpy()])).float() / 255
    g = data.gaze_masks(idx)[valid]
    x = obs_u8.float() / 255
    pos, neg = blurred * (1 - g) + x * g, blurred * g + x * (1 - g)
    with torch.no_grad():
        z_all = m.encoder(batch.obs)
        bc = F.cross_entropy(m.head(z_all), batch.actions)
        z, zp, zn = z_all[valid], m.encoder(pos), m.encoder(neg)
        dp = ((z - zp) ** 2).sum(dim=(1, 2, 3))
        dn = ((z - zn) ** 2).sum(dim=(1, 2, 3))
        expected = bc + torch.relu(dp - dn + 5.0).mean()
    torch.testing.assert_close(out.detach(), expected, rtol=1e-4, atol=1e-4)
    assert "masks" in batch.gaze_reads and "valid" in batch.gaze_reads

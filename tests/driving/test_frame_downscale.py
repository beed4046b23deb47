"""Downscaled driving frames (a CPU budget's): the networks fit any frame size, and training and evaluation
see the same pixels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gabril_bench_tasks.driving.embedded.resolution import DownscaledPolicy, downscale

from gabril_bench import registry
from gabril_bench.errors import ConfigError
from gabril_bench.nets.encoder import Decoder, Encoder, decoder_output_paddings, latent_shape
from gabril_bench.task import DataRequest


@pytest.mark.parametrize("frame", [(180, 320), (90, 160), (45, 80), (84, 84)])
def test_encoder_and_decoder_fit_the_frame(frame):
    domain = "atari" if frame == (84, 84) else "driving"
    z = Encoder(2, domain)(torch.zeros(1, 2, *frame))
    assert tuple(z.shape[1:]) == latent_shape(domain, frame)
    assert tuple(Decoder(3, domain, frame=frame)(z).shape) == (1, 3, *frame)


def test_native_frames_keep_the_official_decoder():
    # the official output padding: 1 on the first stride-2 layer (Atari both sides, driving the height only)
    assert decoder_output_paddings("atari", (84, 84)) == [(1, 1), (0, 0), (0, 0)]
    assert decoder_output_paddings("driving", (180, 320)) == [(1, 0), (0, 0), (0, 0)]
    assert latent_shape("driving") == (64, 20, 38) and latent_shape("atari") == (64, 8, 8)


def test_downscale_is_the_rounded_block_mean():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 256, (2, 3, 180, 320)).astype(np.uint8)
    for f in (2, 4):
        y = downscale(x, f)
        mean = x.reshape(2, 3, 180 // f, f, 320 // f, f).astype(np.float64).mean(axis=(3, 5))
        assert y.dtype == np.uint8 and y.shape == (2, 3, 180 // f, 320 // f)
        assert np.array_equal(y, np.floor(mean + 0.5).astype(np.uint8))
    assert downscale(x, 1) is x


def test_the_policy_wrapper_shrinks_observations_and_keeps_attributes():
    seen = []

    def policy(obs):
        seen.append(obs.shape)
        return np.zeros((len(obs), 7), np.float32)

    policy.device = torch.device("cpu")
    wrapped = DownscaledPolicy(policy, 4)
    wrapped(np.zeros((3, 2, 180, 320), np.uint8))
    assert seen == [(3, 2, 45, 80)] and wrapped.device == torch.device("cpu")
    with pytest.raises(AttributeError):
        wrapped.checkpoint_path  # noqa: B018 - the wrapped policy has none


def test_the_budget_sets_the_resolution_and_the_data_identity():
    spec = registry.tasks.get("driving-seen-highway-v0")
    assert spec.load().info().obs_shape == (2, 180, 320)  # no budget: the official frames
    assert spec.load("paper").info().obs_shape == (2, 180, 320)
    quick = spec.load("quick")
    assert quick.info().obs_shape == (2, 45, 80) and quick.info().extra["frame_downscale"] == 4
    assert quick.data_identity(DataRequest(budget="quick"))["frame_downscale"] == 4
    # cells at the official resolution keep the keys they had before frame sizes varied
    assert "frame_downscale" not in spec.load("paper").data_identity(DataRequest(budget="paper"))
    # for_budget gives a configured copy: the object it was called on keeps its frames
    task = spec.load()
    assert task.for_budget("quick").info().obs_shape == (2, 45, 80)
    assert task.info().obs_shape == (2, 180, 320)


def test_a_task_option_fixes_the_resolution_and_is_checked():
    base = registry.tasks.get("driving-seen-highway-v0")
    import dataclasses

    fixed = dataclasses.replace(base, name="x-fixed", options={**base.options, "frame_downscale": 2})
    assert fixed.load("quick").info().obs_shape == (2, 90, 160)
    bad = dataclasses.replace(base, name="x-bad", options={**base.options, "frame_downscale": 3})
    with pytest.raises(ConfigError, match="frame_downscale must be one of 1, 2, 4"):
        bad.load()


def test_gaze_masks_keep_their_size_relative_to_the_frame():
    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import build_training_data

    demo = tiny_demo("driving", episodes=1, length=6)
    full = build_training_data(demo, tiny_info("driving"), seed=0)
    demo.frames = downscale(demo.frames, 4)
    info = dataclasses_replace_obs(tiny_info("driving"), (2, 45, 80))
    small = build_training_data(demo, info, seed=0)
    assert small.meta["mask_params"]["sigma"] == pytest.approx(full.meta["mask_params"]["sigma"] / 4)
    big = full.mask_frames().float()
    little = small.mask_frames().float()
    # the downscaled mask is close to the block mean of the full one
    ref = big.reshape(-1, 45, 4, 80, 4).mean(dim=(2, 4))
    assert little.shape == ref.shape and float((little - ref).abs().max()) < 0.05


def dataclasses_replace_obs(info, shape):
    import dataclasses

    return dataclasses.replace(info, obs_shape=shape)

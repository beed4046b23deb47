"""The stable public view of the training data that ``Method.prepare`` receives (docs/plugins.md)."""

import dataclasses

import numpy as np
import torch
from test_training_data import _demo, _info

from gabril_bench.training.data import build_training_data
from gabril_bench.training.view import TrainingView


def test_training_data_satisfies_the_view_and_its_helpers_are_right():
    data = build_training_data(_demo([5, 4, 6]), _info(k=2, val_ratio=0.5), seed=3)
    assert isinstance(data, TrainingView)
    assert data.episode_starts.tolist() == [0, 5, 9]
    # the first sample of every episode is dropped (Atari): 4 + 3 + 5 samples
    assert data.sample_episode.tolist() == [0] * 4 + [1] * 3 + [2] * 5
    counts = data.action_counts()
    expected = np.bincount(data.actions[data.train_idx].numpy(), minlength=6)
    assert counts.dtype == torch.int64 and counts.tolist() == expected.tolist() and int(counts.sum()) == len(data.train_idx)
    assert data.obs_uint8(torch.arange(3)).shape == (3, 2, 84, 84)


def test_every_documented_member_exists_on_training_data():
    data = build_training_data(_demo([5, 4]), _info(), seed=0)
    names = set(TrainingView.__annotations__) | {n for n in vars(TrainingView) if not n.startswith("_")}
    fields = {f.name for f in dataclasses.fields(data)}
    for name in names:
        assert name in fields or hasattr(type(data), name), name

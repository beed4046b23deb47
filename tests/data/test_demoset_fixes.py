"""DemoSet details the readers rely on."""

from __future__ import annotations

import numpy as np
import pytest

from gabril_bench.data.demos import DemoSet
from gabril_bench.errors import DataFormatError


def _demo(**kw):
    args = dict(frames=np.zeros((5, 4, 4), np.uint8), actions=np.zeros(5, np.int64), gaze_xy=np.zeros((5, 2)),
                gaze_valid=np.ones(5, bool), lengths=[2, 3], returns=[0.0, 1.0],
                meta={"episodes": [{"seed": 0}, {"seed": 1}]})
    args.update(kw)
    return DemoSet(**args)


def test_end_flags_must_match_steps():
    with pytest.raises(DataFormatError, match="terminated has 4 entries"):
        _demo(terminated=np.zeros(4, bool))


def test_first_episodes_cuts_per_episode_meta():
    assert _demo().first_episodes(1).meta["episodes"] == [{"seed": 0}]


def test_summary_of_empty_set():
    s = _demo(frames=np.zeros((0, 4, 4), np.uint8), actions=np.zeros(0, np.int64), gaze_xy=np.zeros((0, 2)),
              gaze_valid=np.zeros(0, bool), lengths=np.zeros(0, np.int64), returns=np.zeros(0)).summary()
    assert s["episodes"] == 0 and s["episode_lengths"]["max"] == 0

"""Fixtures for the method tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_atari():
    """(info, demo, data) of the conformance kit's tiny Atari task (3 episodes x 24 steps)."""
    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import build_training_data

    info = tiny_info("atari")
    demo = tiny_demo("atari", num_actions=info.num_actions)
    return info, demo, build_training_data(demo, info, seed=0)

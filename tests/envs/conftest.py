"""Helpers shared by the env tests."""

from __future__ import annotations

import gymnasium as gym
import pytest


class AleSpy:
    """Stands in for an ``ALEInterface`` and records every raw ``act`` (the executed ALE action ids)."""

    def __init__(self, ale):
        self._ale = ale
        self.calls: list[int] = []

    def act(self, action, strength: float = 1.0):
        self.calls.append(int(getattr(action, "value", action)))
        return self._ale.act(action, strength)

    def __getattr__(self, name):
        return getattr(self._ale, name)


def find_wrapper(env: gym.Env, cls: type) -> gym.Env:
    cur = env
    while True:
        if isinstance(cur, cls):
            return cur
        if not hasattr(cur, "env"):
            raise LookupError(f"{cls.__name__} not in the wrapper chain")
        cur = cur.env


def install_spy(env: gym.Env) -> AleSpy:
    """Route the sticky wrapper's raw frames through an :class:`AleSpy`."""
    from gabril_bench.envs.atari import StickyAction

    sticky = find_wrapper(env, StickyAction)
    spy = AleSpy(sticky._ale)
    sticky._ale = spy
    return spy


@pytest.fixture
def spy_factory():
    return install_spy

"""An env built with ``preload_seed`` loads its ROM once, and its first episode is the normal env's episode.

The normal path loads the ROM in the constructor (random seed) and again in ``reset(seed=s)``; the preloaded
one loads it in the constructor with ``s`` and skips the reload. Compared frame by frame, with rewards and
ends, on games with different resets (Breakout's fire reset, confounder digits with randomness), and for the
resets after the first and a first reset with another seed.
"""

from __future__ import annotations

import hashlib
import zlib

import numpy as np
import pytest

from gabril_bench.envs.atari import PreloadedAtariEnv, make_atari_env


def _trace(env, seed: int, steps: int = 120) -> tuple[str, list]:
    """Digest of every observation and the (reward, terminated, truncated) sequence of one episode."""
    h = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    h.update(obs.tobytes())
    rows = []
    for _ in range(steps):
        action = zlib.crc32(obs.tobytes()) % env.action_space.n  # observation-dependent actions
        obs, reward, terminated, truncated, _ = env.step(action)
        h.update(obs.tobytes())
        rows.append((float(reward), bool(terminated), bool(truncated)))
        if terminated or truncated:
            break
    return h.hexdigest(), rows


@pytest.mark.parametrize("game,kwargs", [
    ("MsPacman", {}),
    ("Breakout", {}),
    ("Seaquest", {"frame_stack": 2}),
    ("Alien", {"confounded": True, "confound_randomness": 0.3}),
])
def test_first_episode_equals_the_normal_env(game, kwargs):
    seed = 1007
    normal = make_atari_env(game, **kwargs)
    pre = make_atari_env(game, preload_seed=seed, **kwargs)
    try:
        assert isinstance(pre.unwrapped, PreloadedAtariEnv)
        a = _trace(normal, seed)
        assert sum(r for r, _, _ in a[1]) > 0 or game == "Breakout"  # the episode does something
        assert _trace(pre, seed) == a  # the preloaded first episode
        assert _trace(pre, seed) == a  # a later reset with the same seed reloads: still the same
        assert _trace(pre, 2007) == _trace(normal, 2007)
    finally:
        normal.close()
        pre.close()


def test_first_reset_with_another_seed_loads_as_usual():
    normal = make_atari_env("Qbert")
    pre = make_atari_env("Qbert", preload_seed=5)
    try:
        assert _trace(pre, 6) == _trace(normal, 6)
    finally:
        normal.close()
        pre.close()


def test_preloading_saves_the_reload():
    env = make_atari_env("MsPacman", preload_seed=3)
    ale = env.unwrapped.ale
    loads = []
    real = ale.loadROM
    try:
        env.unwrapped.ale = type("Spy", (), {"__getattr__": lambda self, k: getattr(ale, k),
                                             "loadROM": lambda self, p: loads.append(p) or real(p)})()
        env.reset(seed=3)
        assert loads == []  # first reset with the preloaded seed: no second load
        env.reset(seed=3)
        assert len(loads) == 1
    finally:
        env.unwrapped.ale = ale
        env.close()
    assert np.asarray(env.observation_space.shape).tolist() == [1, 84, 84]

"""Human-like idling of the synthetic expert (generator version 2) and the action statistics."""

from __future__ import annotations

import numpy as np
import pytest
from gabril_bench_tasks.atari.synthetic.action_stats import action_statistics
from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig, movement_keys
from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, play_episode, synthesize_game

CHEAP = dict(horizon=8, n_mutations=1, max_first_actions=4)
# MsPacman's opening (~45 agent steps of music) ignores every input: every candidate plan scores the same.
OPENING = 40


def _opening_actions(human_idle: bool, episode: int = 0) -> np.ndarray:
    settings = SynthSettings(max_steps=OPENING, planner=PlannerConfig(human_idle=human_idle, **CHEAP))
    return play_episode("MsPacman", episode=episode, settings=settings)["actions"]


def test_version_1_rests_on_noop_through_the_opening():
    # The behaviour the idle model replaces: a planner that sees no difference rests on NOOP.
    assert (_opening_actions(False) == 0).all()


def test_human_idle_holds_movement_keys_through_the_opening():
    acts = _opening_actions(True)
    assert not (acts == 0).any()
    assert (acts[1:] == acts[:-1]).mean() > 0.6  # held, not mashed


def test_idle_model_varies_between_episodes():
    openings = {tuple(_opening_actions(True, episode=e)) for e in range(4)}
    assert len(openings) > 1


def test_movement_keys_follow_action_names():
    class A:
        def __init__(self, name):
            self.name = name

    assert movement_keys([A("NOOP"), A("FIRE"), A("RIGHT"), A("LEFT")]) == [2, 3]
    assert movement_keys([A("NOOP"), A("FIRE"), A("UPFIRE")]) == [2]  # only directions with fire
    assert movement_keys([A("NOOP"), A("FIRE")]) == [1]


def test_action_statistics_by_hand():
    st = action_statistics([np.array([0, 0, 1, 1, 1, 2]), np.array([1, 1, 0])], num_actions=3)
    assert st["steps"] == 9 and st["episodes"] == 2
    assert st["noop_share"] == pytest.approx(3 / 9)
    assert st["episodes_opening_with_noop"] == 0.5
    assert st["opening_noop_steps"] == pytest.approx(1.0)  # (2 + 0) / 2
    # pairs: 00 01 11 11 12 | 11 10 -> repeats 0-0, 1-1, 1-1, 1-1 = 4 of 7
    assert st["p_repeat"] == pytest.approx(4 / 7)
    assert st["mean_run_length"] == pytest.approx(9 / 5)  # runs 2,3,1 | 2,1
    # best successor of 0: {0:1, 1:1} -> 1 hit; of 1: {1:3, 2:1, 0:1} -> 3 hits
    assert st["prev_action_accuracy"] == pytest.approx(4 / 7)
    assert st["majority_accuracy"] == pytest.approx(5 / 9)


def test_parallel_generation_writes_the_same_bytes(tmp_path):
    kw = dict(episodes=2, seed=1, max_steps=15, progress=False, planner=PlannerConfig(**CHEAP))
    one = synthesize_game("Breakout", out_dir=tmp_path / "a", jobs=1, **kw)
    two = synthesize_game("Breakout", out_dir=tmp_path / "b", jobs=2, **kw)
    assert one.read_bytes() == two.read_bytes()

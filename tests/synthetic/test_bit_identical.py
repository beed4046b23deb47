"""The generator's speedups change no byte: recorded episodes match digests made with the code before them.

``tests/fixtures/synthetic-digests.json`` was produced with ``scripts/synth_digest.py`` at commit ac7a46f (the
generator before the rollout tree, i.e. every candidate re-simulated from the root and the gaze probe on its
own emulator copies): ``fast`` with ``--games Breakout,MsPacman,Seaquest --max-steps 40``, ``slow`` with
``--games all --max-steps 300``. Generator version 2, default settings, seed 0, episode 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gabril_bench_tasks.atari.synthetic.expert import LookaheadExpert, PlannerConfig
from gabril_bench_tasks.atari.synthetic.gaze_model import probe_controllable
from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, episode_digest, record_episode

from gabril_bench.envs.atari import make_atari_env

FIXTURE = json.loads((Path(__file__).parents[1] / "fixtures" / "synthetic-digests.json").read_text())


def _check(entry: dict) -> None:
    settings = SynthSettings(seed=entry["seed"], max_steps=entry["max_steps"])
    rec = record_episode(entry["game"], episode=entry["episode"], settings=settings)
    assert (len(rec.actions), rec.ret) == (entry["steps"], entry["return"]), entry["game"]
    assert episode_digest(rec) == entry["digest"], entry["game"]


@pytest.mark.parametrize("entry", FIXTURE["fast"], ids=lambda e: e["game"])
def test_recorded_episode_is_bit_identical_to_the_old_generator(entry):
    _check(entry)


@pytest.mark.slow
@pytest.mark.parametrize("entry", FIXTURE["slow"], ids=lambda e: e["game"])
def test_recorded_episode_is_bit_identical_to_the_old_generator_all_games(entry):
    _check(entry)


def test_tree_and_plain_planner_take_the_same_actions_and_the_tree_saves_emulation():
    """Side by side on one seed: the tree path (default) and the original path (reuse=False) agree step by step."""
    envs = [make_atari_env("MsPacman") for _ in range(2)]
    for env in envs:
        env.reset(seed=5)
    cfg = PlannerConfig()
    experts = [LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set, config=cfg, seed=1, reuse=reuse)
               for env, reuse in zip(envs, (True, False))]
    try:
        for _ in range(30):
            maps = [probe_controllable(env.unwrapped.ale, env.unwrapped._action_set, [0, 1, 2, 3],
                                       tree=ex.tree) for env, ex in zip(envs, experts)]
            assert np.array_equal(maps[0], maps[1])
            acts = [ex.act() for ex in experts]
            assert acts[0] == acts[1]
            for env, ex in zip(envs, experts):
                _, r, *_ = env.step(acts[0])
                ex.observe(float(r))
            assert np.array_equal(envs[0].unwrapped.ale.getRAM(), envs[1].unwrapped.ale.getRAM())
        assert experts[0].reward_scale == experts[1].reward_scale
        st = experts[0].stats()
        assert st["steps_emulated"] < 0.8 * st["steps_served"], st
        assert st["roots_kept"] > 0, st
    finally:
        for env in envs:
            env.close()


def test_tree_reads_equal_fresh_emulation():
    """Every step read from the tree (shared prefix, transposition or new) is what emulating it again gives."""
    from gabril_bench_tasks.atari.synthetic.rollout_tree import RolloutTree

    env = make_atari_env("Seaquest")  # 18 actions: FIRE variants often reach the same state as their moves
    try:
        env.reset(seed=3)
        ale, acts = env.unwrapped.ale, env.unwrapped._action_set
        for _ in range(30):
            env.step(1)  # leave the opening
        tree = RolloutTree(ale, acts)
        root = tree.sync()
        start = ale.cloneState()
        rng = np.random.default_rng(0)
        plans = [rng.integers(len(acts), size=12).tolist() for _ in range(40)]
        plans += [[p[0]] * 3 for p in plans[:5]]  # probe-like holds
        for plan in plans:
            node = root
            ale.restoreState(start)
            fresh = []
            for a in plan:  # the reference: one continuous emulation from the root
                r = 0
                for i in range(4):
                    r += ale.act(acts[a])
                    if i == 2:
                        prev = ale.getScreenGrayscale()
                fresh.append((r, ale.lives(), ale.game_over(), ale.getRAM().copy(), ale.cloneState(),
                              np.maximum(ale.getScreenGrayscale(), prev)))
            tree.restore_root()  # the reference moved the emulator behind the tree's back
            for a, (r, lives, over, ram, state, screen) in zip(plan, fresh):
                parent, node = node, tree.step(node, a, screen=True)
                assert parent.rewards[a] == r and node.lives == lives and node.over == over
                assert np.array_equal(node.ram, ram) and node.state.equals(state)
                assert np.array_equal(parent.screens[a], screen)
        st = tree.stats()
        assert st["merged"] > 0 and st["steps_emulated"] < st["steps_served"], st
    finally:
        env.close()


def test_recording_probes_on_the_planners_tree(monkeypatch):
    """record_episode hands the expert's tree to the gaze probe (else the probe silently emulates on its own)."""
    from gabril_bench_tasks.atari.synthetic import gaze_model

    calls = []
    real = gaze_model._probe_on_tree
    monkeypatch.setattr(gaze_model, "_probe_on_tree", lambda *a, **k: calls.append(1) or real(*a, **k))
    rec = record_episode("Breakout", episode=0, settings=SynthSettings(max_steps=5, planner=PlannerConfig(horizon=4)))
    assert len(calls) == len(rec.actions) == 5

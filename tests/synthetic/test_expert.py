"""The look-ahead expert: planning never perturbs the recorded episode; it beats random where it is cheap to see."""

from __future__ import annotations

import numpy as np
from gabril_bench_tasks.atari.synthetic.expert import LookaheadExpert, PlannerConfig
from gabril_bench_tasks.atari.synthetic.gaze_model import probe_controllable

from gabril_bench.envs.atari import make_atari_env


def test_planning_and_probing_leave_the_env_untouched():
    """Same seed, same actions: an env that planned and probed before every step records the same episode."""
    a, b = make_atari_env("Seaquest"), make_atari_env("Seaquest")
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    ex = LookaheadExpert(a.unwrapped.ale, a.unwrapped._action_set, config=PlannerConfig(horizon=8), seed=0)
    for _ in range(25):
        probe_controllable(a.unwrapped.ale, a.unwrapped._action_set, [0, 1, 2])
        act = ex.act()
        oa, ra, *_ = a.step(act)
        ex.observe(ra)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa, ob) and ra == rb
    assert np.array_equal(a.unwrapped.ale.getRAM(), b.unwrapped.ale.getRAM())
    assert ex.decisions > 3


def test_actions_persist_like_a_human():
    env = make_atari_env("Breakout")
    env.reset(seed=0)
    ex = LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set, config=PlannerConfig(horizon=12), seed=0)
    acts = []
    for _ in range(60):
        acts.append(ex.act())
        _, r, term, trunc, _ = env.step(acts[-1])
        ex.observe(r)
        if term or trunc:
            break
    acts = np.array(acts)
    assert 0.5 <= (acts[1:] == acts[:-1]).mean() <= 0.95


def test_probe_finds_the_breakout_paddle():
    env = make_atari_env("Breakout")
    env.reset(seed=0)
    m = probe_controllable(env.unwrapped.ale, env.unwrapped._action_set, [0, 2, 3])
    rows = np.flatnonzero((m > 12).any(axis=1))
    assert rows.size and rows.min() > 0.85 * 84  # the paddle sits at the bottom of the screen


def test_extend_macros_is_opt_in_and_skips_decisions():
    """extend_macros (changes the data) is off by default and then absent from the settings hash."""
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, play_episode, settings_hash

    assert "extend_macros" not in PlannerConfig().to_dict()
    assert settings_hash(SynthSettings()) != settings_hash(SynthSettings(planner=PlannerConfig(extend_macros=2)))
    env = make_atari_env("Breakout")
    try:
        env.reset(seed=4)
        ex = LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set,
                             config=PlannerConfig(extend_macros=2), seed=0)
        for _ in range(40):
            a = ex.act()
            _, r, term, trunc, _ = env.step(a)
            ex.observe(float(r))
            if term or trunc:
                break
        assert ex.extensions > 0 and ex.decisions > 0
    finally:
        env.close()
    out = play_episode("Breakout", episode=0, settings=SynthSettings(max_steps=20,
                                                                      planner=PlannerConfig(extend_macros=1)))
    assert out["length"] == 20


def test_halving_is_opt_in_needs_the_tree_and_emulates_less():
    """halving_depths (changes the data) is off by default, then absent from the settings hash; when on, the
    planner rolls out fewer steps than the full planner on the same decisions and still plays valid actions."""
    import pytest
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, settings_hash

    assert "halving_depths" not in PlannerConfig().to_dict()
    halving = PlannerConfig(halving_depths=(8, 16), halving_keep=0.5)
    assert settings_hash(SynthSettings()) != settings_hash(SynthSettings(planner=halving))
    served = {}
    for name, cfg in (("full", PlannerConfig()), ("halving", halving)):
        env = make_atari_env("Seaquest")
        try:
            env.reset(seed=2)
            with pytest.raises(ValueError, match="rollout tree"):
                LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set, config=halving, seed=0, reuse=False)
            ex = LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set, config=cfg, seed=0)
            for _ in range(30):
                a = ex.act()
                assert 0 <= a < env.action_space.n
                _, r, term, trunc, _ = env.step(a)
                ex.observe(float(r))
            served[name] = ex.stats()["steps_served"] / ex.decisions
        finally:
            env.close()
    # 12 candidates x 32 steps against 12 x 8 + 6 x 8 + 3 x 16 (fewer where candidates end early or tie)
    assert served["halving"] < 0.75 * served["full"], served


def test_common_tails_is_opt_in_and_shares_the_continuation_draws():
    """common_tails (changes the data) is off by default, then absent from the settings hash; when on, the
    per-action candidates of a decision hold their first action equally long and then continue alike: after
    the first macro whose draw is not a repeat, all of them take the same actions."""
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, settings_hash

    assert "common_tails" not in PlannerConfig().to_dict()
    assert settings_hash(SynthSettings()) != settings_hash(SynthSettings(planner=PlannerConfig(common_tails=True)))
    env = make_atari_env("MsPacman")
    try:
        env.reset(seed=1)
        ex = LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set,
                             config=PlannerConfig(common_tails=True), seed=3)
        cands = ex._candidates()  # no previous plan yet: only the per-action candidates
        assert len(cands) == min(ex.n_actions, ex.cfg.max_first_actions)
        assert len({c[0] for c in cands}) == len(cands)
        # Each candidate is [first] * k + T with one k and one T for all (T starts with a non-repeat draw, which
        # at most one candidate's distinct first action can equal): from the earliest change on, all agree.
        changes = [next((i for i, a in enumerate(c) if a != c[0]), None) for c in cands]
        assert any(k is not None for k in changes)
        k = min(i for i in changes if i is not None)
        assert len({tuple(c[k:]) for c in cands}) == 1, (k, cands)
        assert all(len(set(c[:k])) == 1 for c in cands)
        a = ex.act()
        assert 0 <= a < ex.n_actions
    finally:
        env.close()

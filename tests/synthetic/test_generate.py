"""Synthetic data generation end to end: official layout, reader round trip, determinism, cache, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gabril_bench_tasks.atari.synthetic import generate
from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig
from gabril_bench_tasks.atari.synthetic.generate import (
    GENERATOR_VERSION,
    SynthSettings,
    aux_path,
    ensure_synthetic_dataset,
    is_complete,
    synthesize_game,
)

from gabril_bench.data.gabril_atari import gabril_atari_path, read_gabril_atari, sidecar_path
from gabril_bench.data.safe_load import load_array_dict
from gabril_bench.envs.atari_games import GAMES, NUM_ACTIONS

STEPS = 30
CHEAP = PlannerConfig(horizon=8, n_mutations=1, max_first_actions=3)  # plumbing tests need no good play


def _check_file(path, game, steps, episodes=1):
    raw = load_array_dict(path)
    lengths = np.asarray(raw["steps"])
    assert len(lengths) == episodes and (lengths <= steps).all()
    n = int(lengths.sum())
    assert raw["observations"].shape == (n + episodes, 84, 84)  # terminal frame kept per episode
    gz = np.asarray(raw["gaze_information"])
    missing = (gz[:, :2] <= -1).any(axis=1)
    assert ((gz[~missing, :2] >= 0) & (gz[~missing, :2] <= 1)).all()
    demo = read_gabril_atari(path)
    assert demo.meta["source"] == "synthetic"
    assert demo.meta["generator"]["version"] == GENERATOR_VERSION
    assert demo.meta["game"] == game
    assert demo.num_steps == n and demo.frames.shape == (n, 84, 84)
    assert demo.actions.min() >= 0 and demo.actions.max() < NUM_ACTIONS[game]
    assert np.array_equal(~demo.gaze_valid, missing)
    assert demo.terminated[-1] or demo.truncated[-1]
    if lengths[-1] == steps:
        assert demo.truncated[-1]  # hit the cap
    assert demo.returns[0] == pytest.approx(demo.meta["episode_returns"][0])
    aux = np.load(aux_path(path))
    assert aux["control_xy"].shape == (n, 2)
    return demo


@pytest.mark.parametrize("game", ["Breakout", "Freeway", "Seaquest"])
def test_tiny_dataset_round_trips(tmp_path, game):
    path = synthesize_game(game, episodes=1, seed=0, max_steps=STEPS, out_dir=tmp_path, progress=False)
    assert path == gabril_atari_path(tmp_path, game, 1)
    _check_file(path, game, STEPS)
    assert is_complete(path)


@pytest.mark.slow
@pytest.mark.parametrize("game", GAMES)
def test_tiny_dataset_round_trips_all_games(tmp_path, game):
    path = synthesize_game(game, episodes=1, seed=0, max_steps=40, out_dir=tmp_path, progress=False)
    _check_file(path, game, 40)


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    kw = dict(episodes=2, max_steps=12, progress=False, planner=CHEAP)
    a = load_array_dict(synthesize_game("Breakout", seed=3, out_dir=tmp_path / "a", **kw))
    b = load_array_dict(synthesize_game("Breakout", seed=3, out_dir=tmp_path / "b", **kw))
    c = load_array_dict(synthesize_game("Breakout", seed=4, out_dir=tmp_path / "c", **kw))
    assert sorted(a) == sorted(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k
    assert not np.array_equal(np.asarray(a["gaze_information"]), np.asarray(c["gaze_information"]))


def test_first_episodes_do_not_depend_on_the_episode_count(tmp_path):
    kw = dict(seed=0, max_steps=10, progress=False, planner=CHEAP)
    one = read_gabril_atari(synthesize_game("Freeway", episodes=1, out_dir=tmp_path / "1", **kw))
    two = read_gabril_atari(synthesize_game("Freeway", episodes=2, out_dir=tmp_path / "2", **kw))
    assert np.array_equal(one.frames, two.first_episodes(1).frames)
    assert np.array_equal(one.gaze_xy, two.first_episodes(1).gaze_xy)


def test_ensure_reuses_complete_files_and_redoes_incomplete_ones(tmp_path, monkeypatch):
    kw = dict(episodes=1, max_steps=8, data_root=tmp_path, progress=False, planner=CHEAP)
    path = ensure_synthetic_dataset("Breakout", seed=0, **kw)
    assert f"synthetic/v{GENERATOR_VERSION}/" in path.as_posix()
    assert path.parent.name == "Breakout"
    meta = json.loads(sidecar_path(path).read_text())
    assert meta["settings_hash"] == path.parent.parent.name
    calls = []
    real = generate._synthesize
    monkeypatch.setattr(generate, "_synthesize", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert ensure_synthetic_dataset("Breakout", seed=0, **kw) == path
    assert calls == []  # cached
    sidecar_path(path).unlink()  # as if the run died between the data file and its sidecar
    assert not is_complete(path)
    ensure_synthetic_dataset("Breakout", seed=0, **kw)
    assert calls == [1] and is_complete(path)
    # other settings live in another folder
    other = ensure_synthetic_dataset("Breakout", seed=1, **kw)
    assert other.parent.parent != path.parent.parent


def test_settings_hash_changes_with_settings():
    assert generate.settings_hash(SynthSettings(seed=0)) != generate.settings_hash(SynthSettings(seed=1))
    assert generate.settings_hash(SynthSettings()) == generate.settings_hash(SynthSettings())
    assert generate.settings_hash(SynthSettings()) != generate.settings_hash(SynthSettings(planner=CHEAP))


def test_cli_writes_official_layout(tmp_path, capsys):
    from gabril_bench.cli.main import main

    rc = main(["data", "synthesize", "--games", "breakout,Freeway", "--episodes", "1", "--max-steps", "10",
               "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    for g in ("Breakout", "Freeway"):
        _check_file(gabril_atari_path(tmp_path, g, 1), g, 10)
    assert "Breakout" in capsys.readouterr().out


def test_cli_jobs_spread_episodes_and_write_the_same_bytes(tmp_path, capsys):
    """-j 2 spreads (game, episode) pairs over one pool; the files equal -j 1's byte for byte."""
    from gabril_bench.cli.main import main

    for j in ("1", "2"):
        assert main(["data", "synthesize", "--games", "Breakout,Freeway", "--episodes", "2", "--max-steps", "8",
                     "--out", str(tmp_path / j), "-j", j, "--no-progress"]) == 0
    for g in ("Breakout", "Freeway"):
        a, b = (gabril_atari_path(tmp_path / j, g, 2) for j in ("1", "2"))
        assert a.read_bytes() == b.read_bytes()
        assert aux_path(a).read_bytes() == aux_path(b).read_bytes()
        _check_file(a, g, 8, episodes=2)


def test_default_jobs_follow_the_affinity_mask(monkeypatch):
    monkeypatch.setattr(generate.os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert generate.available_cores() == 3
    assert generate.default_jobs(2) == 2 and generate.default_jobs(10) == 3


def test_cli_rejects_unknown_game(tmp_path, capsys):
    from gabril_bench.cli.main import main

    assert main(["data", "synthesize", "--games", "nosuchgame", "--episodes", "1", "--out", str(tmp_path)]) == 2
    assert "unknown Atari game" in capsys.readouterr().err


def test_recorded_actions_equal_unrecorded_play():
    """The gaze probe changes nothing: recording and plain play (as expert_vs_random measures) agree."""
    s = SynthSettings(seed=2, max_steps=15, planner=CHEAP)
    rec = generate.record_episode("Assault", episode=0, settings=s)
    play = generate.play_episode("Assault", episode=0, settings=s)
    assert np.array_equal(rec.actions, play["actions"]) and rec.ret == play["return"]

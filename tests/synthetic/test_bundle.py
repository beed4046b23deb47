"""The data shipped with the package: current, complete, and installed without generating."""

from __future__ import annotations

import numpy as np
from gabril_bench_tasks.atari.synthetic import generate
from gabril_bench_tasks.atari.synthetic.bundle import bundled_file
from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, ensure_synthetic_dataset, settings_hash
from gabril_bench_tasks.atari.task import SYNTHETIC_SETTINGS
from gabril_bench_tasks.quickstart import BUNDLED, QUICKSTART_BUDGET, QUICKSTART_GAMES

from gabril_bench.data.gabril_atari import read_gabril_atari


def _quickstart_settings():
    episodes, max_steps = SYNTHETIC_SETTINGS[QUICKSTART_BUDGET]
    return episodes, max_steps, settings_hash(SynthSettings(max_steps=max_steps))


def test_bundle_matches_the_current_generator_and_quickstart_settings():
    # Fails after a generator or settings change until `python scripts/make_bundle.py` is rerun.
    for game, budget in BUNDLED:  # the quickstart's and the ci suite's data
        episodes, max_steps = SYNTHETIC_SETTINGS[budget]
        h = settings_hash(SynthSettings(max_steps=max_steps))
        assert bundled_file(h, game, episodes) is not None, (
            f"no bundled data for {game} under settings {h}: run `python scripts/make_bundle.py`")


def test_quickstart_data_comes_from_the_bundle_without_generating(tmp_path, monkeypatch):
    def no_generation(*a, **k):
        raise AssertionError("generated data although a bundle matches")

    monkeypatch.setattr(generate, "_synthesize", no_generation)
    episodes, max_steps, _ = _quickstart_settings()
    game = QUICKSTART_GAMES[0]
    path = ensure_synthetic_dataset(game, episodes=episodes, max_steps=max_steps, data_root=tmp_path,
                                    progress=False)
    demo = read_gabril_atari(path)
    assert demo.meta["source"] == "synthetic" and demo.num_episodes == episodes
    assert demo.meta["generator"]["version"] == generate.GENERATOR_VERSION
    assert np.isfinite(demo.returns).all()
    # A second call finds the installed copy in the cache.
    assert ensure_synthetic_dataset(game, episodes=episodes, max_steps=max_steps, data_root=tmp_path,
                                    progress=False) == path


def test_a_larger_cached_file_serves_a_smaller_request(tmp_path):
    from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig

    cheap = PlannerConfig(horizon=8, n_mutations=1, max_first_actions=3)
    big = ensure_synthetic_dataset("Breakout", episodes=2, max_steps=12, data_root=tmp_path, progress=False,
                                   planner=cheap, jobs=1)
    small = ensure_synthetic_dataset("Breakout", episodes=1, max_steps=12, data_root=tmp_path, progress=False,
                                     planner=cheap, jobs=1)
    assert small == big


def test_bundled_data_reads_missing_gaze_as_missing():
    """The generator marks frames without gaze with -1: they must stay missing, not be clipped to (0, 0)."""
    from gabril_bench.data.gabril_atari import missing_gaze_rule

    for game, budget in BUNDLED:
        episodes, max_steps = SYNTHETIC_SETTINGS[budget]
        gz = bundled_file(settings_hash(SynthSettings(max_steps=max_steps)), game, episodes)
        assert gz is not None and missing_gaze_rule(gz.with_name(gz.name[: -len(".gz")])) == "invalid", game

"""Scaling-study tasks (the paper's Fig. 5): ids, suites, options the runner reads, and their data slices."""

from __future__ import annotations

import numpy as np
import pytest
from gabril_bench_tasks.atari import GAZE_FRACTIONS, episode_counts, scaling_task_id, scaling_tasks

from gabril_bench import registry
from gabril_bench.envs.atari_games import GAMES
from gabril_bench.runner.cell import data_request_for
from gabril_bench.runner.grid import expand_grid, parse_task_expr
from gabril_bench.stats.scaling import scaling_info
from gabril_bench.training.budgets import get_budget


def test_suites_hold_the_papers_two_games_in_the_confounded_variant():
    gaze = registry.suites.get("atari-gaze-fraction")
    eps = registry.suites.get("atari-episodes")
    assert gaze.tasks[:5] == tuple(f"DemonAttack-confounded-gaze{f:.1f}-v0" for f in GAZE_FRACTIONS)
    assert {t.split("-")[0] for t in gaze.tasks} == {t.split("-")[0] for t in eps.tasks} == {"DemonAttack", "Seaquest"}
    assert all("-confounded-" in t for t in gaze.tasks + eps.tasks)
    assert "Seaquest-confounded-ep50-v0" in eps.tasks and "DemonAttack-confounded-ep20-v0" in eps.tasks
    assert gaze.methods == ("bc", "gabril")


def test_every_game_and_variant_has_its_scaling_ids():
    names = set(registry.tasks.names())
    for game in GAMES:
        for variant in ("normal", "confounded"):
            assert f"{game}-{variant}-gaze0.4-v0" in names and f"{game}-{variant}-ep1-v0" in names
    assert parse_task_expr("Alien-confounded-gaze*") == [f"Alien-confounded-gaze{f:.1f}-v0" for f in GAZE_FRACTIONS]
    assert episode_counts("Seaquest") == (1, 2, 4, 8, 16, 32, 50) and episode_counts("Alien")[-1] == 20
    # the original 30 game tasks are unchanged
    assert registry.tasks.get("Alien-confounded-v0").options == {"game": "Alien", "variant": "confounded"}


def test_options_reach_the_data_request_and_reuse_the_atari_task():
    smoke, paper = get_budget("smoke"), get_budget("paper")
    gaze = registry.tasks.get("DemonAttack-confounded-gaze0.4-v0")
    assert gaze.factory == "gabril_bench_tasks.atari.task:AtariTask"
    req = data_request_for(gaze, paper, None)
    assert req.gaze_fraction == 0.4 and req.num_episodes is None  # all demonstrations (the task's default)
    assert data_request_for(gaze, smoke, None).num_episodes == smoke.num_episodes
    eps = registry.tasks.get("Seaquest-confounded-ep8-v0")
    req = data_request_for(eps, smoke, None)
    assert req.num_episodes == 8 and req.gaze_fraction == 1.0
    task = eps.load()
    assert task.game == "Seaquest" and task.variant == "confounded" and task.info().confounded
    assert scaling_info("Seaquest-confounded-ep8-v0") == ("episodes", 8.0)
    assert scaling_info("DemonAttack-confounded-gaze0.4-v0") == ("gaze_fraction", 0.4)
    assert scaling_info("Other-plugin-gaze0.6-v3") == ("gaze_fraction", 0.6)  # unregistered: by id pattern
    assert scaling_info("DemonAttack-confounded-v0") is None


def test_scaling_tasks_for_any_game_and_custom_values():
    specs = scaling_tasks("Pong", "gaze_fraction", variant="normal", values=(0.1, 0.5))
    assert [s.name for s in specs] == ["Pong-normal-gaze0.1-v0", "Pong-normal-gaze0.5-v0"]
    assert specs[0].options["gaze_fraction"] == 0.1 and specs[0].options["scaling"]["kind"] == "gaze_fraction"
    assert scaling_task_id("Alien", "confounded", "episodes", 4) == "Alien-confounded-ep4-v0"
    with pytest.raises(ValueError, match="unknown scaling kind"):
        scaling_tasks("Alien", "frames")


def test_cells_of_different_fractions_differ_and_the_fraction_masks_gaze(tmp_path):
    from gabril_bench.testing.datasets import write_random_play_dataset
    from gabril_bench.training.data import build_training_data

    write_random_play_dataset(tmp_path, "Breakout", episodes=2, max_steps=40, seed=1)
    cells = expand_grid("Breakout-confounded-gaze0.2-v0,Breakout-confounded-gaze1.0-v0", "bc", "0", "smoke",
                        data_root=str(tmp_path))
    assert len({c.key for c in cells}) == 2
    assert [c.data["gaze_fraction"] for c in cells] == [0.2, 1.0]
    tspec = registry.tasks.get("Breakout-confounded-gaze0.2-v0")
    task = tspec.load()
    req = data_request_for(tspec, get_budget("smoke"), str(tmp_path))
    demo = task.load_demos(req, progress=False)
    low = build_training_data(demo, task.info(), seed=0, gaze_fraction=req.gaze_fraction)
    full = build_training_data(demo, task.info(), seed=0, gaze_fraction=1.0)
    n_low = int(low.gaze_valid[low.train_idx].sum())
    n_full = int(full.gaze_valid[full.train_idx].sum())
    assert n_full > 0 and np.isclose(n_low / n_full, 0.2, atol=0.1)
    assert low.num_samples == full.num_samples  # all observation-action pairs are kept

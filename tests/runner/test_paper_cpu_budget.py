"""The ``paper-cpu`` budget and suite: the calibrated length, its own checkpoints, every Atari game."""

from __future__ import annotations

import dataclasses
import json

import pytest
from gabril_bench_tasks.atari import PAPER_CPU_GAMES

from gabril_bench import registry
from gabril_bench.runner.cell import cell_budget, resolved_spec
from gabril_bench.runner.grid import expand_grid, stale_reason
from gabril_bench.training import budgets
from gabril_bench.training.budgets import describe_budget, get_budget


def test_paper_cpu_is_quick_trained_to_48_epochs_in_fp32():
    paper_cpu, quick = get_budget("paper-cpu"), get_budget("quick")
    assert (paper_cpu.epochs, paper_cpu.precision, paper_cpu.eval_every) == (48, "fp32", 8)
    # the calibration ran `quick --epochs 48 --precision fp32 --eval-every 8`: the same cell but for the name
    # and the predictor's epochs (sized from its held-out curve)
    same = dataclasses.replace(quick, name="paper-cpu", epochs=48, precision="fp32", eval_every=8, predictor_epochs=8)
    assert paper_cpu == same
    assert "evaluated every 8 epochs" in describe_budget("paper-cpu")


def test_the_budget_sets_the_checkpoints_and_the_command_line_overrides_them():
    (cell,) = expand_grid("MsPacman-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False)
    assert cell.eval == {"episodes": 8, "max_steps": 1500, "every": 8}
    (other,) = expand_grid("MsPacman-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False, eval_every=4)
    assert other.eval["every"] == 4 and other.key != cell.key
    spec = json.loads(json.dumps(resolved_spec(cell, None)))
    assert spec["budget_resolved"]["eval_every"] == 8
    assert cell_budget(spec) == get_budget("paper-cpu") and stale_reason(spec) is None


def test_budgets_without_checkpoints_keep_their_identity(monkeypatch):
    (before,) = expand_grid("Breakout-normal-v0", "bc", 0, "smoke", with_data_identity=False)
    assert "eval_every" not in before.identity()["budget_resolved"] and "every" not in before.eval
    monkeypatch.setitem(budgets.BUDGETS, "smoke", dataclasses.replace(get_budget("smoke"), eval_every=1))
    (after,) = expand_grid("Breakout-normal-v0", "bc", 0, "smoke", with_data_identity=False)
    assert after.eval["every"] == 1 and after.key != before.key


def test_every_atari_task_runs_at_paper_cpu():
    cells = expand_grid("atari-normal,atari-confounded", "bc", 0, "paper-cpu", with_data_identity=False)
    atari = [t.name for t in registry.tasks.all() if t.domain == "atari" and t.name.count("-") == 2]
    assert sorted(c.task for c in cells) == sorted(atari) and len(atari) == 30
    assert {c.resolved_budget.epochs for c in cells} == {48}


def test_the_suite_holds_the_calibrated_games_every_method_and_gabril_at_reg():
    suite = registry.suites.get("paper-cpu")
    assert suite.budget == "paper-cpu" and suite.seeds == (0, 1, 2)
    assert suite.tasks == tuple(f"{g}-{v}-v0" for g in PAPER_CPU_GAMES for v in ("normal", "confounded"))
    cells = expand_grid(",".join(suite.tasks), ",".join(suite.methods), list(suite.seeds), suite.budget,
                        with_data_identity=False)
    atari_methods = [m for m in registry.methods.all() if "atari" in m.requirements.domains]
    per_task_seed = len(atari_methods) + 1  # GABRIL twice: its default and `reg`
    assert len(cells) == len(suite.tasks) * len(suite.seeds) * per_task_seed
    assert len({c.key for c in cells}) == len(cells)
    gabril = {json.dumps(c.params, sort_keys=True) for c in cells if c.method == "gabril"}
    assert len(gabril) == 2


def test_the_lr_schedule_is_an_override_only_when_it_changes_the_budgets():
    from gabril_bench.errors import ConfigError
    from gabril_bench.training.budgets import optim_for

    (plain,) = expand_grid("Alien-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False)
    (same,) = expand_grid("Alien-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False,
                          lr_schedule="first-epochs")
    (scaled,) = expand_grid("Alien-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False,
                            lr_schedule="scaled")
    assert plain.key == same.key and scaled.key != plain.key
    assert scaled.train == {"scale_lr_schedule": True}
    # the official halving every 100 of 500 epochs, scaled to 48 epochs: every 10
    assert optim_for("atari", scaled.resolved_budget).lr_step_epochs == 10
    assert optim_for("atari", plain.resolved_budget).lr_step_epochs == 100  # never reached in 48 epochs
    (paper,) = expand_grid("Alien-confounded-v0", "bc", 0, "paper", with_data_identity=False, lr_schedule="scaled")
    assert paper.train == {}  # the paper budget scales already: no override
    with pytest.raises(ConfigError, match="lr_schedule"):
        expand_grid("Alien-confounded-v0", "bc", 0, "paper-cpu", with_data_identity=False, lr_schedule="cosine")

"""Degenerate results (constant action, constant score) are flagged in status, the report and --json."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from _report_fakes import add_cell

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.report.degenerate import entry_flags, footnote
from gabril_bench.runner.store import ResultStore
from gabril_bench.stats.degenerate import cell_flags, group_flags, top_action_share

FIXTURES = Path(__file__).parents[1] / "fixtures"
CONST = {"top_action": 0, "top_action_share": 1.0, "action_repeat_rate": 1.0}
VARIED = {"top_action": 2, "top_action_share": 0.4, "action_repeat_rate": 0.3}


def _rows(*episodes):
    """(score, length, extra) tuples -> episode rows as the runner writes them."""
    return pd.DataFrame([{"score": s, "length": n, "extra": json.dumps(e)} for s, n, e in episodes])


def test_constant_action_is_length_weighted_over_episodes():
    a0 = {"top_action": 0, "top_action_share": 1.0}
    a1 = {"top_action": 1, "top_action_share": 1.0}
    assert cell_flags(_rows((1, 990, a0), (2, 10, a1))) == ["constant-action"]  # 990/1000 = 99%
    assert cell_flags(_rows((1, 989, a0), (2, 11, a1))) == []
    assert top_action_share(_rows((1, 50, a0), (2, 50, a1))) == 0.5  # each episode constant, but not the same
    # the same top action in every episode, 99.5% each
    assert cell_flags(_rows((1, 200, {"top_action": 3, "top_action_share": 0.995}),
                            (2, 200, {"top_action": 3, "top_action_share": 0.995}))) == ["constant-action"]
    # rows from before top_action was recorded: every episode at least 99% one action
    assert cell_flags(_rows((1, 100, {"top_action_share": 1.0}), (2, 100, {"top_action_share": 0.99}))) == [
        "constant-action"]
    assert cell_flags(_rows((1, 100, {"top_action_share": 0.9}), (2, 100, {"top_action_share": 1.0}))) == []


def test_constant_score_needs_two_identical_episodes_and_driving_skips_the_action_check():
    drive = {"route_completion": 0.5}
    assert cell_flags(_rows((40.0, 100, drive), (40.0, 120, drive))) == ["constant-score"]
    assert cell_flags(_rows((40.0, 100, drive), (40.5, 120, drive))) == []
    assert cell_flags(_rows((40.0, 100, drive))) == []  # one episode says nothing
    assert cell_flags(_rows((float("nan"), 100, drive), (float("nan"), 100, drive))) == []
    assert cell_flags(_rows((0.0, 60, CONST), (0.0, 60, CONST))) == ["constant-action", "constant-score"]
    assert group_flags(_rows((3.0, 10, {}), (3.0, 12, {}))) == ["constant-score"]
    assert group_flags(_rows((3.0, 10, {}), (4.0, 12, {}))) == []


def _store(root) -> ResultStore:
    store = ResultStore(root)
    for seed in (0, 1):
        # bc: a constant policy in every seed, the same score everywhere
        add_cell(store, "Breakout-normal-v0", "bc", seed, [2.0, 2.0], extra=CONST)
        add_cell(store, "Breakout-normal-v0", "gabril", seed, [3.0 + seed, 5.0], extra=VARIED)
        # one episode per seed, all seeds the same score: only the group flag can see it
        add_cell(store, "Freeway-normal-v0", "bc", seed, [7.0], extra=VARIED)
        add_cell(store, "Freeway-normal-v0", "gabril", seed, [8.0 + seed], extra=VARIED)
    return store


def test_status_lists_degenerate_cells_and_groups(tmp_path, capsys):
    store = _store(tmp_path / "s")
    assert main(["status", str(store.root)]) == 0
    out = capsys.readouterr().out
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in out.splitlines() if line.startswith(("Breakout", "Freeway"))}
    assert rows[("Breakout-normal-v0", "bc")] == ["2", "0", "0", "0", "0", "0", "2"]  # ... stale, damaged, degenerate
    assert rows[("Breakout-normal-v0", "gabril")][-1] == "0" and rows[("Freeway-normal-v0", "bc")][-1] == "0"
    assert "DEGENERATE Breakout-normal-v0 / bc / seed 0: constant-action, constant-score" in out
    assert "DEGENERATE Freeway-normal-v0 / bc (all 2 seeds, 2 episodes): constant-score" in out
    assert "gabril / seed" not in out

    assert main(["status", str(store.root), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    flags = {(c["task"], c["method"], c["seed"]): c["degenerate"] for c in data["cells"]}
    assert flags[("Breakout-normal-v0", "bc", 0)] == ["constant-action", "constant-score"]
    assert flags[("Breakout-normal-v0", "gabril", 1)] == []
    groups = {(g["task"], g["method"]): g["degenerate"] for g in data["groups"]}
    assert groups[("Freeway-normal-v0", "bc")] == ["constant-score"] and groups[("Freeway-normal-v0", "gabril")] == []
    counts = {(r["task"], r["method"]): r["degenerate"] for r in data["table"]}
    assert counts[("Breakout-normal-v0", "bc")] == 2 and counts[("Breakout-normal-v0", "gabril")] == 0


def test_report_marks_flagged_entries_with_a_footnote(tmp_path, capsys):
    store = _store(tmp_path / "s")
    assert main(["report", str(store.root), "--allow-incomplete"]) == 0  # Freeway has 1 episode per seed
    md = capsys.readouterr().out
    assert "| Breakout | 2.0† | 4.2 |" in md  # bc flagged, gabril not
    assert "| Freeway | 7.0† | 8.5 |" in md
    assert "† degenerate results" in md and "constant-action = one action covers at least 99%" in md
    assert "- Breakout (normal), BC: seed 0: constant-action, constant-score; seed 1: constant-action, " \
           "constant-score; all 2 seeds: constant-score" in md
    assert "- Freeway (normal), BC: all 2 seeds: constant-score" in md
    assert main(["report", str(store.root), "--format", "latex", "--allow-incomplete"]) == 0
    tex = capsys.readouterr().out
    assert "2.0$^\\dagger$" in tex and "\\footnotesize $^\\dagger$ degenerate results" in tex
    assert main(["report", str(store.root), "--format", "csv", "--allow-incomplete"]) == 0
    assert "2.0†" in capsys.readouterr().out

    assert main(["report", str(store.root), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    cells = {(c["task"], c["method"], c["train_seed"]): c["degenerate"] for c in data["cells"]}
    assert cells[("Breakout-normal-v0", "bc", 0)] == ["constant-action", "constant-score"]
    assert cells[("Breakout-normal-v0", "gabril", 0)] == []
    groups = {(g["task"], g["method"]): g for g in data["groups"]}
    assert groups[("Freeway-normal-v0", "bc")]["degenerate"] == ["constant-score"]
    assert groups[("Breakout-normal-v0", "bc")]["degenerate_cells"] == ["constant-action", "constant-score"]
    assert groups[("Breakout-normal-v0", "gabril")]["degenerate"] == [] and data["stale_left_out"] == 0


def test_entry_flags_and_footnote_without_flags(tmp_path):
    store = ResultStore(tmp_path / "s")
    add_cell(store, "Breakout-normal-v0", "gabril", 0, [3.0, 5.0], extra=VARIED)
    df = store.collect()
    assert entry_flags(df) == {} and footnote({}) == ""


@pytest.fixture
def constant_method(monkeypatch):
    monkeypatch.syspath_prepend(str(FIXTURES))
    import faulty_methods

    for spec in faulty_methods.SPECS:
        registry.methods.register(spec)
    yield
    registry.reset_all()


def test_a_constant_policy_end_to_end(tmp_path, constant_method, capsys):
    """A method whose act() is always 0, through the real CLI: status.json, status, report and --json."""
    from gabril_bench.testing.datasets import write_random_play_dataset

    data = tmp_path / "data"
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    root = tmp_path / "store"
    assert main(["run", "--methods", "constant", "--tasks", "Breakout-normal-v0", "--seeds", "0", "--budget",
                 "smoke", "--eval-episodes", "2", "--eval-max-steps", "30", "--store", str(root), "--data-root",
                 str(data), "--quiet", "--no-report"]) == 0
    store = ResultStore(root)
    (key,) = store.keys()
    assert "constant-action" in store.read_status(key)["degenerate"]
    extra = [json.loads(e) for e in store.read_episodes(key)["extra"]]
    assert all(e["top_action"] == 0 and e["top_action_share"] == 1.0 for e in extra)
    capsys.readouterr()
    assert main(["status", str(root)]) == 0
    out = capsys.readouterr().out
    assert "DEGENERATE Breakout-normal-v0 / constant / seed 0: constant-action" in out
    assert main(["report", str(root)]) == 0
    md = capsys.readouterr().out
    assert "† degenerate results" in md and "Breakout (normal), constant: seed 0: constant-action" in md
    assert next(line for line in md.splitlines() if line.startswith("| Breakout |")).endswith("† |")
    assert main(["report", str(root), "--json"]) == 0
    (cell,) = json.loads(capsys.readouterr().out)["cells"]
    assert "constant-action" in cell["degenerate"]

"""``gabril-bench status`` says, per running cell, where it runs, for how long, how far it is and what it scored
at its last intermediate checkpoint."""

from __future__ import annotations

import json

import pandas as pd

from gabril_bench.cli.main import main
from gabril_bench.cli.status import collect_status, running_lines
from gabril_bench.runner.grid import expand_grid
from gabril_bench.runner.intermediate import INTERMEDIATE_FILE
from gabril_bench.runner.plan import plan
from gabril_bench.runner.store import ResultStore


def _running_store(tmp_path):
    store = ResultStore(tmp_path / "store")
    cells = expand_grid("Breakout-normal-v0", "bc", "0-1", "smoke", with_data_identity=False)
    plan(cells, store)
    running, _ = cells
    assert store.try_lock(running.key)  # held by this process: the cell counts as running
    store.write_status(running.key, state="running", host="node7", pid=4242, started=1000.0)
    where = store.cell_dir(running.key)
    (where / "train_state.json").write_text(json.dumps({"epoch": 3, "total_epochs": 8, "saved": 1570.0,
                                                        "tag": running.key, "updates": 30}))
    pd.DataFrame({"epoch": [2, 2, 1], "episode": [0, 1, 0], "score": [10.0, 20.0, 99.0]}).to_csv(
        where / INTERMEDIATE_FILE, index=False)
    return store, running


def test_a_running_cell_shows_its_host_time_epoch_and_last_checkpoint(tmp_path):
    store, running = _running_store(tmp_path)
    cells = [c for c in collect_status(store)["cells"] if c["state"] == "running"]
    assert [c["key"] for c in cells] == [running.key]
    (line,) = running_lines(store, cells, now=1600.0)
    assert line == (f"{cells[0]['label']}, on node7 (pid 4242), for 10 min, epoch 3/8, saved 30 s ago, "
                    "checkpoint epoch 2: 15.0 over 2 episodes")


def test_a_state_of_another_run_or_none_says_no_epoch_yet(tmp_path):
    store, running = _running_store(tmp_path)
    where = store.cell_dir(running.key)
    (where / "train_state.json").write_text(json.dumps({"epoch": 5, "tag": "another-cell"}))
    (where / INTERMEDIATE_FILE).unlink()
    cells = [c for c in collect_status(store)["cells"] if c["state"] == "running"]
    (line,) = running_lines(store, cells, now=1060.0)
    assert line.endswith("for 60 s, no epoch finished yet")


def test_the_status_command_prints_the_running_lines(tmp_path, capsys):
    store, _ = _running_store(tmp_path)
    assert main(["status", str(store.root)]) == 0
    out = capsys.readouterr().out
    assert "running cells" in out and "on node7 (pid 4242)" in out and "epoch 3/8" in out

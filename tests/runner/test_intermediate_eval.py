"""Evaluation at intermediate epochs: off by default (identity unchanged), stored beside the final rows."""

from __future__ import annotations

import pandas as pd
import pytest

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.runner.grid import expand_grid
from gabril_bench.runner.intermediate import INTERMEDIATE_FILE, read_intermediate
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing.datasets import write_random_play_dataset

TASK = "Breakout-confounded-v0"


def test_default_identity_is_unchanged_and_the_option_enters_it():
    plain = expand_grid(TASK, "bc", "0", "smoke", with_data_identity=False)
    same = expand_grid(TASK, "bc", "0", "smoke", with_data_identity=False, eval_every=None)
    every = expand_grid(TASK, "bc", "0", "smoke", with_data_identity=False, eval_every=2)
    assert plain[0].eval == {"episodes": 2, "max_steps": 60}  # no new key by default
    assert plain[0].key == same[0].key != every[0].key
    assert every[0].eval == {"episodes": 2, "max_steps": 60, "every": 2}
    with pytest.raises(ConfigError, match="eval_every"):
        expand_grid(TASK, "bc", "0", "smoke", with_data_identity=False, eval_every=0)


def test_intermediate_scores_are_stored_beside_the_final_ones(tmp_path, capsys):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small batches on a shared 2-core machine
    try:
        _run_and_check(tmp_path, capsys)
    finally:
        torch.set_num_threads(threads)


def _run_and_check(tmp_path, capsys):
    data = tmp_path / "data"
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    common = ["run", "--methods", "bc", "--tasks", TASK, "--seeds", "0", "--budget", "smoke", "--epochs", "3",
              "--data-root", str(data), "--quiet", "--no-report"]
    assert main([*common, "--store", str(tmp_path / "plain")]) == 0
    assert main([*common, "--store", str(tmp_path / "every"), "--eval-every", "1"]) == 0
    plain, every = ResultStore(tmp_path / "plain"), ResultStore(tmp_path / "every")
    (key,) = every.keys()
    rows = read_intermediate(every.cell_dir(key))
    assert sorted(rows["epoch"].unique()) == [1, 2]  # epoch 3 is the final checkpoint
    assert len(rows) == 2 * 2 and set(rows["episode"]) == {0, 1}
    assert not (plain.cell_dir(plain.keys()[0]) / INTERMEDIATE_FILE).exists()
    # the final rows are the same with or without the intermediate evaluations (training is not disturbed)
    cols = ["episode", "eval_seed", "score", "length"]
    a = plain.collect().sort_values("episode").reset_index(drop=True)[cols]
    b = every.collect().sort_values("episode").reset_index(drop=True)[cols]
    pd.testing.assert_frame_equal(a, b)
    assert "epoch" not in every.collect().columns  # the store's rows stay what the report reads
    capsys.readouterr()
    assert main(["report", str(tmp_path / "every"), "--allow-incomplete", "--no-random"]) == 0
    md = capsys.readouterr().out
    assert "checkpoint: final epoch (scores of intermediate checkpoints at epochs [1, 2]" in md

"""A real smoke store shared by the report tests that need trained confounded cells."""

from __future__ import annotations

import pytest

#: Two seeds, smoke budget, short evaluations: a few cells that train in seconds each.
SMOKE = ["--seeds", "0-1", "--budget", "smoke", "--eval-episodes", "2", "--eval-max-steps", "30", "--quiet",
         "--no-report"]


@pytest.fixture(scope="session")
def study_store(tmp_path_factory):
    """``(store, data root)``: BC on Breakout normal and confounded, GABRIL on Breakout confounded, seeds 0-1,
    made by ``gabril-bench run`` on a small random-play dataset."""
    from gabril_bench.cli.main import main
    from gabril_bench.testing.datasets import write_random_play_dataset

    data = tmp_path_factory.mktemp("study-data")
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    store = tmp_path_factory.mktemp("study") / "store"
    common = ["--store", str(store), "--data-root", str(data), *SMOKE]
    assert main(["run", "--methods", "bc", "--tasks", "Breakout-normal-v0,Breakout-confounded-v0", *common]) == 0
    assert main(["run", "--methods", "gabril", "--tasks", "Breakout-confounded-v0", *common]) == 0
    return store, data

"""Executor throughput and per-cell overhead at the smoke budget.

Run: ``pytest -m benchmark --benchmark-enable tests/benchmarks/test_bench_executors.py``

* grid throughput (cells per minute) of the in-process, process-pool (-j 2) and Ray (-j 2, local instance
  started by the run) executors on the same 4-cell grid, side by side in one session;
* the store + executor overhead per cell: ``run_cell`` with the training/evaluation replaced by a constant
  result (lock, status writes, parquet) against a full smoke cell.
"""

from __future__ import annotations

import itertools
import time

import pandas as pd
import pytest

from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore

pytestmark = pytest.mark.benchmark

TASK = "Breakout-confounded-v0"
N_CELLS = 4
_counter = itertools.count()


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    from gabril_bench.testing.datasets import write_random_play_dataset

    root = tmp_path_factory.mktemp("bench-data")
    write_random_play_dataset(root, "Breakout", episodes=2, max_steps=40, seed=1)
    return root


def _grid(store, data_root, *extra):
    return ["run", "--tasks", TASK, "--methods", "bc", "--seeds", f"0-{N_CELLS - 1}", "--budget", "smoke",
            "--eval-max-steps", "30", "--store", str(store), "--data-root", str(data_root), "--quiet",
            "--no-report", *extra]


@pytest.mark.parametrize("executor", ["inprocess", "pool", "ray"])
def test_grid_throughput(benchmark, tmp_path, data_root, executor):
    if executor == "ray":
        pytest.importorskip("ray")
    extra = {"inprocess": [], "pool": ["-j", "2"], "ray": ["--executor", "ray", "-j", "2"]}[executor]
    benchmark.group = f"grid throughput ({N_CELLS} smoke cells)"
    stores = []

    def setup():
        store = tmp_path / f"store{next(_counter)}"
        stores.append(store)
        return (_grid(store, data_root, *extra),), {}

    benchmark.pedantic(main, setup=setup, rounds=1, iterations=1)
    s = ResultStore(stores[-1])
    assert all(s.state(k) == "done" for k in s.keys()) and len(s.keys()) == N_CELLS
    seconds = benchmark.stats.stats.mean
    benchmark.extra_info["cells_per_minute"] = round(60 * N_CELLS / seconds, 2)
    benchmark.extra_info["cell_seconds_in_workers"] = round(sum(s.read_status(k)["seconds"] for k in s.keys()), 1)


@pytest.fixture(scope="module")
def planned_cell(tmp_path_factory, data_root):
    """One planned smoke cell (spec in the store), re-run from scratch by each benchmark round."""
    from gabril_bench.runner.grid import expand_grid
    from gabril_bench.runner.plan import plan

    store = ResultStore(tmp_path_factory.mktemp("overhead") / "store")
    cell = expand_grid(TASK, "bc", "0", "smoke", eval_max_steps=30, data_root=str(data_root))[0]
    plan([cell], store, data_root=str(data_root))
    return store, cell.key


def _reset(store, key):
    def setup():
        if store.episodes_path(key).exists():
            store.episodes_path(key).unlink()
        store.write_status(key, state="pending")
        return (store.root, key), {"progress": False}

    return setup


def test_store_and_executor_overhead_per_cell(benchmark, planned_cell, monkeypatch):
    """run_cell minus the cell's own work: lock, spec/status reads and writes, parquet rows."""
    from gabril_bench.runner import cell as cell_mod

    store, key = planned_cell
    spec = store.read_spec(key)
    frame = pd.DataFrame([{"cell": key, "task": TASK, "domain": "atari", "game": "Breakout", "variant": "confounded",
                           "method": "bc", "params_hash": spec["params_hash"], "params": "{}", "budget": "smoke",
                           "train_seed": 0, "episode": e, "eval_seed": 1000 * e, "score": 0.0, "length": 31,
                           "data_source": "test", "extra": "{}"} for e in range(spec["eval"]["episodes"])])
    monkeypatch.setattr(cell_mod, "execute_cell", lambda *a, **k: (frame, {"train_seconds": 0.0}))
    monkeypatch.setattr(cell_mod, "_versions", lambda: {})
    benchmark.group = "per-cell cost"
    benchmark.pedantic(cell_mod.run_cell, setup=_reset(store, key), rounds=20, iterations=1)
    assert store.state(key) == "done"


def test_full_smoke_cell(benchmark, planned_cell):
    """The same cell doing its work (data, training, evaluation) for comparison."""
    from gabril_bench.runner.cell import run_cell

    store, key = planned_cell
    run_cell(store.root, key, progress=False)  # warm the imports once, as a worker does after its first cell
    benchmark.group = "per-cell cost"
    t0 = time.perf_counter()
    benchmark.pedantic(run_cell, setup=_reset(store, key), rounds=2, iterations=1)
    assert store.state(key) == "done"
    benchmark.extra_info["seconds"] = round((time.perf_counter() - t0) / 2, 2)

"""Executor interface, --emit-commands, the process pool, and the store's lock under concurrent processes."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shlex
import zipfile

import pandas as pd
import pytest
from _runner_helpers import REF_METHODS, REF_TASK, episode_table, grid_args

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.runner.executors import EXECUTORS, InProcessExecutor, executor_class, get_executor
from gabril_bench.runner.pool import PoolExecutor
from gabril_bench.runner.store import ResultStore


def test_executor_registry_is_lazy_and_complete():
    assert set(EXECUTORS) == {"inprocess", "pool", "ray", "slurm"}
    assert isinstance(EXECUTORS["ray"], str)  # ray/submitit load only when chosen
    assert executor_class("pool") is PoolExecutor
    assert isinstance(get_executor("inprocess", jobs=3, address="x"), InProcessExecutor)  # unknown options ignored
    with pytest.raises(ConfigError, match="unknown executor"):
        get_executor("dask")


def test_emit_commands_prints_one_run_cell_line_per_pending_cell(tmp_path, smoke_data, capsys):
    store = tmp_path / "store"
    args = grid_args(store, smoke_data, "Breakout-confounded-v0,Freeway-normal-v0", "bc", "0-1", "--emit-commands")
    assert main(args) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    s = ResultStore(store)
    assert len(lines) == 4 and len(s.keys()) == 4  # specs written, nothing run
    assert all(s.state(k) == "pending" for k in s.keys())
    argv = [shlex.split(ln) for ln in lines]
    assert all(a[:2] == ["gabril-bench", "run-cell"] and a[2] == str(store.resolve()) for a in argv)
    assert sorted(a[3] for a in argv) == s.keys()
    # a printed line runs its cell anywhere
    assert main(argv[0][1:]) == 0
    assert s.state(argv[0][3]) == "done"
    # done cells are no longer emitted
    assert main(args) == 0
    assert len([ln for ln in capsys.readouterr().out.splitlines() if "run-cell" in ln]) == 3


def _race(store_root: str, key: str, start, release, results) -> None:
    from gabril_bench.runner.store import ResultStore

    start.wait()
    won = ResultStore(store_root).try_lock(key)
    results.put((os.getpid(), won))
    release.wait(30)  # keep a won lock alive until everyone has tried


def test_cell_lock_race_between_processes_has_exactly_one_winner(tmp_path):
    ctx = mp.get_context("spawn")
    store = ResultStore(tmp_path / "store")
    store.write_spec("k", {"eval": {"episodes": 1}})
    start, release, results = ctx.Event(), ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_race, args=(str(store.root), "k", start, release, results)) for _ in range(6)]
    for p in procs:
        p.start()
    start.set()
    outcomes = [results.get(timeout=60) for _ in procs]
    assert sum(won for _, won in outcomes) == 1
    winner = next(pid for pid, won in outcomes if won)
    assert json.loads(store.lock_path("k").read_text())["pid"] == winner and store.lock_held("k")
    release.set()
    for p in procs:
        p.join(30)
    assert not store.lock_held("k")  # the winner died: its lock is stale, the cell is free again
    assert store.try_lock("k")


def _probe_worker(_):
    import time

    import torch

    time.sleep(0.5)  # keep each task busy so that the pool must start its second worker (workers spawn on demand)
    return os.environ.get("CUDA_VISIBLE_DEVICES"), torch.get_num_threads(), os.environ.get("GABRIL_BENCH_PROBE")


def test_pool_workers_get_one_gpu_each_and_a_share_of_the_cpus(monkeypatch):
    from concurrent.futures import ProcessPoolExecutor

    from gabril_bench.runner import pool

    monkeypatch.setattr(pool, "visible_gpu_ids", lambda: ["3", "5"])
    monkeypatch.setattr(pool, "available_cpus", lambda: 8)
    workers, gpus, threads = PoolExecutor(jobs=2).plan_workers(10)
    assert (workers, gpus, threads) == (2, ["3", "5"], 4)
    assert PoolExecutor(jobs=16).plan_workers(3)[0] == 3  # never more workers than cells
    assert PoolExecutor().plan_workers(10)[0] == 2  # default: one worker per GPU
    ctx = mp.get_context("spawn")
    slots = ctx.Queue()
    for i in range(2):
        slots.put(i)
    with ProcessPoolExecutor(2, mp_context=ctx, initializer=pool._init_worker,
                             initargs=(slots, gpus, threads, {"GABRIL_BENCH_PROBE": "yes"})) as ex:
        seen = set()
        for _ in range(6):
            seen |= {r for r in ex.map(_probe_worker, range(4))}
            if len({gpu for gpu, _, _ in seen}) == 2:
                break
    assert {gpu for gpu, _, _ in seen} == {"3", "5"}
    assert {(t, env) for _, t, env in seen} == {(4, "yes")}


def test_pool_executor_matches_inprocess_and_builds_the_artefact_once(tmp_path, smoke_data, inprocess_reference):
    store = tmp_path / "store"
    assert main(grid_args(store, smoke_data, REF_TASK, REF_METHODS, "0-1", "-j", "2", "--no-report")) == 0
    s = ResultStore(store)
    assert len(s.keys()) == 2 and all(s.state(k) == "done" for k in s.keys())
    pids = {s.read_status(k)["pid"] for k in s.keys()}
    assert len(pids) == 2 and os.getpid() not in pids  # two spawned workers did the work
    # both teacher cells needed the same gaze predictor at the same time: built once, under its lock
    built = list((s.artefacts_dir / "gaze_predictor").iterdir())
    assert len(built) == 1 and json.loads((built[0] / "status.json").read_text())["attempts"] == 1
    pd.testing.assert_frame_equal(episode_table(store), episode_table(inprocess_reference))


def test_stores_from_several_machines_merge_by_copying_cell_folders(tmp_path):
    import shutil

    def done_cell(store: ResultStore, key: str) -> None:
        store.write_spec(key, {"key": key, "eval": {"episodes": 1}})
        store.write_episodes(key, pd.DataFrame([{"cell": key, "episode": 0, "score": 1.0}]))
        with zipfile.ZipFile(store.policy_path(key), "w") as zf:  # a done cell has its policy
            zf.writestr("fake/data.pkl", b"")
        store.write_status(key, state="done")

    a, b, merged = ResultStore(tmp_path / "a"), ResultStore(tmp_path / "b"), ResultStore(tmp_path / "merged")
    done_cell(a, "k1")
    done_cell(a, "k2")
    done_cell(b, "k3")
    b.write_spec("k4", {"key": "k4", "eval": {"episodes": 1}})  # still pending on machine b
    for store in (a, b):
        shutil.copytree(store.cells_dir, merged.cells_dir, dirs_exist_ok=True)
    assert sorted(merged.collect()["cell"]) == ["k1", "k2", "k3"] and merged.state("k4") == "pending"

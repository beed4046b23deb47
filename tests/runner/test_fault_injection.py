"""Fault injection with real training (issue 12 item 13): random SIGKILLs aimed at training, evaluation,
artefact building and atomic writes; three runners started together on one store; corruption of every file
a cell holds. Each test asserts nothing lost, nothing duplicated, results equal to an uninterrupted run.

The default run has a short campaign (3 kills) and the concurrency test; the long campaign (>= 20 kills,
with a shared gaze-predictor artefact) and the real-training corruption tests are marked ``slow``.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from _runner_helpers import grid_args

from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore

TASK = "Breakout-normal-v0"
EPOCHS = "3"


def _cmd(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "gabril_bench.cli.main", *args]


@pytest.fixture(scope="module")
def short_grid(tmp_path_factory, smoke_data):
    """bc x 3 seeds, 3 epochs, run once in-process: the uninterrupted reference."""
    ref = tmp_path_factory.mktemp("fault-ref") / "store"
    args = lambda store: grid_args(store, smoke_data, TASK, "bc", "0-2", "--epochs", EPOCHS, "--no-report")  # noqa: E731
    assert main(args(ref)) == 0
    return args, ResultStore(ref)


def _rows(store: ResultStore) -> pd.DataFrame:
    df = store.collect()
    return df.sort_values(["cell", "episode"]).reset_index(drop=True)[
        ["cell", "task", "method", "params_hash", "train_seed", "episode", "eval_seed", "score", "length"]]


def assert_whole_and_equal(store: ResultStore, reference: ResultStore, *, logs: bool = True) -> None:
    """Nothing lost, nothing duplicated, the same results as the uninterrupted reference."""
    assert sorted(store.keys()) == sorted(reference.keys())
    assert all(store.state(k) == "done" for k in store.keys()), {k: store.state(k) for k in store.keys()}
    df = store.collect()
    assert not df.duplicated(["cell", "episode"]).any()
    pd.testing.assert_frame_equal(_rows(store), _rows(reference))
    for key in store.keys() if logs else []:
        epochs = int(store.read_status(key)["epochs"])
        with open(store.cell_dir(key) / "train_log.csv") as fh:  # every epoch once, in order
            assert [line.split(",")[0] for line in fh.read().splitlines()[1:]] == [str(e) for e in range(1, epochs + 1)]
    for key in store.keys():
        assert not (store.cell_dir(key) / "lock").exists() and not (store.cell_dir(key) / "train_state.pt").exists()
    assert not [p for p in store.root.rglob("*.tmp")], "temporary files of killed writers were left behind"
    for kind in (store.artefacts_dir.iterdir() if store.artefacts_dir.is_dir() else []):
        assert len(list(kind.iterdir())) == len(list(reference.artefacts_dir.joinpath(kind.name).iterdir()))


# --------------------------------------------------------------------------------------------- phases
def phase_of(store: ResultStore) -> set[str]:
    """What the runner is doing now, seen from the store: training, evaluation, artefact, atomic (a write)."""
    seen = set()
    root = store.root
    if not root.is_dir():
        return seen
    if any(root.rglob(".*.tmp")):
        seen.add("atomic")
    for folder in (store.cells_dir.iterdir() if store.cells_dir.is_dir() else []):
        try:
            state = json.loads((folder / "status.json").read_text()).get("state")
        except (OSError, ValueError):
            continue
        if state == "running":
            seen.add("evaluation" if (folder / "policy.pt").exists() else "training")
            if (folder / "train_state.json").exists() and not (folder / "policy.pt").exists():
                seen.add("epoch-saved")
    if store.artefacts_dir.is_dir() and any(store.artefacts_dir.glob("*/*/lock")):
        seen.add("artefact")
    return seen


def campaign(args: list[str], store: ResultStore, targets: list[str], *, seed: int, min_kills: int,
             max_seconds: float) -> dict[str, int]:
    """Start the run, SIGKILL it when the next target phase is seen (``random``: after a random delay), again
    and again; when a run finishes before ``min_kills``, the next rounds use ``--force``. Returns the phases
    the kills landed in."""
    rng = random.Random(seed)
    hits: dict[str, int] = {}
    kills, i = 0, 0
    deadline = time.time() + max_seconds
    force: list[str] = []
    while kills < min_kills and time.time() < deadline:
        target = targets[i % len(targets)]
        i += 1
        proc = subprocess.Popen(_cmd([*args, *force]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        started, landed = time.time(), None
        delay = rng.uniform(0.5, 6.0)
        while proc.poll() is None and time.time() < deadline:
            now = phase_of(store)
            if (target == "random" and time.time() - started > delay) or target in now:
                landed = target if target != "random" else ("random:" + ",".join(sorted(now)) if now else "random")
                break
            time.sleep(0.005)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
            hits[landed or "deadline"] = hits.get(landed or "deadline", 0) + 1
        else:
            force = ["--force"]  # finished before the campaign did: recompute everything, kills go on
    return {"kills": kills, **hits}


def test_a_short_sigkill_campaign_loses_nothing(tmp_path, short_grid):
    args, reference = short_grid
    store = ResultStore(tmp_path / "store")
    hits = campaign(args(store.root), store, ["epoch-saved", "evaluation", "random"], seed=1, min_kills=3,
                    max_seconds=240)
    assert hits["kills"] == 3, hits
    assert subprocess.run(_cmd(args(store.root))).returncode == 0
    assert_whole_and_equal(store, reference)


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_three_runners_started_together_compute_every_cell_once(tmp_path, short_grid):
    """Each cell is computed by exactly one of them (the state is read again under the cell's lock)."""
    args, reference = short_grid
    store = ResultStore(tmp_path / "store")
    procs = [subprocess.Popen(_cmd(args(store.root)), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outs
    assert {k: store.read_status(k)["attempts"] for k in store.keys()} == {k: 1 for k in reference.keys()}
    assert_whole_and_equal(store, reference)


# ------------------------------------------------------------------------------------------ slow: long
@pytest.fixture(scope="module")
def artefact_grid(tmp_path_factory, smoke_data):
    """bc and gabril[target=teacher] (a gaze-predictor artefact both seeds share) x 2 seeds, 4 epochs."""
    ref = tmp_path_factory.mktemp("fault-long-ref") / "store"
    args = lambda store: grid_args(store, smoke_data, "Breakout-confounded-v0", "bc,gabril[target=teacher]",  # noqa: E731
                                   "0-1", "--epochs", "4", "--no-report")
    assert main(args(ref)) == 0
    return args, ResultStore(ref)


@pytest.mark.slow
def test_a_long_random_sigkill_campaign_loses_nothing(tmp_path, artefact_grid):
    args, reference = artefact_grid
    store = ResultStore(tmp_path / "store")
    targets = ["artefact", "epoch-saved", "atomic", "evaluation", "random", "training", "atomic", "random"]
    hits = campaign(args(store.root), store, targets, seed=7, min_kills=20, max_seconds=3600)  # a safety cap only
    print("kills per phase:", hits)
    assert hits["kills"] >= 20, hits
    assert {"artefact", "training", "evaluation"} <= set(hits), hits
    assert subprocess.run(_cmd(args(store.root))).returncode == 0
    assert_whole_and_equal(store, reference)


# ---------------------------------------------------------------------- slow: corruption with training
def _corrupt(path: Path, how: str) -> None:
    if how == "delete":
        path.unlink()
    elif how == "truncate":
        path.write_bytes(path.read_bytes()[: max(1, path.stat().st_size // 2)])
    else:
        path.write_bytes(b"\x00garbage\xff" * 7)


DONE_FILES = [("spec.json", "garbage"), ("status.json", "truncate"), ("episodes.parquet", "truncate"),
              ("policy.pt", "delete"), ("policy.pt", "garbage"), ("train_log.csv", "garbage"), ("lock", "garbage")]


@pytest.mark.slow
@pytest.mark.parametrize("name,how", DONE_FILES, ids=[f"{n}-{h}" for n, h in DONE_FILES])
def test_corrupting_a_file_of_a_done_cell_loses_nothing(tmp_path, short_grid, name, how, capsys):
    args, reference = short_grid
    store = ResultStore(tmp_path / "store")
    shutil.copytree(reference.root, store.root)
    key = store.keys()[1]
    path = store.cell_dir(key) / name
    if name == "lock":
        path.write_bytes(b"")
    _corrupt(path, how)
    if name == "lock":
        os.utime(path, (time.time() - 3600, time.time() - 3600))  # a torn lock of a writer long gone
    for command in (["status", str(store.root)], ["report", str(store.root), "--no-random"],
                    ["report", str(store.root), "--metrics", "validation"]):
        assert main(command) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert main(args(store.root)) == 0
    # train_log.csv is informational: a done cell stays done (its log as it was left); the rest is recomputed
    assert_whole_and_equal(store, reference, logs=name != "train_log.csv")
    if name == "train_log.csv":
        return
    kept = [p for p in store.cell_dir(key).iterdir() if ".damaged-" in p.name]
    assert (len(kept) == 1) == (how != "delete" and name != "lock"), kept


UNFINISHED_FILES = [("train_state.pt", "garbage"), ("train_state.pt", "truncate"), ("train_state.json", "garbage"),
                    ("train_log.csv", "garbage"), ("train_log.csv", "truncate"), ("status.json", "garbage"),
                    ("lock", "garbage")]


@pytest.mark.slow
@pytest.mark.parametrize("name,how", UNFINISHED_FILES, ids=[f"{n}-{h}" for n, h in UNFINISHED_FILES])
def test_corrupting_a_file_of_an_unfinished_cell_loses_nothing(tmp_path, short_grid, name, how):
    args, reference = short_grid
    store = ResultStore(tmp_path / "store")
    hits = campaign(args(store.root), store, ["epoch-saved"], seed=3, min_kills=1, max_seconds=300)
    assert hits == {"kills": 1, "epoch-saved": 1}, hits
    killed = [k for k in store.keys() if (store.cell_dir(k) / "train_state.pt").exists()]
    assert killed, "the kill did not land after an epoch was saved"
    path = store.cell_dir(killed[0]) / name
    if name == "lock":
        path.write_bytes(b"")
    _corrupt(path, how)
    if name == "lock":
        os.utime(path, (time.time() - 3600, time.time() - 3600))
    assert subprocess.run(_cmd(args(store.root))).returncode == 0
    assert_whole_and_equal(store, reference)

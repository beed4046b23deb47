"""The Slurm executor through submitit's local executor: a job array of cells, requeued on preemption."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pandas as pd
import pytest
from _runner_helpers import REF_METHODS, REF_TASK, episode_table, grid_args

from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore

submitit = pytest.importorskip("submitit")


EPOCHS = "30"  # enough epochs that the preemption lands between two per-epoch checkpoints


def _preempt_first_cell_mid_training(store_root, stop: threading.Event, hits: list) -> None:
    """Like Slurm before a preemption: send the job's signal (USR2) to the first cell seen training,
    once it has saved at least two epochs of training state and is still short of the last one."""
    from gabril_bench.training.train_state import STATE_FILE, read_summary

    s = ResultStore(store_root)
    while not stop.is_set():
        for key in s.keys() if s.cells_dir.is_dir() else []:
            status = s.read_status(key)
            saved = read_summary(s.cell_dir(key) / STATE_FILE) or {}
            if (status.get("state") == "running" and s.lock_held(key) and status.get("pid")
                    and 2 <= int(saved.get("epoch", 0)) < int(EPOCHS) - 5):
                os.kill(int(status["pid"]), signal.SIGUSR2)
                hits.append((key, int(saved["epoch"])))
                return
        time.sleep(0.05)


def test_slurm_requeue_resumes_a_preempted_cell_from_its_checkpoint(tmp_path, smoke_data):
    reference = tmp_path / "reference"
    assert main(grid_args(reference, smoke_data, REF_TASK, REF_METHODS, "0-1", "--epochs", EPOCHS,
                          "--no-report")) == 0
    store = tmp_path / "store"
    stop, hits = threading.Event(), []
    watcher = threading.Thread(target=_preempt_first_cell_mid_training, args=(store, stop, hits), daemon=True)
    watcher.start()
    try:
        code = main(grid_args(store, smoke_data, REF_TASK, REF_METHODS, "0-1", "--epochs", EPOCHS,
                              "--executor", "slurm", "--slurm-cluster", "local", "--slurm-wait",
                              "--slurm-time", "20", "--slurm-array-parallelism", "2", "--no-report"))
    finally:
        stop.set()
        watcher.join(5)
    assert code == 0
    s = ResultStore(store)
    assert len(s.keys()) == 2 and all(s.state(k) == "done" for k in s.keys())
    assert len(hits) == 1, "the preemption signal was never sent (the cells finished too fast?)"
    key, epoch_seen = hits[0]
    preempted = s.read_status(key)
    assert preempted["preemptions"] == 1 and preempted["attempts"] == 2  # requeued once, then run again
    # ...from its checkpoint: at least the epochs saved when the signal went out, not from scratch
    assert epoch_seen <= preempted["resumed_from_epoch"] < int(EPOCHS)
    assert preempted["checkpoint_epoch"] == preempted["resumed_from_epoch"]
    others = [k for k in s.keys() if k != key]
    assert all(s.read_status(k).get("attempts") == 1 and s.read_status(k)["resumed_from_epoch"] == 0
               for k in others)
    # done cells keep their final policy, not the resumable state
    assert not list(store.rglob("train_state.*")) and all((s.cell_dir(k) / "policy.pt").exists() for k in s.keys())
    # the launcher recorded the array's job ids in the store
    manifest = json.loads(next((store / "slurm").glob("*.json")).read_text())
    assert set(manifest["jobs"]) == set(s.keys()) and manifest["cluster"] == "local"
    # resumed training is bitwise the uninterrupted one: identical per-episode results
    pd.testing.assert_frame_equal(episode_table(store), episode_table(reference))


def test_slurm_executor_passes_the_array_cap_and_options_to_sbatch(tmp_path, monkeypatch):
    """The Slurm parameters reach the sbatch script submitit writes (a stand-in srun makes it think it is on Slurm)."""
    from gabril_bench.runner.slurm import SlurmExecutor

    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bindir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    ex = SlurmExecutor(cluster="slurm", partition="gpu", time_min=30, cpus_per_task=4, gpus_per_node=1,
                       mem_gb=16, array_parallelism=3, extra={"account": "abc"})
    executor = ex.make_executor(tmp_path / "logs")
    inner = executor._executor
    inner.parameters["map_count"] = 10  # what map_array sets for a 10-cell array
    script = inner._make_submission_file_text("python -m submitit.core._submit x", "uid")
    for line in ("#SBATCH --array=0-9%3", "#SBATCH --partition=gpu", "#SBATCH --time=30", "#SBATCH --cpus-per-task=4",
                 "#SBATCH --gpus-per-node=1", "#SBATCH --mem=16GB", "#SBATCH --account=abc", "#SBATCH --signal=USR2@"):
        assert line in script, (line, script)

"""A run asked to stop (SIGTERM or SIGHUP to the launcher, Ctrl-C to the terminal) stops its workers too.

Before, a SIGTERM to the launcher of ``run -j 2`` ended the launcher alone: its workers went on training their
cells to the end as orphans, holding the cells' locks, and a rerun saw those cells as running elsewhere.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gabril_bench.runner.store import ResultStore
from gabril_bench.termination import Terminated, terminations_raise
from gabril_bench.training.train_state import STATE_FILE, read_summary

TASKS = "Breakout-confounded-v0,Freeway-normal-v0"


@pytest.fixture
def data_root(smoke_data):
    return smoke_data  # the runner tests' tiny random-play data (conftest.py)


def _command(store: Path, data_root: Path, epochs: int, jobs: int) -> list[str]:
    return [sys.executable, "-m", "gabril_bench.cli.main", "run", "--methods", "bc", "--tasks", TASKS,
            "--seeds", "0", "--budget", "smoke", "--epochs", str(epochs), "--store", str(store),
            "--data-root", str(data_root), "-j", str(jobs), "--no-report", "--yes"]


def _wait_until_training(store: Path, proc: subprocess.Popen, cells: int, timeout_s: float = 240) -> dict[str, int]:
    """Each cell's saved epoch once ``cells`` cells have saved a training state (the run is mid-training)."""
    s = ResultStore(store)
    deadline = time.time() + timeout_s
    while time.time() < deadline and proc.poll() is None:
        keys = s.keys() if s.cells_dir.is_dir() else []
        saved = {k: int((read_summary(s.cell_dir(k) / STATE_FILE) or {}).get("epoch", 0)) for k in keys}
        if sum(epoch >= 1 for epoch in saved.values()) >= cells:
            return saved
        time.sleep(0.1)
    raise AssertionError(f"the run never had {cells} cells training (exit code {proc.poll()})")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


def _assert_released(store: Path, worker_pids: set[int]) -> None:
    s = ResultStore(store)
    deadline = time.time() + 30  # the launcher has exited: its workers must be gone too
    while time.time() < deadline and any(_alive(pid) for pid in worker_pids):
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in worker_pids), "a worker outlived its launcher"
    for key in s.keys():
        assert not (s.cell_dir(key) / "lock").exists(), "a stopped cell kept its lock"
        assert s.state(key) == "pending"


def _worker_pids(store: Path) -> set[int]:
    s = ResultStore(store)
    return {int(s.read_status(k)["pid"]) for k in s.keys() if s.read_status(k).get("state") == "running"}


@pytest.mark.parametrize("jobs", [2, 1], ids=["pool", "in-process"])
def test_sigterm_to_the_launcher_stops_its_workers_and_releases_their_cells(tmp_path, data_root, jobs):
    store = tmp_path / "store"
    proc = subprocess.Popen(_command(store, data_root, epochs=400, jobs=jobs), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_until_training(store, proc, cells=jobs)
        workers = _worker_pids(store)
        assert len(workers) == jobs and os.getpid() not in workers
        proc.send_signal(signal.SIGTERM)  # the launcher alone, as `kill PID` or a scheduler does
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM
    assert "stopped with 0 of 2 cells done" in err and "rerun the same command" in err
    assert "stopped by SIGTERM" in err and "Traceback" not in err and "leaked" not in err
    _assert_released(store, workers)


def test_sigterm_to_run_cell_releases_the_cell(tmp_path, data_root):
    """`run-cell` (a line of `--emit-commands`, run by GNU parallel or a scheduler that sends SIGTERM)."""
    store = tmp_path / "store"
    emit = _command(store, data_root, epochs=400, jobs=1) + ["--emit-commands"]
    lines = subprocess.run(emit, capture_output=True, text=True, check=True).stdout.splitlines()
    key = lines[0].split()[3]  # gabril-bench run-cell STORE KEY --quiet
    proc = subprocess.Popen([sys.executable, "-m", "gabril_bench.cli.main", "run-cell", str(store), key],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until_training(store, proc, cells=1)
        workers = _worker_pids(store)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in err and "Traceback" not in err
    _assert_released(store, workers)


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_ctrl_c_stops_the_pool_and_the_rerun_resumes_each_cell(tmp_path, data_root):
    """Ctrl-C reaches every process of the terminal's group: the launcher and its workers stop, and the same
    command run again resumes each cell from the epoch its training state holds."""
    store, epochs = tmp_path / "store", 40
    cmd = _command(store, data_root, epochs=epochs, jobs=2)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own group, as a terminal's foreground job
    try:
        _wait_until_training(store, proc, cells=2)
        workers = _worker_pids(store)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    _assert_released(store, workers)
    s = ResultStore(store)
    saved = {k: int(read_summary(s.cell_dir(k) / STATE_FILE)["epoch"]) for k in s.keys()}
    assert all(1 <= epoch < epochs for epoch in saved.values())
    assert subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode == 0
    for key, epoch in saved.items():
        status = s.read_status(key)
        assert status["state"] == "done" and status["resumed_from_epoch"] == epoch and status["attempts"] == 2


def test_a_stop_signal_raises_terminated_and_the_old_handler_comes_back():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated) as exc:
        with terminations_raise():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises before this ends
    assert exc.value.code == 128 + signal.SIGTERM and exc.value.signal_name == "SIGTERM"
    assert not isinstance(exc.value, Exception)  # a cell's `except Exception` does not record it as a failure
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_ignored_hangup_stays_ignored():
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with terminations_raise():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)  # nothing happens
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, old)

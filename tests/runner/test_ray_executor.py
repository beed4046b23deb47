"""The Ray executor against a local Ray cluster: same results as in-process; kill -9 of the driver resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from _runner_helpers import REF_METHODS, REF_TASK, episode_table, grid_args

from gabril_bench.cli.main import main
from gabril_bench.runner.ray_executor import (
    RayExecutor,
    default_resources,
    parse_resource_overrides,
    parse_size,
)
from gabril_bench.runner.store import ResultStore

ray = pytest.importorskip("ray")


@pytest.fixture
def local_ray():
    """A local Ray cluster started by the tests (2 CPUs, no dashboard)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_resource_table_and_overrides():
    assert parse_size("4G") == 4 * 1024**3 and parse_size("512M") == 512 * 1024**2 and parse_size(100) == 100
    over = parse_resource_overrides(["gabril:num_cpus=2,memory=1G", "*:num_gpus=0.5"])
    assert over == {"gabril": {"num_cpus": 2.0, "memory": float(1024**3)}, "*": {"num_gpus": 0.5}}
    bc = default_resources({"method": "bc", "params": {}})
    teacher = default_resources({"method": "gabril", "params": {"target": "teacher"}})
    assert bc["num_cpus"] == 1 and bc["num_gpus"] == 0 and teacher["memory"] > bc["memory"]  # builds a predictor
    assert default_resources({"method": "bc", "params": {}}, cluster_gpus=4)["num_gpus"] == 1
    ex = RayExecutor(resources=["*:num_cpus=4", "bc:memory=1G"])
    req = ex.resources_for({"method": "bc", "params": {}, "key": "k"}, {"CPU": 2.0, "memory": 8.0 * 1024**3})
    assert req == {"num_cpus": 2.0, "memory": float(1024**3)}  # clamped to the cluster, no zero GPU request
    with pytest.raises(Exception, match="METHOD:key=value"):
        parse_resource_overrides(["num_cpus=2"])


def test_ray_executor_matches_the_inprocess_executor(tmp_path, smoke_data, inprocess_reference, local_ray):
    """gabril[target=teacher] x 2 seeds: identical per-episode rows; the shared artefact is built once."""
    ref = inprocess_reference
    store = tmp_path / "ray"
    assert main(grid_args(store, smoke_data, REF_TASK, REF_METHODS, "0-1", "--executor", "ray", "--no-report")) == 0
    s = ResultStore(store)
    assert len(s.keys()) == 2 and all(s.state(k) == "done" for k in s.keys())
    assert os.getpid() not in {s.read_status(k)["pid"] for k in s.keys()}  # Ray workers did the work
    built = list((s.artefacts_dir / "gaze_predictor").iterdir())
    assert len(built) == 1 and json.loads((built[0] / "status.json").read_text())["attempts"] == 1
    pd.testing.assert_frame_equal(episode_table(store), episode_table(ref))
    for key in s.keys():  # training itself matches (float noise aside: thread counts differ)
        a, b = s.read_status(key)["final_losses"], ResultStore(ref).read_status(key)["final_losses"]
        assert a == pytest.approx(b, rel=1e-4)


def _kill_and_resume(store, data_root, tasks: str, methods: str, seeds: str, n_cells: int) -> None:
    cmd = [sys.executable, "-m", "gabril_bench.cli.main", *grid_args(store, data_root, tasks, methods, seeds,
                                                                     "--executor", "ray", "-j", "2", "--no-report")]
    env = dict(os.environ)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    s = ResultStore(store)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if any(s.state(k) == "done" for k in s.keys()):
            break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)  # the driver only: Ray's own processes notice and stop its tasks
    proc.wait()
    done_before = {k: s.read_status(k)["finished"] for k in s.keys() if s.state(k) == "done"}
    assert 1 <= len(done_before) < n_cells, "kill came too late to test resuming"
    # the cells in flight die with the driver's job; wait until their locks are stale
    deadline = time.time() + 60
    while time.time() < deadline and any(s.lock_held(k) for k in s.keys()):
        time.sleep(0.5)
    assert subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode == 0
    assert len(s.keys()) == n_cells and all(s.state(k) == "done" for k in s.keys())
    for key, finished in done_before.items():  # finished cells were not run again
        assert s.read_status(key)["finished"] == finished and s.read_status(key)["attempts"] == 1
    df = s.collect()
    assert df["cell"].nunique() == n_cells and not df.duplicated(["cell", "episode"]).any()


def test_ray_driver_killed_part_way_resumes_with_every_cell_done_once(tmp_path, smoke_data):
    _kill_and_resume(tmp_path / "store", smoke_data, "Breakout-confounded-v0,Freeway-normal-v0", "bc", "0-1", 4)


@pytest.mark.slow
def test_ray_full_smoke_grid_matches_inprocess_and_resumes(tmp_path, smoke_data):
    """The issue's grid: 2 tasks x 3 methods x 2 seeds through Ray == in-process; then a killed run resumes."""
    tasks, methods = "Breakout-confounded-v0,Freeway-normal-v0", "bc,gabril,gabril[lam=1]"
    ref = tmp_path / "inprocess"
    assert main(grid_args(ref, smoke_data, tasks, methods, "0-1", "--no-report")) == 0
    store = tmp_path / "ray"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main(grid_args(store, smoke_data, tasks, methods, "0-1", "--executor", "ray", "--no-report")) == 0
    finally:
        ray.shutdown()
    assert len(ResultStore(store).keys()) == 12
    pd.testing.assert_frame_equal(episode_table(store), episode_table(ref))
    _kill_and_resume(tmp_path / "killed", smoke_data, tasks, methods, "0-1", 12)

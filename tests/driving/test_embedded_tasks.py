"""Embedded driving: task specs, the Task contract, suites, light spec module."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gabril_bench import registry
from gabril_bench.task import DataRequest, EpisodeResult, Task, TaskInfo

SCENARIOS = ("intersection", "merge", "highway", "roundabout")


def test_spec_module_is_light():
    code = ("import sys, gabril_bench_tasks.driving as d; "
            "bad = [m for m in ('highway_env', 'pygame', 'torch', 'gymnasium') if m in sys.modules]; "
            "print(len(d.TASKS), bad); assert not bad")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    code = "import sys, gabril_bench_tasks.driving.embedded; assert 'highway_env' not in sys.modules and 'numpy' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_registered_tasks_and_suites():
    names = registry.tasks.names()
    for split in ("seen", "unseen"):
        for s in (*SCENARIOS, "mixed"):
            assert f"driving-{split}-{s}-v0" in names
    seen = registry.suites.get("driving-seen")
    unseen = registry.suites.get("driving-unseen")
    assert seen.tasks == tuple(f"driving-seen-{s}-v0" for s in SCENARIOS)
    assert unseen.tasks == tuple(f"driving-unseen-{s}-v0" for s in SCENARIOS)
    assert registry.suites.get("driving-mixed").tasks == ("driving-mixed-v0",)  # one training, both splits
    assert registry.tasks.get("driving-seen-merge-v0").domain == "driving"


def test_info_contract():
    pytest.importorskip("highway_env")
    task = registry.tasks.get("driving-unseen-highway-v0").load()
    assert isinstance(task, Task)
    info = task.info()
    assert isinstance(info, TaskInfo)
    assert (info.domain, info.obs_shape, info.discrete, info.num_actions) == ("driving", (2, 180, 320), False, 7)
    assert (info.drop_first, info.confounded, info.val_ratio) == (False, False, 0.9999)
    assert info.extra["eval_routes"] == [203] and info.extra["train_routes"] == [103]  # trained on the seen route
    assert task.availability() == (True, "")
    mixed = registry.tasks.get("driving-unseen-mixed-v0").load()
    assert mixed.info().extra["train_routes"] == [101, 102, 103, 104]
    ident = task.data_identity(DataRequest(budget="smoke"))
    assert ident["source"] == "synthetic" and ident["episodes_per_route"] == 1 and ident["train_routes"] == [103]
    assert task.data_identity(DataRequest(num_episodes=3))["episodes_per_route"] == 3


def test_evaluate_contract_batched():
    pytest.importorskip("highway_env")
    task = registry.tasks.get("driving-seen-mixed-v0").load()
    calls = []

    def policy(obs):
        calls.append(obs.shape)
        assert obs.dtype == np.uint8 and obs.shape[1:] == (2, 180, 320)
        out = np.zeros((len(obs), 7), np.float32)
        out[:, 0] = 0.4
        return out

    res = task.evaluate(policy, episodes=5, seed=0, max_steps=12, progress=False)
    assert len(res) == 5 and all(isinstance(r, EpisodeResult) for r in res)
    assert [r.eval_seed for r in res] == [400, 400, 400, 400, 401]
    assert [r.extra["route_id"] for r in res] == ["101", "102", "103", "104", "101"]
    assert calls[0][0] == 5  # one batched call over all runs
    for r in res:
        assert 0 <= r.score <= 100 and r.length == 12
        assert {"route_completion", "infractions", "route_length_m", "route_id", "status"} <= set(r.extra)
        assert r.extra["infractions"]["route_timeout"] == 1  # cut by max_steps
        assert 0 < r.extra["route_completion"] < 30


def test_load_demos_smoke(tmp_path):
    pytest.importorskip("highway_env")
    task = registry.tasks.get("driving-unseen-merge-v0").load()
    demo = task.load_demos(DataRequest(data_root=tmp_path, budget="smoke"), progress=False)
    assert demo.num_episodes == 1 and demo.frames.shape[1:] == (180, 320)
    assert demo.lengths[0] == 150 and demo.actions.shape == (150, 7)
    assert demo.meta["source"] == "synthetic" and demo.meta["routes"] == [102]
    assert demo.gaze_valid.all() and demo.meta["held_gaze"] == "valid"  # official: held samples are gaze
    from gabril_bench_tasks.driving.embedded.generate import load_synthetic_driving

    held = load_synthetic_driving(Path(demo.meta["path"]), [102], 1, held_gaze="invalid").gaze_valid
    assert 0.8 < held.mean() < 1.0  # the option: blinks and dropouts held by the recorder are marked missing

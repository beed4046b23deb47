"""Route runs evaluated in forked processes give the sequential results run by run (issue 17 item 4)."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("highway_env")
pytest.importorskip("pygame")

from gabril_bench_tasks.driving.embedded.evaluate import eval_processes, route_runs_for, run_policy  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402

needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _frame_policy(obs: np.ndarray) -> np.ndarray:
    """Deterministic per frame: throttle from the brightness ahead, steer from the upper/lower imbalance."""
    f = obs[:, -1].astype(np.float64) / 255.0
    ahead = f[:, 60:120, 80:240]
    out = np.zeros((len(obs), 7), np.float32)
    out[:, 0] = 0.35 + 0.5 * ahead.mean(axis=(1, 2))
    out[:, 1] = 3.0 * (f[:, :90, 60:200].mean(axis=(1, 2)) - f[:, 90:, 60:200].mean(axis=(1, 2)))
    out[:, 2] = np.where(ahead.std(axis=(1, 2)) > 0.3, 0.9, 0.0)
    return out


_frame_policy.device = "cpu"


def _cnn_policy():
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv2d(2, 4, 8, stride=8), torch.nn.ReLU(), torch.nn.AdaptiveAvgPool2d(4),
                              torch.nn.Flatten(), torch.nn.Linear(64, 7)).eval()

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.from_numpy(obs).float() / 255.0
            out = net(x).numpy().astype(np.float64)
        out[:, 0] = 0.4 + out[:, 0]
        return out

    policy.device = torch.device("cpu")
    return policy


def _runs():
    specs = [get_scenario("highway", "seen"), get_scenario("roundabout", "unseen")]
    return route_runs_for(specs, 5, seed=0)  # 5 runs over 2 scenarios: uneven shares


def _record(results):
    """What a run is scored by: driving score, route completion, infractions, status and steps."""
    return [(r["route_run"].route_id, r["route_run"].seed, r["route_run"].driving_score,
             r["route_run"].route_completion, r["route_run"].infractions, r["route_run"].status, r["steps"])
            for r in results]


@needs_fork
@pytest.mark.parametrize("which", ["numpy", "cnn"])
def test_parallel_runs_equal_sequential(which: str) -> None:
    """Bitwise for a per-frame numpy policy (the distance driven too). For the CNN, the batches (5 runs
    together here, 3 and 2 in the two processes) and the thread counts differ, so its float outputs may differ
    in the last bits: the scored results are still identical, the driven distance to 1e-9 (it differed by
    2e-12 m)."""
    policy = _frame_policy if which == "numpy" else _cnn_policy()
    runs = _runs()
    seq = run_policy(policy, runs, max_steps=60, processes=1, confounded=which == "cnn")
    par = run_policy(policy, runs, max_steps=60, processes=2, confounded=which == "cnn")
    assert len(seq) == len(par) == len(runs)
    assert _record(par) == _record(seq)
    dist = [(r["route_run"].extra["distance_m"], q["route_run"].extra["distance_m"]) for r, q in zip(seq, par)]
    if which == "numpy":
        assert all(a == b for a, b in dist)
    else:
        assert all(abs(a - b) <= 1e-9 * max(1.0, a) for a, b in dist)
    assert sum(r["steps"] for r in seq) > 60


def test_processes_rules() -> None:
    undeclared = lambda obs: np.zeros((len(obs), 7), np.float32)  # noqa: E731
    with pytest.raises(ValueError, match="CPU policy"):
        eval_processes(undeclared, 4, processes=2)
    assert eval_processes(undeclared, 4) == 1
    assert eval_processes(_frame_policy, 1, processes=4) == 1
    cuda_like = lambda obs: obs  # noqa: E731
    cuda_like.device = "cuda"
    with pytest.raises(ValueError):
        eval_processes(cuda_like, 4, processes=2)


@needs_fork
def test_a_failing_child_is_reported() -> None:
    parent = os.getpid()

    def policy(obs: np.ndarray) -> np.ndarray:
        if os.getpid() != parent:
            raise RuntimeError("boom in the child")
        return np.zeros((len(obs), 7), np.float32)

    policy.device = "cpu"
    with pytest.raises(RuntimeError, match="embedded driving eval process 1 failed"):
        run_policy(policy, _runs()[:2], max_steps=3, processes=2)

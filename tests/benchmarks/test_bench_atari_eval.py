"""Batched Atari evaluation vs the official-style loop (one env, batch-1 policy calls), with a real torch CNN.

Run: ``/work/venv/bin/pytest -m benchmark --benchmark-enable tests/benchmarks/test_bench_atari_eval.py -s``

Workload: MsPacman, 16 episodes (seeds 1 + 1000*e), ``max_episode_steps=300`` (so 16 x 301 = 4816 agent steps per
mode), frame_stack 1, the protocol env (sticky 0.25, 4-frame max-skip, 84x84). Both modes use the same policy
function: a GABRIL-encoder-sized CNN (conv 4x4/2 32, 4x4/2 64, 4x4/2 128, 3x3 128, 1x1 64, Linear(4096, 256),
Linear(256, 256), Linear(256, A); about 34M multiply-adds per sample) under ``torch.inference_mode`` with torch's
default thread count. The time spent inside the policy is measured separately, so the printout says how much of
each mode is env time and how much is policy time.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from gabril_bench.envs.atari import num_actions  # noqa: E402
from gabril_bench.envs.vector_eval import evaluate_atari, evaluate_atari_sequential  # noqa: E402

GAME = "MsPacman"
EPISODES = int(os.environ.get("GABRIL_BENCH_EVAL_EPISODES", "16"))
MAX_STEPS = 300
NUM_ENVS = 16
SEED = 1
MIN_SPEEDUP = float(os.environ.get("GABRIL_BENCH_EVAL_MIN_SPEEDUP", "3.0"))


def make_cnn(in_ch: int, num_actions: int) -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(
        nn.Conv2d(in_ch, 32, 4, 2), nn.ReLU(),
        nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
        nn.Conv2d(64, 128, 4, 2), nn.ReLU(),
        nn.Conv2d(128, 128, 3, 1, 1), nn.ReLU(),
        nn.Conv2d(128, 64, 1), nn.ReLU(),
        nn.Flatten(),
        nn.Linear(4096, 256), nn.ReLU(),
        nn.Linear(256, 256), nn.ReLU(),
        nn.Linear(256, num_actions),
    ).eval()


class TimedPolicy:
    """Greedy CNN policy on uint8 (B, k, 84, 84) that accumulates its own wall time and call count."""

    def __init__(self, net: nn.Module):
        self.net = net
        self.seconds = 0.0
        self.calls = 0
        self.samples = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        with torch.inference_mode():
            x = torch.from_numpy(obs).float().div_(255.0)
            actions = self.net(x).argmax(dim=1).numpy()
        self.seconds += time.perf_counter() - t
        self.calls += 1
        self.samples += obs.shape[0]
        return actions


@pytest.mark.benchmark
def test_bench_vector_eval_vs_sequential(benchmark):
    net = make_cnn(1, num_actions(GAME))
    kw = dict(episodes=EPISODES, seed=SEED, frame_stack=1, max_episode_steps=MAX_STEPS, progress=False)
    warm = TimedPolicy(net)
    warm(np.zeros((NUM_ENVS, 1, 84, 84), np.uint8))
    warm(np.zeros((1, 1, 84, 84), np.uint8))

    seq_policy = TimedPolicy(net)
    t0, c0 = time.perf_counter(), time.process_time()
    seq = evaluate_atari_sequential(seq_policy, GAME, **kw)
    seq_s, seq_cpu = time.perf_counter() - t0, time.process_time() - c0

    vec_policy = TimedPolicy(net)
    box: dict = {}

    def run_vec():
        c = time.process_time()
        box["results"] = evaluate_atari(vec_policy, GAME, num_envs=NUM_ENVS, **kw)
        box["cpu"] = time.process_time() - c

    t0 = time.perf_counter()
    benchmark.pedantic(run_vec, rounds=1, iterations=1)
    vec_s = time.perf_counter() - t0
    vec = box["results"]

    steps = sum(r.length for r in seq)
    same = sum((a.score, a.length) == (b.score, b.length) for a, b in zip(seq, vec))
    ratio = seq_s / vec_s
    info = {
        "game": GAME, "episodes": EPISODES, "max_episode_steps": MAX_STEPS, "num_envs": NUM_ENVS,
        "agent_steps": steps, "torch_threads": torch.get_num_threads(), "cpus": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "sequential_s": round(seq_s, 2), "sequential_policy_s": round(seq_policy.seconds, 2),
        "sequential_env_s": round(seq_s - seq_policy.seconds, 2), "sequential_cpu_s": round(seq_cpu, 2),
        "vector_s": round(vec_s, 2), "vector_policy_s": round(vec_policy.seconds, 2),
        "vector_env_s": round(vec_s - vec_policy.seconds, 2), "vector_cpu_s": round(box["cpu"], 2),
        "vector_policy_calls": vec_policy.calls,
        "policy_ms_per_call_batch1": round(1e3 * seq_policy.seconds / max(seq_policy.calls, 1), 3),
        "policy_ms_per_sample_batched": round(1e3 * vec_policy.seconds / max(vec_policy.samples, 1), 3),
        "episodes_identical": f"{same}/{len(seq)}",
        "speedup": round(ratio, 2),
    }
    benchmark.extra_info.update(info)
    print("\n" + "\n".join(f"  {k}: {v}" for k, v in info.items()))
    assert len(vec) == len(seq) == EPISODES
    assert ratio >= MIN_SPEEDUP, f"batched eval only {ratio:.2f}x faster than sequential: {info}"

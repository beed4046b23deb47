"""Batched Atari evaluation against the one-env-at-a-time loop and against the environments' own limit.

Run: ``python -m pytest -m benchmark --benchmark-enable tests/benchmarks/test_bench_atari_eval.py -s``

Workload: MsPacman, 16 episodes (seeds 1 + 1000*e), ``max_episode_steps=300`` (16 x 301 = 4816 agent steps per
mode), frame_stack 1, the protocol env (sticky 0.25, 4-frame max-skip, 84x84). The policy is a GABRIL-encoder
sized CNN (about 34M multiply-adds per sample) under ``torch.inference_mode``, 2 torch threads.

Measured in one process, one after the other:

* ``sequential``: the official-style loop (one env, batch-1 calls);
* ``in_process``: all envs in this process, one batched call per step (``num_workers=0``);
* ``default``: what ``evaluate_atari`` does by default for a CPU policy with this thread count (2 threads:
  the episodes split over this process and a forked copy, one thread each,
  :func:`gabril_bench.envs.vector_eval.auto_layout`);
* ``workers``: the layout for a policy that cannot be forked (a GPU one): two env worker processes stepping
  while a one-thread policy runs here;
* the limits: the in-process and the default layout driven by free random actions (no policy):
  ``in_process_env_only`` and ``default_env_only`` (the same vector environment with random actions).

It prints steps/s of each, the ratios, and the bound a CPU policy leaves: a step needs E core-seconds of env
work (the in-process env-only run, one core) and P of policy work (the policy timed alone on one thread at the
default layout's batch size), so two cores cannot beat 2 / (E + P) steps/s.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from gabril_bench.envs.atari import num_actions  # noqa: E402
from gabril_bench.envs.vector_eval import auto_layout, evaluate_atari, evaluate_atari_sequential  # noqa: E402

GAME = "MsPacman"
EPISODES = int(os.environ.get("GABRIL_BENCH_EVAL_EPISODES", "16"))
MAX_STEPS = 300
NUM_ENVS = 16
SEED = 1
THREADS = 2
#: A regression guard, not the target (the target and the measured figures are in docs/performance.md).
MIN_SPEEDUP = float(os.environ.get("GABRIL_BENCH_EVAL_MIN_SPEEDUP", "1.5"))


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

    device = torch.device("cpu")  # as the runner's policies declare: it may be forked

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


class RandomPolicy:
    """Free random actions: what the env layout alone can do."""

    def __init__(self, n: int):
        self.n, self.rng = n, np.random.default_rng(0)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.integers(0, self.n, size=obs.shape[0])


def _timed(fn):
    t0 = time.perf_counter()
    results = fn()
    return results, time.perf_counter() - t0


@pytest.mark.benchmark
def test_bench_vector_eval_vs_sequential(benchmark):
    torch.set_num_threads(THREADS)
    net = make_cnn(1, num_actions(GAME))
    kw = dict(episodes=EPISODES, seed=SEED, frame_stack=1, max_episode_steps=MAX_STEPS, progress=False)
    warm = TimedPolicy(net)
    for b in (1, 8, NUM_ENVS):
        warm(np.zeros((b, 1, 84, 84), np.uint8))
    layout = auto_layout(warm, EPISODES)
    batch = -(-NUM_ENVS // max(layout.processes, 1))

    seq_policy = TimedPolicy(net)
    seq, seq_s = _timed(lambda: evaluate_atari_sequential(seq_policy, GAME, **kw))
    inp, inp_s = _timed(lambda: evaluate_atari(TimedPolicy(net), GAME, num_envs=NUM_ENVS, num_workers=0, **kw))
    wrk, wrk_s = _timed(lambda: evaluate_atari(TimedPolicy(net), GAME, num_envs=NUM_ENVS, num_workers=2, **kw))
    free = RandomPolicy(num_actions(GAME))
    _, inp_free_s = _timed(lambda: evaluate_atari(free, GAME, num_envs=NUM_ENVS, num_workers=0, **kw))
    _, dflt_free_s = _timed(lambda: evaluate_atari(free, GAME, num_envs=NUM_ENVS, num_workers=layout.workers,
                                                   processes=layout.processes, **kw))
    box: dict = {}

    def run_default():
        box["results"], box["s"] = _timed(lambda: evaluate_atari(TimedPolicy(net), GAME, num_envs=NUM_ENVS, **kw))

    benchmark.pedantic(run_default, rounds=1, iterations=1)
    dflt, dflt_s = box["results"], box["s"]

    one = TimedPolicy(net)  # the policy alone, one thread, at the default layout's batch size
    torch.set_num_threads(1)
    x = np.random.default_rng(0).integers(0, 255, (batch, 1, 84, 84), dtype=np.uint8)
    for _ in range(40):
        one(x)
    torch.set_num_threads(THREADS)

    steps = sum(r.length for r in seq)
    rate = lambda s: round(steps / s)  # noqa: E731
    env_cost = inp_free_s / steps  # core-seconds of env work per step (one core steps in-process)
    policy_cost = one.seconds / one.samples
    bound = 2 / (env_cost + policy_cost)
    sig = lambda rs: [(r.score, r.length) for r in rs]  # noqa: E731
    same = sum(a == b == c == d for a, b, c, d in zip(sig(seq), sig(inp), sig(wrk), sig(dflt)))
    info = {
        "game": GAME, "episodes": EPISODES, "max_episode_steps": MAX_STEPS, "num_envs": NUM_ENVS,
        "agent_steps": steps, "torch_threads": THREADS, "cpus": os.cpu_count(),
        "load_avg_1min_at_end": round(os.getloadavg()[0], 2),
        "default_layout": str(layout),
        "steps_per_s_sequential": rate(seq_s),
        "steps_per_s_in_process": rate(inp_s),
        "steps_per_s_workers": rate(wrk_s),
        "steps_per_s_default": rate(dflt_s),
        "steps_per_s_in_process_env_only": rate(inp_free_s),
        "steps_per_s_default_env_only": rate(dflt_free_s),
        "default_vs_sequential": round(seq_s / dflt_s, 2),
        "workers_vs_sequential": round(seq_s / wrk_s, 2),
        "in_process_vs_sequential": round(seq_s / inp_s, 2),
        "default_vs_its_env_only_limit": round(dflt_free_s / dflt_s, 2),
        "default_vs_in_process_env_only": round(inp_free_s / dflt_s, 2),
        "env_ms_per_step_one_core": round(1e3 * env_cost, 3),
        "policy_ms_per_sample_one_thread": round(1e3 * policy_cost, 3),
        "policy_ms_per_call_batch1": round(1e3 * seq_policy.seconds / max(seq_policy.calls, 1), 3),
        "two_core_bound_steps_per_s": round(bound),
        "default_vs_two_core_bound": round((steps / dflt_s) / bound, 2),
        "episodes_identical_all_four": f"{same}/{len(seq)}",
    }
    benchmark.extra_info.update(info)
    print("\n" + "\n".join(f"  {k}: {v}" for k, v in info.items()))
    assert len(dflt) == len(seq) == EPISODES
    assert same == EPISODES, "batched evaluation must equal the sequential loop episode by episode"
    assert seq_s / dflt_s >= MIN_SPEEDUP, f"default evaluation only {seq_s / dflt_s:.2f}x the sequential loop: {info}"

"""Synthetic data generation: the original planner path vs the rollout tree, side by side in one process.

Run: ``pytest -m benchmark --benchmark-enable tests/benchmarks/test_bench_synthetic.py -s``

Workload: episode 0 of MsPacman and Breakout (default settings, seed 0), at most ``MAX_STEPS`` agent steps,
recorded with gaze by :func:`record_episode` twice: ``reuse=False`` (every candidate rollout and every gaze-probe
hold emulated from the root, as before the tree) and ``reuse=True`` (the default). Speed is agent steps per
CPU-second of this process (``time.process_time``), which a loaded machine distorts far less than wall time.
The two recordings must be bit-identical (same digest).
"""

from __future__ import annotations

import os
import time

import pytest
from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, episode_digest, record_episode

GAMES = ("MsPacman", "Breakout")
MAX_STEPS = int(os.environ.get("GABRIL_BENCH_SYNTH_STEPS", "200"))
MIN_SPEEDUP = float(os.environ.get("GABRIL_BENCH_SYNTH_MIN_SPEEDUP", "1.3"))


def _record(reuse: bool) -> tuple[int, float, list[str]]:
    settings = SynthSettings(max_steps=MAX_STEPS)
    steps, cpu, digests = 0, 0.0, []
    for game in GAMES:
        c0 = time.process_time()
        rec = record_episode(game, episode=0, settings=settings, reuse=reuse)
        cpu += time.process_time() - c0
        steps += len(rec.actions)
        digests.append(episode_digest(rec))
    return steps, cpu, digests


@pytest.mark.benchmark
def test_bench_synthetic_rollout_tree_vs_original(benchmark):
    old_steps, old_cpu, old_digests = _record(reuse=False)
    box: dict = {}

    def run_new():
        box["out"] = _record(reuse=True)

    benchmark.pedantic(run_new, rounds=1, iterations=1)
    new_steps, new_cpu, new_digests = box["out"]
    info = {
        "games": ",".join(GAMES), "max_steps": MAX_STEPS, "load_avg_1min_after": round(os.getloadavg()[0], 2),
        "old_steps": old_steps, "old_cpu_s": round(old_cpu, 2), "old_steps_per_cpu_s": round(old_steps / old_cpu, 1),
        "new_steps": new_steps, "new_cpu_s": round(new_cpu, 2), "new_steps_per_cpu_s": round(new_steps / new_cpu, 1),
        "speedup_per_cpu_s": round((new_steps / new_cpu) / (old_steps / old_cpu), 2),
        "bit_identical": old_digests == new_digests,
    }
    benchmark.extra_info.update(info)
    print("\n" + "\n".join(f"  {k}: {v}" for k, v in info.items()))
    assert old_digests == new_digests, "the rollout tree changed the recorded episodes"
    assert info["speedup_per_cpu_s"] >= MIN_SPEEDUP, info

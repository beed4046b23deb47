"""The arithmetic of one BC update at `paper-cpu` and the rate one CPU core sustains on it.

Counts the floating-point operations of one BC update (forward and backward, batch 64, one 84 x 84 frame,
the Atari encoder and head) with torch's FLOP counter (a multiply-add counts as 2), then times the update on
one thread the way the runner's cost measurement does, and prints both with their quotient. It answers
whether a faster implementation could shrink the `paper-cpu` grid's wall time: if the update already runs
near the core's fp32 peak, only fewer operations (fewer updates, a lower precision) can.

    python experiments/paper_regime/update_flops.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics

import torch
from torch.utils.flop_counter import FlopCounterMode

from gabril_bench import registry
from gabril_bench.method import Artefacts
from gabril_bench.runner.estimate import MEASURE_BATCH, _measure_update
from gabril_bench.task import TaskInfo

OBS = (1, 84, 84)


def update_flops() -> float:
    """Floating-point operations of one BC update of batch MEASURE_BATCH (7 actions, as Assault)."""
    bc = registry.methods.get("bc")
    info = TaskInfo(domain="atari", obs_shape=OBS, num_actions=7, discrete=True)
    model = bc.load()(bc.params(), info, Artefacts())
    x, y = torch.rand(MEASURE_BATCH, *OBS), torch.randint(7, (MEASURE_BATCH,))
    with FlopCounterMode(display=False) as counter:
        model.action_loss(model(x).float(), y).backward()
    return float(counter.get_total_flops())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed measurements; the median is reported (5)")
    args = parser.parse_args()
    flops = update_flops()
    times = [_measure_update(OBS, "atari", "fp32", "cpu") for _ in range(args.repeats)]
    median = statistics.median(times)
    print(f"CPU capability: {torch.backends.cpu.get_cpu_capability()}; load average {os.getloadavg()[0]:.2f}")
    print(f"one BC update, batch {MEASURE_BATCH}, fp32: {flops / 1e9:.2f} GFLOP")
    print(f"seconds per update on one thread: median {median:.4f} of {[round(t, 4) for t in times]}")
    print(f"sustained rate: {flops / median / 1e9:.0f} GFLOP/s on one core")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

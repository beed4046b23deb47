"""Steps per second of the embedded driving backend: the simulator alone vs with rendering, side by side.

    python scripts/driving_speed.py --steps 150

For every scenario (seen and unseen) the same seed is stepped ``--steps`` times with a fixed throttle-0.3
control (a run that ends early is reset with the next seed), once without rendering (``render=False``: the
simulator's raw rate, what the expert and the blind floor policies use), once rendering the observation
(what evaluation does), and once rendering the confounded variant. One process, one torch thread; the
header holds the load average, since the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _rate(spec, steps: int, *, render: bool, confounded: bool = False) -> float:
    from gabril_bench.driving.embedded.env import EmbeddedDrivingEnv

    env = EmbeddedDrivingEnv(spec, render=render, confounded=confounded)
    control = np.array([0.3, 0, 0, 0, 0, 0, 0], np.float32)
    seed = 400
    env.reset(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        if env.done:
            seed += 1
            env.reset(seed)
        env.step(control)
    return steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    from gabril_bench.driving.embedded.scenarios import scenarios

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=150)
    args = ap.parse_args(argv)
    print(f"<!-- python scripts/driving_speed.py --steps {args.steps}; load average {os.getloadavg()[0]:.2f} -->")
    print("| scenario | simulator only (steps/s) | with rendering (steps/s) | confounded rendering (steps/s) |")
    print("|---|---|---|---|")
    for spec in list(scenarios("seen")) + list(scenarios("unseen")):
        raw = _rate(spec, args.steps, render=False)
        ren = _rate(spec, args.steps, render=True)
        con = _rate(spec, args.steps, render=True, confounded=True)
        print(f"| {spec.key} | {raw:.0f} | {ren:.0f} | {con:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Steps per second of the embedded driving backend: the simulator alone, rendered, and whole evaluations.

    python experiments/driving/driving_speed.py --steps 150          # per scenario: simulator / rendered / confounded
    python experiments/driving/driving_speed.py --eval               # evaluation: raw simulator, one process, all cores

Per scenario (``--steps``, the default): every scenario (seen and unseen) is stepped ``--steps`` times with a
fixed throttle-0.3 control (a run that ends early is reset with the next seed), once without rendering
(``render=False``: the simulator's raw rate, what the expert and the blind floor policies use), once rendering
the observation (what evaluation does), and once rendering the confounded variant; the last column times the
renderer alone on the states of the first run. One process, one thread. (The script runs on older checkouts
of the package too, for before/after figures.)

Evaluation (``--eval``): one route run per scenario (8 runs, seed 400, at most ``--eval-steps`` steps each;
resets included), side by side in one run:

* the simulator's raw rate on those runs (no rendering, fixed control);
* ``run_policy`` with a fixed-control policy (rendering and stepping only), in one process and split over
  ``--processes`` processes (forked, :func:`gabril_bench_tasks.driving.embedded.evaluate.run_policy`);
* the same with a policy of the real driving network's size (the official encoder at 180 x 320 and the policy
  head, 13.5 M parameters, fp32, randomly initialised), wrapped as the runner wraps a trained method
  (:func:`gabril_bench.training.engine.policy_fn`), batch of up to 8 runs, one torch thread per process.

Rates are agent steps per second of wall time. With K cores a K-process evaluation is at most K times the
one-process rate (here: 2 cores, at most 2x); on a shared machine it is at most what K copies of a pure-Python
loop get against one, which the last line reports at the start and at the end of the run. The header holds the cores and the load average at the start
and at the end: on a shared machine only the ratios measured in the same run mean much.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

CONTROL = np.array([0.3, 0, 0, 0, 0, 0, 0], np.float32)


def _rate(spec, steps: int, *, render: bool, confounded: bool = False) -> float:
    from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv

    env = EmbeddedDrivingEnv(spec, render=render, confounded=confounded)
    seed = 400
    env.reset(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        if env.done:
            seed += 1
            env.reset(seed)
        env.step(CONTROL)
    return steps / (time.perf_counter() - t0)


def _render_ms(spec, steps: int) -> float:
    """Milliseconds of one rendered frame alone (no simulation in the timing), over the states of the raw run."""
    from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv

    env = EmbeddedDrivingEnv(spec, render=False)
    seed, spent = 400, 0.0
    env.reset(seed)
    env.render_rgb()  # builds the renderer and its road layer
    for _ in range(steps):
        if env.done:
            seed += 1
            env.reset(seed)
        env.step(CONTROL)
        t0 = time.perf_counter()
        env.render_rgb()
        spent += time.perf_counter() - t0
    return 1e3 * spent / steps


def per_scenario(steps: int) -> None:
    """The per-scenario table (simulator only / rendered / confounded rendered / one frame alone)."""
    from gabril_bench_tasks.driving.embedded.scenarios import scenarios

    print(f"<!-- python experiments/driving/driving_speed.py --steps {steps}; "
          f"load average {os.getloadavg()[0]:.2f} -->")
    print("| scenario | simulator only (steps/s) | with rendering (steps/s) | confounded rendering (steps/s) | "
          "rendering alone (ms/frame) |")
    print("|---|---|---|---|---|")
    for spec in list(scenarios("seen")) + list(scenarios("unseen")):
        raw = _rate(spec, steps, render=False)
        ren = _rate(spec, steps, render=True)
        con = _rate(spec, steps, render=True, confounded=True)
        ms = _render_ms(spec, steps)
        print(f"| {spec.key} ({spec.visual}) | {raw:.0f} | {ren:.0f} | {con:.0f} | {ms:.2f} |", flush=True)
    print(f"<!-- load average at the end {os.getloadavg()[0]:.2f} -->")


def fixed_policy(obs: np.ndarray) -> np.ndarray:
    """The fixed control for every observation (no network: rendering and stepping only)."""
    return np.repeat(CONTROL[None], len(obs), axis=0)


fixed_policy.device = "cpu"  # safe to fork


def encoder_sized_policy():
    """A randomly initialised policy of the real driving network's size, wrapped like a trained method."""
    import torch
    from torch import nn

    from gabril_bench.nets.encoder import Encoder, PolicyHead, latent_shape
    from gabril_bench.training.engine import policy_fn

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            torch.manual_seed(0)
            self.encoder = Encoder(2, domain="driving")
            c, h, w = latent_shape("driving")
            self.head = PolicyHead(c * h * w, 7)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.head(self.encoder(x))

        act = forward

    net = Net().to(memory_format=torch.channels_last)
    return policy_fn(net, torch.device("cpu")), sum(p.numel() for p in net.parameters())


def _raw_runs(runs, max_steps: int) -> tuple[int, float]:
    from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv

    steps, t0 = 0, time.perf_counter()
    for spec, seed in runs:
        env = EmbeddedDrivingEnv(spec, render=False)
        env.reset(seed)
        while not env.done and env.steps < max_steps:
            env.step(CONTROL)
        steps += env.steps
    return steps, time.perf_counter() - t0


def _spin(n: int = 4_000_000) -> None:
    s = 0
    for i in range(n):
        s += i


def headroom(processes: int) -> float:
    """Throughput of ``processes`` forked copies of a pure-Python loop over one copy: the parallelism this
    machine gives right now (about the cores when it is idle, less when other jobs hold cores)."""
    t0 = time.perf_counter()
    _spin()
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    pids = []
    for _ in range(processes - 1):
        pid = os.fork()
        if pid == 0:
            try:
                _spin()
            finally:
                os._exit(0)
        pids.append(pid)
    _spin()
    for pid in pids:
        os.waitpid(pid, 0)
    return processes * one / (time.perf_counter() - t0)


def _eval(policy, runs, max_steps: int, processes: int) -> tuple[int, float, list]:
    from gabril_bench_tasks.driving.embedded.evaluate import run_policy

    t0 = time.perf_counter()
    res = run_policy(policy, runs, max_steps=max_steps, processes=processes)
    return sum(r["steps"] for r in res), time.perf_counter() - t0, res


def evaluation(max_steps: int, processes: int) -> None:
    """The evaluation table: raw simulator, one process and ``processes`` processes, with and without a network."""
    import torch
    from gabril_bench_tasks.driving.embedded.evaluate import route_runs_for
    from gabril_bench_tasks.driving.embedded.scenarios import scenarios

    cores = os.cpu_count() or 1
    load0 = os.getloadavg()[0]
    print(f"<!-- python experiments/driving/driving_speed.py --eval --eval-steps {max_steps} --processes {processes}; "
          f"{cores} cores; load average {load0:.2f} at the start -->")
    if load0 > cores / 2:
        print(f"<!-- warning: load average {load0:.2f} above half the cores: other work shares the machine -->")
    specs = list(scenarios("seen")) + list(scenarios("unseen"))
    runs = route_runs_for(specs, len(specs), seed=0)
    policy, params = encoder_sized_policy()
    torch.set_num_threads(1)
    policy(np.zeros((8, 2, 180, 320), np.uint8))  # warm-up (kernel choice, allocations)
    _eval(fixed_policy, runs, 1, 1)  # warm-up: imports and every road layer cached here before any fork
    spare = headroom(processes)
    rows = []
    steps, wall = _raw_runs(runs, max_steps)
    rows.append(("simulator only (no rendering, fixed control)", 1, steps, wall))
    for name, pol in (("rendered, fixed control (no network)", fixed_policy),
                      (f"rendered + encoder-sized network ({params / 1e6:.1f} M parameters)", policy)):
        for k in (1, processes):
            steps, wall, _ = _eval(pol, runs, max_steps, k)
            rows.append((name, k, steps, wall))
            print(f"<!-- {name}, {k} process(es): {steps} steps in {wall:.1f} s -->", flush=True)
    print(f"| evaluation of {len(runs)} route runs (<= {max_steps} steps each) | processes | steps | steps/s | "
          "vs one process |")
    print("|---|---|---|---|---|")
    base: dict[str, float] = {}
    for name, k, steps, wall in rows:
        rate = steps / wall
        base.setdefault(name, rate)
        print(f"| {name} | {k} | {steps} | {rate:.1f} | {rate / base[name]:.2f}x |")
    print(f"<!-- bound: {processes} processes on {cores} cores give at most {min(processes, cores)}x the one-process "
          f"rate; at the start of this run {processes} copies of a pure-Python loop ran {spare:.2f}x one copy, "
          f"{headroom(processes):.2f}x at the end; load average {os.getloadavg()[0]:.2f} at the end -->")


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=150, help="steps per scenario of the per-scenario table")
    ap.add_argument("--eval", action="store_true", help="measure whole evaluations instead (see above)")
    ap.add_argument("--eval-steps", type=int, default=100, help="step cap of each route run with --eval")
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                    help="processes of the parallel evaluation with --eval (default: the cores)")
    args = ap.parse_args(argv)
    if args.eval:
        evaluation(args.eval_steps, args.processes)
    else:
        per_scenario(args.steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

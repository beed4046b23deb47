"""``gabril-bench calibrate``: measure this machine's training and evaluation costs for plan estimates.

A plan (``run``, ``run --dry-run``) estimates its compute time from this machine's cached costs, else from
the shipped table for its CPU kind (:mod:`gabril_bench.runner.estimate`). ``calibrate`` measures the costs
the given tasks need at the given budgets (a few BC updates of their frame size at the budget's precision
on one thread; a few hundred Atari steps), again even when cached, and saves them in
``<data root>/costs.json``. A ``run`` that really runs measures what is missing itself (when the machine is
idle); a dry run never measures.
"""

from __future__ import annotations

import argparse
import os

from ..training.budgets import BUDGETS

DEFAULT_TASKS = "MsPacman-normal-v0,driving-mixed-v0"
DEFAULT_BUDGETS = "quick,paper"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="measure this machine's training and evaluation costs for plan estimates",
                       description="Measure what one BC update (at each task's frame size and each budget's "
                                   "precision, one thread) and one Atari evaluation step cost here, and save them "
                                   "in <data root>/costs.json, where run and run --dry-run take their estimates "
                                   "from (else from shipped figures for this CPU kind). Measures again even when "
                                   "cached; takes from seconds to a minute.")
    p.add_argument("--tasks", default=DEFAULT_TASKS,
                   help=f"tasks or suites whose frame sizes to measure (default {DEFAULT_TASKS}: Atari and driving)")
    p.add_argument("--budget", default=DEFAULT_BUDGETS, metavar="NAME[,NAME]",
                   help=f"budgets whose precision and frame size to measure, comma separated (default "
                        f"{DEFAULT_BUDGETS}; known: {', '.join(BUDGETS)})")
    p.add_argument("--device", default=None, help="torch device (default: cuda if present, else cpu)")
    p.add_argument("--data-root", default=None,
                   help="where costs.json is saved: the data root (default: $GABRIL_BENCH_DATA, else the user cache)")
    p.set_defaults(func=calibrate)


def _cells(tasks: str, budgets: list[str]) -> list:
    from ..runner.grid import expand_grid

    cells = []
    for budget in budgets:
        cells += expand_grid(tasks, "bc", [0], budget, with_data_identity=False)
    return cells


def calibrate(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..runner.estimate import Costs, busy_load, cache_file, estimate_plan
    from ..runner.hardware import KIND_WORDS
    from .plan_summary import plan_device

    budgets = [b.strip() for b in str(args.budget).split(",") if b.strip()]
    unknown = [b for b in budgets if b not in BUDGETS]
    if unknown or not budgets:
        raise ConfigError(f"--budget {args.budget!r}: unknown budget {', '.join(unknown) or '(none)'}; "
                          f"choose from {', '.join(BUDGETS)}")
    if args.data_root:
        os.environ["GABRIL_BENCH_DATA"] = str(args.data_root)  # costs.json lives in the data root
    cells = _cells(args.tasks, budgets)
    device = plan_device(args)
    costs = Costs(measure="always")
    load = busy_load()
    print(f"measuring on {device} ({KIND_WORDS.get(costs.kind, costs.kind)}, {os.cpu_count()} CPU cores"
          + (f", load average {load:.1f}" if load is not None else "") + ") ...", flush=True)
    estimate_plan(cells, data_root=args.data_root, device=device, threads=1, costs=costs)
    for what, seconds, shipped in costs.measured:
        print(f"  {what}: {_secs(seconds)} (shipped table: {_secs(shipped)})")
    if not costs.measured:
        print("  nothing to measure for these tasks (a CARLA server's costs are not estimated)")
        return 0
    print(f"saved in {cache_file()}; plans on this machine now estimate from these figures")
    if load is not None:
        print(f"note: measured under load average {load:.1f} on {os.cpu_count()} cores: the figures are "
              "overestimates, and plans say so until a calibration on an idle machine replaces them")
    return 0


def _secs(seconds: float) -> str:
    return f"{seconds * 1000:.2f} ms" if seconds < 0.1 else f"{seconds:.3f} s"


def measure_for_plan(cells: list, *, grid: dict, args, workers: int) -> None:
    """At the start of a run: measure the costs this plan needs that are not cached (when the machine is idle),
    so that the next plans here estimate from this machine; says so in one line."""
    from ..runner.estimate import Costs, cache_file, estimate_plan, format_duration
    from .plan_summary import plan_device

    costs = Costs(measure="missing")
    device = plan_device(args)
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    est = estimate_plan(cells, data_root=grid.get("data_root"), device=device, threads=threads, costs=costs,
                        store_root=grid.get("store"))
    if costs.measured and not getattr(args, "quiet", False):
        print(f"costs measured here for the next plans ({cache_file()}): this plan would take "
              f"{format_duration(est.seconds)} of compute by them", flush=True)

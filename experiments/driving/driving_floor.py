"""Print the trivial-policy floor of the embedded driving backend as a markdown table (kept in docs/driving.md).

    python experiments/driving/driving_floor.py --runs 8 -j 2       # every scenario, seen and unseen, on 2 processes
    python experiments/driving/driving_floor.py --runs 2 --scenarios seen-merge unseen-merge
    python experiments/driving/driving_floor.py --runs 3 --scenarios seen-roundabout --policies expert 'expert replay'
    python experiments/driving/driving_floor.py --runs 8 --sweep --scenarios seen-intersection   # more blind policies

Rows: the expert, blind policies (constant throttle at several levels with zero steer, uniform-random controls,
always-brake, throttle pulses, a fixed-time halt, a random constant steer, the expert's actions replayed open
loop from another seed's run) and, for reference, the expert's own steering with a constant throttle (blind only
longitudinally). Columns: scenario keys; cells: mean driving score over ``--runs`` runs with environment seeds
400, 401, ... (the evaluation seeds). The header holds the command line, the load average and the wall time.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    from gabril_bench_tasks.driving.embedded.floor import (
        EXPERT_MIN,
        FLOOR_MAX,
        KNOWN_VIOLATIONS,
        default_policies,
        floor_table,
        floor_violations,
        sweep_policies,
    )
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS, scenarios

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=8, help="runs per scenario (seeds 400, 401, ...)")
    ap.add_argument("--scenarios", nargs="*", default=None, help="scenario keys, e.g. seen-merge (default: all)")
    ap.add_argument("--policies", nargs="*", default=None,
                    help="policy names (or unique prefixes), e.g. expert 'expert replay' (default: all rows)")
    ap.add_argument("--sweep", action="store_true",
                    help="the wider sweep of blind policies (floor.sweep_policies) instead of the table's rows")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("-j", "--jobs", type=int, default=1,
                    help="processes (this one and forks) sharing the route runs; the table is the same")
    args = ap.parse_args(argv)
    specs = [SCENARIOS[k] for k in args.scenarios] if args.scenarios else \
        list(scenarios("seen")) + list(scenarios("unseen"))
    policies = sweep_policies() if args.sweep else default_policies()
    if args.policies:
        chosen = []
        for want in args.policies:
            hits = [p for p in policies if p.name == want] or [p for p in policies if p.name.startswith(want)]
            if len(hits) != 1:
                ap.error(f"--policies {want!r} matches {len(hits)} rows; rows: {', '.join(p.name for p in policies)}")
            chosen.append(hits[0])
        policies = [p for p in policies if p in chosen]
    load0 = os.getloadavg()
    t0 = time.time()
    table = floor_table(specs, policies, args.runs, progress=args.progress, jobs=args.jobs)
    wall = time.time() - t0
    load1 = os.getloadavg()
    cmd = "python " + " ".join(shlex.quote(a) for a in [os.path.relpath(sys.argv[0])] + (argv or sys.argv[1:]))
    print(f"<!-- {cmd} ; {args.jobs} process(es) on {os.cpu_count()} cores; {args.runs} runs per cell, "
          f"seeds 400-{400 + args.runs - 1}; wall {wall:.0f} s; "
          f"load average {load0[0]:.2f} at start, {load1[0]:.2f} at end -->")
    print("| policy | " + " | ".join(s.key for s in specs) + " | max |")
    print("|---|" + "---|" * (len(specs) + 1))
    for pol in policies:
        means = [float(np.mean(table[pol.name][s.key])) for s in specs]
        worst = min(means) if pol.kind == "expert" else max(means)
        cells = [f"{m:.1f}" for m in means]
        label = pol.name if pol.blind or pol.kind == "expert" else f"*{pol.name}*"
        print(f"| {label} | " + " | ".join(cells) + f" | {'min ' if pol.kind == 'expert' else ''}{worst:.1f} |")
    bad = floor_violations(table, policies)
    new = floor_violations(table, policies, skip=KNOWN_VIOLATIONS)
    print(f"\nFloor (blind <= {FLOOR_MAX:g}, expert >= {EXPERT_MIN:g}): {'holds' if not bad else 'VIOLATED'}"
          + "".join(f"\n- {b}{'' if b in new else ' (known: floor.KNOWN_VIOLATIONS)'}" for b in bad))
    return 0 if not bad else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""What ``gabril-bench run`` is about to do, said before it does it (and the confirmation a big plan needs).

Printed by ``run`` and ``run --dry-run`` before anything runs, first a summary: the plan's size
(``15 tasks x 11 methods x 8 seeds = 1320 cells``), its seeds and budget and where they came from, the data
source of every task (real, with its file, or synthetic), the store, the device and precision, and an
estimated compute time (:mod:`gabril_bench.runner.estimate`: this machine's cached costs, else the shipped
table, and the plan says which). Then a task x method table of cell counts (:mod:`.plan_table`).

A local plan asks for confirmation on a terminal, and refuses without one elsewhere, when it would take
more than :data:`~gabril_bench.runner.estimate.CONFIRM_HOURS` compute-hours here (whatever the machine's
load), trains on synthetic data at the ``paper`` budget, or runs a suite at its ``paper`` budget without
``--budget`` being given; ``--yes`` skips the question.
"""

from __future__ import annotations

import json
import os
import sys
from collections import Counter, defaultdict

from ..errors import ConfigError


def _data_sources(cells: list, data_root: str | None) -> dict[str, str]:
    """task -> 'real (file)' / 'synthetic' / 'human (CARLA dataset)' for the tasks of ``cells``."""
    from .. import registry
    from ..runner.data_request import data_request_for

    out: dict[str, str] = {}
    for cell in cells:
        if cell.task in out:
            continue
        tspec = registry.tasks.get(cell.task)
        try:
            budget = cell.resolved_budget
            ident = tspec.load(budget).data_identity(data_request_for(tspec, budget, data_root))
        except Exception as exc:  # noqa: BLE001 - a task that cannot say is reported as such
            out[cell.task] = f"unknown ({type(exc).__name__})"
            continue
        source = str(ident.get("source", "unknown"))
        out[cell.task] = f"{source} ({ident['file']})" if ident.get("file") else source
    return out


def plan_device(args) -> str:
    """The device the plan's cells train on here: ``--device``, else cuda where torch sees a GPU, else cpu."""
    from ..runner.hardware import default_device_name

    return getattr(args, "device", None) or default_device_name()


def summarise_plan(planned: list, *, grid: dict, args, workers: int, local: bool,
                   costs=None) -> tuple[list[str], list[str]]:
    """The plan's summary lines, and the reasons it needs confirmation (empty: none).

    ``costs``: a :class:`~gabril_bench.runner.estimate.Costs` (default: cached or shipped, never measured).
    """
    from .. import registry
    from ..data.roots import data_root
    from ..runner.estimate import CONFIRM_HOURS, cost_source_phrase, estimate_plan, format_duration
    from ..runner.hardware import precision_here
    from ..training.bf16_fallback import bf16_fallback_text
    from ..training.budgets import describe_budget
    from .plan_table import format_seeds, size_line

    all_cells = [p.cell for p in planned]
    to_run = [p.cell for p in planned if p.action == "run"]
    lines = [size_line(planned, pairs=bool(grid.get("pairs")))]
    if not all_cells:
        return lines, []
    seeds_from = grid.get("seeds_from") or "--seeds"
    lines.append(f"  seeds: {format_seeds([c.seed for c in all_cells])} ({seeds_from})")
    budget_from = grid.get("budget_from") or "--budget"
    budgets = sorted({(c.budget, json.dumps(c.train, sort_keys=True)) for c in all_cells})
    domain = registry.tasks.get(all_cells[0].task).domain
    for name, train in budgets:
        lines.append(f"  budget: {describe_budget(name, json.loads(train) or None, domain)} ({budget_from})")
    sources = _data_sources(all_cells, grid.get("data_root"))
    by_source: dict[str, list[str]] = defaultdict(list)
    for task, source in sources.items():
        by_source[source.split(" ")[0]].append(task)
    root = data_root(grid.get("data_root"))
    for source, tasks in sorted(by_source.items()):
        shown = ", ".join(sorted(tasks)[:4]) + (f" and {len(tasks) - 4} more" if len(tasks) > 4 else "")
        detail = ""
        if source == "real":
            detail = " [" + "; ".join(sorted({sources[t] for t in tasks})[:3]) + "]"
        lines.append(f"  data: {source} for {len(tasks)} task{'s' * (len(tasks) != 1)} ({shown}){detail}")
    if "synthetic" in by_source:
        lines.append(f"        synthetic = the embedded generator, not the paper's human data; real data is looked "
                     f"for under {root} (`gabril-bench data import`, docs/data.md)")
    if grid.get("store"):
        lines.append(f"  store: {grid['store']}")
    device = plan_device(args)
    precisions = sorted({c.resolved_budget.precision for c in all_cells})
    if local:
        precisions = [p if precision_here(device, p) == p else f"{p} (runs fp32 here: no native bf16 kernels)"
                      for p in precisions]
        if any("runs fp32 here" in p for p in precisions):
            _already_said(bf16_fallback_text(str(device).split(":")[0]))
    lines.append(f"  device: {device}, precision {'/'.join(precisions) or '-'}; {os.cpu_count()} CPU cores here; "
                 f"{workers} local worker{'s' * (workers != 1)}" if local else
                 f"  device: {device} (cells run where the executor places them), precision {'/'.join(precisions)}")
    lines += _skips_and_repairs(planned)
    reasons = []
    if to_run:
        from ..runner.estimate import Costs

        costs = costs or Costs()
        threads = max(1, (os.cpu_count() or 1) // max(1, workers))
        est = estimate_plan(to_run, data_root=grid.get("data_root"), device=device, threads=threads, costs=costs,
                            store_root=grid.get("store"))
        wall = (f"wall {format_duration(est.wall_seconds(workers))} on {workers} worker{'s' * (workers != 1)}"
                if local else "wall time depends on the cluster")
        lines.append(f"  estimate: {format_duration(est.seconds)} of compute for {len(to_run)} cell{'s' * (len(to_run) != 1)} ({wall})"
                     + "".join(f"; {note}" for note in est.notes))
        lines.append(f"    from {cost_source_phrase(costs, device)}")
        if est.seconds / 3600 > CONFIRM_HOURS:
            reasons.append(f"it would take about {format_duration(est.seconds)} of compute here")
        synthetic_paper = [c for c in to_run if c.budget == "paper" and sources.get(c.task, "").startswith("synthetic")]
        if synthetic_paper:
            reasons.append(f"{len(synthetic_paper)} cells train on synthetic data at the paper budget (the paper's "
                           "numbers need the real data: `gabril-bench data import`)")
        if grid.get("budget_from", "").startswith("the suite") and grid.get("budget") == "paper":
            reasons.append(f"suite {grid.get('suite')!r} runs at its own budget, paper, by default (pass --budget "
                           "quick for a CPU-sized run, or --budget paper to choose it)")
    if reasons:
        lines.append("  this plan needs confirmation: " + "; ".join(reasons))
    return lines, reasons


def _skips_and_repairs(planned: list) -> list[str]:
    """One line per kind of skipped cell with its reason, and one for cells recomputed after damage."""
    out = []
    skipped = Counter((p.action[5:], p.reason) for p in planned if p.action in ("skip-unavailable", "skip-failed",
                                                                                "skip-running"))
    for (what, reason), n in sorted(skipped.items()):
        out.append(f"  skip {n} cell{'s' * (n != 1)}: {what}" + (f" ({reason})" if reason else ""))
    repairs = Counter(p.state for p in planned if p.action == "run" and p.state in ("damaged", "stale"))
    if repairs:
        out.append("  recompute: " + ", ".join(f"{n} {state}" for state, n in sorted(repairs.items()))
                   + " (-v names them; a damaged file is kept aside as <file>.damaged-<time>)")
    return out


def confirm(reasons: list[str], *, yes: bool, local: bool) -> None:
    """Ask on a terminal, refuse elsewhere, unless ``yes``; remote executors are not asked."""
    if not reasons or yes or not local:
        return
    if sys.stdin is not None and sys.stdin.isatty():
        answer = input("Run it? [y/N] ").strip().lower()
        if answer in ("y", "yes"):
            return
        raise ConfigError("not started (answered no); shrink the grid (--budget quick, fewer seeds) or pass --yes")
    raise ConfigError("not started: " + "; ".join(reasons) + ". Pass --yes to run it anyway, or shrink the grid "
                      "(e.g. --budget quick, fewer seeds or tasks); `--dry-run` shows the plan")


def _already_said(text: str) -> None:
    """Count a note as shown: the plan's precision line says it, so neither this process nor its local
    workers (they inherit the launcher's shown notes) repeat it as a ``note:`` line."""
    from .. import notes

    if notes.installed():
        notes.mark_seen(text)

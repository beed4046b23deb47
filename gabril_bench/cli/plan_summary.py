"""What ``gabril-bench run`` is about to do, said before it does it (and the confirmation a big plan needs).

Printed by ``run`` and ``run --dry-run`` before anything runs: the budget, the data source of every task
(real, with its file, or synthetic), the store, the device and precision, the cells to run and an
estimated compute time from costs measured on this machine (:mod:`gabril_bench.runner.estimate`).

A local plan that trains on synthetic data at the ``paper`` budget, or that would take more than
:data:`~gabril_bench.runner.estimate.CONFIRM_HOURS` compute-hours here, asks for confirmation on a terminal
and refuses without one elsewhere; ``--yes`` skips the question.
"""

from __future__ import annotations

import json
import os
import sys
from collections import defaultdict

from ..errors import ConfigError


def _data_sources(cells: list, data_root: str | None) -> dict[str, str]:
    """task -> 'real (file)' / 'synthetic' / 'human (CARLA dataset)' for the tasks of ``cells``."""
    from .. import registry
    from ..runner.data_request import data_request_for
    from ..training.budgets import resolve_budget

    out: dict[str, str] = {}
    for cell in cells:
        if cell.task in out:
            continue
        tspec = registry.tasks.get(cell.task)
        try:
            budget = resolve_budget(cell.budget, cell.train)
            ident = tspec.load(budget).data_identity(data_request_for(tspec, budget, data_root))
        except Exception as exc:  # noqa: BLE001 - a task that cannot say is reported as such
            out[cell.task] = f"unknown ({type(exc).__name__})"
            continue
        source = str(ident.get("source", "unknown"))
        out[cell.task] = f"{source} ({ident['file']})" if ident.get("file") else source
    return out


def summarise_plan(to_run: list, all_cells: list, *, grid: dict, args, workers: int,
                   local: bool) -> tuple[list[str], list[str]]:
    """The plan's header lines, and the reasons it needs confirmation (empty: none)."""
    from ..data.roots import data_root
    from ..runner.estimate import CONFIRM_HOURS, estimate_plan, format_duration
    from ..training.budgets import describe_budget, resolve_budget
    from ..training.engine import default_device

    lines = []
    budgets = sorted({(c.budget, json.dumps(c.train, sort_keys=True)) for c in all_cells})
    from .. import registry

    domain = registry.tasks.get(all_cells[0].task).domain if all_cells else "atari"
    for name, train in budgets:
        lines.append(f"  budget: {describe_budget(name, json.loads(train) or None, domain)}")
    if grid.get("suite_budget") and grid["suite_budget"] != grid["budget"] and not grid.get("budget_given"):
        lines.append(f"  note: suite {grid['suite']!r} was made for --budget {grid['suite_budget']}; the default "
                     f"budget is {grid['budget']} for every suite and task (pass --budget to choose)")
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
    device = getattr(args, "device", None) or str(default_device())
    precisions = sorted({resolve_budget(c.budget, c.train).precision for c in all_cells})
    if local and "bf16" in precisions:
        import torch

        from ..training.precision import effective_precision

        if effective_precision(torch.device(device), "bf16") != "bf16":
            precisions = [p if p != "bf16" else "bf16 (runs fp32 here: no native bf16 kernels)" for p in precisions]
    lines.append(f"  device: {device}, precision {'/'.join(precisions) or '-'}; {os.cpu_count()} CPU cores here; "
                 f"{workers} local worker{'s' * (workers != 1)}" if local else
                 f"  device: {device} (cells run where the executor places them), precision {'/'.join(precisions)}")
    reasons = []
    if to_run:
        est = estimate_plan(to_run, data_root=grid.get("data_root"), device="cpu" if device == "cpu" else device)
        hours = est.seconds / 3600
        wall = format_duration(est.wall_seconds(workers)) if local else "depends on the cluster"
        lines.append(f"  estimated compute on this machine: {format_duration(est.seconds)} for {len(to_run)} cells "
                     f"(wall {wall}); {'; '.join(est.notes)}")
        if hours > CONFIRM_HOURS and not est.busy:  # a busy machine's figure is an overestimate: not asked on it
            reasons.append(f"it would take about {format_duration(est.seconds)} of compute here")
        synthetic_paper = [c for c in to_run if c.budget == "paper" and sources.get(c.task, "").startswith("synthetic")]
        if synthetic_paper:
            reasons.append(f"{len(synthetic_paper)} cells train on synthetic data at the paper budget (the paper's "
                           "numbers need the real data: `gabril-bench data import`)")
    if reasons:
        lines.append("  this plan needs confirmation: " + "; ".join(reasons))
    return lines, reasons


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

"""Causal-confusion table for driving: each scenario's normal and confounded task side by side.

A driving task ``<base>-confounded-v0`` (frames that show the ego's previous control) pairs with ``<base>-v0``
(the same routes and demonstrations, normal frames). The per-task tables report each on its own; this table puts
every method's driving score on both frame kinds in one row per (scenario, split), with BC's change, so the
comparison the ``driving-confounded`` suite is run for (BC normal vs BC and GABRIL confounded) is read in one
place. Scores are the mean over training seeds of the per-seed mean over route runs, ± the seed std.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..stats.columns import display_name, order_methods
from .driving import driving_summary
from .tables import _render

CONFOUNDED_MARK = "-confounded"


def normal_task_of(task: str) -> str | None:
    """The normal task a confounded driving task pairs with (``None`` for a task that is not confounded)."""
    if CONFOUNDED_MARK not in task:
        return None
    return task.replace(CONFOUNDED_MARK, "", 1)


def confusion_pairs(tasks) -> list[tuple[str, str]]:
    """(normal task, confounded task) pairs that are both present in ``tasks``, sorted by the normal task."""
    present = set(tasks)
    return sorted((normal, t) for t in present if (normal := normal_task_of(t)) in present)


def _cell_text(stats: tuple[float, float, int] | None) -> str:
    if stats is None:
        return "-"
    mean, std, n = stats
    return f"{mean:.1f}" + ("" if np.isnan(std) else f" ± {std:.1f}") + f" ({n})"


def render_confusion_table(df: pd.DataFrame, fmt: str = "markdown") -> str:
    """The side-by-side table of every (normal, confounded) task pair in the driving rows ``df``; an empty
    string when the rows hold no such pair."""
    pairs = confusion_pairs(df["task"].unique())
    if not pairs:
        return ""
    # the per-task driving summary already holds each (split, method column)'s seed mean, std and seed count
    stats: dict[tuple[str, str, str], tuple[float, float, int]] = {}
    for task, block in df[df["task"].isin({t for pair in pairs for t in pair})].groupby("task"):
        for r in driving_summary(block).itertuples():
            stats[(task, r.split, r.method)] = (r.driving_score, r.seed_std, r.seeds)
    methods = order_methods({m for _, _, m in stats})
    present = {(task, m) for task, _, m in stats}
    header = ["Scenario", "Split"]
    kinds = (("normal", 0), ("confounded", 1))
    columns = [(m, kind, i) for kind, i in kinds for m in methods if any((pair[i], m) in present for pair in pairs)]
    header += [f"{display_name(m)}, {kind}" for m, kind, _ in columns]
    has_bc = "bc" in methods
    if has_bc:
        header.append("BC: confounded - normal")
    rows = []
    for pair in pairs:
        splits = sorted(df.loc[df["task"].isin(pair), "variant"].unique())
        for split in splits:
            row = [pair[0].removesuffix("-v0"), split]
            row += [_cell_text(stats.get((pair[i], split, m))) for m, _, i in columns]
            if has_bc:
                normal, confounded = (stats.get((t, split, "bc")) for t in pair)
                row.append(f"{confounded[0] - normal[0]:+.1f}" if normal and confounded else "-")
            rows.append(row)
    if fmt == "latex":
        rows = [[c.replace("±", "$\\pm$") for c in r] for r in rows]
    table = _render(header, rows, fmt, n_score_rows=len(rows))
    if fmt != "markdown":
        return table
    return ("## Driving, causal confusion: normal vs confounded frames\n\n"
            "- each confounded task next to its normal task (same routes and demonstrations; the confounded frames "
            "show the ego's previous control); driving score: mean over seeds ± seed std (seeds)\n\n" + table)

"""Driving report: driving score per method on seen and unseen routes, like the paper's CARLA figure.

Per (split, method): mean driving score over training seeds of the per-seed mean over route runs, the
seed standard deviation, mean route completion, infractions per route run by type, and the
improvement over BC in percent ``100 * (DS(M) - DS(BC)) / DS(BC)``. Each table's header says which scoring rule
the route runs were scored by (``extra["scoring"]``: the official runner's, or Bench2Drive's).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Collection

import numpy as np
import pandas as pd

from ..stats.columns import display_name, method_columns, order_methods
from .tables import _render, marker


def _infraction_counts(extra_json: str) -> Counter:
    extra = json.loads(extra_json) if isinstance(extra_json, str) and extra_json else {}
    counts: Counter = Counter()
    for key, value in (extra.get("infractions") or {}).items():
        if isinstance(value, (list, tuple)):
            counts[key] += len(value)
        elif isinstance(value, (int, float)) and value:
            counts[key] += int(value) if float(value).is_integer() else 1
    return counts


SCORING_TEXT = {
    "official": "official runner (Leaderboard 2.0 statistics manager, min-speed penalty applied)",
    "bench2drive": "Bench2Drive (min-speed penalty dropped)",
}


def scoring_note(df: pd.DataFrame) -> str:
    """Which scoring rule the rows' route runs used, in words (several are listed; rows without one are counted)."""
    rules = [json.loads(e).get("scoring") if isinstance(e, str) and e else None for e in df["extra"]]
    known = sorted({r for r in rules if r})
    parts = [SCORING_TEXT.get(r, r) for r in known]
    missing = sum(r is None for r in rules)
    if missing:
        parts.append(f"not recorded for {missing} route run{'s' if missing != 1 else ''}")
    return "; ".join(parts) if parts else "not recorded"


def driving_summary(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (split, method column) with score statistics and infraction rates."""
    df = df.assign(column=method_columns(df))
    df = df.assign(route_completion=df["extra"].map(
        lambda e: float(json.loads(e).get("route_completion", np.nan)) if e else np.nan))
    rows = []
    for (split, column), block in df.groupby(["variant", "column"]):
        per_seed = block.groupby("train_seed")["score"].mean()
        inf = Counter()
        for e in block["extra"]:
            inf.update(_infraction_counts(e))
        runs = len(block)
        rows.append({
            "split": split, "method": column, "driving_score": per_seed.mean(),
            "seed_std": per_seed.std(ddof=1) if len(per_seed) > 1 else np.nan,
            "seeds": len(per_seed), "runs_per_seed": int(block.groupby("train_seed").size().min()),
            "route_completion": block["route_completion"].mean(),
            **{f"inf/{k}": v / runs for k, v in sorted(inf.items())},
        })
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    bc = out[out["method"] == "bc"].set_index("split")["driving_score"]
    out["vs_bc_pct"] = [
        100 * (r.driving_score - bc[r.split]) / bc[r.split] if r.split in bc.index and bc[r.split] else np.nan
        for r in out.itertuples()
    ]
    return out.fillna({c: 0.0 for c in out.columns if c.startswith("inf/")})


def render_driving_report(df: pd.DataFrame, fmt: str = "markdown", marked: Collection[tuple[str, str]] = (),
                          title: str | None = None) -> str:
    """Per split, the driving-score table of one task's rows; ``marked`` (split, method column) entries get the
    degenerate marker; ``title`` (the task id, when a report holds several tasks) goes into each header."""
    if title is None and "task" in df.columns and df["task"].nunique() > 1:  # one table set per task, never a blend
        return "\n".join(render_driving_report(block, fmt, marked, title=str(task))
                         for task, block in df.groupby("task", sort=True))
    summary = driving_summary(df)
    if summary.empty:
        return "(no driving results)\n"
    inf_cols = [c for c in summary.columns if c.startswith("inf/")]
    sources = ", ".join(sorted(df["data_source"].unique()))
    parts = []
    for split in sorted(summary["split"].unique()):
        block = summary[summary["split"] == split].set_index("method")
        cols = order_methods(block.index)
        header = ["Method", "Driving score", "Seed std", "vs BC", "Route completion",
                  *[c[4:] + "/run" for c in inf_cols]]
        rows = []
        for col in cols:
            r = block.loc[col]
            mark = marker(fmt) if (split, col) in marked else ""
            rows.append([display_name(col), f"{r.driving_score:.1f}{mark}", "-" if np.isnan(r.seed_std) else f"{r.seed_std:.1f}",
                         "-" if np.isnan(r.vs_bc_pct) else f"{r.vs_bc_pct:+.1f}%", f"{r.route_completion:.1f}",
                         *[f"{r[c]:.2f}" for c in inf_cols]])
        table = _render(header, rows, fmt, n_score_rows=len(rows))
        seeds = sorted(set(block["seeds"].astype(int)))
        runs = sorted(set(block["runs_per_seed"].astype(int)))
        head = (f"## Driving, {split} routes" + (f": {title}" if title else "") + f"\n\n- data: {sources}"
                + ("  ** SYNTHETIC demonstrations **" if "synthetic" in sources else "")
                + f"\n- seeds per method: {seeds}; route runs per seed: {runs}; checkpoint: final epoch; "
                  "driving score = route completion x infraction penalty (Leaderboard 2.0)"
                + f"\n- scoring: {scoring_note(df[df['variant'] == split])}\n\n")
        parts.append(head + table if fmt == "markdown" else table)
    return "\n".join(parts)

"""Which tasks are scaling-study tasks (the paper's Fig. 5), and at which x value.

A scaling task carries ``options["scaling"] = {"kind": "gaze_fraction" | "episodes", "value": x}`` (see
``gabril_bench_tasks.atari.scaling_tasks``). Tasks from other plugins that are not registered here are
recognised by their id pattern (``...-gaze0.4-v0``, ``...-ep8-v0``).
"""

from __future__ import annotations

import re

KIND_LABELS = {"gaze_fraction": "fraction of frames with gaze", "episodes": "gaze-included training episodes"}
_ID_PATTERNS = (("gaze_fraction", re.compile(r"-gaze([0-9.]+)-v\d+$")), ("episodes", re.compile(r"-ep(\d+)-v\d+$")))


def scaling_info(task: str) -> tuple[str, float] | None:
    """``(kind, value)`` for a scaling task id, else None."""
    from .. import registry

    try:
        opts = registry.tasks.get(task).options
    except Exception:
        opts = None
    if opts is not None:
        sc = opts.get("scaling")
        if isinstance(sc, dict) and "kind" in sc:
            return str(sc["kind"]), float(sc["value"])
        return None
    for kind, pattern in _ID_PATTERNS:
        m = pattern.search(task)
        if m:
            return kind, float(m.group(1))
    return None


def split_scaling(df):
    """(main rows, scaling rows with columns ``scaling_kind`` and ``scaling_value``)."""
    if df.empty or "task" not in df.columns:
        return df, df.iloc[0:0]
    info = {t: scaling_info(t) for t in df["task"].unique()}
    is_scaling = df["task"].map(lambda t: info[t] is not None)
    scaling = df[is_scaling].copy()
    if not scaling.empty:
        scaling["scaling_kind"] = scaling["task"].map(lambda t: info[t][0])
        scaling["scaling_value"] = scaling["task"].map(lambda t: info[t][1])
    return df[~is_scaling], scaling


def scaling_seed_scores(scaling):
    """Per-seed scores of scaling rows: (kind, variant, game, value, column, train_seed) -> score."""
    from .columns import method_columns

    df = scaling.assign(column=method_columns(scaling))
    return (df.groupby(["scaling_kind", "variant", "game", "scaling_value", "column", "train_seed"], as_index=False)
              .agg(score=("score", "mean"), episodes=("score", "size")))


def scaling_summary(scaling):
    """Mean, seed standard deviation and seed count per (kind, variant, game, value, column)."""
    seeds = scaling_seed_scores(scaling)
    return (seeds.groupby(["scaling_kind", "variant", "game", "scaling_value", "column"], as_index=False)
                 .agg(mean=("score", "mean"), std=("score", "std"), seeds=("train_seed", "nunique"),
                      episodes=("episodes", "min")))


def render_scaling(scaling, fmt: str = "markdown") -> str:
    """One table per study: x values as rows, methods as columns, ``mean ± seed sd (n seeds)``."""
    import math

    from .columns import display_name, order_methods

    summary = scaling_summary(scaling)
    out = []
    if fmt == "csv":
        return summary.to_csv(index=False)
    for (kind, variant, game), block in summary.groupby(["scaling_kind", "variant", "game"]):
        methods = order_methods(block["column"])
        header = [KIND_LABELS.get(kind, kind), *[display_name(m) for m in methods]]
        rows = []
        for value, vblock in block.groupby("scaling_value"):
            cells = []
            for m in methods:
                r = vblock[vblock["column"] == m]
                if r.empty:
                    cells.append("-")
                    continue
                r = r.iloc[0]
                sd = "" if math.isnan(r["std"]) else f" ± {r['std']:.1f}"
                cells.append(f"{r['mean']:.1f}{sd} ({int(r['seeds'])})")
            label = f"{value:.1f}" if kind == "gaze_fraction" else f"{int(value)}"
            rows.append([label, *cells])
        title = f"Scaling: {game} ({variant}) vs {KIND_LABELS.get(kind, kind)}"
        note = ("score = mean over seeds of per-seed episode means ± standard deviation over seeds (number of "
                "seeds); checkpoint: final epoch")
        if fmt == "latex":
            lines = [f"% {title}", f"% {note}", "\\begin{tabular}{l" + "c" * len(methods) + "}", "\\toprule",
                     " & ".join(header) + " \\\\", "\\midrule"]
            lines += [" & ".join(c.replace("±", "$\\pm$") for c in r) + " \\\\" for r in rows]
            lines += ["\\bottomrule", "\\end{tabular}"]
            out.append("\n".join(lines) + "\n")
        else:
            md = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + [":-:"] * len(methods)) + "|"]
            md += ["| " + " | ".join(r) + " |" for r in rows]
            out.append(f"## {title}\n\n- {note}\n\n" + "\n".join(md) + "\n")
    return "\n".join(out)

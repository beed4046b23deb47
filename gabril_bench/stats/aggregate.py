"""From per-episode rows to aggregate statistics over tasks (``gabril-bench report --stats``).

Steps:

1. per-seed scores: the mean over a training seed's evaluation episodes (the unit of replication);
2. normalisation per task (a task = one (variant, game) of a domain):

   * ``bc``: ``score / Score(BC)``, Score(BC) the task's mean over BC's seeds (1 = BC's level). Tasks where
     Score(BC) <= 0 have no BC-normalised score and are left out (listed under the table);
   * ``human``: ``(score - random) / (human - random)`` with the reference scores of
     :mod:`gabril_bench.stats.reference` (Atari only; 0 = random, 1 = human);

3. per method: mean, median, IQM and optimality gap (gamma = 1) with stratified bootstrap intervals over
   seeds within tasks, and the probability of improvement over BC (raw per-seed scores; the statistic is
   invariant to the per-task normalisation), on the tasks both the method and BC have.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import bootstrap as bs
from .reference import REFERENCE_SCORES, SOURCE

NORMALISATIONS = ("bc", "human")
STAT_NAMES = {"mean": "Mean", "median": "Median", "iqm": "IQM", "optimality_gap": "Optimality gap"}


def seed_scores(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (domain, variant, game, column, train_seed) with the mean ``score`` of its episodes.

    ``column`` is the method label as in the report (parameters appended when a method has several
    settings)."""
    from .columns import method_columns, refuse_merged_tasks

    if df.empty:
        return pd.DataFrame(columns=["domain", "variant", "game", "column", "train_seed", "score", "episodes"])
    df = df.assign(column=method_columns(df))
    refuse_merged_tasks(df)
    if "domain" not in df.columns:
        df = df.assign(domain="atari")
    return (df.groupby(["domain", "variant", "game", "column", "train_seed"], as_index=False)
              .agg(score=("score", "mean"), episodes=("score", "size")))


def normalise(seeds: pd.DataFrame, how: str, baseline: str = "bc") -> tuple[pd.DataFrame, list[str]]:
    """Add a ``norm`` column; returns (rows with a finite ``norm``, notes on left-out tasks)."""
    notes: list[str] = []
    out = seeds.copy()
    if how == "bc":
        base = (out[out["column"] == baseline].groupby(["domain", "variant", "game"])["score"].mean()
                .rename("base"))
        out = out.join(base, on=["domain", "variant", "game"])
        bad = base[~(base > 0)]
        for (_, variant, game), value in bad.items():
            notes.append(f"{variant}/{game}: Score(BC) = {value:g}, no BC-normalised score")
        first = out.groupby(["domain", "variant", "game"])["base"].first()
        missing = [f"{v}/{g}" for (_, v, g), b in first.items() if pd.isna(b)]
        if missing:
            notes.append(f"no BC results for {', '.join(missing)}")
        out["norm"] = out["score"] / out["base"].where(out["base"] > 0)
        out = out.drop(columns="base")
    elif how == "human":
        ref = out["game"].map(REFERENCE_SCORES)
        missing = sorted(set(out.loc[ref.isna(), "game"]))
        if missing:
            notes.append(f"no random/human reference scores for {', '.join(missing)}")
        rnd = ref.map(lambda r: r[0] if isinstance(r, tuple) else np.nan)
        hum = ref.map(lambda r: r[1] if isinstance(r, tuple) else np.nan)
        out["norm"] = (out["score"] - rnd) / (hum - rnd)
    elif how == "raw":
        out["norm"] = out["score"]
    else:
        raise ValueError(f"unknown normalisation {how!r}; use one of {NORMALISATIONS} or 'raw'")
    return out[np.isfinite(out["norm"])], notes


def task_arrays(rows: pd.DataFrame, column: str, tasks: list[tuple], value: str = "norm") -> list[np.ndarray]:
    block = rows[rows["column"] == column]
    groups = {k: g[value].to_numpy(float) for k, g in block.groupby(["domain", "variant", "game"])}
    return [groups[t] for t in tasks]


@dataclass
class MethodStats:
    method: str
    tasks: int
    seeds: list[int]  # distinct seed counts per task
    stats: dict[str, bs.Interval]
    poi: bs.Interval | None  # P(method > BC)


@dataclass
class AggregateTable:
    """Aggregates of one normalisation over one set of tasks (one domain/variant block)."""

    title: str
    normalisation: str
    rows: list[MethodStats]
    tasks: list[tuple]
    reps: int
    seed: int
    ci: float
    notes: list[str] = field(default_factory=list)
    checkpoint: str = "checkpoint: final epoch"  # which evaluated checkpoints the scores come from

    def header_lines(self) -> list[str]:
        seeds = sorted({n for r in self.rows for n in r.seeds})
        norm = {"bc": "score / Score(BC) per task (1 = BC)",
                "human": f"(score - random) / (human - random) per game (0 = random, 1 = human; {SOURCE})",
                "raw": "raw scores"}[self.normalisation]
        return [
            f"normalisation: {norm}",
            f"tasks: {len(self.tasks)} ({', '.join(g for _, _, g in self.tasks)}); training seeds per task: "
            f"{seeds}; unit of replication: training seed (evaluation episodes averaged within a seed first)",
            self.checkpoint,
            f"intervals: {100 * self.ci:.0f}% percentile stratified bootstrap over seeds within tasks, "
            f"{self.reps} resamples, numpy default_rng seed {self.seed}",
            "IQM = 25% trimmed mean over all runs; optimality gap at gamma = 1; P(>BC) = probability of "
            "improvement over BC (Mann-Whitney per task, averaged over tasks)",
        ]


def aggregate_block(seeds: pd.DataFrame, *, normalisation: str = "bc", baseline: str = "bc",
                    reps: int = bs.DEFAULT_REPS, seed: int = bs.DEFAULT_SEED, ci: float = bs.DEFAULT_CI,
                    title: str = "") -> AggregateTable:
    """Aggregate one block of per-seed scores (one domain and variant)."""
    from .columns import order_methods

    rows_norm, notes = normalise(seeds, normalisation, baseline)
    table_rows: list[MethodStats] = []
    base_tasks = set(map(tuple, seeds.loc[seeds["column"] == baseline, ["domain", "variant", "game"]]
                         .drop_duplicates().to_numpy()))
    all_tasks: set[tuple] = set()
    for column in order_methods(seeds["column"]):
        mrows = rows_norm[rows_norm["column"] == column]
        tasks = sorted(set(map(tuple, mrows[["domain", "variant", "game"]].drop_duplicates().to_numpy())))
        if normalisation == "bc":
            tasks = [t for t in tasks if t in base_tasks]
        if not tasks:
            continue
        all_tasks.update(tasks)
        arrays = task_arrays(mrows, column, tasks)
        stats = bs.interval_estimates(arrays, reps=reps, seed=seed, ci=ci)
        poi = None
        if column != baseline:
            poi_tasks = sorted(set(map(tuple, seeds.loc[seeds["column"] == column, ["domain", "variant", "game"]]
                                       .drop_duplicates().to_numpy())) & base_tasks)
            if poi_tasks:
                x = task_arrays(seeds, column, poi_tasks, value="score")
                y = task_arrays(seeds, baseline, poi_tasks, value="score")
                poi = bs.probability_of_improvement_interval(x, y, reps=reps, seed=seed, ci=ci)
        counts = sorted({len(a) for a in arrays})
        table_rows.append(MethodStats(column, len(tasks), counts, stats, poi))
    return AggregateTable(title, normalisation, table_rows, sorted(all_tasks), reps, seed, ci, notes)


def aggregate_tables(df: pd.DataFrame, *, normalisations: tuple[str, ...] = NORMALISATIONS, baseline: str = "bc",
                     reps: int = bs.DEFAULT_REPS, seed: int = bs.DEFAULT_SEED, ci: float = bs.DEFAULT_CI
                     ) -> list[AggregateTable]:
    """One table per (domain, variant) and normalisation (``human`` only where reference scores exist)."""
    seeds = seed_scores(df)
    out = []
    for (domain, variant), block in seeds.groupby(["domain", "variant"]):
        for how in normalisations:
            if how == "human" and not block["game"].isin(list(REFERENCE_SCORES)).any():
                continue
            if how == "bc" and baseline not in set(block["column"]):
                continue
            title = f"{domain.capitalize() if domain != 'atari' else 'Atari'}, {variant} variant: " \
                    f"{'BC' if how == 'bc' else 'human'}-normalised"
            out.append(aggregate_block(block, normalisation=how, baseline=baseline, reps=reps, seed=seed, ci=ci,
                                       title=title))
    return out


def render_table(table: AggregateTable, fmt: str = "markdown") -> str:
    """The aggregate table as markdown (default) or CSV."""
    from .columns import display_name

    stat_keys = list(STAT_NAMES)
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["table", "method", "tasks", "seeds", *[f"{k}{s}" for k in stat_keys for s in ("", "_lo", "_hi")],
                    "poi", "poi_lo", "poi_hi"])
        for r in table.rows:
            vals = [v for k in stat_keys for v in (r.stats[k].point, r.stats[k].low, r.stats[k].high)]
            poi = [r.poi.point, r.poi.low, r.poi.high] if r.poi else ["", "", ""]
            w.writerow([table.title, r.method, r.tasks, "/".join(map(str, r.seeds)), *vals, *poi])
        return buf.getvalue()
    if not table.rows:
        notes = "".join(f"- left out: {n}\n" for n in table.notes)
        return f"### {table.title}\n\n(no task has a {table.normalisation}-normalised score)\n\n{notes}"
    pct = table.normalisation in ("bc", "human")
    header = ["Method", "Tasks", "Seeds", *[STAT_NAMES[k] for k in stat_keys], "P(>BC)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + [":-:"] * (len(header) - 1)) + "|"]
    for r in table.rows:
        cells = [display_name(r.method), str(r.tasks), "/".join(map(str, r.seeds))]
        cells += [r.stats[k].fmt(pct=pct) for k in stat_keys]
        cells.append(r.poi.fmt(digits=2) if r.poi else "-")
        lines.append("| " + " | ".join(cells) + " |")
    head = "\n".join(f"- {h}" for h in table.header_lines())
    notes = ("\n\n" + "\n".join(f"- left out: {n}" for n in table.notes)) if table.notes else ""
    return f"### {table.title}\n\n{head}\n\n" + "\n".join(lines) + "\n" + notes + ("\n" if notes else "")


def render_stats(df: pd.DataFrame, *, fmt: str = "markdown", reps: int = bs.DEFAULT_REPS,
                 seed: int = bs.DEFAULT_SEED, ci: float = bs.DEFAULT_CI,
                 normalisations: tuple[str, ...] = NORMALISATIONS, checkpoint: str | None = None) -> str:
    """The aggregate tables of ``df`` as text; ``checkpoint`` replaces the line saying which evaluated
    checkpoints the rows come from (default: the final one)."""
    tables = aggregate_tables(df, normalisations=normalisations, reps=reps, seed=seed, ci=ci)
    if checkpoint:
        for table in tables:
            table.checkpoint = checkpoint
    if not tables:
        return "(no aggregate statistics: they need BC results or games with reference scores)\n"
    return "\n".join(render_table(t, fmt) for t in tables)

"""The paper's tables from per-episode rows: per-game scores and Advantage over BC (ABC).

* Score(M, G): mean over training seeds of the per-seed mean over evaluation episodes. (With equal
  episode counts per seed this is the paper's mean over all seeds x episodes.)
* ABC(M, G) = (Score(M, G) - Score(BC, G)) / Score(BC, G), a ratio of game-level means (paper; docs/fidelity.md#abc-and-the-tables).
* Mean ABC and median ABC across games.

Columns are ordered as in the paper: BC; architecture-based; regularisation-based; dropout-based
(:mod:`gabril_bench.stats.columns` names and orders them).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..stats.columns import display_name, method_columns, order_methods, refuse_merged_tasks


@dataclass
class ScoreTable:
    """Per (variant, game) x method: mean score, seed spread and counts."""

    mean: pd.DataFrame  # index (variant, game), columns method labels
    seed_std: pd.DataFrame
    seeds: pd.DataFrame  # number of training seeds
    episodes: pd.DataFrame  # evaluation episodes per seed (min over seeds)
    sources: list[str] = field(default_factory=list)
    budgets: list[str] = field(default_factory=list)


def per_seed_scores(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (variant, game, method column, training seed): mean over its episodes."""
    df = df.assign(column=method_columns(df))
    refuse_merged_tasks(df)
    return (df.groupby(["variant", "game", "column", "train_seed"], as_index=False)
              .agg(score=("score", "mean"), episodes=("score", "size")))


def score_table(df: pd.DataFrame) -> ScoreTable:
    if df.empty:
        raise ConfigError("the store has no finished cells to report on; run `gabril-bench run` first")
    seeds = per_seed_scores(df)
    g = seeds.groupby(["variant", "game", "column"])
    columns = order_methods(seeds["column"])
    pivot = lambda s: s.unstack("column").reindex(columns=columns)  # noqa: E731
    return ScoreTable(
        mean=pivot(g["score"].mean()), seed_std=pivot(g["score"].std(ddof=1)),
        seeds=pivot(g["train_seed"].nunique()), episodes=pivot(g["episodes"].min()),
        sources=sorted(df["data_source"].unique()), budgets=sorted(df["budget"].unique()),
    )


def abc_table(scores: ScoreTable, baseline: str = "bc") -> pd.DataFrame:
    """ABC per (variant, game) x method relative to ``baseline``."""
    if baseline not in scores.mean.columns:
        raise ConfigError(f"ABC needs the {baseline!r} column; add --methods {baseline} to the grid")
    base = scores.mean[baseline]
    abc = scores.mean.sub(base, axis=0).div(base.where(base != 0), axis=0)
    return abc


def abc_summary(abc: pd.DataFrame) -> pd.DataFrame:
    """Mean and median ABC across games, per variant."""
    rows = []
    for variant, block in abc.groupby(level="variant"):
        rows.append(pd.Series(block.mean(skipna=True), name=(variant, "Mean ABC")))
        rows.append(pd.Series(block.median(skipna=True), name=(variant, "Median ABC")))
    return pd.DataFrame(rows)


def completeness_problems(scores: ScoreTable) -> list[str]:
    """Why an aggregate would be unfair: missing games for a method, or unequal seed/episode counts.

    Aggregates are per variant, so a method missing from a whole variant (the quickstart runs GABRIL on the
    confounded variant only) is not a gap: it is simply not in that variant's table. A method with some but
    not all of a variant's games is."""
    problems = []
    for _variant, block in scores.mean.groupby(level="variant", sort=False):
        missing = block.isna()
        for col in block.columns:
            if missing[col].all():
                continue
            games = [f"{v}/{g}" for (v, g) in block.index[missing[col]]]
            if games:
                problems.append(f"{col}: no results for {', '.join(games)}")
    seed_counts = set(scores.seeds.stack().dropna().astype(int).tolist())
    if len(seed_counts) > 1:
        problems.append(f"unequal numbers of seeds per cell: {sorted(seed_counts)}")
    ep_counts = set(scores.episodes.stack().dropna().astype(int).tolist())
    if len(ep_counts) > 1:
        problems.append(f"unequal numbers of evaluation episodes per seed: {sorted(ep_counts)}")
    return problems


def load_paper_tables() -> dict:
    import yaml

    text = resources.files("gabril_bench.report").joinpath("reference/paper_tables.yaml").read_text()
    return yaml.safe_load(text)


def paper_scores(variant: str) -> pd.DataFrame:
    tables = load_paper_tables()["tables"]
    if variant not in tables:
        return pd.DataFrame()
    return pd.DataFrame(tables[variant]["scores"]).T


def paper_abc(variant: str) -> pd.DataFrame:
    tables = load_paper_tables()["tables"]
    if variant not in tables:
        return pd.DataFrame()
    return pd.DataFrame(tables[variant]["abc"]).T.rename(index={"mean": "Mean ABC", "median": "Median ABC"})


# ------------------------------------------------------------------ rendering
def _fmt(value: float, pct: bool = False) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    return f"{100 * value:.1f}%" if pct else f"{value:.1f}"


#: Marks a flagged (degenerate) score in the tables (gabril_bench.report.degenerate); explained in a footnote.
MARKER = "†"


def marker(fmt: str) -> str:
    """The degenerate-result marker in an output format."""
    return "$^\\dagger$" if fmt == "latex" else MARKER


def render_variant(scores: ScoreTable, abc: pd.DataFrame | None, variant: str, fmt: str = "markdown",
                   compare_paper: bool = False, marked: Collection[tuple[str, str]] = ()) -> str:
    """One table like the paper's: games as rows, methods as columns, ABC rows at the bottom.

    ``marked`` holds (game, method column) entries whose score gets the degenerate-result marker."""
    mean = scores.mean.xs(variant, level="variant")
    mean = mean.loc[:, mean.notna().any()]  # methods not run on this variant get no (empty) column
    rows: list[list[str]] = []
    paper = paper_scores(variant) if compare_paper else pd.DataFrame()
    for game, row in mean.iterrows():
        cells = []
        for col in mean.columns:
            cell = _fmt(row[col])
            if (game, col) in marked:
                cell += marker(fmt)
            base = col.split("[")[0]
            if compare_paper and game in paper.index and base in paper.columns:
                cell += f" ({paper.loc[game, base]:g})"
            cells.append(cell)
        rows.append([str(game), *cells])
    if abc is not None:
        summary = abc_summary(abc.xs(variant, level="variant", drop_level=False))
        ref = paper_abc(variant) if compare_paper else pd.DataFrame()
        for (_, name), srow in summary.iterrows():
            cells = []
            for col in mean.columns:
                cell = _fmt(srow.get(col), pct=True)
                base = col.split("[")[0]
                if compare_paper and name in ref.index and base in ref.columns:
                    cell += f" ({100 * ref.loc[name, base]:.1f}%)"
                cells.append(cell)
            rows.append([name, *cells])
    header = ["Environment", *[display_name(c) for c in mean.columns]]
    return _render(header, rows, fmt, n_score_rows=len(mean))


def _render(header: list[str], rows: list[list[str]], fmt: str, n_score_rows: int) -> str:
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        w.writerows(rows)
        return buf.getvalue()
    if fmt == "latex":
        lines = ["\\begin{tabular}{l" + "c" * (len(header) - 1) + "}", "\\toprule",
                 " & ".join(header) + " \\\\", "\\midrule"]
        for i, r in enumerate(rows):
            if i == n_score_rows:
                lines.append("\\midrule")
            lines.append(" & ".join(c.replace("%", "\\%") for c in r) + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}"]
        return "\n".join(lines) + "\n"
    if fmt != "markdown":
        raise ConfigError(f"unknown format {fmt!r}; use markdown, csv or latex")
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + [":-:"] * (len(header) - 1)) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"

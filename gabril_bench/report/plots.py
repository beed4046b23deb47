"""Figures from per-episode rows (``gabril-bench report STORE --plots DIR``), each as PNG and PDF.

* ``scores_<variant>``: per-game score bars per method, with 95% bootstrap intervals over training seeds;
* ``aggregate_<variant>_<norm>``: mean / median / IQM / optimality gap with stratified bootstrap intervals
  (BC- and human-normalised), in the style of rliable's interval plots;
* ``profile_<variant>_<norm>``: performance profiles (fraction of runs above tau) with bootstrap bands;
* ``scaling_<kind>_<game>_<variant>``: the Fig. 5 curves: score vs gaze fraction / number of episodes,
  mean over seeds with a band of +-1 standard deviation over seeds (the paper divides its sd by 5);
* ``driving``: driving-score bars per method for seen and unseen routes (driving rows: score = driving
  score, variant = split).

The unit of replication is the training seed everywhere (episodes are averaged within a seed first);
the checkpoint is the final epoch. matplotlib runs on its Agg backend (no display needed).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..stats import bootstrap as bs


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)
    paths = []
    for ext in ("png", "pdf"):
        path = out_dir / f"{stem}.{ext}"
        fig.savefig(path, dpi=130, bbox_inches="tight")
        paths.append(path)
    _plt().close(fig)
    return paths


def _labels(columns) -> list[str]:
    from ..stats.columns import display_name

    return [display_name(c) for c in columns]


def _colors(n: int):
    plt = _plt()
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


def _mean_ci(values: np.ndarray, reps: int, seed: int) -> tuple[float, float, float]:
    """Mean over seeds with a 95% percentile bootstrap interval (a point when there is one seed)."""
    values = np.asarray(values, float)
    if values.size < 2:
        m = float(values.mean()) if values.size else float("nan")
        return m, m, m
    iv = bs.bootstrap_statistic([values], lambda t: float(t[0].mean()), reps=reps, seed=seed)
    return iv.point, iv.low, iv.high


# ------------------------------------------------------------------------------------ per game
def plot_game_scores(df: pd.DataFrame, out_dir: str | Path, *, reps: int = 1000, seed: int = 0) -> list[Path]:
    from ..stats.aggregate import seed_scores
    from ..stats.columns import order_methods

    plt = _plt()
    out_dir = Path(out_dir)
    seeds = seed_scores(df[df["domain"] != "driving"]) if "domain" in df else seed_scores(df)
    written: list[Path] = []
    for (domain, variant), block in seeds.groupby(["domain", "variant"]):
        games = sorted(block["game"].unique())
        methods = order_methods(block["column"])
        width = 0.8 / max(len(methods), 1)
        fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(games) * max(1, len(methods)) ** 0.5 + 2), 4))
        for i, (m, color) in enumerate(zip(methods, _colors(len(methods)))):
            means, lo, hi = [], [], []
            for g in games:
                vals = block[(block["game"] == g) & (block["column"] == m)]["score"].to_numpy()
                pm, pl, ph = _mean_ci(vals, reps, seed) if vals.size else (np.nan, np.nan, np.nan)
                means.append(pm)
                lo.append(pm - pl)
                hi.append(ph - pm)
            x = np.arange(len(games)) + (i - (len(methods) - 1) / 2) * width
            ax.bar(x, means, width, yerr=[lo, hi], capsize=2, color=color, label=_labels([m])[0])
        ax.set_xticks(np.arange(len(games)))
        ax.set_xticklabels(games, rotation=30, ha="right")
        ax.set_ylabel("score (mean over seeds)")
        n_seeds = sorted(int(v) for v in block.groupby(["game", "column"])["train_seed"].nunique().unique())
        ax.set_title(f"{domain}, {variant}: per-game scores (95% bootstrap CI over seeds; seeds {n_seeds})",
                     fontsize=9)
        ax.legend(fontsize=7, ncol=min(4, len(methods)))
        written += _save(fig, out_dir, f"scores_{domain}_{variant}")
    return written


# ------------------------------------------------------------------------------------ aggregates
def plot_aggregates(df: pd.DataFrame, out_dir: str | Path, *, reps: int = 2000, seed: int = 0) -> list[Path]:
    from ..stats.aggregate import STAT_NAMES, aggregate_tables

    plt = _plt()
    out_dir = Path(out_dir)
    main = df[df["domain"] != "driving"] if "domain" in df else df
    written: list[Path] = []
    for table in aggregate_tables(main, reps=reps, seed=seed):
        if not table.rows:
            continue
        keys = list(STAT_NAMES)
        fig, axes = plt.subplots(1, len(keys) + 1, figsize=(3.1 * (len(keys) + 1), 0.45 * len(table.rows) + 1.6),
                                 sharey=True)
        names = _labels([r.method for r in table.rows])
        colors = _colors(len(table.rows))
        y = np.arange(len(table.rows))
        for ax, key in zip(axes, keys + ["poi"]):
            for j, r in enumerate(table.rows):
                iv = r.stats[key] if key != "poi" else r.poi
                if iv is None:
                    continue
                ax.plot([iv.low, iv.high], [j, j], lw=6, color=colors[j], alpha=0.6, solid_capstyle="butt")
                ax.plot([iv.point], [j], "|", color="k", ms=12)
            ax.set_title(STAT_NAMES.get(key, "P(X > BC)"), fontsize=9)
            if key == "poi":
                ax.axvline(0.5, ls="--", color="gray", lw=0.8)
            elif table.normalisation == "bc":
                ax.axvline(1.0 if key != "optimality_gap" else 0.0, ls=":", color="gray", lw=0.8)
            ax.grid(axis="x", alpha=0.3)
        axes[0].set_yticks(y)
        axes[0].set_yticklabels(names)
        seeds = sorted({int(n) for r in table.rows for n in r.seeds})
        fig.suptitle(f"{table.title} ({len(table.tasks)} tasks, seeds {seeds}; "
                     f"{100 * table.ci:.0f}% stratified bootstrap CI, {table.reps} reps)", fontsize=9)
        fig.tight_layout()
        stem = f"aggregate_{table.title.split(':')[0].replace(', ', '_').replace(' variant', '')}_{table.normalisation}"
        written += _save(fig, out_dir, stem.lower())
    return written


def plot_performance_profiles(df: pd.DataFrame, out_dir: str | Path, *, reps: int = 1000, seed: int = 0,
                              taus: np.ndarray | None = None) -> list[Path]:
    from ..stats.aggregate import normalise, seed_scores, task_arrays
    from ..stats.columns import order_methods

    plt = _plt()
    out_dir = Path(out_dir)
    main = df[df["domain"] != "driving"] if "domain" in df else df
    seeds = seed_scores(main)
    written: list[Path] = []
    for (domain, variant), block in seeds.groupby(["domain", "variant"]):
        for how in ("bc", "human"):
            if how == "bc" and "bc" not in set(block["column"]):
                continue
            rows, _ = normalise(block, how)
            if rows.empty:
                continue
            grid = taus if taus is not None else np.linspace(min(0.0, rows["norm"].min()),
                                                             max(2.0 if how == "bc" else 1.0, rows["norm"].max()),
                                                             81)
            fig, ax = plt.subplots(figsize=(5.5, 3.6))
            methods = order_methods(rows["column"])
            for m, color in zip(methods, _colors(len(methods))):
                mrows = rows[rows["column"] == m]
                tasks = sorted(set(map(tuple, mrows[["domain", "variant", "game"]].drop_duplicates().to_numpy())))
                arrays = task_arrays(mrows, m, tasks)
                prof, lo, hi = bs.performance_profile_interval(arrays, grid, reps=reps, seed=seed)
                ax.plot(grid, prof, color=color, label=_labels([m])[0])
                ax.fill_between(grid, lo, hi, color=color, alpha=0.2)
            ax.set_xlabel("BC-normalised score tau" if how == "bc" else "human-normalised score tau")
            ax.set_ylabel("fraction of runs with score > tau")
            ax.set_title(f"{domain}, {variant}: performance profile (95% bootstrap band)", fontsize=9)
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
            written += _save(fig, out_dir, f"profile_{domain}_{variant}_{how}")
    return written


# ------------------------------------------------------------------------------------ scaling
def plot_scaling(df: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    from ..stats.columns import order_methods
    from ..stats.scaling import KIND_LABELS, scaling_summary, split_scaling

    plt = _plt()
    out_dir = Path(out_dir)
    _, scaling = split_scaling(df)
    if scaling.empty:
        return []
    summary = scaling_summary(scaling)
    written: list[Path] = []
    for (kind, variant, game), block in summary.groupby(["scaling_kind", "variant", "game"]):
        fig, ax = plt.subplots(figsize=(4.8, 3.4))
        methods = order_methods(block["column"])
        for m, color in zip(methods, _colors(len(methods))):
            b = block[block["column"] == m].sort_values("scaling_value")
            x, y, sd = b["scaling_value"].to_numpy(), b["mean"].to_numpy(), b["std"].fillna(0).to_numpy()
            ax.plot(x, y, "o-", color=color, label=_labels([m])[0])
            ax.fill_between(x, y - sd, y + sd, color=color, alpha=0.2)
        if kind == "episodes":
            ax.set_xscale("log", base=2)
        ax.set_xlabel(KIND_LABELS.get(kind, kind))
        ax.set_ylabel("score (mean over seeds)")
        seeds = sorted(int(v) for v in block["seeds"].unique())
        ax.set_title(f"{game} ({variant}); band: +-1 sd over seeds (seeds {seeds})", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        written += _save(fig, out_dir, f"scaling_{kind}_{game}_{variant}")
    return written


# ------------------------------------------------------------------------------------ driving
def plot_driving(df: pd.DataFrame, out_dir: str | Path, *, reps: int = 1000, seed: int = 0) -> list[Path]:
    """Driving-score bars per method, seen vs unseen routes (``variant`` holds the split)."""
    from ..stats.aggregate import seed_scores
    from ..stats.columns import order_methods

    if "domain" not in df or not (df["domain"] == "driving").any():
        return []
    plt = _plt()
    seeds = seed_scores(df[df["domain"] == "driving"])
    # one driving score per (split, method, seed): the mean over the split's routes/scenarios
    per = seeds.groupby(["variant", "column", "train_seed"], as_index=False)["score"].mean()
    splits = sorted(per["variant"].unique(), key=lambda s: (s != "seen", s))
    methods = order_methods(per["column"])
    width = 0.8 / max(len(splits), 1)
    fig, ax = plt.subplots(figsize=(max(5, 0.8 * len(methods) + 2), 3.6))
    for i, (split, color) in enumerate(zip(splits, _colors(len(splits)))):
        means, lo, hi = [], [], []
        for m in methods:
            vals = per[(per["variant"] == split) & (per["column"] == m)]["score"].to_numpy()
            pm, pl, ph = _mean_ci(vals, reps, seed) if vals.size else (np.nan, np.nan, np.nan)
            means.append(pm)
            lo.append(pm - pl)
            hi.append(ph - pm)
        x = np.arange(len(methods)) + (i - (len(splits) - 1) / 2) * width
        ax.bar(x, means, width, yerr=[lo, hi], capsize=2, color=color, label=f"{split} routes")
    ax.set_xticks(np.arange(len(methods)))
    ax.set_xticklabels(_labels(methods), rotation=30, ha="right")
    ax.set_ylabel("driving score (%)")
    n_seeds = sorted(int(v) for v in per.groupby(["variant", "column"])["train_seed"].nunique().unique())
    ax.set_title(f"Driving score, seen vs unseen routes (95% bootstrap CI over seeds; seeds {n_seeds})",
                 fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, Path(out_dir), "driving")


def write_all_plots(df: pd.DataFrame, out_dir: str | Path, *, reps: int = 2000, seed: int = 0) -> list[Path]:
    """Every figure the rows allow; returns the written files."""
    from ..errors import ConfigError
    from ..stats.scaling import split_scaling

    if df.empty:
        raise ConfigError("no finished cells to plot; run `gabril-bench run` first")
    main, _ = split_scaling(df)
    written: list[Path] = []
    if not main.empty and (main.get("domain", pd.Series(["atari"])) != "driving").any():
        written += plot_game_scores(main, out_dir, reps=min(reps, 1000), seed=seed)
        written += plot_aggregates(main, out_dir, reps=reps, seed=seed)
        written += plot_performance_profiles(main, out_dir, reps=min(reps, 1000), seed=seed)
    written += plot_scaling(df, out_dir)
    written += plot_driving(main, out_dir, reps=min(reps, 1000), seed=seed)
    return written

"""Is the benchmark in the paper's regime? ``gabril-bench report STORE --metrics regime``.

The paper's confounded BC keeps 0.36-0.99 of normal BC's score (Tables I-II) and never falls to random
play: the confounder weakens BC, it does not collapse it. Whether a budget and data set reproduce that is
read from **BC alone**, so that no method under study tunes the benchmark it is measured on: the cells of
other methods are left out (and counted).

Per Atari game (a task's setting: ``Seaquest``, or ``Seaquest-ep8`` for a scaling task), budget, BC
label and evaluated epoch (the intermediate checkpoints of ``--eval-every`` or the budget's ``eval_every``,
and the final one):

* normal and confounded BC: mean ± sd over training seeds of each seed's mean episode score;
* their ratio beside the paper's (``reference/paper_tables.yaml``) and uniform-random play under the
  cells' protocol (measured once and cached in the store, as the score report does);
* confounded BC's held-out accuracy beside the copy ceiling (``val_copy_acc``: predicting each action by
  the expert's previous one, what the digit gives away), both at that epoch from ``train_log.csv``;
* the degenerate flags of the checkpoint's cells (:mod:`gabril_bench.stats.degenerate`);
* the seeds per method a 20 % difference between two methods would need at this spread
  (:func:`gabril_bench.stats.sizing.seeds_for_sd`);
* the ratio's 90 % interval from a stratified bootstrap over training seeds (each variant's seeds
  resampled on their own; episodes are never resampled, as everywhere in the statistics), and where it
  lies against the paper's band: ``inside``, ``outside`` or ``overlaps`` (the seeds do not settle whether
  the game is in the regime); ``-`` below 2 seeds a variant;
* **in regime**: the ratio within :data:`RATIO_TOLERANCE` of the paper's, both variants above random play,
  no flag, and confounded BC's held-out accuracy more than :data:`PINNED_MARGIN` below the copy ceiling
  (``?`` when the ceiling or random play is unknown and everything else holds). A cell trained before the
  ceiling was logged gets it from its data, rebuilt here (when the data is at hand).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ConfigError

#: The paper's per-game ratio within this distance counts as its regime.
RATIO_TOLERANCE = 0.15
#: Confounded BC's held-out accuracy counts as pinned at the copy ceiling within this distance of it.
PINNED_MARGIN = 0.02
#: Coverage of the ratio's bootstrap interval.
RATIO_CI = 0.90
#: The method the regime is read from.
REFERENCE_METHOD = "bc"
VARIANTS = ("normal", "confounded")


def paper_ratios() -> dict[str, float]:
    """BC confounded / BC normal per game, from the paper's Tables I and II."""
    from .tables import load_paper_tables

    tables = load_paper_tables()["tables"]
    normal, confounded = tables["normal"]["scores"], tables["confounded"]["scores"]
    return {g: confounded[g]["bc"] / normal[g]["bc"] for g in normal if g in confounded and normal[g].get("bc")}


def _training_log(cell_dir: Path) -> pd.DataFrame:
    path = Path(cell_dir) / "train_log.csv"
    if not path.is_file():
        return pd.DataFrame()
    try:
        return pd.read_csv(path)
    except (OSError, ValueError, pd.errors.EmptyDataError):
        return pd.DataFrame()


def _copy_ceiling_from_data(spec: dict[str, Any]) -> float:
    """The held-out copy ceiling of a cell rebuilt from its data (NaN when its data cannot be loaded here)."""
    from ..errors import GabrilBenchError
    from ..runner.cell_context import resolve_cell
    from ..training.validation import copy_accuracy

    try:
        data = resolve_cell(spec).training_data()
    except (GabrilBenchError, OSError, ValueError, KeyError):
        return math.nan
    return copy_accuracy(data, data.val_idx)


def _checkpoint_rows(store, key: str, spec: dict[str, Any], done: bool) -> pd.DataFrame:
    """Every evaluated checkpoint of a cell, with ``epoch``: its intermediate ones, and the final one if done."""
    from ..runner.data_request import cell_budget
    from ..runner.intermediate import read_intermediate

    inter = read_intermediate(store.cell_dir(key))
    parts = []
    if done:
        final = store.read_episodes(key).copy()
        final["epoch"] = cell_budget(spec).epochs
        parts.append(final)
        if len(inter):
            inter = inter[inter["epoch"] != final["epoch"].iloc[0]]
    if len(inter):
        parts.append(inter)
    if not parts:
        return pd.DataFrame()
    rows = pd.concat(parts, ignore_index=True)
    rows["cell"] = key
    return rows


def regime_rows(store, *, include_unfinished: bool = False) -> pd.DataFrame:
    """Every evaluated episode of the store's BC cells on Atari normal/confounded tasks, at every checkpoint,
    with ``variant``, ``setting``, ``label``, ``val_acc`` and ``val_copy_acc`` at that epoch.

    ``include_unfinished`` adds the checkpoints that cells not yet done have evaluated so far.
    ``attrs["other_methods"]`` counts the cells left out because another method made them.
    """
    from ..stats.columns import method_columns

    done = set(store.iter_done())
    keys = sorted(done) + ([k for k in store.keys() if k not in done] if include_unfinished else [])
    parts, other = [], 0
    for key in keys:
        try:
            spec = store.read_spec(key)
        except (OSError, ValueError):
            continue
        options = spec.get("task_options") or {}
        if options.get("variant") not in VARIANTS or spec.get("domain", "atari") != "atari":
            continue
        if spec.get("method") != REFERENCE_METHOD:
            other += 1
            continue
        rows = _checkpoint_rows(store, key, spec, done=key in done)
        if rows.empty:
            continue
        log = _training_log(store.cell_dir(key))
        for column in ("val_acc", "val_copy_acc"):
            by_epoch = dict(zip(log["epoch"], log[column])) if column in log.columns and "epoch" in log.columns else {}
            rows[column] = [float(by_epoch.get(int(e), math.nan)) for e in rows["epoch"]]
        variant = str(options["variant"])
        if variant == "confounded" and not np.isfinite(rows["val_copy_acc"].to_numpy(dtype=float)).any():
            rows["val_copy_acc"] = _copy_ceiling_from_data(spec)  # a cell trained before the ceiling was logged
        rows["variant"] = variant
        rows["setting"] = str(spec["task"]).replace(f"-{variant}", "").rsplit("-v", 1)[0]
        rows["game"] = str(options.get("game", rows["setting"].iloc[0]))
        rows["budget_name"] = str(spec.get("budget", ""))
        rows["params_hash"] = spec.get("params_hash", "")
        rows["params"] = json.dumps(spec.get("params") or {}, sort_keys=True)
        rows["train"] = json.dumps(spec["train"], sort_keys=True) if spec.get("train") else ""
        rows["method"] = spec["method"]
        rows["domain"] = "atari"
        parts.append(rows)
    if not parts:
        out = pd.DataFrame()
    else:
        out = pd.concat(parts, ignore_index=True)
        out["label"] = [str(label) for label in method_columns(out)]
    out.attrs["other_methods"] = other
    return out


def regime_table(rows: pd.DataFrame, random: dict[str, tuple[float, int]] | None = None) -> pd.DataFrame:
    """One row per (setting, budget, BC label, epoch) that has both variants' cells: the module docstring's columns."""
    from ..stats.degenerate import flag_cells
    from ..stats.sizing import seeds_for_sd

    paper = paper_ratios()
    random = random or {}
    table = []
    for (setting, budget, label, epoch), block in rows.groupby(["setting", "budget_name", "label", "epoch"]):
        if set(block["variant"]) != set(VARIANTS):
            continue
        game = str(block["game"].iloc[0])
        entry: dict[str, Any] = {"setting": setting, "game": game, "budget": budget, "method": label,
                                 "epoch": epoch if isinstance(epoch, str) else int(epoch)}
        runs = []
        for variant in VARIANTS:
            part = block[block["variant"] == variant]
            per_seed = part.groupby("train_seed")["score"].mean()
            runs.append(per_seed.to_numpy(float))
            mean = float(per_seed.mean())
            sd = float(per_seed.std(ddof=1)) if len(per_seed) > 1 else math.nan
            entry[f"{variant}_mean"], entry[f"{variant}_sd"] = mean, sd
            entry[f"{variant}_seeds"] = int(len(per_seed))
            entry[f"{variant}_flags"] = sorted({f for flags in flag_cells(part).values() for f in flags})
            per_cell = part.groupby("cell")[["val_acc", "val_copy_acc"]].first()
            entry[f"{variant}_val_acc"] = float(per_cell["val_acc"].mean())
            entry[f"{variant}_copy_acc"] = float(per_cell["val_copy_acc"].mean())
            needed = seeds_for_sd(mean, sd) if math.isfinite(sd) else None
            entry[f"{variant}_seeds_for_20pct"] = math.nan if needed is None else float(needed)
        entry["random"] = float(random.get(game, (math.nan, 0))[0])
        entry["ratio"] = entry["confounded_mean"] / entry["normal_mean"] if entry["normal_mean"] > 0 else math.nan
        entry["paper_ratio"] = float(paper.get(game, math.nan))
        entry["ratio_low"], entry["ratio_high"] = ratio_interval(runs)
        entry["band"] = _band(entry)
        entry["in_regime"] = _verdict(entry)
        table.append(entry)
    return pd.DataFrame(table)


def ratio_interval(runs: list[np.ndarray], ci: float = RATIO_CI) -> tuple[float, float]:
    """Bootstrap interval of confounded / normal from per-seed means ``[normal runs, confounded runs]``
    (each variant's seeds resampled on their own); NaNs below 2 seeds a variant or at a zero normal mean."""
    from ..stats.bootstrap import bootstrap_statistic

    if min(len(r) for r in runs) < 2 or not runs[0].mean() > 0:
        return math.nan, math.nan

    def ratio(tasks: list[np.ndarray]) -> float:
        base = tasks[0].mean()
        return float(tasks[1].mean() / base) if base > 0 else math.inf

    interval = bootstrap_statistic(runs, ratio, ci=ci)
    return interval.low, interval.high


def _band(entry: dict[str, Any]) -> str:
    """Where the ratio's interval lies against the paper's band: inside, outside, overlaps (- unknown)."""
    low, high, paper = entry["ratio_low"], entry["ratio_high"], entry["paper_ratio"]
    if not (math.isfinite(low) and math.isfinite(paper)):
        return "-"
    lo, hi = paper - RATIO_TOLERANCE, paper + RATIO_TOLERANCE
    if lo <= low and high <= hi:
        return "inside"
    return "outside" if high < lo or low > hi else "overlaps"


def _verdict(entry: dict[str, Any]) -> str:
    """``yes``, ``no`` or ``?`` (every condition that can be judged holds, but random play or the copy ceiling
    is unknown)."""
    rnd, ceiling, acc = entry["random"], entry["confounded_copy_acc"], entry["confounded_val_acc"]
    known = math.isfinite(rnd) and math.isfinite(ceiling) and math.isfinite(acc)
    holds = (abs(entry["ratio"] - entry["paper_ratio"]) <= RATIO_TOLERANCE
             and not entry["normal_flags"] and not entry["confounded_flags"]
             and (not math.isfinite(rnd) or (entry["confounded_mean"] > rnd and entry["normal_mean"] > rnd))
             and not (math.isfinite(ceiling) and math.isfinite(acc) and acc >= ceiling - PINNED_MARGIN))
    return "no" if not holds else ("yes" if known else "?")


def _ci_text(low: float, high: float, band: str) -> str:
    return f"[{low:.2f}, {high:.2f}] ({band})" if math.isfinite(low) and math.isfinite(high) else "-"


def _num(value: float, digits: int = 1) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"


def render_regime(store, *, fmt: str = "markdown", include_unfinished: bool = False,
                  with_random: bool = True, checkpoints: str = "final") -> str:
    """The regime report of a store (markdown, CSV or JSON). ``checkpoints="last:K"`` adds, per game, a row
    over each cell's last K checkpoints (:func:`gabril_bench.report.checkpoints.late_regime_rows`) after
    the per-checkpoint rows."""
    from .checkpoints import late_regime_rows, parse_checkpoints

    choice = parse_checkpoints(checkpoints)
    if fmt not in ("markdown", "csv", "json", "latex"):
        raise ConfigError(f"unknown format {fmt!r}; use markdown, csv, latex or json")
    rows = regime_rows(store, include_unfinished=include_unfinished)
    other = rows.attrs.get("other_methods", 0)
    if rows.empty:
        raise ConfigError(f"store {store.root} has no BC cells of an Atari normal or confounded task"
                          + (" done" if not include_unfinished else "") + "; the regime is read from BC on both "
                          "variants, e.g. `gabril-bench run --tasks MsPacman-normal-v0,MsPacman-confounded-v0 "
                          f"--methods bc --budget paper-cpu --store {store.root}`"
                          + ("" if include_unfinished else " (--allow-incomplete reads cells still running)"))
    random: dict[str, tuple[float, int]] = {}
    if with_random:
        from .random_reference import random_scores

        random = random_scores(Path(store.root), rows.drop_duplicates(["cell", "episode"]))
    table = regime_table(rows, random)
    if not choice.final_only and not table.empty:
        late = regime_table(late_regime_rows(rows, choice), random)
        table = pd.concat([table, late], ignore_index=True).sort_values(
            ["setting", "budget", "method"], kind="stable", ignore_index=True)
    if table.empty:
        raise ConfigError(f"store {store.root} has BC cells on only one variant of each game; the regime "
                          "compares BC on the normal and the confounded variant of the same game: run both")
    if fmt == "json":
        return json.dumps(json.loads(table.to_json(orient="records")), indent=1)
    if fmt == "csv":
        flat = table.assign(normal_flags=table["normal_flags"].map(";".join),
                            confounded_flags=table["confounded_flags"].map(";".join))
        return flat.to_csv(index=False)
    return _markdown(table, other, with_random, latex=fmt == "latex")


def _markdown(table: pd.DataFrame, other: int, with_random: bool, latex: bool) -> str:
    from ..stats.columns import display_name
    from .tables import _render

    pm = "$\\pm$" if latex else "±"
    header = ["Game", "Budget", "BC", "epoch", "BC normal", "BC confounded", "ratio", "ratio 90 % CI (band)",
              "paper", "random",
              "conf. held-out acc / copy ceiling", "flags", "seeds for 20 % (normal / conf.)", "in regime"]
    body = []
    for r in table.itertuples():
        flags = ", ".join([f"normal: {f}" for f in r.normal_flags] + [f"conf.: {f}" for f in r.confounded_flags])
        body.append([str(r.setting), str(r.budget), display_name(str(r.method)), str(r.epoch),
                     f"{_num(r.normal_mean)} {pm} {_num(r.normal_sd)} ({r.normal_seeds})",
                     f"{_num(r.confounded_mean)} {pm} {_num(r.confounded_sd)} ({r.confounded_seeds})",
                     _num(r.ratio, 2), _ci_text(r.ratio_low, r.ratio_high, r.band), _num(r.paper_ratio, 2),
                     _num(r.random),
                     f"{_num(r.confounded_val_acc, 3)} / {_num(r.confounded_copy_acc, 3)}", flags or "-",
                     f"{_num(r.normal_seeds_for_20pct, 0)} / {_num(r.confounded_seeds_for_20pct, 0)}",
                     str(r.in_regime)])
    fmt = "latex" if latex else "markdown"
    text = _render(header, body, fmt, n_score_rows=len(body))
    if latex:
        return text
    notes = [
        "BC only: the regime is a property of the benchmark (data, budget), read without any method under study"
        + (f"; {other} cells of other methods left out" if other else ""),
        "mean ± sd over training seeds of each seed's mean episode score (seeds in brackets), at each "
        "evaluated epoch (the budget's or --eval-every's checkpoints, and the final one)",
        "paper: BC confounded / BC normal in the paper (Tables I-II); random: uniform-random play under the "
        "cells' protocol" + ("" if with_random else " (not measured: --no-random)"),
        "copy ceiling: held-out accuracy of predicting each action by the expert's previous one (what the "
        "digit gives away); - for cells trained before it was logged",
        "seeds for 20 %: training seeds per method for a 20 % difference of this mean to be two standard "
        "errors at this spread",
        f"ratio CI: {int(100 * RATIO_CI)} % stratified bootstrap interval over training seeds (episodes not "
        f"resampled), against the paper's ratio ± {RATIO_TOLERANCE}: inside, outside or overlaps (the seeds do "
        "not settle it); - below 2 seeds a variant",
        f"in regime: ratio within {RATIO_TOLERANCE} of the paper's, both variants above random play, no "
        f"degenerate flag, confounded held-out accuracy more than {PINNED_MARGIN} below the copy ceiling "
        "(?: all else holds, the ceiling or random play is unknown)",
    ]
    return "## The paper's regime (BC normal against BC confounded)\n\n" + text.rstrip() + "\n\n" + "\n".join(
        f"- {n}" for n in notes) + "\n"

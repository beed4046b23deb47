"""``gabril-bench report [STORE]``: per-game scores and ABC (markdown, CSV, LaTeX), optionally beside the paper's;
``--metrics validation``: the held-out validation table instead; ``--metrics regime``: whether BC's
confounded/normal ratio is the paper's (:mod:`gabril_bench.report.regime`); ``--metrics without-digit`` /
``digit-attention``: what the confounded cells' policies do without the digit, and where they look."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .argtypes import nonnegative_int, positive_int
from .store_arg import add_store_argument, existing_store


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="the paper's tables (scores, ABC) from a result store")
    add_store_argument(p)
    p.add_argument("--format", choices=["markdown", "csv", "latex"], default="markdown")
    p.add_argument("--json", action="store_true",
                   help="print JSON instead: per cell and per task x method the score, counts and degenerate flags")
    p.add_argument("--out", default=None, help="also write report.md, .csv, .tex and .json files into this folder")
    p.add_argument("--no-random", action="store_true",
                   help="do not measure uniform-random play under the cells' protocol (cached in the store)")
    p.add_argument("--compare-paper", action="store_true", help="show the paper's published numbers in parentheses")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="aggregate even if methods miss games or seed counts differ (marked in the header)")
    p.add_argument("--stats", action="store_true",
                   help="also print aggregate statistics: mean, median, IQM, optimality gap (BC- and "
                        "human-normalised) with stratified bootstrap intervals, and P(improvement over BC)")
    p.add_argument("--bootstrap-reps", type=positive_int, default=2000, help="bootstrap resamples for --stats (2000)")
    p.add_argument("--bootstrap-seed", type=nonnegative_int, default=0, help="bootstrap generator seed for --stats (0)")
    p.add_argument("--metrics", choices=["scores", "validation", "regime", "without-digit", "digit-attention"],
                   default="scores",
                   help="scores: the paper's score/ABC tables (default); validation: per task x method, the "
                        "final held-out accuracy, cross-entropy, majority baseline and gaze alignment; "
                        "regime: BC normal against BC confounded per game and checkpoint, beside the paper's "
                        "ratio and random play (is the benchmark in the paper's regime?); "
                        "without-digit: the confounded cells' policies evaluated in the normal env (no digit); "
                        "digit-attention: their attention share inside --region and correlation with gaze")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="without-digit: evaluation episodes per seed (default: each cell's own)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="without-digit: agent-step cap per episode (default: each cell's own)")
    p.add_argument("--frames", type=positive_int, default=64,
                   help="digit-attention: demonstration frames per cell (64)")
    p.add_argument("--region", default=None, metavar="ROW0:ROW1,COL0:COL1",
                   help="digit-attention: half-open pixel ranges of the 84x84 frame (default: the box the "
                        "confounder draws its digits in, with a margin; the report names it)")
    p.add_argument("--games", default=None, metavar="G1,G2",
                   help="without-digit, digit-attention: only these games (default: every confounded game)")
    p.add_argument("--checkpoints", default="final", metavar="final|last:K",
                   help="scores: which evaluated checkpoints a cell's score comes from: final (the paper's, "
                        "default) or last:K, the mean over each cell's last K checkpoints (cells trained with "
                        "--eval-every or a budget's eval_every); regime: also a row per game over the last K")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write figures (PNG and PDF) into DIR: per-game scores, aggregate intervals, "
                        "performance profiles, scaling curves, driving scores")
    p.set_defaults(func=run)


def seed_and_chance_lines(store, block, variant: str, with_random: bool) -> str:
    """Markdown lines under a variant's table: every seed's mean per (game, method), and random play.

    The table shows means over seeds; a difference is only a claim when it exceeds the seed spread, and a
    score only means something against chance, so both are printed next to it.
    """
    from ..stats.columns import method_columns

    here = block[block["variant"] == variant]
    here = here.assign(column=method_columns(here))
    per_seed = here.groupby(["game", "column", "train_seed"])["score"].mean()
    chance = {}
    if with_random:
        try:
            from ..report.random_reference import random_scores

            chance = random_scores(store.root, here)
        except Exception as exc:  # the report stands without it
            print(f"(no random-play reference: {type(exc).__name__}: {exc})", file=sys.stderr)
    lines = []
    for game in sorted(here["game"].unique()):
        parts = []
        for column, seeds in per_seed.loc[game].groupby(level=0):
            values = seeds.to_numpy()
            sd = f", sd {values.std(ddof=1):.1f}" if len(values) > 1 else ""
            parts.append(f"{column} " + ", ".join(f"{v:.1f}" for v in values) + sd)
        if game in chance:
            parts.append(f"uniform-random play {chance[game][0]:.1f} ({chance[game][1]} episodes, same "
                         "protocol and evaluation seeds)")
        lines.append(f"- {game}: per-seed means: " + "; ".join(parts))
    return "\n\n" + "\n".join(lines) + "\n" if lines else ""


def budget_line(block, store=None) -> str:
    """The budgets of a report block with what they mean (epochs, batch, schedule, precision). With ``store``,
    the precision each cell actually trained at (``precision_used`` in its status) replaces the budget's where
    they differ: a bf16 budget trains fp32 on CPUs without native bf16 kernels (training/precision.py)."""
    import json

    import pandas as pd

    from ..training.budgets import describe_budget

    train = block["train"] if "train" in block else pd.Series([""] * len(block), index=block.index)
    train = train.fillna("").astype(str)
    combos = sorted({(b, t) for b, t in zip(block["budget"], train)})
    domain = str(block["domain"].iloc[0]) if "domain" in block and len(block) else "atari"
    parts = []
    for b, t in combos:
        text = describe_budget(b, json.loads(t) if t else None, domain)
        if store is not None and "cell" in block:
            cells = block.loc[(block["budget"] == b) & (train == t), "cell"].unique()
            text += _precision_used_note(store, cells, text)
        parts.append(text)
    return "; ".join(parts)


def _precision_used_note(store, cells, described: str) -> str:
    """`` -- trained fp32 in 3 of 3 cells (no native bf16 kernels)`` when cells ran another precision than the
    budget says, else ""."""
    used: dict[str, int] = {}
    for key in cells:
        try:
            value = store.read_status(str(key)).get("precision_used")
        except Exception:  # a status that cannot be read is reported by `status`; here it only lacks the note
            value = None
        if value:
            used[value] = used.get(value, 0) + 1
    requested = "bf16" if "bf16 autocast" in described else "fp32"
    other = {p: n for p, n in used.items() if p != requested}
    if not other:
        return ""
    counts = ", ".join(f"trained {p} in {n} of {len(cells)} cells" for p, n in sorted(other.items()))
    why = " (no native bf16 kernels on that CPU)" if requested == "bf16" else ""
    return f" -- {counts}{why}"


def build_report(store, *, fmt: str = "markdown", compare_paper: bool = False, allow_incomplete: bool = False,
                 keys: set[str] | None = None, stats: bool = False, bootstrap_reps: int = 2000,
                 bootstrap_seed: int = 0, random_reference: bool = True, checkpoints: str = "final") -> str:
    """The report text for all done cells (or only ``keys``); ``fmt`` markdown, csv, latex or json.

    Markdown Atari tables are followed by each seed's mean and, with ``random_reference``, uniform-random
    play measured under the cells' own protocol (:mod:`gabril_bench.report.random_reference`, cached).

    Scaling-study tasks (Fig. 5, e.g. ``DemonAttack-confounded-gaze0.4-v0``) get their own section and are
    kept out of the per-game tables and aggregates. ``stats`` appends the aggregate statistics.
    ``checkpoints`` (``final`` or ``last:K``, :mod:`gabril_bench.report.checkpoints`) picks the evaluated
    checkpoints each cell's score averages. Stale cells
    (made under an older budget definition) are left out, and the text says how many; degenerate results
    are marked in the tables and listed under them."""
    import json

    from ..errors import ConfigError
    from ..report.checkpoints import parse_checkpoints
    from ..report.degenerate import entry_flags, footnote
    from ..report.settings import gaze_settings_line
    from ..report.tables import abc_table, completeness_problems, render_variant, score_table
    from ..runner.intermediate import checkpoint_note
    from ..stats.scaling import split_scaling

    if fmt == "json":
        return json.dumps(build_report_data(store, keys=keys, checkpoints=checkpoints), indent=2, sort_keys=True,
                          default=str) + "\n"
    choice = parse_checkpoints(checkpoints)
    df, _, left_out, epochs_used = _report_rows(store, keys, choice)
    df, scaling = split_scaling(df)
    sections = []
    if left_out and fmt == "markdown":
        sections.append(f"> {left_out}\n")
    elif left_out and fmt == "latex":
        sections.append(f"% {left_out}\n")
    for domain, block in df.groupby("domain"):
        if domain == "driving":
            try:
                from ..report.driving import render_driving_report
                from ..report.driving_confusion import render_confusion_table
            except ImportError:
                sections.append("(driving report not available in this build)\n")
                continue
            settings = gaze_settings_line(block)
            if settings and fmt in ("markdown", "latex"):
                sections.append(("> " if fmt == "markdown" else "% ") + f"driving {settings}\n")
            # one table set per task: a confounded and a normal highway (or two scenarios) are different
            # benchmarks, and averaging them into one "seen routes" row would hide the comparison
            for task, task_block in block.groupby("task", sort=True):
                flagged = entry_flags(task_block)
                sections.append(render_driving_report(task_block, fmt=fmt, marked={(v, c) for v, _, c in flagged},
                                                      title=str(task) if block["task"].nunique() > 1 else None)
                                + footnote(flagged, fmt))
                if stats:  # BC-normalised driving scores per split (no human reference for driving)
                    sections.append(render_stats_section(task_block, fmt=fmt, reps=bootstrap_reps,
                                                         seed=bootstrap_seed, problems=[]))
            confusion = render_confusion_table(block, fmt=fmt)
            if confusion:  # a confounded task and its normal task both in the store: side by side
                sections.append(confusion)
            continue
        flagged = entry_flags(block)
        scores = score_table(block)
        problems = completeness_problems(scores)
        if problems and not allow_incomplete:
            raise ConfigError("incomplete aggregate: " + "; ".join(problems)
                              + ". Finish the grid, or pass --allow-incomplete.")
        abc = abc_table(scores) if "bc" in scores.mean.columns else None
        seeds = sorted(set(scores.seeds.stack().dropna().astype(int)))
        # episodes per seed at each checkpoint: with last:K a seed's rows span K checkpoints
        episodes = sorted(set(scores.episodes.stack().dropna().astype(int) // choice.last))
        checkpoint_text = (checkpoint_note(store, block["cell"].unique()) if choice.final_only
                           else choice.describe(epochs_used))
        head = [f"data: {', '.join(scores.sources)}"
                + ("  ** SYNTHETIC demonstrations, not the paper's human data **" if "synthetic" in scores.sources
                   else ""),
                f"budget: {budget_line(block, store)}; seeds per cell: {seeds}; evaluation episodes per seed: "
                f"{episodes}; {checkpoint_text}; score = mean over seeds of "
                "per-seed episode means",
                "ABC = (Score(M) - Score(BC)) / Score(BC) per game; Mean/Median across games"
                + ("; paper values in parentheses" if compare_paper else "")]
        settings = gaze_settings_line(block)
        if settings:
            head.append(settings)
        if problems:
            head.append("INCOMPLETE: " + "; ".join(problems))
        for variant in scores.mean.index.get_level_values("variant").unique():
            title = f"Atari, {variant} variant"
            here = {k: v for k, v in flagged.items() if k[0] == variant}
            table = render_variant(scores, abc, variant, fmt=fmt, compare_paper=compare_paper,
                                   marked={(g, c) for _, g, c in here}) + footnote(here, fmt)
            if fmt == "markdown":
                table += seed_and_chance_lines(store, block, variant, random_reference)
                sections.append(f"## {title}\n\n" + "\n".join(f"- {h}" for h in head) + "\n\n" + table)
            elif fmt == "latex":
                sections.append(f"% {title}\n" + "".join(f"% {h}\n" for h in head) + table)
            else:
                sections.append(table)
        if stats:
            sections.append(render_stats_section(block, fmt=fmt, reps=bootstrap_reps, seed=bootstrap_seed,
                                                 problems=problems,
                                                 checkpoint=None if choice.final_only else checkpoint_text))
    if not scaling.empty:
        from ..stats.scaling import render_scaling

        sections.append(render_scaling(scaling, fmt=fmt))
    return "\n".join(sections)


def stale_note(store, keys: set[str] | None = None) -> tuple[int, str]:
    """(number of stale cells a report leaves out, a one-line note saying so, or "")."""
    from .status import stale_lines

    stale = store.stale_cells()
    if keys is not None:
        stale = {k: r for k, r in stale.items() if k in keys}
    if not stale:
        return 0, ""
    counts: dict[str, int] = {}
    for reason in stale.values():
        counts[reason] = counts.get(reason, 0) + 1
    return len(stale), (f"left out {len(stale)} stale cell{'s' if len(stale) != 1 else ''}: "
                        + "; ".join(stale_lines([{"reason": r, "cells": n} for r, n in sorted(counts.items())])))


def _report_rows(store, keys: set[str] | None, choice=None):
    """(rows of the done cells to report, how many stale cells are left out, the note saying so or "", the
    epochs the rows come from: [] for the final checkpoint, else those of ``choice``'s last K checkpoints)."""
    from ..errors import ConfigError
    from ..report.checkpoints import CheckpointChoice, late_checkpoint_rows

    count, note = stale_note(store, keys)
    damaged = {k: r for k, r in store.damaged_cells().items() if keys is None or k in keys}
    if damaged:  # never reported, and said so: `status` names each file, `run` recomputes them
        note = "; ".join(filter(None, [note, f"left out {len(damaged)} damaged cell{'s' if len(damaged) != 1 else ''}"
                                            " (`gabril-bench status` names the files; `gabril-bench run` recomputes "
                                            "them)"]))
    df = store.collect()
    if keys is not None and not df.empty:
        df = df[df["cell"].isin(keys)]
    if df.empty:
        raise ConfigError(f"store {store.root} has no finished cells"
                          + (f" ({note})" if note else "; run `gabril-bench run` first"))
    df, epochs = late_checkpoint_rows(store, df, choice or CheckpointChoice())
    return df, count, note, epochs


def build_report_data(store, *, keys: set[str] | None = None, checkpoints: str = "final") -> dict:
    """The report as plain data (``--json``): per cell and per (task, method column) the score, the seed and
    episode counts and the ``degenerate`` flags, plus how many stale cells were left out and the checkpoint
    epochs the scores average (``checkpoints``: ``final`` or ``last:K``; [] for the final checkpoint)."""
    import json

    from ..report.checkpoints import parse_checkpoints
    from ..stats.columns import method_columns
    from ..stats.degenerate import flag_cells, group_flags

    df, count, note, epochs = _report_rows(store, keys, parse_checkpoints(checkpoints))
    df = df.assign(column=method_columns(df))
    by_cell = flag_cells(df)
    cells = []
    for key, block in df.groupby("cell", sort=True):
        first = block.iloc[0]
        train = first.get("train")
        cells.append({"key": str(key), "task": first["task"], "domain": first["domain"], "game": first["game"],
                      "variant": first["variant"], "method": first["method"], "column": first["column"],
                      "params": json.loads(first["params"]), "budget": first["budget"],
                      "train": json.loads(train) if isinstance(train, str) and train else {},
                      "train_seed": int(first["train_seed"]), "episodes": int(len(block)),
                      "score": float(block["score"].mean()), "degenerate": by_cell.get(str(key), [])})
    groups = []
    # by variant too: a driving protocol task evaluates one cell on both splits (rows tagged seen / unseen)
    for (task, variant, column), block in df.groupby(["task", "variant", "column"], sort=True):
        per_seed = block.groupby("train_seed")["score"].mean()
        flagged = sorted({f for k in block["cell"].unique() for f in by_cell.get(str(k), [])})
        groups.append({"task": task, "game": block["game"].iloc[0], "variant": variant,
                       "method": block["method"].iloc[0], "column": column, "seeds": int(len(per_seed)),
                       "episodes": int(len(block)), "score": float(per_seed.mean()),
                       "seed_std": float(per_seed.std(ddof=1)) if len(per_seed) > 1 else None,
                       "degenerate": group_flags(block), "degenerate_cells": flagged})
    return {"store": str(store.root), "stale_left_out": count, "stale_note": note,
            "checkpoint_epochs": epochs, "cells": cells, "groups": groups}


def render_stats_section(block, *, fmt: str, reps: int, seed: int, problems: list[str],
                         checkpoint: str | None = None) -> str:
    """The aggregate statistics of one domain block (markdown or CSV; LaTeX gets the markdown as comments).
    ``checkpoint``: the line naming the evaluated checkpoints the rows come from (default: the final one)."""
    from ..stats.aggregate import render_stats

    text = render_stats(block, fmt="csv" if fmt == "csv" else "markdown", reps=reps, seed=seed,
                        checkpoint=checkpoint)
    if problems:
        text = "INCOMPLETE: " + "; ".join(problems) + "\n\n" + text
    if fmt == "latex":
        return "".join(f"% {line}\n" for line in text.splitlines())
    return ("## Aggregate statistics\n\n" + text) if fmt == "markdown" else text


def print_default_report(store, *, allow_incomplete: bool = True, cells=None) -> None:
    from ..errors import GabrilBenchError

    keys = {c.key for c in cells} if cells is not None else None
    try:
        print(build_report(store, allow_incomplete=allow_incomplete, keys=keys))
    except GabrilBenchError as exc:
        print(f"(no report: {exc})", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..report.checkpoints import parse_checkpoints

    store = existing_store(args.store)
    choice = parse_checkpoints(getattr(args, "checkpoints", "final"))
    metrics = getattr(args, "metrics", "scores")
    if not choice.final_only and metrics not in ("scores", "regime"):
        raise ConfigError(f"--checkpoints applies to the score tables and --metrics regime only; --metrics "
                          f"{metrics} reads each cell's final policy (drop --checkpoints)")
    if metrics == "validation":
        return run_validation_report(store, args)
    if metrics == "regime":
        return run_regime_report(store, args)
    if metrics in ("without-digit", "digit-attention"):
        return run_confounded_report(store, args)
    fmt = "json" if getattr(args, "json", False) else args.format
    opts = {"compare_paper": args.compare_paper, "allow_incomplete": args.allow_incomplete,
            "stats": getattr(args, "stats", False), "bootstrap_reps": getattr(args, "bootstrap_reps", 2000),
            "bootstrap_seed": getattr(args, "bootstrap_seed", 0),
            "random_reference": not getattr(args, "no_random", False),
            "checkpoints": getattr(args, "checkpoints", "final")}
    text = build_report(store, fmt=fmt, **opts)
    print(text)
    if fmt == "csv":  # the CSV stays a table: the note on left-out stale cells goes to stderr
        _, note = stale_note(store)
        if note:
            print(note, file=sys.stderr)
    if args.out:
        write_formats(args.out, "report", lambda each: build_report(store, fmt=each, **opts))
    if getattr(args, "plots", None):
        from ..report.plots import write_all_plots

        written = write_all_plots(_report_rows(store, None, choice)[0], args.plots, reps=opts["bootstrap_reps"],
                                  seed=opts["bootstrap_seed"])
        print(f"wrote {len(written)} figures to {args.plots}: " + ", ".join(p.name for p in written))
    return 0


def write_formats(folder: str, name: str, render, *, json: bool = True) -> None:
    """Write ``render(fmt)`` as <name>.md, .csv, .tex (and .json) into ``folder`` and say so."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    formats = [("markdown", "md"), ("csv", "csv"), ("latex", "tex")] + ([("json", "json")] if json else [])
    for fmt, ext in formats:
        (out / f"{name}.{ext}").write_text(render(fmt))
    print(f"wrote {out}/" + ", ".join(f"{name}.{ext}" for _, ext in formats))


def run_validation_report(store, args: argparse.Namespace) -> int:
    """``--metrics validation``: the held-out metrics table (and validation.md/.csv/.tex with ``--out``)."""
    from ..report.validation import render_validation

    print(render_validation(store, fmt=args.format))
    if args.out:
        write_formats(args.out, "validation", lambda fmt: render_validation(store, fmt=fmt), json=False)
    return 0


def run_regime_report(store, args: argparse.Namespace) -> int:
    """``--metrics regime``: BC normal against BC confounded per game and checkpoint (and regime.md/.csv/.json
    with ``--out``); ``--allow-incomplete`` also reads the checkpoints of cells still running."""
    from ..report.regime import render_regime

    opts = {"include_unfinished": args.allow_incomplete, "with_random": not args.no_random,
            "checkpoints": getattr(args, "checkpoints", "final")}
    print(render_regime(store, fmt="json" if getattr(args, "json", False) else args.format, **opts))
    if args.out:
        write_formats(args.out, "regime", lambda fmt: render_regime(store, fmt=fmt, **opts))
    return 0


def run_confounded_report(store, args: argparse.Namespace) -> int:
    """``--metrics without-digit`` / ``digit-attention``: measured once, printed in ``--format`` (or ``--json``),
    and with ``--out`` written as <metric>.md/.csv/.tex/.json."""
    from ..report.region_attention import parse_region

    games = {g.strip() for g in args.games.split(",") if g.strip()} if getattr(args, "games", None) else None
    if args.metrics == "without-digit":
        from ..report.cross_eval import render_without_digit as render
        from ..report.cross_eval import without_digit_table

        table = without_digit_table(store, episodes=args.episodes, max_steps=args.max_steps, games=games)
    else:
        from ..report.region_attention import region_attention_table
        from ..report.region_attention import render_region_attention as render

        region = parse_region(args.region)  # a bad region is refused before any policy is loaded
        table = region_attention_table(store, frames=args.frames, region=region, games=games)
    print(render(table, fmt="json" if getattr(args, "json", False) else args.format))
    if args.out:
        write_formats(args.out, args.metrics, lambda fmt: render(table, fmt=fmt))
    return 0

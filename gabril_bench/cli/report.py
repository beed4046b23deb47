"""``gabril-bench report [STORE]``: per-game scores and ABC (markdown, CSV, LaTeX), optionally beside the paper's."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="the paper's tables (scores, ABC) from a result store")
    p.add_argument("store", nargs="?", default="results/default")
    p.add_argument("--format", choices=["markdown", "csv", "latex"], default="markdown")
    p.add_argument("--out", default=None, help="also write report.md, .csv and .tex files into this folder")
    p.add_argument("--compare-paper", action="store_true", help="show the paper's published numbers in parentheses")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="aggregate even if methods miss games or seed counts differ (marked in the header)")
    p.add_argument("--stats", action="store_true",
                   help="also print aggregate statistics: mean, median, IQM, optimality gap (BC- and "
                        "human-normalised) with stratified bootstrap intervals, and P(improvement over BC)")
    p.add_argument("--bootstrap-reps", type=int, default=2000, help="bootstrap resamples for --stats (2000)")
    p.add_argument("--bootstrap-seed", type=int, default=0, help="bootstrap generator seed for --stats (0)")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write figures (PNG and PDF) into DIR: per-game scores, aggregate intervals, "
                        "performance profiles, scaling curves, driving scores")
    p.set_defaults(func=run)


def build_report(store, *, fmt: str = "markdown", compare_paper: bool = False, allow_incomplete: bool = False,
                 keys: set[str] | None = None, stats: bool = False, bootstrap_reps: int = 2000,
                 bootstrap_seed: int = 0) -> str:
    """The report text for all done cells (or only ``keys``).

    Scaling-study tasks (Fig. 5, e.g. ``DemonAttack-confounded-gaze0.4-v0``) get their own section and are
    kept out of the per-game tables and aggregates. ``stats`` appends the aggregate statistics."""
    from ..errors import ConfigError
    from ..report.tables import abc_table, completeness_problems, render_variant, score_table
    from ..stats.scaling import split_scaling

    df = store.collect()
    if keys is not None and not df.empty:
        df = df[df["cell"].isin(keys)]
    if df.empty:
        raise ConfigError(f"store {store.root} has no finished cells; run `gabril-bench run` first")
    df, scaling = split_scaling(df)
    sections = []
    for domain, block in df.groupby("domain"):
        if domain == "driving":
            try:
                from ..report.driving import render_driving_report
            except ImportError:
                sections.append("(driving report not available in this build)\n")
                continue
            sections.append(render_driving_report(block, fmt=fmt))
            if stats:  # BC-normalised driving scores per split (no human reference for driving)
                sections.append(render_stats_section(block, fmt=fmt, reps=bootstrap_reps, seed=bootstrap_seed,
                                                     problems=[]))
            continue
        scores = score_table(block)
        problems = completeness_problems(scores)
        if problems and not allow_incomplete:
            raise ConfigError("incomplete aggregate: " + "; ".join(problems)
                              + ". Finish the grid, or pass --allow-incomplete.")
        abc = abc_table(scores) if "bc" in scores.mean.columns else None
        seeds = sorted(set(scores.seeds.stack().dropna().astype(int)))
        episodes = sorted(set(scores.episodes.stack().dropna().astype(int)))
        head = [f"data: {', '.join(scores.sources)}"
                + ("  ** SYNTHETIC demonstrations, not the paper's human data **" if "synthetic" in scores.sources
                   else ""),
                f"budget: {', '.join(scores.budgets)}; seeds per cell: {seeds}; evaluation episodes per seed: "
                f"{episodes}; checkpoint: final epoch; score = mean over seeds of per-seed episode means",
                "ABC = (Score(M) - Score(BC)) / Score(BC) per game; Mean/Median across games"
                + ("; paper values in parentheses" if compare_paper else "")]
        if problems:
            head.append("INCOMPLETE: " + "; ".join(problems))
        for variant in scores.mean.index.get_level_values("variant").unique():
            title = f"Atari, {variant} variant"
            table = render_variant(scores, abc, variant, fmt=fmt, compare_paper=compare_paper)
            if fmt == "markdown":
                sections.append(f"## {title}\n\n" + "\n".join(f"- {h}" for h in head) + "\n\n" + table)
            elif fmt == "latex":
                sections.append(f"% {title}\n" + "".join(f"% {h}\n" for h in head) + table)
            else:
                sections.append(table)
        if stats:
            sections.append(render_stats_section(block, fmt=fmt, reps=bootstrap_reps, seed=bootstrap_seed,
                                                 problems=problems))
    if not scaling.empty:
        from ..stats.scaling import render_scaling

        sections.append(render_scaling(scaling, fmt=fmt))
    return "\n".join(sections)


def render_stats_section(block, *, fmt: str, reps: int, seed: int, problems: list[str]) -> str:
    """The aggregate statistics of one domain block (markdown or CSV; LaTeX gets the markdown as comments)."""
    from ..stats.aggregate import render_stats

    text = render_stats(block, fmt="csv" if fmt == "csv" else "markdown", reps=reps, seed=seed)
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
    from ..runner.store import ResultStore

    store = ResultStore(args.store)
    opts = {"compare_paper": args.compare_paper, "allow_incomplete": args.allow_incomplete,
            "stats": getattr(args, "stats", False), "bootstrap_reps": getattr(args, "bootstrap_reps", 2000),
            "bootstrap_seed": getattr(args, "bootstrap_seed", 0)}
    text = build_report(store, fmt=args.format, **opts)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for fmt, ext in (("markdown", "md"), ("csv", "csv"), ("latex", "tex")):
            (out / f"report.{ext}").write_text(build_report(store, fmt=fmt, **opts))
        print(f"wrote {out}/report.md, report.csv, report.tex")
    if getattr(args, "plots", None):
        from ..report.plots import write_all_plots

        written = write_all_plots(store.collect(), args.plots, reps=opts["bootstrap_reps"],
                                  seed=opts["bootstrap_seed"])
        print(f"wrote {len(written)} figures to {args.plots}: " + ", ".join(p.name for p in written))
    return 0

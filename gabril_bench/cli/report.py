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
    p.set_defaults(func=run)


def build_report(store, *, fmt: str = "markdown", compare_paper: bool = False, allow_incomplete: bool = False,
                 keys: set[str] | None = None) -> str:
    """The report text for all done cells (or only ``keys``)."""
    from ..errors import ConfigError
    from ..report.tables import abc_table, completeness_problems, render_variant, score_table

    df = store.collect()
    if keys is not None and not df.empty:
        df = df[df["cell"].isin(keys)]
    if df.empty:
        raise ConfigError(f"store {store.root} has no finished cells; run `gabril-bench run` first")
    sections = []
    for domain, block in df.groupby("domain"):
        if domain == "driving":
            try:
                from ..report.driving import render_driving_report
            except ImportError:
                sections.append("(driving report not available in this build)\n")
                continue
            sections.append(render_driving_report(block, fmt=fmt))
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
    return "\n".join(sections)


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
    text = build_report(store, fmt=args.format, compare_paper=args.compare_paper,
                        allow_incomplete=args.allow_incomplete)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for fmt, ext in (("markdown", "md"), ("csv", "csv"), ("latex", "tex")):
            (out / f"report.{ext}").write_text(
                build_report(store, fmt=fmt, compare_paper=args.compare_paper, allow_incomplete=args.allow_incomplete))
        print(f"wrote {out}/report.md, report.csv, report.tex")
    return 0

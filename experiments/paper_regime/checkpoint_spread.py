"""How much averaging a cell's last K checkpoints shrinks BC's seed spread at `paper-cpu`, from per-episode CSVs.

Reads the per-episode rows that the paper-regime reports commit (``docs/results/*-episodes.csv``: one row per
game, variant, training seed, evaluated epoch and episode) and prints, per study (one CSV), game and variant, the seed mean and
coefficient of variation (sd over training seeds / mean) of BC's score at the final checkpoint and as the mean
over the last K evaluated checkpoints (``report --checkpoints last:K``), and the BC confounded / normal ratio
both ways, each with the regime report's stratified bootstrap interval over seeds. BC only: rows of any other method are refused, so no gaze method's score can steer the choice.

    python experiments/paper_regime/checkpoint_spread.py CSV [CSV ...] [--last 3] [--epochs 48]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from gabril_bench.report.regime import RATIO_CI, ratio_interval


def load(paths: list[str], epochs: int) -> pd.DataFrame:
    frames = []
    for path in paths:
        df = pd.read_csv(path)
        if "method" in df and set(df["method"].dropna()) - {"bc"}:
            sys.exit(f"{path}: holds rows of {sorted(set(df['method']) - {'bc'})}; this study reads BC only")
        if "precision_used" in df:
            df = df[df["precision_used"] == "fp32"]
        if "epochs" in df:
            df = df[df["epochs"] == epochs]
        # each file is its own study (its own CPU kind and code date): never pool one seed across files
        study = Path(path).name.removesuffix("-episodes.csv")
        frames.append(df[["game", "variant", "train_seed", "epoch", "episode", "score"]].assign(study=study))
    return pd.concat(frames).drop_duplicates()


def spread(rows: pd.DataFrame, final: int, last: int) -> pd.DataFrame:
    out = []
    for (study, game, variant), block in rows.groupby(["study", "game", "variant"]):
        per = block.groupby(["train_seed", "epoch"])["score"].mean().unstack()
        if final not in per or per.shape[0] < 2:
            continue
        late_epochs = sorted(per.columns)[-last:]
        late = per[late_epochs].dropna().mean(axis=1)
        at_final = per[final].dropna()
        out.append({"study": study, "game": game, "variant": variant, "seeds": len(at_final),
                    "final_runs": at_final.to_numpy(float), "late_runs": late.to_numpy(float),
                    "final_mean": at_final.mean(), "final_cv": at_final.std(ddof=1) / at_final.mean(),
                    "late_epochs": ",".join(map(str, late_epochs)), "late_mean": late.mean(),
                    "late_cv": late.std(ddof=1) / late.mean()})
    return pd.DataFrame(out)


def _ci(interval: tuple[float, float]) -> str:
    low, high = interval
    return f"[{low:.2f}, {high:.2f}]" if np.isfinite(low) and np.isfinite(high) else "-"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", nargs="+")
    parser.add_argument("--last", type=int, default=3, help="checkpoints averaged (3)")
    parser.add_argument("--epochs", type=int, default=48, help="the final epoch of the cells read (48)")
    args = parser.parse_args()
    table = spread(load(args.csv, args.epochs), args.epochs, args.last)
    print(f"| study | game | variant | seeds | final: mean (seed cv) | last {args.last}: mean (seed cv) |")
    print("|---|---|---|---|---|---|")
    for r in table.itertuples():
        print(f"| {r.study} | {r.game} | {r.variant} | {r.seeds} | {r.final_mean:.1f} ({r.final_cv:.2f}) | "
              f"{r.late_mean:.1f} ({r.late_cv:.2f}) |")
    ci = f"{100 * RATIO_CI:.0f} % interval"
    print(f"\n| study | game | ratio at the final checkpoint ({ci}) | ratio over the last {args.last} ({ci}) |")
    print("|---|---|---|---|")
    wide = table.set_index(["study", "game", "variant"])
    for study, game in sorted({(s, g) for s, g, _ in wide.index}):
        if (study, game, "normal") in wide.index and (study, game, "confounded") in wide.index:
            n, c = wide.loc[(study, game, "normal")], wide.loc[(study, game, "confounded")]
            final = _ci(ratio_interval([n.final_runs, c.final_runs]))
            late = _ci(ratio_interval([n.late_runs, c.late_runs]))
            print(f"| {study} | {game} | {c.final_mean / n.final_mean:.2f} {final} | {c.late_mean / n.late_mean:.2f} {late} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

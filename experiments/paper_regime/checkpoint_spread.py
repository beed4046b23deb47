"""How much averaging a cell's last K checkpoints shrinks BC's seed spread at `paper-cpu`, from per-episode CSVs.

Reads the per-episode rows that the paper-regime reports commit (``docs/results/*-episodes.csv``: one row per
game, variant, training seed, evaluated epoch and episode) and prints, per game and variant, the seed mean and
coefficient of variation (sd over training seeds / mean) of BC's score at the final checkpoint and as the mean
over the last K evaluated checkpoints (``report --checkpoints last:K``), and the BC confounded / normal ratio
both ways. BC only: rows of any other method are refused, so no gaze method's score can steer the choice.

    python experiments/paper_regime/checkpoint_spread.py CSV [CSV ...] [--last 3] [--epochs 48]
"""

from __future__ import annotations

import argparse
import sys

import pandas as pd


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
        frames.append(df[["game", "variant", "train_seed", "epoch", "episode", "score"]])
    return pd.concat(frames).drop_duplicates()


def spread(rows: pd.DataFrame, final: int, last: int) -> pd.DataFrame:
    out = []
    for (game, variant), block in rows.groupby(["game", "variant"]):
        per = block.groupby(["train_seed", "epoch"])["score"].mean().unstack()
        if final not in per or per.shape[0] < 2:
            continue
        late_epochs = sorted(per.columns)[-last:]
        late = per[late_epochs].dropna().mean(axis=1)
        at_final = per[final].dropna()
        out.append({"game": game, "variant": variant, "seeds": len(at_final),
                    "final_mean": at_final.mean(), "final_cv": at_final.std(ddof=1) / at_final.mean(),
                    "late_epochs": ",".join(map(str, late_epochs)), "late_mean": late.mean(),
                    "late_cv": late.std(ddof=1) / late.mean()})
    return pd.DataFrame(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", nargs="+")
    parser.add_argument("--last", type=int, default=3, help="checkpoints averaged (3)")
    parser.add_argument("--epochs", type=int, default=48, help="the final epoch of the cells read (48)")
    args = parser.parse_args()
    table = spread(load(args.csv, args.epochs), args.epochs, args.last)
    print(f"| game | variant | seeds | final: mean (seed cv) | last {args.last}: mean (seed cv) |")
    print("|---|---|---|---|---|")
    for r in table.itertuples():
        print(f"| {r.game} | {r.variant} | {r.seeds} | {r.final_mean:.1f} ({r.final_cv:.2f}) | "
              f"{r.late_mean:.1f} ({r.late_cv:.2f}) |")
    print(f"\n| game | ratio at the final checkpoint | ratio over the last {args.last} |")
    print("|---|---|---|")
    wide = table.set_index(["game", "variant"])
    for game in sorted({g for g, _ in wide.index}):
        if (game, "normal") in wide.index and (game, "confounded") in wide.index:
            n, c = wide.loc[(game, "normal")], wide.loc[(game, "confounded")]
            print(f"| {game} | {c.final_mean / n.final_mean:.2f} | {c.late_mean / n.late_mean:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The evaluation protocol as a lever on its own: the same final BC policies, evaluated again under other
episode counts and step caps.

Each done cell of a BC calibration store keeps its final policy (``policy.pt``); this script evaluates it
again on its own task (digit drawn on confounded tasks, as in training) with the same base seed as the
cell, under each ``--protocol EPISODESxCAP``, and prints per game and protocol normal and confounded BC
(mean ± sd over seeds), their ratio and the share of episodes the cap cut off. Nothing is trained and no
gaze method is read (the store must hold BC cells only, as for ``summarize.py``).

    python experiments/paper_regime/eval_cap.py --store STORE --protocol 8x1500 --protocol 16x5000 \
        [--csv OUT.csv]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from gabril_bench.runner.cell_context import resolve_cell
from gabril_bench.runner.restore import load_policy
from gabril_bench.runner.store import ResultStore


def parse_protocol(text: str) -> tuple[int, int]:
    """``"16x5000"`` -> (16 episodes, cap 5000 agent steps)."""
    try:
        episodes, cap = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give EPISODESxCAP, e.g. 16x5000") from None
    if episodes < 1 or cap < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: episodes and cap must be positive")
    return episodes, cap


def evaluate_store(store: ResultStore, protocols: list[tuple[int, int]]) -> pd.DataFrame:
    """One row per (cell, protocol, episode) of every done BC cell of ``store``."""
    rows = []
    for key in store.iter_done():
        spec = store.read_spec(key)
        if spec["method"] != "bc":
            raise SystemExit(f"{store.root} holds a {spec['method']} cell ({key}): this study reads BC cells only")
        cell = resolve_cell(spec)
        policy = load_policy(store.cell_dir(key) / "policy.pt", store_root=store.root)
        for episodes, cap in protocols:
            for i, result in enumerate(cell.task.evaluate(policy, episodes=episodes, seed=cell.seed, max_steps=cap,
                                                          progress=False)):
                rows.append({"game": cell.tspec.options["game"], "variant": cell.tspec.options["variant"],
                             "train_seed": cell.seed, "protocol": f"{episodes}x{cap}", "episode": i,
                             "score": float(result.score), "length": int(result.length),
                             "capped": int(result.length) >= cap, "cell": key})
    return pd.DataFrame(rows)


def table(rows: pd.DataFrame) -> str:
    """Markdown: per game and protocol, both variants (mean ± sd of the seed means), ratio, capped share."""
    lines = ["| game | protocol | BC normal | BC confounded | ratio | capped (normal / conf.) |", "|---|---|---|---|---|---|"]
    for (game, protocol), block in rows.groupby(["game", "protocol"], sort=True):
        cells, capped = {}, {}
        for variant in ("normal", "confounded"):
            part = block[block["variant"] == variant]
            per_seed = part.groupby("train_seed")["score"].mean()
            cells[variant] = (per_seed.mean(), per_seed.std(ddof=1), len(per_seed)) if len(per_seed) else (np.nan, np.nan, 0)
            capped[variant] = part["capped"].mean() if len(part) else np.nan
        ratio = cells["confounded"][0] / cells["normal"][0] if cells["normal"][0] else np.nan
        fmt = " | ".join(f"{m:.1f} ± {s:.1f} ({n})" for m, s, n in (cells["normal"], cells["confounded"]))
        lines.append(f"| {game} | {protocol} | {fmt} | {ratio:.2f} | {capped['normal']:.2f} / {capped['confounded']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", required=True, help="result store of the BC calibration cells")
    p.add_argument("--protocol", action="append", type=parse_protocol, required=True,
                   help="EPISODESxCAP, e.g. 16x5000 (repeat for several)")
    p.add_argument("--csv", default=None, help="also write every per-episode row here")
    args = p.parse_args(argv)
    rows = evaluate_store(ResultStore(args.store), args.protocol)
    if rows.empty:
        raise SystemExit(f"{args.store}: no done cells")
    print(table(rows))
    if args.csv:
        rows.to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Compare the expert's returns of two ``expert_vs_random.py --json`` runs (a planner variant against the default).

Same games, episodes and env seeds in both (the runs are deterministic per seed). Per game: mean return of
each, their ratio, and z = difference / its standard error (population std of each run's episodes, as the
table prints it, over the episode count). A game counts as **lower** when z < -2. The last line gives the
geometric mean of the ratios and the count of lower games: "the same expert quality" means no lower game.

    python experiments/synthetic_data/expert_vs_random.py --games all --episodes 3 --json default.json
    python experiments/synthetic_data/expert_vs_random.py --games all --episodes 3 --common-tails --json variant.json
    python experiments/synthetic_data/expert_quality_compare.py default.json variant.json
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def _returns(path: str) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for row in json.loads(open(path).read()):
        if row["policy"] == "expert":
            out.setdefault(row["game"], []).append(float(row["return"]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", help="expert_vs_random.py --json output of the reference planner")
    ap.add_argument("variant", help="the same for the planner variant")
    args = ap.parse_args(argv)
    base, var = _returns(args.base), _returns(args.variant)
    games = sorted(set(base) & set(var))
    if not games:
        raise SystemExit("the two files share no game with expert episodes; run both with the same --games")
    print("| game | reference return | variant return | variant / reference | z | lower |")
    print("|---|---|---|---|---|---|")
    ratios, lower = [], []
    for g in games:
        b, v = np.array(base[g]), np.array(var[g])
        se = np.sqrt(b.var() / len(b) + v.var() / len(v))
        z = (v.mean() - b.mean()) / se if se > 0 else (0.0 if v.mean() == b.mean() else np.sign(v.mean() - b.mean()) * np.inf)
        ratio = v.mean() / b.mean() if b.mean() else float("nan")
        ratios.append(ratio)
        if z < -2:
            lower.append(g)
        print(f"| {g} | {b.mean():.1f} ± {b.std():.1f} | {v.mean():.1f} ± {v.std():.1f} | {ratio:.2f} | {z:+.1f} "
              f"| {'yes' if z < -2 else ''} |")
    good = [r for r in ratios if r > 0 and np.isfinite(r)]
    print(f"\ngeometric mean of the ratios over {len(good)} games: {np.exp(np.mean(np.log(good))):.2f}; "
          f"lower (z < -2) on {len(lower)} of {len(games)}: {', '.join(lower) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Summarise a phenomenon-study store: does the confounder hurt BC, and does GABRIL help?

Usage: ``python experiments/phenomenon/phenomenon_table.py STORE [--random-episodes N]``

Per game, for BC on the normal variant, BC on the confounded variant and GABRIL on the confounded variant:
mean over training seeds of the per-seed mean return, the standard deviation over seeds and every seed's
mean; the policies' action repeat rate (P(a_t = a_(t-1)) in evaluation, a copying policy is near 1); and
the final training loss of the behaviour-cloning term (a confounded policy that copies the drawn digit
fits the data faster). Optionally a uniform-random policy's mean return, measured with the same
evaluation protocol and seeds.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd

from gabril_bench.runner.store import ResultStore

CONFIGS = [("bc", "normal"), ("bc", "confounded"), ("gabril", "confounded")]


def config_label(method: str, variant: str, params: str) -> str:
    """``gabril confounded`` or ``gabril[lam=100] confounded`` when a grid holds several settings."""
    return f"{method} {variant}" if not params else f"{method}[{params}] {variant}"


def load(store_root: str) -> pd.DataFrame:
    store = ResultStore(store_root)
    df = store.collect()
    if df.empty:
        raise SystemExit(f"{store_root}: no finished cells")
    extra = df["extra"].map(json.loads)
    df["repeat_rate"] = extra.map(lambda e: e.get("action_repeat_rate", np.nan))
    losses = {}
    for key in df["cell"].unique():
        final = store.read_status(key).get("final_losses") or {}
        losses[key] = final.get("bc", final.get("loss", np.nan))
    df["final_bc_loss"] = df["cell"].map(losses)
    # Label each method setting by the parameters that differ between the store's settings of that method.
    df["setting"] = ""
    for _method, block in df.groupby("method"):
        settings = {p: json.loads(p) for p in block["params"].unique()}
        if len(settings) > 1:
            keys = sorted({k for d in settings.values() for k in d
                           if len({json.dumps(v.get(k)) for v in settings.values()}) > 1})
            labels = {p: ",".join(f"{k}={d.get(k)}" for k in keys) for p, d in settings.items()}
            df.loc[block.index, "setting"] = block["params"].map(labels)
    return df


def random_returns(game: str, episodes: int, seed: int, max_steps: int) -> float:
    from gabril_bench.envs.atari import num_actions
    from gabril_bench.envs.vector_eval import evaluate_atari

    rng = np.random.default_rng(seed)
    n = num_actions(game)
    results = evaluate_atari(lambda obs: rng.integers(0, n, size=len(obs)), game, episodes=episodes, seed=seed,
                             max_episode_steps=max_steps, progress=False)
    return float(np.mean([r.score for r in results]))


def summarise(df: pd.DataFrame, random_episodes: int = 0, max_steps: int = 1500) -> pd.DataFrame:
    rows = []
    for game, block in df.groupby("game"):
        row: dict = {"game": game}
        configs = [(m, v, s) for m, v in CONFIGS
                   for s in (sorted(block.loc[block["method"] == m, "setting"].unique()) or [""])]
        for method, variant, setting in configs:
            cell = block[(block["method"] == method) & (block["variant"] == variant) & (block["setting"] == setting)]
            label = config_label(method, variant, setting)
            if cell.empty:
                row[label] = "not run"
                continue
            per_seed = cell.groupby("train_seed")["score"].mean()
            std = per_seed.std(ddof=1) if len(per_seed) > 1 else float("nan")
            row[label] = (f"{per_seed.mean():.1f} ± {std:.1f} (n={len(per_seed)}: "
                          + ", ".join(f"{v:.0f}" for v in per_seed) + ")")
            row[f"{label} repeat"] = f"{cell['repeat_rate'].mean():.2f}"
            row[f"{label} loss"] = f"{cell.groupby('train_seed')['final_bc_loss'].first().mean():.3f}"
        if random_episodes:
            row["random"] = f"{random_returns(game, random_episodes, 0, max_steps):.1f}"
        rows.append(row)
    return pd.DataFrame(rows).set_index("game")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("--random-episodes", type=int, default=0,
                        help="also measure a uniform-random policy over this many episodes")
    parser.add_argument("--max-steps", type=int, default=1500, help="the random policy's step cap (the study's)")
    args = parser.parse_args()
    table = summarise(load(args.store), args.random_episodes, args.max_steps).T
    print("| | " + " | ".join(table.columns) + " |")
    print("|---" * (len(table.columns) + 1) + "|")
    for name, row in table.iterrows():
        print(f"| {name} | " + " | ".join(str(v) for v in row) + " |")


if __name__ == "__main__":
    main()

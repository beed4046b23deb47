"""Does the synthetic gaze lead the agent, as human gaze does? A data statistic, no training.

Human gaze anticipates: people look where the controlled object is about to go and at what is about to
matter, before they act on it. This script measures, per game of the embedded synthetic data, how far the
gaze at step t is from the controlled object's position at step t + k, for lags k = -K..K agent steps
(distances in screen units, both axes normalised to [0, 1]). A gaze that leads the object is closest at some
k > 0; a gaze that follows it is closest at k <= 0, and nearer at -1 than at +1 when it trails.

The controlled object's position per step is the generator's own probe (``control_xy`` in the data file's
``.gaze-aux.npz`` sidecar, docs/synthetic-data.md); steps where it or the gaze is missing are left out.

    python experiments/paper_regime/gaze_lead.py --games Phoenix,DemonAttack,Seaquest [--episodes 6] \
        [--max-lag 8] [--data-root DIR]
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from gabril_bench_tasks.atari.synthetic.generate import aux_path, ensure_synthetic_dataset

from gabril_bench.data.gabril_atari import read_gabril_atari


def lag_profile(gaze_xy: np.ndarray, valid: np.ndarray, target_xy: np.ndarray, lengths: np.ndarray,
                max_lag: int) -> pd.DataFrame:
    """Mean distance between the gaze at t and ``target_xy`` at t + k, per lag k, within episodes."""
    n = len(gaze_xy)
    episode = np.repeat(np.arange(len(lengths)), lengths)
    ok = valid & np.isfinite(target_xy).all(axis=1)
    rows = []
    for k in range(-max_lag, max_lag + 1):
        i = np.arange(max(0, -k), min(n, n - k))
        j = i + k
        keep = (episode[i] == episode[j]) & ok[i] & ok[j]
        dist = np.sqrt(((gaze_xy[i[keep]] - target_xy[j[keep]]) ** 2).sum(axis=1))
        rows.append({"lag": k, "distance": float(dist.mean()), "pairs": int(keep.sum())})
    return pd.DataFrame(rows)


def summary(profile: pd.DataFrame) -> dict[str, float]:
    """The lag of the closest approach and the asymmetry around zero (> 0: the gaze is nearer the future)."""
    best = profile.loc[profile["distance"].idxmin()]
    d = profile.set_index("lag")["distance"]
    return {"closest_lag": int(best["lag"]), "distance_at_0": float(d[0]),
            "past_minus_future": float(d[-1] - d[1])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--games", required=True, help="comma-separated game names")
    p.add_argument("--episodes", type=int, default=6, help="demonstration episodes read per game (default 6)")
    p.add_argument("--max-lag", type=int, default=8, help="largest lag in agent steps (default 8)")
    p.add_argument("--data-root", default=None, help="data root (default: $GABRIL_BENCH_DATA, else the cache)")
    args = p.parse_args()
    if args.max_lag < 1:
        p.error("--max-lag must be at least 1 (the summary compares lags -1 and +1)")
    lines = ["| game | episodes | closest lag (agent steps) | distance at lag 0 | distance at -1 minus +1 | "
             "distance by lag |", "|---|---|---|---|---|---|"]
    for game in [g.strip() for g in args.games.split(",") if g.strip()]:
        # the cached data the tasks use (generated on first use, as by a run)
        path = ensure_synthetic_dataset(game, episodes=args.episodes, data_root=args.data_root)
        demo = read_gabril_atari(path, clip_gaze=True, missing_gaze="invalid").first_episodes(args.episodes)
        control = np.load(aux_path(path))["control_xy"][: int(demo.lengths.sum())]
        prof = lag_profile(demo.gaze_xy, demo.gaze_valid, control, demo.lengths, args.max_lag)
        s = summary(prof)
        curve = " ".join(f"{r.lag:+d}:{r.distance:.3f}" for r in prof.itertuples())
        lines.append(f"| {game} | {demo.num_episodes} | {s['closest_lag']:+d} | {s['distance_at_0']:.3f} "
                     f"| {s['past_minus_future']:+.3f} | {curve} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

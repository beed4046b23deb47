#!/usr/bin/env python
"""Compare the synthetic look-ahead expert with a uniform-random policy, per game, on the same env seeds.

Prints a markdown table: expert mean +- std vs random mean +- std over the same N episodes (env seeds from
``gabril_bench_tasks.atari.synthetic.generate.episode_seeds``), P(a_t == a_{t-1}) of both, and the expert's agent steps/s
(wall clock) and steps per CPU-second (its worker's CPU time: comparable on a loaded machine).

    python experiments/synthetic_data/expert_vs_random.py --games all --episodes 3 --max-steps 1000 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np


def _one(game: str, episode: int, policy: str, seed: int, max_steps: int, planner: dict) -> dict:
    from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, play_episode

    settings = SynthSettings(seed=seed, max_steps=max_steps, planner=PlannerConfig(**planner))
    out = play_episode(game, episode=episode, settings=settings, policy=policy)
    a = out.pop("actions")
    out.update(game=game, episode=episode, policy=policy, repeats=int((a[1:] == a[:-1]).sum()),
               pairs=max(len(a) - 1, 0))
    return out


def _fmt(x: list[float]) -> str:
    return f"{np.mean(x):.1f} ± {np.std(x):.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--games", default="all")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", help="also write the per-episode results to this file")
    ap.add_argument("--halving-depths", default="",
                    help="planner option halving_depths, e.g. 8,16 (default: off, the generator's default)")
    ap.add_argument("--halving-keep", type=float, default=0.5, help="planner option halving_keep")
    ap.add_argument("--common-tails", action="store_true", help="planner option common_tails")
    args = ap.parse_args(argv)
    planner: dict = {"common_tails": True} if args.common_tails else {}
    if args.halving_depths:
        planner.update(halving_depths=tuple(int(d) for d in args.halving_depths.split(",")),
                       halving_keep=args.halving_keep)

    from gabril_bench_tasks.atari.synthetic.cli import parse_games

    games = parse_games(args.games)
    tasks = [(g, e, p) for g in games for p in ("expert", "random") for e in range(args.episodes)]
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
        futs = [pool.submit(_one, g, e, p, args.seed, args.max_steps, planner) for g, e, p in tasks]
        rows = []
        for f in futs:
            rows.append(f.result())
            r = rows[-1]
            print(f"  {r['game']:<15} {r['policy']:<6} ep{r['episode']} return={r['return']:.0f} "
                  f"len={r['length']} {r['length'] / r['seconds']:.0f} steps/s", file=sys.stderr, flush=True)
    print(f"\n{len(games)} games x {args.episodes} episodes, max {args.max_steps} agent steps per episode, "
          f"seed {args.seed}, planner options {planner or 'default'}; {time.time() - t0:.0f} s wall with {args.jobs} jobs, "
          f"load average at the end {os.getloadavg()[0]:.2f}\n")
    print("| game | expert return | random return | expert − random | expert P(repeat) | random P(repeat) "
          "| expert steps/s | expert steps per CPU-s |")
    print("|---|---|---|---|---|---|---|---|")
    for g in games:
        ex = [r for r in rows if r["game"] == g and r["policy"] == "expert"]
        rd = [r for r in rows if r["game"] == g and r["policy"] == "random"]
        er, rr = [r["return"] for r in ex], [r["return"] for r in rd]
        rep_e = sum(r["repeats"] for r in ex) / max(sum(r["pairs"] for r in ex), 1)
        rep_r = sum(r["repeats"] for r in rd) / max(sum(r["pairs"] for r in rd), 1)
        sps = sum(r["length"] for r in ex) / sum(r["seconds"] for r in ex)
        cps = sum(r["length"] for r in ex) / sum(r["cpu_seconds"] for r in ex)
        print(f"| {g} | {_fmt(er)} | {_fmt(rr)} | {np.mean(er) - np.mean(rr):+.1f} | {rep_e:.2f} | {rep_r:.2f} "
              f"| {sps:.0f} | {cps:.0f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

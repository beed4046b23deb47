"""Action statistics of demonstration files (docs/synthetic-data.md, "How persistent is the expert").

For each data file (synthetic or real, official GABRIL Atari layout): NOOP share, share of episodes that
open with NOOP and the mean length of that opening run, P(a_t = a_t-1), mean run length, the accuracy of
predicting a_t from a_t-1 alone (what the confounder's digit gives away) and of the majority action.

    python experiments/synthetic_data/synthetic_action_stats.py --games MsPacman,Breakout --episodes 6 --max-steps 1000
    python experiments/synthetic_data/synthetic_action_stats.py --files path/to/num_episodes_20_fs4_human.pt
"""

from __future__ import annotations

import argparse

import numpy as np
from gabril_bench_tasks.atari.synthetic.action_stats import action_statistics

from gabril_bench.data.gabril_atari import read_gabril_atari

COLUMNS = ["noop_share", "episodes_opening_with_noop", "opening_noop_steps", "p_repeat", "mean_run_length",
           "prev_action_accuracy", "majority_accuracy"]


def file_row(path, episodes: int | None = None) -> tuple[str, dict]:
    from gabril_bench.envs.atari import num_actions

    demo = read_gabril_atari(path)
    if episodes is not None and episodes < demo.num_episodes:
        demo = demo.first_episodes(episodes)
    game = demo.meta.get("game", str(path))
    bounds = np.concatenate([[0], np.cumsum(demo.lengths)])
    eps = [np.asarray(demo.actions[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    return game, action_statistics(eps, num_actions(game))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--games", help="synthetic data of these games (cached or generated)")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--generator-v1", action="store_true", help="the version-1 expert (NOOP resting), for comparison")
    p.add_argument("--files", nargs="*", default=[])
    args = p.parse_args()
    rows = []
    if args.games:
        from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig
        from gabril_bench_tasks.atari.synthetic.generate import ensure_synthetic_dataset

        planner = PlannerConfig(human_idle=False) if args.generator_v1 else None
        for game in args.games.split(","):
            path = ensure_synthetic_dataset(game, episodes=args.episodes, max_steps=args.max_steps, seed=args.seed,
                                            planner=planner, progress=False)
            rows.append(file_row(path, args.episodes))
    rows.extend(file_row(f) for f in args.files)
    print("| game | steps | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    for game, st in rows:
        print(f"| {game} | {st['steps']} | " + " | ".join(f"{st[c]:.3f}" if c != "opening_noop_steps"
                                                         else f"{st[c]:.1f}" for c in COLUMNS) + " |")


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""Which games' emulation reads ALE's random generator? (Those must not use the synthetic expert's rollout tree.)

ALE advances its generator on every emulated frame (the sticky-action draw, even at probability 0), and
``cloneState()`` leaves it out. A game whose emulation *reads* it (Stella fills undriven TIA bits with random
bits) therefore continues differently from the same emulator state depending on how many frames were emulated
before, so the rollout tree, which emulates fewer frames than the original planner, would change its data.
This plays random windows of ``--steps`` agent steps and, for each, continues the same state twice (the second
time with the generator moved on by the first); a game is listed when any pair of continuations differs.
Games found are kept in ``gabril_bench_tasks.atari.synthetic.generate.RNG_DEPENDENT_GAMES``.

    python scripts/synth_rng_check.py --games all --windows 60
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def diverging_windows(game: str, windows: int, steps: int, seed: int = 0) -> int:
    """Windows (out of ``windows``) in which two continuations of one state, differing only in ALE's RNG, differ."""
    from gabril_bench_tasks.atari.synthetic.generate import episode_seeds

    from gabril_bench.envs.atari import make_atari_env

    env = make_atari_env(game)
    try:
        env.reset(seed=episode_seeds(seed, game, 0)[0])
        ale, acts = env.unwrapped.ale, env.unwrapped._action_set
        rng = np.random.default_rng(seed)
        bad = 0
        for _ in range(windows):
            plan = rng.integers(len(acts), size=steps).tolist()
            root = ale.cloneState()
            runs = []
            for _ in range(2):
                ale.restoreState(root)
                rams = []
                for a in plan:
                    for _ in range(4):
                        ale.act(acts[a])
                    rams.append(ale.getRAM().copy())
                runs.append(np.stack(rams))
            bad += not np.array_equal(runs[0], runs[1])
            ale.restoreState(root)
            for _ in range(steps):  # move on, restarting after a game over
                for _ in range(4):
                    ale.act(acts[int(rng.integers(len(acts)))])
                if ale.game_over():
                    ale.reset_game()
        return bad
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--games", default="all")
    ap.add_argument("--windows", type=int, default=60)
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args(argv)

    import ale_py
    from gabril_bench_tasks.atari.synthetic.cli import parse_games
    from gabril_bench_tasks.atari.synthetic.generate import RNG_DEPENDENT_GAMES

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)
    found = []
    for game in parse_games(args.games):
        n = diverging_windows(game, args.windows, args.steps)
        print(f"{game:<15} {n}/{args.windows} windows diverge", flush=True)
        if n:
            found.append(game)
    print(f"RNG-dependent: {found}; listed in RNG_DEPENDENT_GAMES: {sorted(RNG_DEPENDENT_GAMES)}")
    return 0 if set(found) <= RNG_DEPENDENT_GAMES else 1


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Print the SHA-256 digest of recorded synthetic episodes (default settings), one JSON object per line.

Used to prove that a change to the generator leaves its output bit-identical: run it before and after the
change and compare (``tests/fixtures/synthetic-digests.json`` holds digests made this way).

    python scripts/synth_digest.py --games Breakout,MsPacman --episodes 1 --max-steps 40
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--games", default="Breakout,MsPacman,Seaquest")
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--first-episode", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import ale_py
    from gabril_bench_tasks.atari.synthetic.cli import parse_games
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, episode_digest, record_episode

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)
    settings = SynthSettings(seed=args.seed, max_steps=args.max_steps)
    for game in parse_games(args.games):
        for e in range(args.first_episode, args.first_episode + args.episodes):
            rec = record_episode(game, episode=e, settings=settings)
            print(json.dumps({"game": game, "episode": e, "seed": args.seed, "max_steps": args.max_steps,
                              "steps": len(rec.actions), "return": rec.ret, "digest": episode_digest(rec),
                              "cpu_seconds": round(rec.cpu_seconds, 2)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

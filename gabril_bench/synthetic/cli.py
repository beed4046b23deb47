"""``gabril-bench data synthesize``: write synthetic expert demonstrations with gaze (light module).

Registered by :mod:`gabril_bench.cli.data` through :func:`register_synthesize`. Heavy imports (ale-py, cv2,
torch) happen inside :func:`run_synthesize` and in the worker processes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..cli.argtypes import nonnegative_int, positive_int
from ..errors import ConfigError

__all__ = ["register_synthesize", "run_synthesize", "parse_games"]

DEFAULT_MAX_STEPS = 1000  # keep equal to generate.DEFAULT_MAX_STEPS (not imported: this module stays light)


def register_synthesize(actions: argparse._SubParsersAction) -> None:
    """Add the ``synthesize`` action to the ``data`` sub-subparsers."""
    p = actions.add_parser(
        "synthesize", help="generate synthetic expert demonstrations with synthetic gaze",
        description="Play each game with a look-ahead expert that plans on the ALE emulator, record the protocol "
                    "env (NoFrameskip-v4, sticky 0.25, frameskip 4, 84x84 grey) with a synthetic eye tracker, and "
                    "write OUT/<Game>/num_episodes_<N>_fs4_human.pt in the official GABRIL Atari layout, with a "
                    "<file>.meta.json sidecar marking it synthetic. See docs/synthetic-data.md.",
    )
    p.add_argument("--games", required=True, help="comma-separated game names (e.g. Alien,Breakout) or 'all'")
    p.add_argument("--episodes", type=positive_int, required=True, metavar="N", help="episodes per game")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="base seed (default 0); same seed, same bytes")
    p.add_argument("--max-steps", type=positive_int, default=DEFAULT_MAX_STEPS, metavar="M",
                   help=f"agent steps per episode at most; capped episodes are marked truncated (default "
                        f"{DEFAULT_MAX_STEPS})")
    p.add_argument("--out", required=True, metavar="DIR", help="output data root (files go to DIR/<Game>/)")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="J", help="games generated in parallel (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_synthesize)


def parse_games(spec: str) -> list[str]:
    """``"all"`` or a comma-separated list -> canonical game names (unknown names raise ConfigError)."""
    from ..envs.atari_games import GAMES, canonical_game

    if spec.strip().lower() == "all":
        return list(GAMES)
    games = [canonical_game(g.strip()) for g in spec.split(",") if g.strip()]
    if not games:
        raise ConfigError("--games is empty; give comma-separated names such as Alien,Breakout, or 'all'")
    return list(dict.fromkeys(games))


def _worker(game: str, episodes: int, seed: int, max_steps: int, out: str, queue: Any) -> tuple[str, str, dict]:
    import json

    import ale_py

    from ..data.gabril_atari import sidecar_path
    from .generate import synthesize_game

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no ALE banner per env (this process only)

    pending = [0]

    def tick(n: int) -> None:
        pending[0] += n
        if pending[0] >= 25:
            queue.put(pending[0])
            pending[0] = 0

    path = synthesize_game(game, episodes=episodes, seed=seed, max_steps=max_steps, out_dir=out, progress=tick)
    if pending[0]:
        queue.put(pending[0])
    meta = json.loads(sidecar_path(path).read_text(encoding="utf-8"))
    return game, str(path), meta


def run_synthesize(args: argparse.Namespace) -> int:
    """Generate the requested games (in ``--jobs`` processes) and print one line per written file."""
    import multiprocessing as mp
    import queue as queue_mod
    import threading
    from concurrent.futures import ProcessPoolExecutor

    from ..progress import progress_bar

    games = parse_games(args.games)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps < 1:
        raise ConfigError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    out = Path(args.out).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    total = len(games) * args.episodes * args.max_steps
    bar = progress_bar(total=total, unit="step", desc="synthesize", enabled=not args.no_progress, dynamic_ncols=True)
    results: list[tuple[str, str, dict]] = []
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        q = manager.Queue()
        stop = threading.Event()

        def pump() -> None:
            while not stop.is_set() or not q.empty():
                try:
                    bar.update(q.get(timeout=0.2))
                except queue_mod.Empty:
                    continue
                except (EOFError, OSError):
                    return

        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        try:
            if args.jobs == 1:
                for g in games:
                    results.append(_worker(g, args.episodes, args.seed, args.max_steps, str(out), q))
            else:
                with ProcessPoolExecutor(max_workers=min(args.jobs, len(games)), mp_context=ctx) as pool:
                    futs = [pool.submit(_worker, g, args.episodes, args.seed, args.max_steps, str(out), q)
                            for g in games]
                    results = [f.result() for f in futs]
        finally:
            stop.set()
            thread.join(timeout=5)
            bar.close()
    for game, path, meta in results:
        rets = meta.get("episode_returns", [])
        mean = sum(rets) / len(rets) if rets else float("nan")
        sps = meta.get("agent_steps_per_s") or 0.0
        print(f"{game:<15} {path}  episodes={len(rets)} steps={sum(meta.get('episode_lengths', []))} "
              f"mean_return={mean:.1f} p_repeat={meta.get('p_repeat_action') or 0:.2f} {sps:.0f} steps/s",
              file=sys.stdout)
    return 0

"""``gabril-bench data synthesize``: write synthetic expert demonstrations with gaze (light module).

Contributed to :mod:`gabril_bench.cli.data` through the ``gabril_bench.commands`` entry point
``synthesize = gabril_bench_tasks.atari.synthetic.cli:register_synthesize`` (pyproject.toml). Heavy imports (ale-py,
cv2, torch) happen inside :func:`run_synthesize` and in the worker processes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gabril_bench.cli.argtypes import nonnegative_int, positive_int
from gabril_bench.errors import ConfigError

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
    p.add_argument("-j", "--jobs", type=positive_int, default=None, metavar="J",
                   help="worker processes; the episodes of all games are spread over them (default: one per "
                        "available core, at most the number of episodes). The bytes written do not depend on it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_synthesize)


def parse_games(spec: str) -> list[str]:
    """``"all"`` or a comma-separated list -> canonical game names (unknown names raise ConfigError)."""
    from gabril_bench.envs.atari_games import GAMES, canonical_game

    if spec.strip().lower() == "all":
        return list(GAMES)
    games = [canonical_game(g.strip()) for g in spec.split(",") if g.strip()]
    if not games:
        raise ConfigError("--games is empty; give comma-separated names such as Alien,Breakout, or 'all'")
    return list(dict.fromkeys(games))


def _episode_worker(game: str, episode: int, settings: Any, queue: Any) -> Any:
    """Record one episode in a worker process, reporting steps to ``queue`` in batches."""
    import ale_py

    from .generate import record_episode

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no ALE banner per env (this process only)
    pending = [0]

    def tick(n: int) -> None:
        pending[0] += n
        if pending[0] >= 25:
            queue.put(pending[0])
            pending[0] = 0

    rec = record_episode(game, episode=episode, settings=settings, on_step=tick)
    if pending[0]:
        queue.put(pending[0])
    return rec


def run_synthesize(args: argparse.Namespace) -> int:
    """Generate the requested games (their episodes spread over ``--jobs`` processes); one line per file."""
    import json
    import multiprocessing as mp
    import queue as queue_mod
    import threading
    from concurrent.futures import ProcessPoolExecutor

    from gabril_bench.data.gabril_atari import sidecar_path
    from gabril_bench.progress import progress_bar

    from .generate import _settings, available_cores, record_episode, write_records

    games = parse_games(args.games)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps < 1:
        raise ConfigError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    tasks = [(g, e) for g in games for e in range(args.episodes)]
    jobs = min(args.jobs if args.jobs is not None else available_cores(), len(tasks))
    settings = _settings(args.seed, args.max_steps, None, None)
    out = Path(args.out).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    total = len(tasks) * args.max_steps
    bar = progress_bar(total=total, unit="step", desc="synthesize", enabled=not args.no_progress, dynamic_ncols=True)
    paths: list[tuple[str, Path]] = []

    def finish(game: str, recs: list[Any]) -> None:
        paths.append((game, write_records(game, recs, settings, out)))

    if jobs == 1:
        import ale_py

        ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)
        try:
            for g in games:
                finish(g, [record_episode(g, episode=e, settings=settings, on_step=bar.update)
                           for e in range(args.episodes)])
        finally:
            bar.close()
    else:
        ctx = mp.get_context("spawn")  # the caller may hold torch's thread pools, which do not survive a fork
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
                # One pool over every (game, episode): with 3 games on 2 cores no worker idles while another
                # still has a whole game to do. A game is written as soon as its last episode is in.
                with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                    futs = {g: [pool.submit(_episode_worker, g, e, settings, q) for e in range(args.episodes)]
                            for g in games}
                    for g in games:
                        finish(g, [f.result() for f in futs[g]])
            finally:
                stop.set()
                thread.join(timeout=5)
                bar.close()
    results = [(g, str(p), json.loads(sidecar_path(p).read_text(encoding="utf-8"))) for g, p in paths]
    for game, path, meta in results:
        rets = meta.get("episode_returns", [])
        mean = sum(rets) / len(rets) if rets else float("nan")
        sps = meta.get("agent_steps_per_s") or 0.0
        print(f"{game:<15} {path}  episodes={len(rets)} steps={sum(meta.get('episode_lengths', []))} "
              f"mean_return={mean:.1f} p_repeat={meta.get('p_repeat_action') or 0:.2f} {sps:.0f} steps/s",
              file=sys.stdout)
    return 0

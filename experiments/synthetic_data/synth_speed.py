#!/usr/bin/env python
"""Synthetic data generation speed: agent steps per CPU-second and wall steps/s, old path vs new, 1 vs 2 workers.

Each row records ``--episodes`` episodes of each game (default settings, seed 0, ``--max-steps`` steps at most)
and reports the steps, the CPU seconds of this process and its worker processes together
(``resource.getrusage``; comparable on a loaded machine, unlike wall time), steps per CPU-second, wall seconds
and wall steps/s. Rows: ``old`` = the original code path (``reuse=False``: every rollout and probe emulated from
the root), ``new`` = the rollout tree (the default); both with 1 and 2 worker processes. All rows write the same
episodes; the script checks their digests agree.

    python experiments/synthetic_data/synth_speed.py --games MsPacman,Breakout --episodes 2 --max-steps 300

``--profile`` instead splits the default path's CPU time per game: ALE emulation (``act``), emulator snapshots
(``cloneState``/``restoreState``) and everything else (the planner's Python, the gaze model, the recorded env
steps), which says what bounds it.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time


def _cpu() -> float:
    """CPU seconds of this process and its reaped children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def conditions() -> str:
    """Cores, torch threads and the load average (every speed figure is quoted with them)."""
    try:
        import torch

        threads = torch.get_num_threads()
    except ImportError:
        threads = "n/a"
    from gabril_bench_tasks.atari.synthetic.generate import available_cores

    one, five, fifteen = os.getloadavg()
    return (f"{available_cores()} cores available ({os.cpu_count()} online), torch threads {threads}, "
            f"load average {one:.2f} {five:.2f} {fifteen:.2f}")


def per_game(games: list[str], episodes: int, settings, variant=None) -> int:
    """Old and new path per game (1 worker, this process), with the ratio and whether the bytes agree.

    ``variant``: settings with an opt-in planner variant (``variant_depths``, ``common_tails``); adds that
    planner's columns (it changes the data, so it is compared on speed and return only)."""
    from gabril_bench_tasks.atari.synthetic.generate import (
        RNG_DEPENDENT_GAMES,
        episode_digest,
        record_episode,
    )

    paths = ["old", "new"] + (["variant"] if variant is not None else [])
    extra = " variant steps per CPU-s | variant / old | return old / variant |" if variant is not None else ""
    print("| game | steps | old steps per CPU-s | new steps per CPU-s | new / old | bit-identical |" + extra)
    print("|---|---|---|---|---|---|" + ("---|---|---|" if variant is not None else ""))
    tot = {p: [0, 0.0] for p in paths}
    same_all = True
    for g in games:
        out = {}
        for path in paths:
            steps, cpu, dig, ret = 0, 0.0, [], 0.0
            for e in range(episodes):
                c0 = time.process_time()
                rec = record_episode(g, episode=e, settings=variant if path == "variant" else settings,
                                     reuse=path != "old")
                cpu += time.process_time() - c0
                steps += len(rec.actions)
                ret += rec.ret
                dig.append(episode_digest(rec))
            out[path] = (steps, cpu, dig, ret)
            tot[path][0] += steps
            tot[path][1] += cpu
        (so, co, do, ro_), (sn, cn, dn, _) = out["old"], out["new"]
        same_all &= do == dn
        note = " (original path: RNG-dependent)" if g in RNG_DEPENDENT_GAMES else ""
        line = f"| {g} | {sn} | {so / co:.1f} | {sn / cn:.1f} | {(sn / cn) / (so / co):.2f}{note} | {do == dn} |"
        if variant is not None:
            sh, ch, _, rh = out["variant"]
            line += f" {sh / ch:.1f} | {(sh / ch) / (so / co):.2f} | {ro_:.0f} / {rh:.0f} |"
        print(line, flush=True)
    ro, rn = tot["old"][0] / tot["old"][1], tot["new"][0] / tot["new"][1]
    line = f"| all | {tot['new'][0]} | {ro:.1f} | {rn:.1f} | {rn / ro:.2f} | {same_all} |"
    if variant is not None:
        rh = tot["variant"][0] / tot["variant"][1]
        line += f" {rh:.1f} | {rh / ro:.2f} | |"
    print(line)
    print(f"[conditions] end: {conditions()}")
    return 0 if same_all else 1


class _TimedALE:
    """Forwards to an ``ale_py.ALEInterface`` and sums the CPU time of each method it calls."""

    def __init__(self, ale, seconds: dict[str, float], calls: dict[str, int]) -> None:
        self._ale, self._seconds, self._calls = ale, seconds, calls

    def __getattr__(self, name: str):
        attr = getattr(self._ale, name)
        if not callable(attr):
            return attr
        seconds, calls = self._seconds, self._calls

        def timed(*args, **kwargs):
            c0 = time.process_time()
            try:
                return attr(*args, **kwargs)
            finally:
                seconds[name] = seconds.get(name, 0.0) + time.process_time() - c0
                calls[name] = calls.get(name, 0) + 1

        # kept on the instance, so later calls skip __getattr__ (act runs ~100k times per game: keep it cheap)
        setattr(self, name, timed)
        return timed


def profile(games: list[str], episodes: int, settings) -> int:
    """Per game: where the default path's CPU time goes (the planner's and the probe's emulator calls are timed
    through :class:`_TimedALE`; the recorded env's own steps fall under "rest")."""
    from gabril_bench_tasks.atari.synthetic import expert as expert_mod
    from gabril_bench_tasks.atari.synthetic.generate import record_episode

    seconds: dict[str, float] = {}
    calls: dict[str, int] = {}
    plain_init = expert_mod.LookaheadExpert.__init__

    def timed_init(self, ale, *args, **kwargs):
        plain_init(self, _TimedALE(ale, seconds, calls), *args, **kwargs)

    print("| game | steps | CPU s | emulation (act) | snapshots (clone + restore) | rest | frames emulated per step |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    tot = [0, 0.0, 0.0, 0.0]
    expert_mod.LookaheadExpert.__init__ = timed_init
    try:
        for g in games:
            seconds.clear()
            calls.clear()
            steps, cpu = 0, 0.0
            for e in range(episodes):
                c0 = time.process_time()
                steps += len(record_episode(g, episode=e, settings=settings).actions)
                cpu += time.process_time() - c0
            emu = seconds.get("act", 0.0)
            snap = seconds.get("cloneState", 0.0) + seconds.get("restoreState", 0.0)
            tot = [tot[0] + steps, tot[1] + cpu, tot[2] + emu, tot[3] + snap]
            print(f"| {g} | {steps} | {cpu:.1f} | {emu / cpu:.0%} | {snap / cpu:.0%} | {(cpu - emu - snap) / cpu:.0%} "
                  f"| {calls.get('act', 0) / max(steps, 1):.0f} |", flush=True)
    finally:
        expert_mod.LookaheadExpert.__init__ = plain_init
    n, cpu, emu, snap = tot
    print(f"| all | {n} | {cpu:.1f} | {emu / cpu:.0%} | {snap / cpu:.0%} | {(cpu - emu - snap) / cpu:.0%} | |")
    print(f"[conditions] end: {conditions()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--games", default="MsPacman,Breakout")
    ap.add_argument("--episodes", type=int, default=2, help="per game (2 workers need >= 2 to overlap)")
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--modes", default="old:1,new:1,old:2,new:2", help="comma-separated path:workers rows")
    ap.add_argument("--halving-depths", default="",
                    help="with --per-game: also time the planner with PlannerConfig.halving_depths (e.g. 8,16)")
    ap.add_argument("--halving-keep", type=float, default=0.5)
    ap.add_argument("--common-tails", action="store_true",
                    help="with --per-game: the extra planner column also uses PlannerConfig.common_tails")
    ap.add_argument("--per-game", action="store_true",
                    help="instead: one row per game, old and new path in this process one after the other")
    ap.add_argument("--profile", action="store_true",
                    help="instead: where the default path's CPU time goes, per game")
    args = ap.parse_args(argv)

    import ale_py
    from gabril_bench_tasks.atari.synthetic.cli import parse_games
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, _record_episodes, episode_digest

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)
    games = parse_games(args.games)
    settings = SynthSettings(max_steps=args.max_steps)
    print(f"[conditions] start: {conditions()}")
    print(f"{len(games)} games ({', '.join(games)}) x {args.episodes} episodes, max {args.max_steps} steps\n")
    if args.profile:
        return profile(games, args.episodes, settings)
    if args.per_game:
        variant = None
        if args.halving_depths or args.common_tails:
            import dataclasses

            from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig

            depths = tuple(int(d) for d in args.halving_depths.split(",")) if args.halving_depths else ()
            variant = dataclasses.replace(settings, planner=PlannerConfig(
                halving_depths=depths, halving_keep=args.halving_keep, common_tails=args.common_tails))
            print(f"variant planner: halving_depths={depths}, halving_keep={args.halving_keep}, "
                  f"common_tails={args.common_tails}\n")
        return per_game(games, args.episodes, settings, variant)
    print("| path | workers | steps | CPU s | steps per CPU-s | wall s | wall steps/s |")
    print("|---|---|---|---|---|---|---|")
    digests: dict[str, list[str]] = {}
    rate: dict[str, float] = {}
    for row in args.modes.split(","):
        path, workers = row.split(":")
        c0, t0 = _cpu(), time.perf_counter()
        recs = [r for g in games for r in _record_episodes(g, args.episodes, settings, False, int(workers),
                                                           reuse=path == "new")]
        cpu, wall = _cpu() - c0, time.perf_counter() - t0
        steps = sum(len(r.actions) for r in recs)
        digests[row] = [episode_digest(r) for r in recs]
        rate[row] = steps / cpu
        print(f"| {path} | {workers} | {steps} | {cpu:.1f} | {steps / cpu:.1f} | {wall:.1f} | {steps / wall:.1f} |",
              flush=True)
    same = len({tuple(d) for d in digests.values()}) == 1
    print(f"\nall rows recorded identical episodes: {same}")
    if "old:1" in rate and "new:1" in rate:
        print(f"steps per CPU-second, new / old (1 worker): {rate['new:1'] / rate['old:1']:.2f}x")
    print(f"[conditions] end: {conditions()}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Does synthetic gaze land on action-relevant content? Per game, compared with random points.

For every valid gaze sample at step t >= 1 of an episode (84x84 frames as stored):

* **motion**: mean |frame_t - frame_{t-1}| in a (2r+1)^2 window at the gaze point, versus the same at uniformly
  random points and at *shuffled* gaze (the gaze of a random other step of the same game: same spatial bias,
  wrong moment). Ratio = gaze / baseline.
* **control distance**: distance (normalised units) from the gaze point to the controllable object's centroid
  (from ``<file>.gaze-aux.npz``, where the probe identified one), versus uniform random points; and the share
  of samples within 0.1 of it.

    python experiments/synthetic_data/gaze_relevance.py DATA_ROOT [--games all] [--radius 3]

DATA_ROOT holds ``<Game>/num_episodes_<N>_fs4_human.pt`` files written by ``gabril-bench data synthesize``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def window_means(diff: np.ndarray, xy: np.ndarray, r: int) -> np.ndarray:
    """Mean of ``diff[i]`` (N, H, W) in a (2r+1)^2 window around normalised ``xy[i]``, via an integral image."""
    n, h, w = diff.shape
    ii = np.zeros((n, h + 1, w + 1), dtype=np.float64)
    ii[:, 1:, 1:] = diff.cumsum(1).cumsum(2)
    col = np.clip((xy[:, 0] * w).astype(int), 0, w - 1)
    row = np.clip((xy[:, 1] * h).astype(int), 0, h - 1)
    r0, r1 = np.clip(row - r, 0, h), np.clip(row + r + 1, 0, h)
    c0, c1 = np.clip(col - r, 0, w), np.clip(col + r + 1, 0, w)
    k = np.arange(n)
    s = ii[k, r1, c1] - ii[k, r0, c1] - ii[k, r1, c0] + ii[k, r0, c0]
    return s / ((r1 - r0) * (c1 - c0))


def analyse(path: Path, radius: int, rng: np.random.Generator) -> dict:
    from gabril_bench_tasks.atari.synthetic.generate import aux_path

    from gabril_bench.data.gabril_atari import read_gabril_atari

    demo = read_gabril_atari(path)
    aux = np.load(aux_path(path)) if aux_path(path).is_file() else None
    eid = demo.episode_ids()
    idx = np.arange(demo.num_steps)
    keep = (idx > 0) & (eid == np.roll(eid, 1)) & demo.gaze_valid  # t >= 1 within an episode, valid gaze
    t = idx[keep]
    diff = np.abs(demo.frames[t].astype(np.int16) - demo.frames[t - 1].astype(np.int16)).astype(np.float64)
    gaze = demo.gaze_xy[t].astype(np.float64)
    uni = rng.random(gaze.shape)
    shuf = gaze[rng.permutation(len(gaze))]
    m_g, m_u, m_s = (window_means(diff, p, radius).mean() for p in (gaze, uni, shuf))
    out = {"game": demo.meta.get("game"), "samples": int(len(t)), "motion_gaze": m_g, "motion_uniform": m_u,
           "motion_shuffled": m_s, "ratio_uniform": m_g / m_u if m_u > 0 else float("inf"),
           "ratio_shuffled": m_g / m_s if m_s > 0 else float("inf"),
           "valid_fraction": float(demo.gaze_valid.mean())}
    if aux is not None:
        fix = aux["fixation"].astype(np.int64) + 1_000_000 * eid  # fixation ids restart per episode
        change = np.flatnonzero(np.diff(fix) != 0)
        runs = np.diff(np.concatenate([[-1], change, [len(fix) - 1]]))
        out["dwell_mean"] = float(runs[1:-1].mean()) if len(runs) > 2 else float("nan")
        c = aux["control_xy"][t].astype(np.float64)
        ok = np.isfinite(c).all(axis=1)
        if ok.any():
            d_g = np.linalg.norm(gaze[ok] - c[ok], axis=1)
            d_u = np.linalg.norm(uni[ok] - c[ok], axis=1)
            out.update(control_identified=float(ok.mean()), dist_gaze=float(d_g.mean()),
                       dist_uniform=float(d_u.mean()), near_gaze=float((d_g < 0.1).mean()),
                       near_uniform=float((d_u < 0.1).mean()))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", help="data root with <Game>/num_episodes_<N>_fs4_human.pt")
    ap.add_argument("--games", default="all")
    ap.add_argument("--radius", type=int, default=3, help="window half-size in 84x84 pixels (default 3 -> 7x7)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from gabril_bench_tasks.atari.synthetic.cli import parse_games

    from gabril_bench.data.gabril_atari import find_gabril_atari

    rng = np.random.default_rng(args.seed)
    rows = []
    for g in parse_games(args.games):
        p = find_gabril_atari(args.root, g)
        if p is None:
            print(f"{g}: no file under {args.root}, skipped", file=sys.stderr)
            continue
        rows.append(analyse(p, args.radius, rng))
    print(f"window {2 * args.radius + 1}x{2 * args.radius + 1} px of 84x84; motion = mean |frame_t - frame_t-1|\n")
    print("| game | samples | missing | dwell (samples) | motion at gaze | at uniform | ratio vs uniform "
          "| ratio vs shuffled gaze | dist. to controllable: gaze | uniform | within 0.1: gaze | uniform |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ctrl = (f"{r['dist_gaze']:.3f} | {r['dist_uniform']:.3f} | {r['near_gaze']:.2f} | {r['near_uniform']:.2f}"
                if "dist_gaze" in r else "- | - | - | -")
        print(f"| {r['game']} | {r['samples']} | {100 * (1 - r['valid_fraction']):.1f}% | "
              f"{r.get('dwell_mean', float('nan')):.1f} | {r['motion_gaze']:.2f} | {r['motion_uniform']:.2f} | "
              f"{r['ratio_uniform']:.1f} | {r['ratio_shuffled']:.1f} | {ctrl} |")
    if rows:
        ru = [r["ratio_uniform"] for r in rows if np.isfinite(r["ratio_uniform"])]
        print(f"\nmedian ratio vs uniform: {np.median(ru):.1f} (min {np.min(ru):.1f}, max {np.max(ru):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Regenerate the shipped synthetic data (tasks/atari/synthetic/bundled/) and check it is byte-identical.

A generator change that claims to leave the data unchanged (a speedup) must pass this: it regenerates every
bundled game with the current code into a scratch folder (``--jobs`` worker processes) and compares the
``.pt`` bytes with the shipped gzip, the gaze diagnostics array by array and the per-episode returns.

    python scripts/check_bundle_identical.py --jobs 2
"""

from __future__ import annotations

import argparse
import gzip
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: available cores)")
    args = ap.parse_args(argv)

    from gabril_bench_tasks.atari.synthetic.bundle import BUNDLE_DIR
    from gabril_bench_tasks.atari.synthetic.generate import synthesize_game

    out = Path(tempfile.mkdtemp(prefix="gb-bundle-check-"))
    ok = True
    for folder in sorted(p for p in BUNDLE_DIR.iterdir() if p.is_dir()):
        for gz in sorted(folder.glob("*/num_episodes_*_fs4_human.pt.gz")):
            game, episodes = gz.parent.name, int(gz.name.split("_")[2])
            meta_old = json.loads(Path(str(gz)[: -len(".gz")] + ".meta.json").read_text())
            settings = meta_old["settings"]
            t0 = time.perf_counter()
            path = synthesize_game(game, episodes=episodes, seed=settings["seed"], max_steps=settings["max_steps"],
                                   out_dir=out / folder.name, progress=False, jobs=args.jobs)
            if json.loads(Path(f"{path}.meta.json").read_text())["settings_hash"] != folder.name:
                print(f"{game}: settings hash differs from the bundle's {folder.name} (generator changed)")
                ok = False
                continue
            same_pt = gzip.open(gz, "rb").read() == path.read_bytes()
            aux_new = np.load(f"{path}.gaze-aux.npz")
            aux_old = np.load(str(gz)[: -len(".gz")] + ".gaze-aux.npz")
            same_aux = sorted(aux_new.files) == sorted(aux_old.files) and all(
                np.array_equal(aux_new[k], aux_old[k], equal_nan=True) for k in aux_old.files)
            meta_new = json.loads(Path(f"{path}.meta.json").read_text())
            same_ret = meta_new["episode_returns"] == meta_old["episode_returns"]
            kids = resource.getrusage(resource.RUSAGE_CHILDREN)
            print(f"{game}: .pt identical {same_pt}, aux identical {same_aux}, returns identical {same_ret} "
                  f"({meta_new['episode_returns']}); {time.perf_counter() - t0:.0f} s wall, "
                  f"{meta_new['agent_steps_per_cpu_s']:.1f} steps per CPU-s now vs "
                  f"{meta_old['agent_steps_per_cpu_s']:.1f} when the bundle was made; worker CPU so far "
                  f"{kids.ru_utime + kids.ru_stime:.0f} s", flush=True)
            ok &= same_pt and same_aux and same_ret
    print("bundle reproduced byte for byte" if ok else "bundle NOT reproduced")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""Rebuild the synthetic data shipped with the package (tasks/atari/synthetic/bundled/).

The quickstart (MsPacman) and the ``ci`` suite (Breakout) train on synthetic demonstrations; shipping them
saves the minutes the expert needs to generate them. After any change that bumps ``GENERATOR_VERSION`` or
the data settings of ``BUNDLED`` (tasks/quickstart), run (it generates the data into a scratch data root, then stores it gzip-compressed):

    python scripts/make_bundle.py

and commit the new ``bundled/<settings-hash>/`` folder (remove the old one). ``tests/synthetic/test_bundle.py``
fails while the bundle is out of date.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile

from gabril_bench_tasks.atari.synthetic.bundle import BUNDLE_DIR, write_bundle
from gabril_bench_tasks.atari.synthetic.generate import SynthSettings, ensure_synthetic_dataset, settings_hash


def main() -> None:
    from gabril_bench_tasks.atari.task import SYNTHETIC_SETTINGS
    from gabril_bench_tasks.quickstart import BUNDLED

    p = argparse.ArgumentParser(description="rebuild the bundled quickstart data")
    p.add_argument("--data-root", default=None, help="data root to generate into (default: a scratch folder)")
    args = p.parse_args()
    root = args.data_root or tempfile.mkdtemp(prefix="gb-bundle-")
    wanted = {(game, *SYNTHETIC_SETTINGS[budget]) for game, budget in BUNDLED}
    hashes = {settings_hash(SynthSettings(max_steps=max_steps)) for _, _, max_steps in wanted}
    for old in BUNDLE_DIR.glob("*"):
        if old.is_dir() and old.name not in hashes:
            shutil.rmtree(old)
    for game, episodes, max_steps in sorted(wanted):
        h = settings_hash(SynthSettings(max_steps=max_steps))
        path = ensure_synthetic_dataset(game, episodes=episodes, max_steps=max_steps, data_root=root)
        if int(path.name.split("_")[2]) != episodes:
            raise SystemExit(f"{path} holds more than {episodes} episodes; use an empty --data-root")
        print(write_bundle(path, h, game))


if __name__ == "__main__":
    main()

"""Uniform-random play under a report's own evaluation protocol, so a score can be read against chance.

Published random scores (DQN Zoo, Mnih et al.) are for 30-minute episodes with no-op starts; a cell here is
evaluated over its own episodes, step cap and evaluation seeds. So the report measures random play on
exactly those: for each game, the training seeds of its cells (evaluation seeds derive from them) and the
episodes and step cap they were evaluated with. The digit of the confounded variant is only drawn on the
observation, so random play scores the same in both variants and is measured once per game. Results are
cached in ``<store>/references/random.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["random_scores"]


def _cache_path(store_root: Path) -> Path:
    return Path(store_root) / "references" / "random.json"


def _measure(game: str, seed: int, episodes: int, max_steps: int) -> list[float]:
    import ale_py

    from ..envs.atari import num_actions
    from ..envs.vector_eval import evaluate_atari

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no emulator banner inside a report
    n = num_actions(game)
    rng = np.random.default_rng([seed, 0x5A4D])  # its own stream: the evaluation seeds stay the cells'

    def act(obs: np.ndarray) -> np.ndarray:  # one stream over the batches: in-process keeps the scores stable
        return rng.integers(0, n, size=len(obs))

    return [float(r.score) for r in evaluate_atari(act, game, episodes=episodes, seed=seed,
                                                   max_episode_steps=max_steps, num_workers=0,
                                                   progress=False)]


def random_scores(store_root: Path, block: pd.DataFrame) -> dict[str, tuple[float, int]]:
    """``{game: (mean return of uniform-random play, episodes)}`` for the Atari rows of a report block.

    Per game, one evaluation per (training seed, episodes, step cap) found among its cells; the cap comes
    from each cell's spec (``eval.max_steps``), read through the ``cell`` column.
    """
    from ..atomic import atomic_write_json
    from ..runner.store import ResultStore

    store = ResultStore(store_root)
    path = _cache_path(store_root)
    try:
        cache = json.loads(path.read_text())
    except (OSError, ValueError):
        cache = {}
    caps: dict[str, int] = {}
    for key in block["cell"].unique():
        try:
            caps[key] = int(store.read_spec(key)["eval"]["max_steps"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    per_seed = (block.assign(cap=block["cell"].map(caps)).dropna(subset=["cap"])
                .groupby(["game", "train_seed", "cap"])["episode"].nunique().reset_index())
    out: dict[str, list[float]] = {}
    changed = False
    for row in per_seed.itertuples(index=False):
        ident = f"{row.game}|seed={int(row.train_seed)}|episodes={int(row.episode)}|max_steps={int(row.cap)}"
        if ident not in cache:
            cache[ident] = _measure(str(row.game), int(row.train_seed), int(row.episode), int(row.cap))
            changed = True
        out.setdefault(str(row.game), []).extend(cache[ident])
    if changed:
        try:
            atomic_write_json(path, cache)
        except OSError:  # a read-only store still gets its report
            pass
    return {game: (float(np.mean(v)), len(v)) for game, v in out.items()}

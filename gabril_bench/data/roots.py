"""Where demonstration data lives.

Resolution order of :func:`data_root`:

1. an explicit path (the CLI's ``--data-root``);
2. the environment variable ``GABRIL_BENCH_DATA``;
3. ``~/.cache/gabril-bench/data``.

Inside it the formats keep their official layouts, e.g. ``<root>/<Game>/num_episodes_20_fs4_human.pt``
for GABRIL Atari and ``<root>/bench2drive220/route_<id>/seed_<s>/`` for GABRIL CARLA.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "DEFAULT_ROOT", "data_root"]

ENV_VAR = "GABRIL_BENCH_DATA"
DEFAULT_ROOT = Path("~/.cache/gabril-bench/data")


def data_root(explicit: str | os.PathLike | None = None) -> Path:
    """The data root: ``explicit`` if given, else ``$GABRIL_BENCH_DATA`` if set and non-empty, else the
    default ``~/.cache/gabril-bench/data``. ``~`` is expanded; the folder is not created or checked."""
    if explicit is not None and str(explicit) != "":
        return Path(explicit).expanduser()
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        return Path(env).expanduser()
    return DEFAULT_ROOT.expanduser()

"""Pre-generated data sets that task families ship inside their packages (for ``gabril-bench data list``).

The framework does not know where a task family keeps them: each family declares a function in the
``gabril_bench.shipped_data`` entry-point group (:mod:`gabril_bench.extensions`) that returns its shipped
sets, each a dict ``{"key": <settings hash>, "games": [<name>, ...], "path": <folder>}``. The Atari tasks
declare ``atari = "gabril_bench_tasks.atari.synthetic.bundle:shipped_data"``.
"""

from __future__ import annotations

from typing import Any

from ..extensions import SHIPPED_DATA_GROUP, load_group, warn_broken

__all__ = ["shipped_data", "REQUIRED_KEYS"]

#: What ``data list`` prints of a shipped set.
REQUIRED_KEYS = ("key", "games", "path")


def shipped_data() -> list[dict[str, Any]]:
    """Every shipped data set of the installed task families, in entry-point name order."""
    out: list[dict[str, Any]] = []
    for c in load_group(SHIPPED_DATA_GROUP):
        try:
            sets = [dict(s) for s in c.obj()]
            missing = sorted({k for s in sets for k in REQUIRED_KEYS if k not in s})
            if missing:
                raise ValueError(f"a shipped data set lacks {', '.join(missing)}")
        except Exception as exc:  # one broken family must not hide the others
            warn_broken(SHIPPED_DATA_GROUP, c.name, c.value, c.distribution, exc)
            continue
        out.extend(sets)
    return out

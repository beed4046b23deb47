"""Extension points that plugin distributions fill through entry points, besides the registry's specs.

Entry-point groups (a third-party package adds its own entries to the same groups):

* ``gabril_bench.commands``: ``<action> = "module:function"``; ``function(actions)`` adds the action
  ``gabril-bench data <action>`` to the ``data`` sub-subparsers (:mod:`gabril_bench.cli.data`). The Atari
  tasks contribute ``synthesize``. The function must be light: heavy imports go inside the action's ``func``.
* ``gabril_bench.shipped_data``: ``<name> = "module:function"``; ``function()`` returns the pre-generated
  data sets the distribution ships inside its package (:mod:`gabril_bench.data.shipped`, for
  ``gabril-bench data list``).

Entries are read only when their point is used (building the ``data`` parser, listing holdings), never at
``import gabril_bench``. One that fails to load is skipped with a one-line warning naming its distribution,
so that a broken plugin does not take every command down with it. ``GABRIL_BENCH_DISABLE_PLUGINS=1`` loads
only gabril-bench's own entries, as for the registry.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from .registry import BUILTIN_DISTRIBUTION, DISABLE_ENV

__all__ = ["COMMANDS_GROUP", "SHIPPED_DATA_GROUP", "Contribution", "load_group", "warn_broken"]

COMMANDS_GROUP = "gabril_bench.commands"
SHIPPED_DATA_GROUP = "gabril_bench.shipped_data"


@dataclass(frozen=True)
class Contribution:
    """One loaded entry point: its name, the distribution that declared it, its target and the loaded object."""

    name: str
    distribution: str
    value: str
    obj: Any


def warn_broken(group: str, name: str, value: str, distribution: str, exc: BaseException) -> None:
    """Say in one line that a contributed entry was skipped, who declared it and how to get rid of it."""
    warnings.warn(
        f"{group} entry point {name!r} = {value!r} from distribution {distribution!r} was skipped: {exc}. "
        f"Fix or uninstall that package, or set {DISABLE_ENV}=1.",
        RuntimeWarning, stacklevel=3,
    )


def load_group(group: str) -> list[Contribution]:
    """The entries of ``group``, loaded, sorted by name; broken ones are skipped with a warning."""
    only_builtin = os.environ.get(DISABLE_ENV, "").strip() not in ("", "0", "false", "False")
    seen: set[tuple[str, str, str]] = set()
    out = []
    for ep in sorted(metadata.entry_points(group=group), key=lambda e: (e.name, e.value)):
        dist = ep.dist.name if ep.dist is not None else "<unknown>"
        if (dist, ep.name, ep.value) in seen:  # the same distribution visible twice on sys.path
            continue
        seen.add((dist, ep.name, ep.value))
        if only_builtin and dist.replace("_", "-") != BUILTIN_DISTRIBUTION:
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # a broken third-party plugin must say who it is
            warn_broken(group, ep.name, ep.value, dist, exc)
            continue
        out.append(Contribution(ep.name, dist, ep.value, obj))
    return out

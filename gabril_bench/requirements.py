"""External requirements a task may declare (for example a CARLA server), checked without heavy imports.

Checkers register here by name; the driving package adds ``carla-server``.
"""

from __future__ import annotations

from collections.abc import Callable

# name -> callable returning (ok, reason)
CHECKERS: dict[str, Callable[[], tuple[bool, str]]] = {}


def _carla_server() -> tuple[bool, str]:
    try:
        from gabril_bench_tasks.carla.config import check_carla_server
    except ImportError:
        return False, "CARLA support is not installed in this build of gabril-bench"
    return check_carla_server()


CHECKERS["carla-server"] = _carla_server


def check_requirements(requires: tuple[str, ...] | list[str]) -> tuple[bool, str]:
    """(True, "") if every named requirement is met here, else (False, the first reason)."""
    for name in requires:
        checker = CHECKERS.get(name)
        if checker is None:
            return False, f"unknown requirement {name!r}"
        ok, reason = checker()
        if not ok:
            return False, reason
    return True, ""

"""External requirements a task may declare (for example a CARLA server), checked without heavy imports.

Checkers register here by name, with :func:`register_checker`, from the task package that declares the
requirement when its specs load (the CARLA tasks register ``carla-server``): a ``TaskSpec.requires`` name is
known once the registry has read the specs that use it.
"""

from __future__ import annotations

from collections.abc import Callable

Checker = Callable[[], tuple[bool, str]]

# name -> callable returning (ok, reason)
CHECKERS: dict[str, Checker] = {}


def register_checker(name: str, checker: Checker) -> None:
    """Make requirement ``name`` checkable: ``checker()`` returns ``(True, "")`` when it is met here, else
    ``(False, reason-with-fix)``. It must be cheap and import nothing heavy (plans and listings call it).
    Registering a name again replaces its checker (a module reloaded in a test registers anew)."""
    CHECKERS[name] = checker


def check_requirements(requires: tuple[str, ...] | list[str]) -> tuple[bool, str]:
    """(True, "") if every named requirement is met here, else (False, the first reason)."""
    for name in requires:
        checker = CHECKERS.get(name)
        if checker is None:
            return False, (f"unknown requirement {name!r}: no loaded task package registers a checker for it "
                           "(gabril_bench.requirements.register_checker)")
        ok, reason = checker()
        if not ok:
            return False, reason
    return True, ""

"""Executors: how pending cells get run. All call the same stateless :func:`run_cell`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..errors import ConfigError
from .cell import run_cell


class Executor:
    """Runs ``run_cell(store, key)`` for every key; returns key -> final state."""

    name = "base"

    def run(self, store_root: Path, keys: Sequence[str], *, progress: bool = True) -> dict[str, str]:
        raise NotImplementedError


class InProcessExecutor(Executor):
    """Cells one after another in this process (the default; debugger friendly)."""

    name = "inprocess"

    def run(self, store_root: Path, keys: Sequence[str], *, progress: bool = True) -> dict[str, str]:
        results = {}
        for i, key in enumerate(keys, 1):
            if progress:
                print(f"[{i}/{len(keys)}] cell {key}", flush=True)
            results[key] = run_cell(store_root, key, progress=progress)
            if progress:
                print(f"[{i}/{len(keys)}] cell {key}: {results[key]}", flush=True)
        return results


EXECUTORS: dict[str, type[Executor]] = {"inprocess": InProcessExecutor}


def get_executor(name: str, **options) -> Executor:
    if name not in EXECUTORS:
        raise ConfigError(f"unknown executor {name!r}; available: {sorted(EXECUTORS)}")
    return EXECUTORS[name](**options)

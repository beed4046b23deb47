"""A cell spec's budget and data request: what the grid, the cells and the checkpoint loader share (few imports)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..cell_spec import CellSpec
from ..task import CostHint, DataRequest
from ..training.budgets import Budget, resolve_budget


def data_request_for(task_spec, budget: Budget, data_root: str | None) -> DataRequest:
    """The demonstrations a task loads for ``budget`` (its options may override the episode count)."""
    opts = task_spec.options
    return DataRequest(
        data_root=Path(data_root) if data_root else None,
        num_episodes=opts.get("num_episodes", budget.num_episodes),
        gaze_fraction=float(opts.get("gaze_fraction", 1.0)),
        budget=budget.name,
    )


def cell_budget(spec: CellSpec | Mapping[str, Any]) -> Budget:
    """The spec's budget with its overrides (``train``) applied: the same resolution as the cell's identity.

    A cell run resolves it once, in :func:`~gabril_bench.runner.cell_context.resolve_cell`; this takes a
    :class:`CellSpec` or its JSON document (scripts and tools read spec.json files)."""
    if isinstance(spec, CellSpec):
        return resolve_budget(spec.budget, spec.train)
    return resolve_budget(spec["budget"], spec.get("train"))


def training_samples(ident: dict[str, Any], budget: Budget, hint: CostHint | None = None) -> float | None:
    """An upper bound of a cell's training samples per epoch from its data identity (None: unknown); ``hint``:
    the task's :meth:`~gabril_bench.task.Task.cost_hint`."""
    if ident.get("source") == "synthetic" and "max_steps" in ident:  # Atari
        return 0.95 * ident["episodes"] * ident["max_steps"]
    if ident.get("source") == "synthetic" and "episodes_per_route" in ident:  # embedded driving
        cap = ident.get("max_demo_steps")
        if cap is None:  # whole routes (quick and paper budgets): at most the task's longest route
            cap = hint.demo_steps if hint is not None and hint.demo_steps is not None else 500
        return 0.95 * ident["episodes_per_route"] * len(ident.get("train_routes", [1])) * cap
    if ident.get("source") == "real" and ident.get("bytes"):
        return 0.95 * ident["bytes"] / (84 * 84)  # uint8 84x84 frames dominate a GABRIL Atari file
    return None

"""The data request of a cell: which demonstrations a task loads for a budget (shared by the grid and cells)."""

from __future__ import annotations

from pathlib import Path

from ..task import DataRequest
from ..training.budgets import Budget


def data_request_for(task_spec, budget: Budget, data_root: str | None) -> DataRequest:
    """The demonstrations a task loads for ``budget`` (its options may override the episode count)."""
    opts = task_spec.options
    return DataRequest(
        data_root=Path(data_root) if data_root else None,
        num_episodes=opts.get("num_episodes", budget.num_episodes),
        gaze_fraction=float(opts.get("gaze_fraction", 1.0)),
        budget=budget.name,
    )

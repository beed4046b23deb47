"""Evaluation at intermediate epochs (the official script evaluates every ``eval_interval`` = 100 epochs).

Off by default. With ``gabril-bench run --eval-every N`` a cell's ``eval`` identity gets ``"every": N`` and,
after every N-th epoch before the last, the current policy is evaluated under the cell's protocol (same
episodes, seeds and step cap as the final evaluation). Those rows, one per episode with an ``epoch``
column, go to ``<cell>/intermediate_episodes.csv`` **beside** the final rows: ``episodes.parquet`` keeps
only the final checkpoint's rows, so everything that reads a store (report, stats, regression) is
unchanged, and the report uses the final checkpoint and says so (naming the intermediate epochs stored).

Evaluating does not disturb training: the torch RNG state is saved and restored around it and the method
goes back to ``train()`` mode. A run resumed from its per-epoch state keeps the rows written before the
interruption (an evaluation cut short by the interruption is lost: its weights were not kept).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..cell_spec import CellSpec
    from ..training.context import ResolvedCell

INTERMEDIATE_FILE = "intermediate_episodes.csv"


def eval_every(spec: CellSpec) -> int | None:
    """The cell's intermediate-evaluation interval in epochs, or None (the default: final checkpoint only)."""
    every = (spec.eval or {}).get("every")
    return int(every) if every else None


def checkpoint_epochs(epochs: int, every: int | None) -> list[int]:
    """The epochs evaluated besides the final one: every ``every``-th before the last (none without ``every``)."""
    if not every:
        return []
    return list(range(every, epochs, every))


def intermediate_evaluator(cell: ResolvedCell, *, method: Any, device: Any, cell_dir: Path, fresh: bool,
                           progress: bool = False) -> Callable[[int, dict[str, float]], None] | None:
    """The ``on_epoch`` callback of :func:`~gabril_bench.training.engine.train_method` for this cell, or None.

    ``fresh`` (no training state to resume from) removes rows an earlier attempt left behind."""
    every = eval_every(cell.spec)
    epochs = cell.budget.epochs
    path = Path(cell_dir) / INTERMEDIATE_FILE
    if fresh and path.exists():
        path.unlink()
    if every is None:
        return None
    checkpoints = set(checkpoint_epochs(epochs, every))  # the final checkpoint is the cell's own evaluation

    def on_epoch(epoch: int, _logs: dict[str, float]) -> None:
        if epoch not in checkpoints:
            return
        import pandas as pd
        import torch

        from ..training.engine import policy_fn
        from .episode_rows import episode_row

        cpu_state = torch.get_rng_state()
        cuda_state = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None
        try:
            episodes = cell.task.evaluate(policy_fn(method, device), episodes=int(cell.spec.eval["episodes"]),
                                          seed=cell.seed, max_steps=int(cell.spec.eval["max_steps"]),
                                          progress=progress)
        finally:
            method.train()
            torch.set_rng_state(cpu_state)
            if cuda_state is not None:
                torch.cuda.set_rng_state_all(cuda_state)
        doc, demo = cell.spec.to_json(), cell.demo()
        rows = pd.DataFrame([{**episode_row(doc, cell.tspec, demo, ep), "epoch": epoch} for ep in episodes])
        old = read_intermediate(cell_dir)
        if not old.empty:
            rows = pd.concat([old[old["epoch"] != epoch], rows], ignore_index=True)
        from ..atomic import atomic_write_bytes

        # through the atomic writer: a fixed temporary name could be a planted link written through
        atomic_write_bytes(path, rows.to_csv(index=False).encode())

    return on_epoch


def read_intermediate(cell_dir: Path):
    """The intermediate rows of a cell (a DataFrame with an ``epoch`` column; empty when there are none)."""
    import pandas as pd

    path = Path(cell_dir) / INTERMEDIATE_FILE
    if not path.is_file():
        return pd.DataFrame()
    return pd.read_csv(path)


def intermediate_epochs(store: Any, keys) -> list[int]:
    """The epochs with intermediate evaluations stored among the cells ``keys`` (sorted, unique)."""
    epochs: set[int] = set()
    for key in keys:
        rows = read_intermediate(store.cell_dir(key))
        if not rows.empty:
            epochs.update(int(e) for e in rows["epoch"].unique())
    return sorted(epochs)


def checkpoint_note(store: Any, keys) -> str:
    """The report's checkpoint statement: the final epoch, and which intermediate epochs are stored beside it."""
    epochs = intermediate_epochs(store, keys)
    if not epochs:
        return "checkpoint: final epoch"
    return (f"checkpoint: final epoch (scores of intermediate checkpoints at epochs {epochs} are stored beside "
            f"it in each cell's {INTERMEDIATE_FILE}; not used here)")

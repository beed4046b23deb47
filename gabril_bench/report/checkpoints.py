"""Which evaluated checkpoints a cell's score comes from: the final one (the paper's), or the last K.

A cell trained with intermediate evaluations (``--eval-every``, or a budget's ``eval_every``) keeps the
episodes of every evaluated checkpoint (runner/intermediate.py). ``report --checkpoints last:K`` scores each
cell by the mean over its last K evaluated checkpoints: the final one and the K-1 before it, each with the
same episodes and evaluation seeds. On short CPU budgets the score moves a lot from checkpoint to checkpoint
(docs/budgets.md), so averaging late checkpoints shrinks the spread between training seeds; the paper's
protocol, and the default, is the final checkpoint alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from ..errors import ConfigError
from ..stats.degenerate import CHECKPOINT_COLUMN

#: Columns that are the same on every row of a cell: taken from its final rows, so intermediate rows (read
#: back from CSV, where an empty JSON field becomes NaN) carry exactly the final rows' values.
_CELL_COLUMNS = ("cell", "task", "domain", "game", "variant", "method", "params_hash", "params", "budget",
                 "train", "train_seed", "data_source")


@dataclass(frozen=True)
class CheckpointChoice:
    """How many of a cell's last evaluated checkpoints its score averages (1: the final one only)."""

    last: int = 1

    @property
    def final_only(self) -> bool:
        return self.last == 1

    def describe(self, epochs: list[int]) -> str:
        if self.final_only:
            return "checkpoint: final epoch"
        return (f"checkpoints: score = mean over each cell's last {self.last} evaluated checkpoints "
                f"(epochs {', '.join(map(str, epochs))}), the same episodes at each (--checkpoints last:{self.last})")


def parse_checkpoints(text: str) -> CheckpointChoice:
    """``final`` or ``last:K`` (K >= 1) as a :class:`CheckpointChoice`; a clear ConfigError otherwise."""
    value = str(text).strip().lower()
    if value == "final":
        return CheckpointChoice(1)
    head, sep, count = value.partition(":")
    if head == "last" and sep and count.isdigit() and int(count) >= 1:
        return CheckpointChoice(int(count))
    raise ConfigError(f"--checkpoints {text!r}: expected 'final' (the paper's final checkpoint) or 'last:K' "
                      "(the mean over each cell's last K evaluated checkpoints, e.g. last:3)")


def _cell_epochs(store, key: str) -> int:
    from ..runner.data_request import cell_budget

    return int(cell_budget(store.read_spec(key)).epochs)


def late_checkpoint_rows(store, df: pd.DataFrame, choice: CheckpointChoice) -> tuple[pd.DataFrame, list[int]]:
    """``df`` (the final rows of done cells) with each cell's rows of its ``choice.last - 1`` latest
    intermediate checkpoints added, and the sorted epochs used across the cells. Each row names its
    checkpoint's epoch in ``checkpoint_epoch``, so a degenerate flag at any one checkpoint is the cell's.

    Every cell must have that many checkpoints: a score averaged over 3 checkpoints for one method and 1 for
    another would not be comparable, so a shortfall is an error naming the cells and the fix."""
    from ..runner.intermediate import read_intermediate

    if choice.final_only or df.empty:
        return df, []
    parts, epochs, short = [], set(), []
    for key, final in df.groupby("cell", sort=True):
        key = str(key)
        last_epoch = _cell_epochs(store, key)
        inter = read_intermediate(store.cell_dir(key))
        earlier = sorted({int(e) for e in inter["epoch"]} - {last_epoch}) if not inter.empty else []
        if len(earlier) < choice.last - 1:
            first = final.iloc[0]
            short.append(f"{first['task']} / {first['method']} / seed {int(first['train_seed'])} "
                         f"(checkpoints at epochs {earlier + [last_epoch]})")
            continue
        chosen = earlier[len(earlier) - (choice.last - 1):]
        rows = inter[inter["epoch"].isin(chosen)].rename(columns={"epoch": CHECKPOINT_COLUMN})
        for column in _CELL_COLUMNS:
            if column in final.columns:
                rows[column] = final[column].iloc[0]
        rows = rows[[c for c in final.columns if c in rows.columns] + [CHECKPOINT_COLUMN]]
        final = final.assign(**{CHECKPOINT_COLUMN: last_epoch})
        parts += [final, rows.astype(final.dtypes.to_dict())]
        epochs.update(chosen + [last_epoch])
    _refuse_shortfall(choice, short, "cell", "Train them with intermediate evaluations (`gabril-bench run "
                      "--eval-every N`, or a budget with eval_every such as paper-cpu), or report with --checkpoints "
                      "final.")
    return pd.concat(parts, ignore_index=True), sorted(epochs)


def _refuse_shortfall(choice: CheckpointChoice, short: list[str], what: str, fix: str) -> None:
    """A ConfigError naming the cells (up to 5) that evaluated fewer than ``choice.last`` checkpoints."""
    if short:
        raise ConfigError(f"--checkpoints last:{choice.last}: {len(short)} {what}{'s' if len(short) != 1 else ''} "
                          f"evaluated fewer than {choice.last} checkpoints: " + "; ".join(short[:5])
                          + ("; ..." if len(short) > 5 else "") + f". {fix}")


def late_regime_rows(rows: pd.DataFrame, choice: CheckpointChoice) -> pd.DataFrame:
    """The regime report's rows (every checkpoint of each BC cell, with ``epoch``, ``val_acc`` and
    ``val_copy_acc``) cut to each cell's last ``choice.last`` checkpoints, relabelled as one checkpoint
    ``"last K (E1-E2)"`` whose held-out accuracies are the means over those epochs. A cell with fewer
    checkpoints is an error naming it and the fix, as in :func:`late_checkpoint_rows`."""
    parts, short = [], []
    for _, cell in rows.groupby("cell", sort=True):
        epochs = sorted(int(e) for e in cell["epoch"].unique())
        if len(epochs) < choice.last:
            first = cell.iloc[0]
            short.append(f"{first['task']} / seed {int(first['train_seed'])} (checkpoints at epochs {epochs})")
            continue
        chosen = epochs[-choice.last:]
        part = cell[cell["epoch"].isin(chosen)].copy()
        part[CHECKPOINT_COLUMN] = part["epoch"].astype(int)
        per_epoch = part.groupby("epoch")[["val_acc", "val_copy_acc"]].first()
        for column in ("val_acc", "val_copy_acc"):
            part[column] = float(per_epoch[column].mean())
        part["epoch"] = f"last {choice.last} ({chosen[0]}-{chosen[-1]})"
        parts.append(part)
    _refuse_shortfall(choice, short, "BC cell", "Train them with `gabril-bench run --eval-every N`, or drop "
                      "--checkpoints.")
    return pd.concat(parts, ignore_index=True) if parts else rows.iloc[0:0]

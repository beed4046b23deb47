"""Action statistics of demonstrations: how much the previous action gives away the next one.

These are the numbers that decide how strong the confounder's shortcut is (the digit shows the previous
action), so they are measured for every synthetic data set and compared with human play in
docs/synthetic-data.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["action_statistics"]


def _runs(actions: np.ndarray) -> np.ndarray:
    """Lengths of the runs of equal consecutive actions."""
    if len(actions) == 0:
        return np.zeros(0, dtype=np.int64)
    change = np.flatnonzero(actions[1:] != actions[:-1]) + 1
    bounds = np.concatenate([[0], change, [len(actions)]])
    return np.diff(bounds)


def action_statistics(episodes: Sequence[np.ndarray], num_actions: int, noop: int = 0) -> dict[str, float]:
    """Per-data-set statistics of discrete action sequences (one array per episode).

    * ``noop_share``: fraction of steps whose action is ``noop``;
    * ``episodes_opening_with_noop``: fraction of episodes whose first action is ``noop``;
    * ``opening_noop_steps``: mean length of the NOOP run an episode opens with (0 if it opens otherwise);
    * ``p_repeat``: P(a_t = a_{t-1});
    * ``mean_run_length``: mean length of runs of one action;
    * ``prev_action_accuracy``: accuracy of the best predictor of a_t from a_{t-1} alone (for each previous
      action, its most frequent successor, fitted and scored on the same data: the confounder's ceiling);
    * ``majority_accuracy``: accuracy of always predicting the most frequent action (the floor).
    """
    eps = [np.asarray(e, dtype=np.int64) for e in episodes if len(e) > 0]
    if not eps:
        raise ValueError("action_statistics needs at least one non-empty episode")
    allv = np.concatenate(eps)
    prev = np.concatenate([e[:-1] for e in eps])
    nxt = np.concatenate([e[1:] for e in eps])
    runs = np.concatenate([_runs(e) for e in eps])
    opening = [int(_runs(e)[0]) if e[0] == noop else 0 for e in eps]
    joint = np.zeros((num_actions, num_actions), dtype=np.int64)
    np.add.at(joint, (prev, nxt), 1)
    pairs = max(len(prev), 1)
    counts = np.bincount(allv, minlength=num_actions)
    return {
        "steps": int(len(allv)),
        "episodes": len(eps),
        "noop_share": float(np.mean(allv == noop)),
        "episodes_opening_with_noop": float(np.mean([e[0] == noop for e in eps])),
        "opening_noop_steps": float(np.mean(opening)),
        "p_repeat": float(np.mean(prev == nxt)) if len(prev) else float("nan"),
        "mean_run_length": float(runs.mean()),
        "prev_action_accuracy": float(joint.max(axis=1).sum() / pairs) if len(prev) else float("nan"),
        "majority_accuracy": float(counts.max() / len(allv)),
    }

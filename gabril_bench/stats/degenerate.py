"""Degenerate results: flagged wherever they are shown, never averaged in silently.

The flags are computed here, from episode rows: the runner records a cell's flags in its status, ``status`` and
``report --json`` list them, and :mod:`gabril_bench.report.degenerate` marks them in the tables.

Flags of one cell (its evaluation episode rows):

* ``constant-action``: the policy's most frequent action covers at least 99% of all its evaluation steps,
  length-weighted over the episodes. Each episode records its ``top_action`` and ``top_action_share``
  (gabril_bench.envs.vector_eval); the count of action ``a`` is the sum of ``share x length`` over the
  episodes whose top action is ``a``. Rows from before ``top_action`` was recorded only know the share: then
  the flag means that every episode is at least 99% one action (length-weighted). Episodes without action
  statistics (driving) are left out of the check.
* ``constant-score``: at least 2 evaluation episodes, and all of them returned exactly the same score
  (each episode has its own evaluation seed, so a working policy rarely does that).

Flag of a group of cells (by default a (task, method, params, budget overrides) group over training seeds):

* ``constant-score``: at least 2 episodes in the group, and all episodes of all training seeds gave the same
  score.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

CONSTANT_ACTION = "constant-action"
CONSTANT_SCORE = "constant-score"
#: The share of evaluation steps the most frequent action must reach for ``constant-action``.
ACTION_SHARE_THRESHOLD = 0.99
#: Episode-row columns that identify a (task, method, params) group across training seeds.
GROUP_COLUMNS = ("task", "method", "params_hash", "train", "budget")
#: What the flags mean, for footnotes and help texts.
FLAG_MEANINGS = {
    CONSTANT_ACTION: f"one action covers at least {ACTION_SHARE_THRESHOLD:.0%} of the policy's evaluation steps",
    CONSTANT_SCORE: "every evaluation episode returned exactly the same score",
}


def _records(rows: Any) -> list[dict[str, Any]]:
    """Episode rows (a DataFrame or dicts) as dicts with ``score``, ``length`` and a parsed ``extra``."""
    if hasattr(rows, "to_dict"):
        rows = rows.to_dict("records")
    out = []
    for row in rows:
        extra = row.get("extra")
        if isinstance(extra, str):
            extra = json.loads(extra) if extra else {}
        out.append({"score": row.get("score"), "length": row.get("length"), "extra": extra or {}})
    return out


def _constant_score(scores: Sequence[Any]) -> bool:
    values = [float(s) for s in scores if s is not None]
    # NaN != NaN, so NaN scores never count as constant
    return len(values) >= 2 and len(values) == len(scores) and all(v == values[0] for v in values)


def top_action_share(rows: Any) -> float | None:
    """Share of all evaluation steps taken by the most frequent action (None: no action statistics)."""
    counts: dict[Any, float] = {}
    steps = 0
    for i, rec in enumerate(_records(rows)):
        share = rec["extra"].get("top_action_share")
        length = rec["length"]
        if share is None or not length:
            continue  # driving episodes carry no action statistics
        top = rec["extra"].get("top_action")
        # Older rows do not say which action: count the episode's top action as its own.
        label = ("action", top) if top is not None else ("episode", i)
        counts[label] = counts.get(label, 0.0) + round(float(share) * int(length))
        steps += int(length)
    if not steps:
        return None
    if any(label[0] == "episode" for label in counts):
        return sum(counts.values()) / steps  # each episode's own top action (see the module docstring)
    return max(counts.values()) / steps


def cell_flags(rows: Any) -> list[str]:
    """The flags of one cell from its evaluation episode rows (a DataFrame or dicts), in a fixed order."""
    records = _records(rows)
    flags = []
    share = top_action_share(records)
    if share is not None and share >= ACTION_SHARE_THRESHOLD:
        flags.append(CONSTANT_ACTION)
    if _constant_score([r["score"] for r in records]):
        flags.append(CONSTANT_SCORE)
    return flags


def group_flags(rows: Any) -> list[str]:
    """The flags of a group of cells (all training seeds): ``constant-score`` if every episode scored the same."""
    return [CONSTANT_SCORE] if _constant_score([r["score"] for r in _records(rows)]) else []


#: A per-episode frame that holds several evaluated checkpoints of a cell names each row's in this column
#: (``report --checkpoints last:K``); a flag at any one checkpoint is then the cell's.
CHECKPOINT_COLUMN = "checkpoint_epoch"


def flag_cells(df) -> dict[str, list[str]]:
    """``{cell key: flags}`` for every cell in a per-episode frame (empty lists for healthy cells)."""
    if df.empty:
        return {}
    if CHECKPOINT_COLUMN not in df.columns:
        return {str(key): cell_flags(block) for key, block in df.groupby("cell", sort=True)}
    found: dict[str, set[str]] = {}
    for (key, _), block in df.groupby(["cell", CHECKPOINT_COLUMN], sort=True):
        found.setdefault(str(key), set()).update(cell_flags(block))
    return {key: [f for f in (CONSTANT_ACTION, CONSTANT_SCORE) if f in flags] for key, flags in found.items()}


def flag_groups(df, by: Iterable[str] = GROUP_COLUMNS) -> dict[tuple, list[str]]:
    """``{group values: flags}`` for every group of a per-episode frame (missing ``by`` columns count as empty)."""
    if df.empty:
        return {}
    by = list(by)
    df = df.assign(**{c: "" for c in by if c not in df.columns})
    df = df.assign(**{c: df[c].fillna("") for c in by})
    return {tuple(k if isinstance(k, tuple) else (k,)): group_flags(block)
            for k, block in df.groupby(by, sort=True)}


def describe(flags: Iterable[str]) -> str:
    """``"constant-action, constant-score"``."""
    return ", ".join(flags)


def meanings(flags: Iterable[str]) -> str:
    """``"constant-action = ...; constant-score = ..."`` for the given flags."""
    return "; ".join(f"{f} = {FLAG_MEANINGS.get(f, f)}" for f in sorted(set(flags)))


def summary(flags_by_key: Mapping[Any, list[str]]) -> dict[Any, list[str]]:
    """Only the flagged entries of a ``{key: flags}`` mapping."""
    return {k: v for k, v in flags_by_key.items() if v}

"""The done cells of a store's confounded Atari tasks, labelled as the score tables label methods, and how a
table measured on them prints.

Shared by ``gabril-bench report --metrics without-digit`` and ``--metrics digit-attention``
(:mod:`gabril_bench.report.cross_eval`, :mod:`gabril_bench.report.region_attention`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ..errors import ConfigError


@dataclass(frozen=True)
class ConfoundedCell:
    """One done cell of a confounded Atari task."""

    key: str
    spec: dict[str, Any]
    game: str
    task: str
    method: str  # the score tables' label: ``gabril``, ``gabril[lam=100.0]``, ``bc@epochs=2``
    seed: int


def confounded_cells(store, games: set[str] | None = None) -> list[ConfoundedCell]:
    """The done cells of ``store`` whose task draws the previous action's digit (variant ``confounded``),
    optionally only of ``games``; sorted by key. A store with none is one :class:`ConfigError` line."""
    specs = []
    for key in sorted(store.iter_done()):
        spec = store.read_spec(key)
        options = spec.get("task_options") or {}
        if options.get("variant") != "confounded" or (games and options.get("game") not in games):
            continue
        specs.append(spec)
    if not specs:
        which = f" of {', '.join(sorted(games))}" if games else ""
        raise ConfigError(f"store {store.root} has no done cells of a confounded Atari task{which}; train some "
                          "first, e.g. `gabril-bench run --tasks Breakout-confounded-v0 --methods bc,gabril "
                          f"--store {store.root}`")
    labels = _method_labels(specs)
    return [ConfoundedCell(key=s["key"], spec=s, game=str(s["task_options"]["game"]), task=str(s["task"]),
                           method=label, seed=int(s["seed"])) for s, label in zip(specs, labels)]


def _method_labels(specs: list[dict[str, Any]]) -> list[str]:
    # the score tables' rule, so a row here names its method as the score row it explains
    from ..stats.columns import method_columns

    frame = pd.DataFrame([{"method": s["method"], "domain": s.get("domain", "atari"),
                           "params": json.dumps(s.get("params") or {}, sort_keys=True),
                           "params_hash": s.get("params_hash", ""),
                           "train": json.dumps(s["train"], sort_keys=True) if s.get("train") else ""}
                          for s in specs])
    return [str(label) for label in method_columns(frame)]


def spread(values) -> tuple[float, float]:
    """(mean, sample sd over seeds; NaN for one seed) of ``values``."""
    series = pd.Series(list(values), dtype=float)
    return float(series.mean()), float(series.std(ddof=1)) if len(series) > 1 else float("nan")


def mean_sd(mean: float, sd: float, digits: int) -> str:
    """``12.3 ± 4.5``; the mean alone where there is no sd (one seed)."""
    text = f"{mean:.{digits}f}"
    return text + (f" ± {sd:.{digits}f}" if sd == sd else "")  # NaN != NaN


def render_report(table: pd.DataFrame, *, fmt: str, title: str, notes: list[str], header: list[str],
                  rows: list[list[str]]) -> str:
    """``table`` as the report prints it: markdown (title, notes, ``header`` and ``rows``), LaTeX (the same,
    notes as comments), CSV (the raw columns of ``table``) or JSON (its records)."""
    from .tables import _render

    if fmt == "json":
        return table.to_json(orient="records", indent=2) + "\n"
    if fmt == "csv":  # a list (each seed's value) stays one field
        return table.apply(lambda col: col.map(lambda v: ";".join(f"{x:g}" for x in v) if isinstance(v, list)
                                               else v)).to_csv(index=False)
    if fmt == "latex":
        body = [[c.replace("_", "\\_").replace("±", "$\\pm$") for c in r] for r in rows]
        return f"% {title}\n" + "".join(f"% {n}\n" for n in notes) + _render(header, body, fmt, len(body))
    text = _render(header, rows, fmt, len(rows))  # an unknown format is its one-line error there
    return f"## {title}\n\n" + "".join(f"- {n}\n" for n in notes) + "\n" + text

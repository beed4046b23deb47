"""Method columns: which results a report and its statistics average together, and how a column is named and ordered.

A column is a method under one setting: the method's name, plus the parameters that differ from its defaults
(``gabril[lam=1.0]``) and the budget overrides (``bc@precision=bf16``). Columns are ordered as in the paper
(:data:`PAPER_ORDER`), then by the registered method's ``order``; a table shows a column by the method's
display name.
"""

from __future__ import annotations

import json

import pandas as pd

from .. import registry
from ..errors import ConfigError

PAPER_ORDER = ["bc", "visarl", "agil", "contrastive", "cgl", "gril", "gabril", "gmd", "gmd+gabril", "oreo",
               "oreo+gabril"]


def method_columns(df: pd.DataFrame) -> pd.Series:
    """Column label per row: the method name, plus the parameters that differ from the method's defaults
    for the row's domain (``gabril[lam=1.0]``), also when the grid has only that one setting."""
    labels = df["method"].copy()
    if "params" in df.columns and len(df):
        cache: dict[tuple[str, str], dict | None] = {}
        domains = df["domain"] if "domain" in df.columns else pd.Series([None] * len(df), index=df.index)
        multi = set()
        if "params_hash" in df.columns:
            n = df.groupby("method")["params_hash"].nunique()
            multi = set(n[n > 1].index)

        def label(method: str, params: str, domain: str | None) -> str:
            if (method, domain) not in cache:
                d = default_params(method, domain)
                cache[(method, domain)] = {} if d is None and method in multi else d  # unknown: name them all
            return param_label(method, params, cache[(method, domain)]) if params else method

        labels = pd.Series([label(m, p, d) for m, p, d in zip(df["method"], df["params"], domains)],
                           index=df.index, dtype=object)
    # budget overrides (--epochs, --precision) and a task's setting (its gaze rewritten) make a separate
    # column, never a merge
    train = df["train"].fillna("") if "train" in df.columns else pd.Series([""] * len(df), index=df.index)
    settings = _task_settings(df["task"]) if "task" in df.columns else pd.Series([""] * len(df), index=df.index)
    suffixes = {pair: _suffix(*pair) for pair in set(zip(train, settings))}  # a few distinct pairs, many rows
    return labels + pd.Series([suffixes[pair] for pair in zip(train, settings)], index=df.index, dtype=object)


def _suffix(train_json: str, setting: str) -> str:
    train = json.loads(train_json) if train_json else {}
    parts = [f"{k}={v}" for k, v in sorted(train.items())] + ([setting] if setting else [])
    return "@" + ",".join(parts) if parts else ""


def _task_settings(tasks: pd.Series) -> pd.Series:
    """Each row's task ``setting`` (:class:`~gabril_bench.registry.TaskSpec`); "" for plain or unknown tasks."""
    known: dict[str, str] = {}
    for task in tasks.unique():
        try:
            known[task] = registry.tasks.get(task).setting
        except Exception:  # a task not registered here: nothing says it is a setting of another
            known[task] = ""
    return tasks.map(known)


def refuse_merged_tasks(df: pd.DataFrame) -> None:
    """Two tasks whose results would land in one table cell (same variant, game and method ``column``, e.g. a
    confounded task and its ``-rand0.25`` twin) would be averaged together without a word: refuse instead.
    Every per-seed aggregation calls it (the report tables and the statistics)."""
    if "task" not in df.columns or df.empty:
        return
    tasks = df.groupby(["variant", "game", "column"])["task"].unique()
    merged = tasks[tasks.map(len) > 1]
    if merged.empty:
        return
    (variant, game, column), names = next(iter(merged.items()))
    raise ConfigError(
        f"the store holds {column} results of {len(names)} tasks that share one table cell ({game}, {variant}): "
        f"{', '.join(sorted(map(str, names)))}. They differ in data or protocol, so averaging them would mix "
        "two experiments; report them from separate stores (`gabril-bench run --store`), one task each")


def default_params(method: str, domain: str | None) -> dict | None:
    """The method's default parameters for ``domain``; None when the method is not registered here (then
    no parameter is named: without its defaults every one would look changed)."""
    try:
        return registry.methods.get(method).params.resolve({}, domain=domain).canonical()
    except Exception:
        return None


def param_label(method: str, params_json: str, defaults: dict | None) -> str:
    """``method[k=v,...]`` naming the parameters of ``params_json`` that differ from ``defaults`` (just
    ``method`` when none do, or when the defaults are unknown)."""
    if defaults is None:
        return method
    params = json.loads(params_json)
    diff = {k: v for k, v in params.items() if defaults.get(k) != v}
    return f"{method}[{','.join(f'{k}={v}' for k, v in sorted(diff.items()))}]" if diff else method


def _order_key(label: str) -> tuple[int, str]:
    base = label.split("[")[0].split("@")[0]
    if base in PAPER_ORDER:
        return PAPER_ORDER.index(base), label
    try:
        return registry.methods.get(base).order, label
    except Exception:
        return 10_000, label


def order_methods(labels) -> list[str]:
    """The distinct column labels in the paper's order, then the registered methods' ``order``, then by name."""
    return sorted(set(labels), key=_order_key)


def display_name(label: str) -> str:
    """A column label as a table shows it: the method's registered display name, then the label's
    ``[parameters]`` and ``@overrides``."""
    cut = min((i for i in (label.find("["), label.find("@")) if i >= 0), default=len(label))
    base, rest = label[:cut], label[cut:]
    try:
        name = registry.methods.get(base).label
    except Exception:
        name = base
    return name + rest

"""``gabril-bench status [STORE]``: done / failed / running / pending / stale / damaged per task x method, and
degenerate results (constant action or score, see gabril_bench/stats/degenerate.py).

A damaged cell (an unreadable or inconsistent file) is listed with the file and what is wrong with it; the
rest of the store is reported as usual. A cell whose lock is stale (its process is gone, or its heartbeat is
older than the lock timeout, on any host) counts as pending and is listed as ``stale lock (host, age)``."""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from typing import Any

from .store_arg import add_store_argument, existing_store

STATES = ["done", "failed", "running", "pending", "stale", "damaged"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="cell states per task x method in a result store")
    add_store_argument(p)
    p.add_argument("--failed", action="store_true", help="also print each failed cell's error")
    p.add_argument("--json", action="store_true",
                   help="print the status as JSON: counts, and per cell its state and degenerate flags")
    p.set_defaults(func=run)


def collect_status(store) -> dict[str, Any]:
    """The status of every cell in ``store`` as plain data (what ``--json`` prints)."""
    from ..errors import DamagedCellError
    from ..stats.degenerate import GROUP_COLUMNS, flag_cells, group_flags

    keys = store.keys()
    cells: list[dict[str, Any]] = []
    sources: set[str] = set()
    for key in keys:
        state = store.state(key)
        try:
            spec = store.read_spec(key)
        except DamagedCellError:
            spec = {}
        try:
            status = store.read_status(key)
        except DamagedCellError:
            status = {}
        if status.get("data_source"):
            sources.add(status["data_source"])
        cell = {"key": key, "label": spec.get("label", key), "task": spec.get("task"), "method": spec.get("method"),
                "params": spec.get("params"), "train": spec.get("train") or {}, "budget": spec.get("budget"),
                "seed": spec.get("seed"), "state": state, "degenerate": []}
        if state == "failed":
            cell["error"] = status.get("error")
        if state == "stale":
            cell["stale_reason"] = store.stale_reason(key)
        if state == "damaged":
            cell["damaged"] = store.damaged_reason(key)
        lock = store.lock_info(key)
        if lock is not None and not lock.held:  # `run` takes it over, `store prune` removes it
            cell["stale_lock"] = {"host": lock.host, "pid": lock.pid, "age_s": round(lock.age_s, 1),
                                  "why": lock.why, "text": lock.describe()}
        cells.append(cell)
    # Flags are computed from the episode rows (the source of truth), for done cells only.
    df = store.collect() if any(c["state"] == "done" for c in cells) else None
    groups: list[dict[str, Any]] = []
    if df is not None and not df.empty:
        by_cell = flag_cells(df)
        for cell in cells:
            cell["degenerate"] = by_cell.get(cell["key"], [])
        labels = {c["key"]: c["label"] for c in cells}
        # Hand-made or older rows may lack some columns: they group as empty values.
        frame = df.assign(**{c: "" for c in [*GROUP_COLUMNS, "params"] if c not in df.columns})
        frame = frame.assign(**{c: frame[c].fillna("") for c in GROUP_COLUMNS})
        for values, block in frame.groupby(list(GROUP_COLUMNS), sort=True):
            ident = dict(zip(GROUP_COLUMNS, values))
            label = labels.get(block["cell"].iloc[0], "").rsplit(" / seed", 1)[0]
            groups.append({"label": label, "task": ident["task"], "method": ident["method"],
                           "params": json.loads(block["params"].iloc[0] or "{}"),
                           "train": json.loads(ident["train"]) if ident["train"] else {}, "budget": ident["budget"],
                           "seeds": int(block["train_seed"].nunique()) if "train_seed" in block else 1,
                           "episodes": int(len(block)),
                           "degenerate": group_flags(block)})
    table: dict[tuple[str, str], dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for cell in cells:
        counts = table[(str(cell["task"]), str(cell["method"]))]
        counts[cell["state"]] += 1
        counts["degenerate"] += int(bool(cell["degenerate"]))
    stale: dict[str, int] = defaultdict(int)
    for cell in cells:
        if cell["state"] == "stale":
            stale[cell["stale_reason"]] += 1
    return {
        "store": str(store.root), "total": len(keys), "data_sources": sorted(sources),
        "table": [{"task": t, "method": m, **{s: counts.get(s, 0) for s in [*STATES, "degenerate"]}}
                  for (t, m), counts in sorted(table.items())],
        "stale": [{"reason": reason, "cells": n} for reason, n in sorted(stale.items())],
        "cells": cells, "groups": groups,
    }


def stale_lines(stale: list[dict[str, Any]]) -> list[str]:
    """One line per reason: how many cells are stale, and that they are neither reused nor reported."""
    return [f"{s['cells']} cell{'s were' if s['cells'] != 1 else ' was'} {s['reason']}; they are not reused or "
            "reported; rerun to recompute" for s in stale]


def running_lines(store, cells: list[dict[str, Any]], now: float | None = None) -> list[str]:
    """One line per running cell: where it runs, for how long, how far it is and its last checkpoint's score."""
    import time

    from ..atomic import read_json
    from ..runner.estimate import format_duration
    from ..runner.intermediate import read_intermediate
    from ..training.train_state import SUMMARY_FILE

    now = time.time() if now is None else now
    lines = []
    for cell in sorted(cells, key=lambda c: c["label"]):
        where = store.cell_dir(cell["key"])
        try:
            status = store.read_status(cell["key"])
        except Exception:  # a status being replaced: the line says less, the table already counted it
            status = {}
        parts = [cell["label"]]
        if status.get("host"):
            parts.append(f"on {status['host']} (pid {status.get('pid', '?')})")
        if status.get("started"):
            parts.append(f"for {format_duration(max(0.0, now - float(status['started'])))}")
        try:
            summary = read_json(where / SUMMARY_FILE)
        except (OSError, ValueError):
            summary = None
        if isinstance(summary, dict) and summary.get("tag") == cell["key"] and summary.get("epoch") is not None:
            total = summary.get("total_epochs")
            age = f", saved {format_duration(max(0.0, now - float(summary['saved'])))} ago" if summary.get("saved") else ""
            parts.append(f"epoch {summary['epoch']}" + (f"/{total}" if total else "") + age)
        else:
            parts.append("no epoch finished yet")
        try:
            rows = read_intermediate(where)
        except (OSError, ValueError):
            rows = None
        if rows is not None and len(rows) and "epoch" in rows.columns and "score" in rows.columns:
            last = rows[rows["epoch"] == rows["epoch"].max()]
            parts.append(f"checkpoint epoch {int(last['epoch'].iloc[0])}: {last['score'].mean():.1f} over "
                         f"{len(last)} episodes")
        lines.append(", ".join(parts))
    return lines


def run(args: argparse.Namespace) -> int:
    from ..stats.degenerate import describe, meanings
    store = existing_store(args.store)  # a missing folder is an error, not "no cells"
    data = collect_status(store)
    if getattr(args, "json", False):
        print(json.dumps(data, indent=2, sort_keys=True, default=str))
        return 0
    if not data["total"]:
        print(f"store {store.root}: no cells")
        return 0
    rows = data["table"]
    cols = [*STATES, "degenerate"]
    w_task = max(len(r["task"]) for r in rows)
    w_m = max(len(r["method"]) for r in rows)
    sources = data["data_sources"]
    print(f"store {store.root}: {data['total']} cells" + (f"; data source: {', '.join(sources)}" if sources else ""))
    print(f"{'task':<{w_task}}  {'method':<{w_m}}  " + "  ".join(f"{s:>10}" for s in cols))
    for r in rows:
        print(f"{r['task']:<{w_task}}  {r['method']:<{w_m}}  " + "  ".join(f"{r[s]:>10}" for s in cols))
    for line in stale_lines(data["stale"]):
        print(line)
    damaged = [c for c in data["cells"] if c["state"] == "damaged"]
    if damaged:
        print("damaged cells (`gabril-bench run` with their grid sets the file aside as <file>.damaged-<time> and "
              "recomputes them):")
        for c in damaged:
            print(f"  DAMAGED {c['label']} ({c['key']}): {c['damaged']}")
    stale_locks = [c for c in data["cells"] if c.get("stale_lock")]
    if stale_locks:
        print("cells with a stale lock (`gabril-bench run` takes them over; `gabril-bench store prune` removes the "
              "lock):")
        for c in stale_locks:
            print(f"  {c['stale_lock']['text']} {c['label']} ({c['key']}): {c['stale_lock']['why']}")
    running = [c for c in data["cells"] if c["state"] == "running"]
    if running:
        print("running cells (epochs done; the last intermediate checkpoint's mean score, with --eval-every):")
        for line in running_lines(store, running):
            print(f"  {line}")
    flagged = sorted((c for c in data["cells"] if c["degenerate"]), key=lambda c: c["label"])
    flagged_groups = [g for g in data["groups"] if g["degenerate"]]
    if flagged or flagged_groups:
        used = {f for c in flagged for f in c["degenerate"]} | {f for g in flagged_groups for f in g["degenerate"]}
        print(f"degenerate results ({meanings(used)}):")
        for c in flagged:
            print(f"  DEGENERATE {c['label']}: {describe(c['degenerate'])}")
        for g in flagged_groups:
            train = ",".join(f"{k}={v}" for k, v in sorted(g["train"].items()))
            print(f"  DEGENERATE {g['label']}{' @' + train if train else ''} (all {g['seeds']} "
                  f"seeds, {g['episodes']} episodes): {describe(g['degenerate'])}")
    if args.failed:
        for c in data["cells"]:
            if c["state"] == "failed":
                print(f"FAILED {c['label']}: {c.get('error')}")
    return 0

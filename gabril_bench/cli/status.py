"""``gabril-bench status [STORE]``: done / failed / running / pending per task x method."""

from __future__ import annotations

import argparse
from collections import defaultdict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="cell states per task x method in a result store")
    p.add_argument("store", nargs="?", default="results/default")
    p.add_argument("--failed", action="store_true", help="also print each failed cell's error")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..runner.store import ResultStore

    store = ResultStore(args.store)
    keys = store.keys()
    if not keys:
        print(f"store {store.root}: no cells")
        return 0
    table: dict[tuple[str, str], dict[str, int]] = defaultdict(lambda: defaultdict(int))
    failures = []
    sources = set()
    for key in keys:
        spec = store.read_spec(key)
        state = store.state(key)
        table[(spec["task"], spec["method"])][state] += 1
        status = store.read_status(key)
        if status.get("data_source"):
            sources.add(status["data_source"])
        if state == "failed":
            failures.append((spec["label"], status.get("error")))
    states = ["done", "failed", "running", "pending"]
    w_task = max(len(t) for t, _ in table)
    w_m = max(len(m) for _, m in table)
    print(f"store {store.root}: {len(keys)} cells" + (f"; data source: {', '.join(sorted(sources))}" if sources else ""))
    print(f"{'task':<{w_task}}  {'method':<{w_m}}  " + "  ".join(f"{s:>7}" for s in states))
    for (task, method), counts in sorted(table.items()):
        print(f"{task:<{w_task}}  {method:<{w_m}}  " + "  ".join(f"{counts.get(s, 0):>7}" for s in states))
    if args.failed:
        for label, err in failures:
            print(f"FAILED {label}: {err}")
    return 0

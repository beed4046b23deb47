"""``gabril-bench run-cell STORE KEY``: run one cell whose spec is already in the store (for any scheduler)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run-cell", help="run one cell of a store by key (used by executors and schedulers)")
    p.add_argument("store", help="result store folder")
    p.add_argument("key", help="cell key (see `gabril-bench run --dry-run`)")
    p.add_argument("--device", default=None, help="torch device (default: cuda if present, else cpu)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..runner.cell import run_cell
    from ..runner.store import ResultStore

    store = ResultStore(args.store)  # a file where the store belongs: one line
    cell_dir = store.cell_dir(args.key)  # a malformed key (a path, '..'): one line, nothing written
    if not (cell_dir / "spec.json").exists():
        raise ConfigError(f"no cell {args.key!r} in store {args.store} (write the specs with "
                          "`gabril-bench run ... --emit-commands`)")
    store.read_spec(args.key)  # a damaged spec (unreadable, or naming another key): one line, nothing written
    from ..termination import terminations_raise

    # `kill`, a scheduler's or GNU parallel's SIGTERM: the cell releases its lock and keeps its training state
    with terminations_raise():
        state = run_cell(store.root, args.key, progress=not args.quiet, device=args.device)
    print(f"{args.key}: {state}")
    return 0 if state in ("done", "running") else 1

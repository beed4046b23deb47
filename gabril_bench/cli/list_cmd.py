"""``gabril-bench list [methods|tasks|suites] [--json]``: what is registered, without importing torch."""

from __future__ import annotations

import argparse
import json

from .. import registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list registered methods, tasks and suites")
    p.add_argument("kind", nargs="?", choices=["methods", "tasks", "suites", "all"], default="all")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def _rows(kind: str) -> list[dict]:
    rows = []
    for spec in getattr(registry, kind).all():
        row = {"name": spec.name, "version": spec.version, "distribution": spec.distribution,
               "summary": spec.summary}
        if kind == "methods":
            row["needs"] = spec.requirements.describe()
            row["family"] = spec.family
            row["domains"] = list(spec.requirements.domains)
        elif kind == "tasks":
            row["domain"] = spec.domain
            row["requires"] = list(spec.requires)
            row["status"] = _task_status(spec)
        elif kind == "suites":
            row["tasks"] = len(spec.tasks)
        rows.append(row)
    return rows


def _task_status(spec) -> str:
    """Tasks with external requirements explain what they need (without building the task)."""
    if not spec.requires:
        return "ok"
    from ..requirements import check_requirements

    ok, reason = check_requirements(spec.requires)
    return "ok" if ok else f"unavailable: {reason}"


def run(args: argparse.Namespace) -> int:
    kinds = ["methods", "tasks", "suites"] if args.kind == "all" else [args.kind]
    data = {k: _rows(k) for k in kinds}
    if args.json:
        print(json.dumps(data if args.kind == "all" else data[args.kind], indent=2))
        return 0
    for kind in kinds:
        rows = data[kind]
        print(f"{kind} ({len(rows)}):")
        if not rows:
            print("  (none registered)")
            continue
        extra = {"methods": "needs", "tasks": "domain", "suites": "tasks"}[kind]
        w_name = max(len(r["name"]) for r in rows)
        w_dist = max(len(r["distribution"]) for r in rows)
        for r in rows:
            note = f"[{r[extra]}]"
            if kind == "tasks" and r["status"] != "ok":
                note += f" ({r['status']})"
            print(f"  {r['name']:<{w_name}}  {r['version']:<6}  {r['distribution']:<{w_dist}}  {r['summary']} {note}")
        print()
    return 0

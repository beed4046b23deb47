"""``gabril-bench list [methods|tasks|suites] [--all] [--json]``: what is registered, without importing torch.

The default text is compact: methods and suites one line each, tasks counted per family (domain
plus the tags shared by several tasks), each reason a task is unavailable said once as a numbered
note. ``--all`` lists every task on its own line (the notes still said once); ``--json`` gives every
row in full, methods with their parameters and presets.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import Counter

from .. import registry

_MIN_SHARED = 5  # a tag on fewer tasks than this names a scenario (each has up to 4 variants), not a family


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list registered methods, tasks and suites",
                       description="List registered plugins. Tasks are counted per family unless --all is given; "
                                   "`gabril-bench show method NAME` shows one method in full.")
    p.add_argument("kind", nargs="?", choices=["methods", "tasks", "suites", "all"], default="all")
    p.add_argument("--all", dest="every", action="store_true", help="every task on its own line")
    p.add_argument("--json", action="store_true", help="machine-readable output (always every row)")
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
            row["parameters"] = [f.name for f in dataclasses.fields(spec.params)]
            row["presets"] = dict(getattr(spec.params, "PRESETS", {}))
        elif kind == "tasks":
            row["domain"] = spec.domain
            row["tags"] = list(spec.tags)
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


class _Notes:
    """Numbered notes, each text once."""

    def __init__(self) -> None:
        self.texts: dict[str, int] = {}

    def ref(self, text: str) -> str:
        n = self.texts.setdefault(text, len(self.texts) + 1)
        return f"[{n}]"

    def lines(self) -> list[str]:
        return [f"[{n}] {t}" for t, n in self.texts.items()]


def task_families(rows: list[dict]) -> dict[tuple[str, ...], list[dict]]:
    """Tasks grouped by domain plus the tags they share with at least ``_MIN_SHARED`` tasks, in row order."""
    counts = Counter(t for r in rows for t in r["tags"])
    out: dict[tuple[str, ...], list[dict]] = {}
    for r in rows:
        key = (r["domain"], *[t for t in r["tags"] if t != r["domain"] and counts[t] >= _MIN_SHARED])
        out.setdefault(key, []).append(r)
    return out


def run(args: argparse.Namespace) -> int:
    kinds = ["methods", "tasks", "suites"] if args.kind == "all" else [args.kind]
    data = {k: _rows(k) for k in kinds}
    if args.json:
        print(json.dumps(data if args.kind == "all" else data[args.kind], indent=2))
        return 0
    notes = _Notes()
    for kind in kinds:
        rows = data[kind]
        print(f"{kind} ({len(rows)}):")
        if not rows:
            print("  (none registered)")
        elif kind == "tasks" and not args.every:
            _print_task_families(rows, notes)
        else:
            _print_rows(kind, rows, notes)
        if kind == "methods" and rows:
            fam = Counter(r["family"] for r in rows)
            print("  by family: " + ", ".join(f"{f} {n}" for f, n in fam.items()))
        print()
    for line in notes.lines():
        print(line)
    hints = []
    if "tasks" in kinds and not args.every:
        hints.append("`gabril-bench list tasks --all` lists every task")
    if "methods" in kinds:
        hints.append("`gabril-bench show method NAME` shows a method's parameters and presets")
    if hints:
        print(("\n" if notes.texts else "") + "; ".join(hints) + ".")
    return 0


def _print_rows(kind: str, rows: list[dict], notes: _Notes) -> None:
    extra = {"methods": "needs", "tasks": "domain", "suites": "tasks"}[kind]
    w_name = max(len(r["name"]) for r in rows)
    w_dist = max(len(r["distribution"]) for r in rows)
    for r in rows:
        note = f"[{r[extra]}]"
        if kind == "methods" and r["presets"]:
            note += f" presets: {', '.join(r['presets'])}"
        if kind == "tasks" and r["status"] != "ok":
            note += f" unavailable {notes.ref(r['status'].removeprefix('unavailable: '))}"
        print(f"  {r['name']:<{w_name}}  {r['version']:<6}  {r['distribution']:<{w_dist}}  {r['summary']} {note}")


def _print_task_families(rows: list[dict], notes: _Notes) -> None:
    fams = task_families(rows)
    labels = {key: " ".join(key) for key in fams}
    w = max(len(v) for v in labels.values())
    wn = max(len(str(len(v))) for v in fams.values())
    for key, members in fams.items():
        names = [m["name"] for m in members]
        span = names[0] if len(names) == 1 else f"{names[0]} ... {names[-1]}"
        dists = sorted({m["distribution"] for m in members})
        status = sorted({m["status"] for m in members})
        bad = [s for s in status if s != "ok"]
        tail = "" if not bad else " unavailable " + " ".join(notes.ref(s.removeprefix("unavailable: ")) for s in bad)
        dist = "" if dists == ["gabril-bench"] else f" ({', '.join(dists)})"
        print(f"  {labels[key]:<{w}}  {len(members):>{wn}}  {span}{dist}{tail}")

"""``gabril-bench data import PATH...`` and ``gabril-bench data list`` (registered by :mod:`.data`).

Heavy imports (torch for validation) happen inside the ``func``s.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..errors import GabrilBenchError
from ..termination import terminations_raise

__all__ = ["register_import", "register_list"]


def register_import(actions: argparse._SubParsersAction) -> None:
    """Add the ``import`` action."""
    p = actions.add_parser(
        "import", help="validate and install published data sets into the data root",
        description="Install the official GABRIL Atari / GABRIL CARLA dataset.zip files, their extracted "
                    "dataset/ folders, or Atari-HEAD per-game zips (or a folder of them) into the data root, "
                    "where `run` looks for real data: <root>/gabril-atari/<Game>/, <root>/bench2drive220/"
                    "route_<id>/, <root>/atari-head/<game>/. Every file is read with the safe loaders first; a "
                    "partial or corrupt archive is refused and nothing is installed. Each game or route gets a "
                    "manifest.json (file, size, sha256, episodes, frames); importing the same files again does "
                    "nothing. Names, declared sizes and the free space are checked before anything is "
                    "extracted; imports into one data root wait for each other. See docs/data.md.",
    )
    p.add_argument("paths", nargs="+", metavar="PATH", help="zip files or folders")
    p.add_argument("--data-root", help="data root (default: $GABRIL_BENCH_DATA or ~/.cache/gabril-bench/data)")
    p.add_argument("--replace", action="store_true",
                   help="replace a game or route the data root already holds with other content")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_import)


def run_import(args: argparse.Namespace) -> int:
    from ..data.importer import import_data
    from ..data.roots import data_root
    from .data_roots import one_line

    root = data_root(args.data_root)
    quiet = args.json or not sys.stderr.isatty()  # progress only on a terminal; logs get the result lines
    log = (lambda s: None) if quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    notice = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731 - waiting for a lock: always said
    try:
        # a polite kill unwinds the import, whose `finally` removes its staging folder
        with terminations_raise():
            result = import_data(args.paths, root, replace=args.replace, log=log, notice=notice)
    except GabrilBenchError as exc:
        raise one_line(exc) from None
    if args.json:
        print(json.dumps({"root": str(root), "installed": result.installed, "skipped": result.skipped,
                          "ignored": result.ignored}, indent=2))
        return 0
    for u in result.installed:
        counts = "" if u["episodes"] is None else f"{u['episodes']} episodes, {u['frames']} frames, "
        print(f"installed {u['format']} {u['name']} -> {u['dest']} ({counts}{u['files']} file(s), "
              f"{_size(u['bytes'])})")
    for u in result.skipped:
        print(f"already installed: {u['format']} {u['name']} at {u['dest']} (same files, same sha256)")
    if result.ignored:
        shown = ", ".join(result.ignored[:3]) + (", ..." if len(result.ignored) > 3 else "")
        print(f"ignored {len(result.ignored)} other file(s): {shown}")
    if not result.installed:
        print(f"nothing to do: {root} already holds everything given")
    else:
        print(f"data root: {root}  (see it with `gabril-bench data list`; `gabril-bench run` now uses it)")
    return 0


def register_list(actions: argparse._SubParsersAction) -> None:
    """Add the ``list`` action."""
    p = actions.add_parser(
        "list", help="show what the data root holds (real and synthetic)",
        description="List the data root's real data (imported, from their manifests, or placed by hand, from "
                    "their file names) and its synthetic caches. Nothing is loaded.",
    )
    p.add_argument("--data-root", help="data root (default: $GABRIL_BENCH_DATA or ~/.cache/gabril-bench/data)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_list)


def run_list(args: argparse.Namespace) -> int:
    from ..data.holdings import holdings
    from ..data.roots import data_root

    info = holdings(data_root(args.data_root))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(format_holdings(info))
    return 0


def format_holdings(info: dict[str, Any]) -> str:
    """Text of ``data list``."""
    lines = [f"data root: {info['root']}", "", f"real data ({len(info['real'])}):"]
    if not info["real"]:
        lines.append("  none (import the published data sets with `gabril-bench data import`; docs/data.md)")
    for e in info["real"]:
        if e["manifest"]:
            what = (f"{e['episodes']} episodes, {e['frames']} frames, " if e.get("episodes") is not None else "")
            what += f"{e['files']} files, {_size(e['bytes'])}; imported {e.get('imported_at') or '?'}"
        else:
            known = (f"{e['episodes']} episodes, " if e.get("episodes") is not None else
                     f"{e['trials']} trials, " if e.get("trials") is not None else "")
            what = f"{known}{e['files']} files, {_size(e['bytes'])}; no manifest (placed by hand)"
        lines.append(f"  {e['format']:<13} {e['name']:<16} {what}  {e['path']}")
    lines += ["", f"synthetic data, generated on demand ({len(info['synthetic'])}):"]
    if not info["synthetic"]:
        lines.append("  none yet")
    for e in info["synthetic"]:
        if e["domain"] == "atari":
            what = ", ".join(f"{g} ({n} ep)" for g, n in e["games"].items()) or "empty"
        else:
            what = f"{e['routes']} routes"
        lines.append(f"  {e['domain']:<8} {e['version']}/{e['key']}  {what}; {_size(e['bytes'])}  {e['path']}")
    for b in info.get("bundled", []):
        lines.append(f"  shipped with the package (copied into the cache on first use): {', '.join(b['games'])} "
                     f"({b['key']})")
    return "\n".join(lines)


def _size(n: int) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"

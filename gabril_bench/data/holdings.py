"""What a data root holds, without loading any data file (for ``gabril-bench data list``).

Real data: units installed by :mod:`~gabril_bench.data.importer` (from their manifests) and data sets
placed by hand in the layouts :func:`~gabril_bench.data.catalog.find_layouts` knows (from their file
names). Synthetic data: the caches the suite generates on demand, ``<root>/synthetic/v<ver>/<hash>/``
(Atari) and ``<root>/synthetic-driving/v<ver>/<hash>/`` (embedded driving), and the pre-generated
synthetic data the task families ship inside their packages (:mod:`~gabril_bench.data.shipped`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from .catalog import atari_games, carla_routes, find_layouts, groups_of
from .importer import read_manifest

__all__ = ["holdings"]

_ATARI_FILE = re.compile(r"num_episodes_(\d+)_fs4_human\.pt$")


def holdings(root: str | os.PathLike) -> dict[str, Any]:
    """``{"root", "real": [...], "synthetic": [...]}``; each entry a dict with format, name, path, bytes and
    what is known without reading the data (episodes, frames from a manifest; otherwise file counts)."""
    root = Path(root)
    real = []
    for layout in find_layouts(root) if root.is_dir() else []:
        for group in groups_of(layout):
            real.append(_real_entry(layout.format, group))
    meta_csv = root / "atari-head" / "meta_data.csv"
    if meta_csv.is_file():
        real.append({"format": "atari-head", "name": "meta_data.csv", "path": str(meta_csv),
                     "bytes": meta_csv.stat().st_size, "manifest": False, "files": 1})
    return {"root": str(root), "real": real, "synthetic": _synthetic(root), "bundled": _bundled()}


def _bundled() -> list[dict[str, Any]]:
    """Synthetic data the task families ship inside their packages (copied into the cache on first use)."""
    from .shipped import shipped_data

    return shipped_data()


def _real_entry(fmt: str, group: Path) -> dict[str, Any]:
    name = group.name[:-4] if group.is_file() else group.name
    manifest = read_manifest(group) if group.is_dir() else None
    files = [f for f in group.rglob("*") if f.is_file()] if group.is_dir() else [group]
    entry: dict[str, Any] = {"format": fmt, "name": name, "path": str(group),
                             "bytes": sum(f.stat().st_size for f in files), "manifest": manifest is not None}
    if manifest is not None:
        entry.update(episodes=manifest.get("episodes"), frames=manifest.get("frames"),
                     files=len(manifest.get("files", [])), imported_at=manifest.get("imported_at"),
                     source=manifest.get("source"))
    elif fmt == "gabril-atari":
        n = [int(m.group(1)) for f in files if (m := _ATARI_FILE.match(f.name))]
        entry.update(files=len(n), episodes=max(n) if n else None)
    elif fmt == "gabril-carla":
        entry.update(files=len(files), episodes=sum(1 for d in group.iterdir() if d.is_dir()))
    else:
        entry.update(files=len(files), trials=sum(1 for f in files if f.name.endswith(".tar.bz2")))
    return entry


def _synthetic(root: Path) -> list[dict[str, Any]]:
    out = []
    for kind, folder in (("atari", root / "synthetic"), ("driving", root / "synthetic-driving")):
        if not folder.is_dir():
            continue
        for version in sorted(d for d in folder.iterdir() if d.is_dir()):
            for digest in sorted(d for d in version.iterdir() if d.is_dir()):
                files = [f for f in digest.rglob("*") if f.is_file()]
                entry = {"domain": kind, "version": version.name, "key": digest.name, "path": str(digest),
                         "bytes": sum(f.stat().st_size for f in files)}
                if kind == "atari":
                    entry["games"] = {g.name: max(int(m.group(1)) for f in g.iterdir()
                                                  if (m := _ATARI_FILE.match(f.name)))
                                      for g in atari_games(digest)}
                else:
                    entry["routes"] = len(carla_routes(digest))
                out.append(entry)
    return out

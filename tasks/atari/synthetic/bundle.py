"""Pre-generated synthetic data shipped inside the package, so the quickstart needs no generation.

Generating the quickstart's demonstrations takes minutes on a 2-core machine (the expert plans on the
emulator); the same bytes, gzip-compressed, are about 1 MB a game. A bundle is the three files of one
cached data set (``.pt`` gzip-compressed, ``.meta.json``, ``.gaze-aux.npz``) under
``tasks/atari/synthetic/bundled/<settings-hash>/<Game>/``. It is used only when its settings hash equals the
one the current generator computes, so a generator change (a new ``GENERATOR_VERSION``) makes the bundle
inert and the data is generated instead; ``tests/synthetic/test_bundle.py`` keeps the bundle current.

Rebuild it after a generator change with ``python scripts/make_bundle.py`` (see its docstring).
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["BUNDLE_DIR", "bundled_file", "install_bundled", "write_bundle", "shipped_data"]

BUNDLE_DIR = Path(__file__).resolve().parent / "bundled"


def bundled_file(settings_hash: str, game: str, episodes: int) -> Path | None:
    """The bundled gzip ``.pt`` holding at least ``episodes`` episodes of ``game`` for these settings."""
    folder = BUNDLE_DIR / settings_hash / game
    if not folder.is_dir():
        return None
    best: tuple[int, Path] | None = None
    for p in folder.glob("num_episodes_*_fs4_human.pt.gz"):
        try:
            n = int(p.name.split("_")[2])
        except (IndexError, ValueError):
            continue
        if n >= episodes and (best is None or n < best[0]):
            best = (n, p)
    return best[1] if best else None


def shipped_data() -> list[dict[str, Any]]:
    """The bundles, for ``gabril-bench data list`` (the ``gabril_bench.shipped_data`` entry point ``atari``)."""
    if not BUNDLE_DIR.is_dir():
        return []
    return [{"key": d.name, "games": sorted(g.name for g in d.iterdir() if g.is_dir()), "path": str(d)}
            for d in sorted(BUNDLE_DIR.iterdir()) if d.is_dir()]


def _copy_atomic(src: Path, dst: Path, *, gunzip: bool = False) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
    try:
        with os.fdopen(fd, "wb") as out, (gzip.open(src, "rb") if gunzip else open(src, "rb")) as inp:
            shutil.copyfileobj(inp, out, 1 << 20)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, dst)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def install_bundled(settings_hash: str, game: str, episodes: int, cache_root: Path) -> Path | None:
    """Copy a matching bundle into ``cache_root/<Game>/`` (data, aux, then the sidecar); return the data path.

    The sidecar is written last, as the generator does, so an interrupted install is never taken for a
    complete data set.
    """
    src = bundled_file(settings_hash, game, episodes)
    if src is None:
        return None
    name = src.name[: -len(".gz")]
    dst = cache_root / game / name
    _copy_atomic(src, dst, gunzip=True)
    _copy_atomic(src.with_name(name + ".gaze-aux.npz"), Path(f"{dst}.gaze-aux.npz"))
    _copy_atomic(src.with_name(name + ".meta.json"), Path(f"{dst}.meta.json"))
    return dst


def write_bundle(data_path: Path, settings_hash: str, game: str) -> Path:
    """Store a cached data set (its three files) as a bundle; returns the gzip path."""
    folder = BUNDLE_DIR / settings_hash / game
    folder.mkdir(parents=True, exist_ok=True)
    gz = folder / (data_path.name + ".gz")
    with open(data_path, "rb") as inp, gzip.GzipFile(gz, "wb", compresslevel=9, mtime=0) as out:
        shutil.copyfileobj(inp, out, 1 << 20)
    shutil.copyfile(f"{data_path}.gaze-aux.npz", folder / (data_path.name + ".gaze-aux.npz"))
    shutil.copyfile(f"{data_path}.meta.json", folder / (data_path.name + ".meta.json"))
    return gz

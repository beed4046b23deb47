"""``gabril-bench data inspect ROOT`` on a whole data root: one table per data set found in it.

Called by :func:`gabril_bench.cli.data.run_inspect` when the path holds one or more of the published
layouts (see :mod:`gabril_bench.data.catalog`). With ``--game`` the named game (or route) is read in
full and printed like a single data set.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DataFormatError, DataNotFoundError, GabrilBenchError

__all__ = ["inspect_root", "one_line"]

_GROUP_WORD = {"gabril-atari": "game", "gabril-carla": "route", "atari-head": "game"}


def one_line(exc: GabrilBenchError) -> GabrilBenchError:
    """The same error with its text on one line (readers may quote multi-line library messages)."""
    text = " ".join(str(exc).split())
    if text == str(exc):
        return exc
    try:
        return type(exc)(text)
    except TypeError:
        return GabrilBenchError(text)


def inspect_root(root: Path, layouts: list, args: argparse.Namespace, single: Any) -> int:
    """Print the summary of every layout in ``root`` (or, with ``args.game``, of that one game/route).

    ``single(path, fmt, game)`` prints the full summary of one data set (``data inspect`` on a file).
    """
    from ..data.catalog import groups_of, match_group, summarise, totals

    if args.format != "auto":
        layouts = [lay for lay in layouts if lay.format == args.format]
        if not layouts:
            raise DataFormatError(f"{root}: holds no {args.format} data set; drop --format to see what it holds")
    if args.game:
        for lay in layouts:
            group = match_group(lay, groups_of(lay), args.game)
            if group is not None:
                with _readable(group, lay.format) as path:
                    return single(path, lay.format, args.game)
        held = ", ".join(f"{lay.format}: " + ", ".join(_name(g) for g in groups_of(lay)) for lay in layouts)
        raise DataNotFoundError(f"{root}: no game or route {args.game!r} here (it holds {held}); check --game")
    if args.num_episodes is not None:
        raise ConfigError("--num-episodes applies to one data set; add --game to pick a game or route of the root")
    report = []
    for lay in layouts:
        groups = summarise(lay, clip_gaze=True)
        report.append({"format": lay.format, "path": str(lay.path), "groups": [g.as_dict() for g in groups],
                       "totals": totals(groups)})
    if args.json:
        print(json.dumps({"root": str(root), "datasets": report}, indent=2))
    else:
        print(format_root(root, report))
    return 0


def _name(group: Path) -> str:
    return group.name[:-4] if group.name.lower().endswith(".zip") else group.name


@contextmanager
def _readable(group: Path, fmt: str) -> Iterator[Path]:
    """A path the single-set readers take: the group itself, or an Atari-HEAD zip extracted to a temp dir."""
    if not (fmt == "atari-head" and group.is_file()):
        yield group
        return
    with tempfile.TemporaryDirectory(prefix="gabril-bench-head-") as tmp:
        try:
            with zipfile.ZipFile(group) as zf:
                members = [m for m in zf.infolist() if m.filename.endswith((".tar.bz2", ".txt")) and not m.is_dir()]
                for m in members:
                    target = Path(tmp) / Path(m.filename).name  # flat: member paths never leave tmp
                    with zf.open(m) as src, open(target, "wb") as dst:
                        while chunk := src.read(1 << 20):
                            dst.write(chunk)
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:
            raise DataFormatError(f"{group}: cannot read the zip, it looks truncated or corrupt "
                                  f"({' '.join(str(exc).split())[:200]}); re-download it") from None
        folder = Path(tmp) / _name(group)
        folder.mkdir()
        for f in Path(tmp).iterdir():
            if f.is_file():
                f.rename(folder / f.name)
        yield folder


def format_root(root: Path, report: list[dict[str, Any]]) -> str:
    """The text tables of ``data inspect ROOT``."""
    lines = [f"root: {root}"]
    for ds in report:
        word = _GROUP_WORD[ds["format"]]
        n = len(ds["groups"])
        lines += ["", f"{ds['format']}: {ds['path']} ({n} {word}{'s' if n != 1 else ''})"]
        rows = [[g["name"], str(g["episodes"]), str(g["frames"]), f"{100 * g['gaze_coverage']:.1f}%",
                 _returns(g["returns"]), g["note"]] for g in ds["groups"]]
        t = ds["totals"]
        rows.append(["total", str(t["episodes"]), str(t["frames"]), f"{100 * t['gaze_coverage']:.1f}%",
                     _returns(t["returns"]), ""])
        header = [word, "episodes", "frames", "gaze", "return mean [min, max]", "note"]
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        for r in [header, *rows]:
            cells = [r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:4], widths[1:4])]
            cells += [r[4].ljust(widths[4]), r[5]]
            lines.append("  " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def _returns(r: dict[str, Any]) -> str:
    if r["mean"] is None:
        return "unknown"
    return f"{r['mean']:.4g} [{r['min']:.4g}, {r['max']:.4g}]"

"""``gabril-bench data ACTION ...``: work with demonstration data sets.

Each action is a sub-subcommand. To add one, write ``_register_<action>(actions)`` that adds its
parser to ``actions`` and sets ``func``, and append it to :data:`ACTIONS`. Keep heavy imports (torch,
cv2, ale-py) inside the ``func``; this module is imported for every ``gabril-bench`` call.

Task families contribute actions of their own through the ``gabril_bench.commands`` entry-point group
(:mod:`gabril_bench.extensions`), listed after the built-in ones: the Atari tasks add ``synthesize``.

``inspect`` reads a data set in any supported format (or a whole data root) and prints its summary;
``import`` installs published data sets into the data root; ``list`` shows what the data root holds.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DataFormatError, DataNotFoundError, GabrilBenchError
from .argtypes import positive_int
from .data_import import register_import, register_list

FORMATS = ("auto", "gabril-atari", "gabril-carla", "atari-head")
_ATARI_FILE = re.compile(r"num_episodes_\d+_fs4_human\.pt$")
_CARLA_FILES = ("observations.pt", "actions.pt", "gaze.pt")
_ROUTE = re.compile(r"route_(\d+)$")
_SEED = re.compile(r"seed_(\d+)$")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="inspect demonstration data sets",
                       description="Work with demonstration data sets (GABRIL Atari, GABRIL CARLA, Atari-HEAD).")
    actions = p.add_subparsers(dest="data_action", metavar="ACTION")
    for add in ACTIONS:
        add(actions)
    _add_contributed(actions)

    def _no_action(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=_no_action)


def _add_contributed(actions: argparse._SubParsersAction) -> None:
    """Add the actions task families declare in the ``gabril_bench.commands`` group (skipping broken ones)."""
    from ..extensions import COMMANDS_GROUP, load_group, warn_broken

    for c in load_group(COMMANDS_GROUP):
        try:
            if c.name in actions.choices:
                raise ValueError(f"`gabril-bench data {c.name}` exists already")
            c.obj(actions)
        except Exception as exc:  # a broken plugin must not take `gabril-bench` down
            warn_broken(COMMANDS_GROUP, c.name, c.value, c.distribution, exc)


# ------------------------------------------------------------------------------------ inspect
def _register_inspect(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "inspect", help="summarise a demonstration data set",
        description="Read a data set and print its summary: format, game, episodes, frames, action counts, "
                    "gaze coverage, returns. On a data root (the official dataset/ folder or its parent, "
                    "dataset/bench2drive220, an Atari-HEAD root with meta_data.csv and per-game folders or zips, "
                    "or an installed data root) it prints one line per game or route and totals; --game picks "
                    "one game (or route) of the root. Otherwise the format is detected from the path unless "
                    "--format is given: a .pt file or a game folder -> gabril-atari; a route_*/seed_* folder -> "
                    "gabril-carla; a folder of .tar.bz2 + .txt trials -> atari-head.",
    )
    p.add_argument("path", help="file or folder; a relative path not found here is tried under the data root")
    p.add_argument("--format", choices=FORMATS, default="auto", help="data format (default: detect)")
    p.add_argument("--game", help="game (or CARLA route id): picks that game or route of a data root, in every "
                                  "layout; needed for an atari-head game folder whose name is not the game")
    p.add_argument("--num-episodes", type=positive_int, metavar="N", help="only the first N episodes")
    p.add_argument("--clip-gaze", action="store_true",
                   help="gabril-atari with --missing-gaze invalid: clip out-of-range gaze to [0, 1] instead of failing")
    p.add_argument("--missing-gaze", choices=["clip", "invalid"], default=None,
                   help="gabril-atari: 'clip' every gaze value into [0, 1] like the official loader (default for "
                        "official files), or 'invalid': a value <= -1 marks a missing sample (default for files "
                        "whose sidecar says so, as this project's writer does)")
    p.add_argument("--data-root", help="data root (default: $GABRIL_BENCH_DATA or ~/.cache/gabril-bench/data)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_inspect)


def run_inspect(args: argparse.Namespace) -> int:
    from .data_roots import inspect_root, one_line

    try:
        path = _resolve(Path(args.path), args.data_root)
        if path.is_dir():
            from ..data.catalog import find_layouts

            layouts = find_layouts(path)
            if layouts:  # a data root (official dataset/ folder, Atari-HEAD root, installed data root)
                return inspect_root(path, layouts, args, lambda p, fmt, game: _inspect_one(p, fmt, game, args))
            if args.format == "auto" and any((path / d).is_dir() for d in ("synthetic", "synthetic-driving")):
                raise DataNotFoundError(
                    f"{path}: holds no real data, only synthetic caches; `gabril-bench data list` shows them, "
                    "`gabril-bench data import` installs the published data sets (docs/data.md)"
                )
        fmt = args.format if args.format != "auto" else detect_format(path, args.game)
        return _inspect_one(path, fmt, args.game, args)
    except GabrilBenchError as exc:
        raise one_line(exc) from None


def _inspect_one(path: Path, fmt: str, game: str | None, args: argparse.Namespace) -> int:
    demo = load_demos(path, fmt, game=game, num_episodes=args.num_episodes, clip_gaze=args.clip_gaze,
                      missing_gaze=args.missing_gaze)
    info = dict(demo.summary(), path=str(demo.meta.get("path", path)), notes=_notes(demo.meta))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_summary(info))
    return 0


def _resolve(path: Path, data_root: str | None) -> Path:
    if path.exists():
        return path
    if not path.is_absolute():
        from ..data.roots import data_root as root_of

        under = root_of(data_root) / path
        if under.exists():
            return under
    raise DataNotFoundError(f"{path}: no such file or folder (also looked under the data root); check the path")


def detect_format(path: Path, game: str | None = None) -> str:
    """Guess the format of ``path`` from names alone (nothing is loaded)."""
    if path.is_file():
        name = path.name
        if name.endswith(".tar.bz2") or name.endswith(".txt"):
            return "atari-head"
        if name in _CARLA_FILES:
            return "gabril-carla"
        if name.endswith(".pt"):
            return "gabril-atari"
    elif path.is_dir():
        children = list(path.iterdir())
        names = {c.name for c in children}
        if _SEED.match(path.name) or "observations.pt" in names:
            return "gabril-carla"
        if any(c.is_dir() and (_ROUTE.match(c.name) or _SEED.match(c.name)) for c in children):
            return "gabril-carla"
        if any(_ATARI_FILE.match(n) for n in names):
            return "gabril-atari"
        if any(n.endswith(".tar.bz2") for n in names):
            return "atari-head"
        if game and any(c.is_dir() and c.name.lower() == game.lower() for c in children):
            return "gabril-atari"
    raise DataFormatError(
        f"{path}: cannot tell the data format: expected a GABRIL Atari .pt file or <Game> folder, a GABRIL CARLA "
        "folder with route_<id>/seed_<s>/, or an Atari-HEAD folder of .tar.bz2 + .txt trials; pass --format "
        "(and --game for a data root)"
    )


def load_demos(path: Path, fmt: str, *, game: str | None = None, num_episodes: int | None = None,
               clip_gaze: bool = False, missing_gaze: str | None = None) -> Any:
    """Read ``path`` in format ``fmt`` into a DemoSet (imports the reader only now)."""
    if fmt == "gabril-atari":
        from ..data.gabril_atari import read_gabril_atari, require_gabril_atari

        if path.is_dir() and game and not any(_ATARI_FILE.match(c.name) for c in path.iterdir()):
            path = require_gabril_atari(path, game)
        return read_gabril_atari(path, num_episodes=num_episodes, clip_gaze=clip_gaze, missing_gaze=missing_gaze)
    if fmt == "gabril-carla":
        from ..data.gabril_carla import read_gabril_carla

        root, routes, seeds = _carla_selection(path)
        demo = read_gabril_carla(root, routes=routes, seeds=seeds)
    elif fmt == "atari-head":
        demo = _read_atari_head(path, game)
    else:
        raise ConfigError(f"unknown data format {fmt!r}; choose one of {FORMATS[1:]}")
    return demo if num_episodes is None else demo.first_episodes(num_episodes)


def _carla_selection(path: Path) -> tuple[Path, list[int] | None, list[int] | None]:
    """A data-set root, a route folder, a seed folder or a file in one -> (root, routes, seeds)."""
    if path.is_file():
        path = path.parent
    seed, route = _SEED.match(path.name), _ROUTE.match(path.parent.name)
    if seed and route:
        return path.parent.parent, [int(route.group(1))], [int(seed.group(1))]
    if seed or (path / "observations.pt").exists():
        raise DataFormatError(f"{path}: an episode folder must sit at route_<id>/seed_<s>/; rename it or point at the root")
    route = _ROUTE.match(path.name)
    if route:
        return path.parent, [int(route.group(1))], None
    return path, None, None


def _read_atari_head(path: Path, game: str | None) -> Any:
    from ..data.atari_head import read_atari_head

    guessed = game or (path.name if path.is_dir() else path.parent.name)
    try:
        return read_atari_head(path, guessed)
    except ConfigError as exc:
        if game:
            raise
        raise ConfigError(f"{exc} (the game was guessed from the folder name; pass --game)") from None


# ------------------------------------------------------------------------------------ output
_NOTE_KEYS = ("domain", "frame_skip", "episodes_in_file", "missing_gaze", "gaze_clipped", "unmapped_actions",
              "null_actions", "dropped_frames", "dropped_episodes", "grayscale", "action_names")

#: How ``data inspect`` states the missing-gaze rule the GABRIL Atari reader used.
_MISSING_GAZE_TEXT = {
    "clip": "clip (as the official loader: every value clipped into [0, 1], no sample missing)",
    "invalid": "invalid (a value <= -1 marks a missing sample; other values must lie in [0, 1])",
}


def _notes(meta: dict[str, Any]) -> dict[str, Any]:
    notes = {k: meta[k] for k in _NOTE_KEYS if k in meta}
    if "missing_gaze" in notes:
        notes["missing_gaze"] = _MISSING_GAZE_TEXT.get(notes["missing_gaze"], notes["missing_gaze"])
    if "gaze_clipped" in notes:
        notes["gaze_clipped"] = f"{notes['gaze_clipped']} sample(s) moved into [0, 1]"
    return notes


def format_summary(info: dict[str, Any]) -> str:
    """Human-readable lines for ``data inspect``."""
    rows: list[tuple[str, str]] = [
        ("path", info["path"]),
        ("format", f"{info.get('format')} (source: {info.get('source') or 'unknown'})"),
        ("game", str(info.get("game") or "-")),
        ("episodes", str(info["episodes"])),
        ("frames", f"{info['frames']} ({'x'.join(str(d) for d in info['frame_shape'])})"),
    ]
    lens = info["episode_lengths"]
    rows.append(("episode length", f"min {lens['min']}, mean {lens['mean']:.1f}, max {lens['max']}"))
    ret = info["returns"]
    rows.append(("returns", "unknown" if ret["mean"] is None else
                 f"mean {ret['mean']:.4g}, min {ret['min']:.4g}, max {ret['max']:.4g}"))
    rows.append(("gaze coverage", f"{100 * info['gaze_coverage']:.1f}% of frames have a gaze sample"))
    if "action_counts" in info:
        total = sum(info["action_counts"].values()) or 1
        rows.append(("actions", "  ".join(f"{a}: {c} ({100 * c / total:.1f}%)" for a, c in info["action_counts"].items())))
    else:
        names = info["notes"].get("action_names") or [str(i) for i in range(info["action_dims"])]
        rows.append(("actions", f"{info['action_dims']}-d continuous, mean "
                     + ", ".join(f"{n} {m:.3g}" for n, m in zip(names, info["action_mean"]))))
    for k, v in info["notes"].items():
        if k != "action_names":
            rows.append((k.replace("_", " "), str(v)))
    width = max(len(k) for k, _ in rows) + 1
    return "\n".join(f"{k + ':':<{width}} {v}" for k, v in rows)


#: The built-in ``data`` actions, in --help order. Append new ``_register_<action>`` functions here.
ACTIONS: list[Callable[[argparse._SubParsersAction], None]] = [_register_inspect, register_import, register_list]

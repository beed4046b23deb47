"""Task families extend the CLI and the data listing through entry points (gabril_bench/extensions.py).

``gabril-bench data synthesize`` and the shipped Atari bundle reach the framework through the
``gabril_bench.commands`` and ``gabril_bench.shipped_data`` groups, not through an import of the task package.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from gabril_bench_tasks.atari.synthetic.bundle import BUNDLE_DIR
from gabril_bench_tasks.atari.synthetic.cli import register_synthesize

from gabril_bench import extensions
from gabril_bench.cli import data as data_cli
from gabril_bench.cli.main import build_parser, main
from gabril_bench.data.holdings import holdings
from gabril_bench.data.shipped import shipped_data
from gabril_bench.extensions import COMMANDS_GROUP, SHIPPED_DATA_GROUP, load_group


@dataclass
class _Dist:
    name: str


@dataclass
class _EntryPoint:
    """What load_group reads of an importlib.metadata.EntryPoint."""

    name: str
    value: str
    dist: _Dist | None
    target: Any

    def load(self) -> Any:
        if isinstance(self.target, Exception):
            raise self.target
        return self.target


def _data_actions() -> list[str]:
    sub = next(a for a in build_parser()._subparsers._group_actions if a.dest == "command")
    data = sub.choices["data"]
    return list(next(a for a in data._subparsers._group_actions if a.dest == "data_action").choices)


@pytest.fixture
def entry_points(monkeypatch):
    """Replace the installed entry points of one group (the others stay as installed)."""
    real = extensions.metadata.entry_points

    def install(group: str, eps: list[_EntryPoint]) -> None:
        monkeypatch.setattr(extensions.metadata, "entry_points",
                            lambda group_=None, **kw: eps if kw.get("group", group_) == group else real(**kw))

    return install


def test_synthesize_comes_from_the_atari_tasks_entry_point(entry_points):
    (c,) = [c for c in load_group(COMMANDS_GROUP) if c.name == "synthesize"]
    assert c.obj is register_synthesize and c.distribution == "gabril-bench"
    assert register_synthesize not in data_cli.ACTIONS  # not wired in by an import
    assert _data_actions() == ["inspect", "import", "list", "synthesize"]  # the --help order of before
    entry_points(COMMANDS_GROUP, [])
    assert _data_actions() == ["inspect", "import", "list"]


def test_a_contributed_action_runs_and_broken_ones_are_skipped_with_a_note(entry_points, capsys):
    def register_hello(actions):
        p = actions.add_parser("hello", help="say hello")
        p.set_defaults(func=lambda args: print("hello from a plugin") or 0)

    third = _Dist("gb-third-party")
    entry_points(COMMANDS_GROUP, [
        _EntryPoint("hello", "gb_third:register_hello", third, register_hello),
        _EntryPoint("broken", "gb_third:nope", third, ImportError("No module named 'gb_third'")),
        _EntryPoint("list", "gb_third:register_list", third, lambda actions: None),
    ])
    assert main(["data", "hello"]) == 0
    out, err = capsys.readouterr()
    assert out == "hello from a plugin\n"
    notes = [line for line in err.splitlines() if line.startswith("note: ")]
    assert len(notes) == 2
    assert ("gabril_bench.commands entry point 'broken' = 'gb_third:nope' from distribution 'gb-third-party' "
            "was skipped: No module named 'gb_third'. Fix or uninstall that package, or set "
            "GABRIL_BENCH_DISABLE_PLUGINS=1.") in notes[0]
    assert "'list'" in notes[1] and "`gabril-bench data list` exists already" in notes[1]
    assert main(["data", "list", "--json"]) == 0  # the built-in action is the one that runs


def test_disable_plugins_keeps_only_the_builtin_entries(entry_points, monkeypatch):
    entry_points(COMMANDS_GROUP, [
        _EntryPoint("hello", "gb_third:register_hello", _Dist("gb-third-party"), lambda actions: None),
        _EntryPoint("synthesize", "x:y", _Dist("gabril_bench"), register_synthesize),
    ])
    assert [c.name for c in load_group(COMMANDS_GROUP)] == ["hello", "synthesize"]
    monkeypatch.setenv("GABRIL_BENCH_DISABLE_PLUGINS", "1")
    assert [c.name for c in load_group(COMMANDS_GROUP)] == ["synthesize"]


def test_the_shipped_atari_bundle_reaches_data_list_through_its_entry_point(tmp_path, capsys):
    keys = sorted(d.name for d in BUNDLE_DIR.iterdir() if d.is_dir())
    shipped = shipped_data()
    assert [s["key"] for s in shipped] == keys and keys
    assert all(Path(s["path"]).parent == BUNDLE_DIR for s in shipped)
    assert {"Breakout", "MsPacman", "Seaquest"} <= set(shipped[0]["games"])
    assert holdings(tmp_path)["bundled"] == shipped
    assert main(["data", "list", "--data-root", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bundled"] == shipped
    assert main(["data", "list", "--data-root", str(tmp_path)]) == 0
    games = ", ".join(shipped[0]["games"])
    assert (f"  shipped with the package (copied into the cache on first use): {games} ({keys[0]})"
            in capsys.readouterr().out)


def test_a_broken_shipped_data_provider_is_skipped_with_a_warning(entry_points):
    good = [{"key": "k1", "games": ["Pong"], "path": "/somewhere/k1"}]
    entry_points(SHIPPED_DATA_GROUP, [
        _EntryPoint("a", "gb_third:shipped", _Dist("gb-third-party"), lambda: [{"key": "k0"}]),
        _EntryPoint("b", "gb_other:shipped", _Dist("gb-other"), lambda: good),
    ])
    with pytest.warns(RuntimeWarning, match="'a' = 'gb_third:shipped' from distribution 'gb-third-party' was "
                                            "skipped: a shipped data set lacks games, path"):
        assert shipped_data() == good

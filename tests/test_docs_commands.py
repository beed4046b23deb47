"""Every `gabril-bench ...` command in the docs' ```bash blocks parses with the real command line.

The commands are parsed, not run (fast): each is split like a shell would, synopsis brackets are expanded
(`[--json]` is included, `[methods|tasks|suites]` gives one command per choice), placeholders such as
`STORE` or `<cell key>` stay as values, and the result goes through `gabril-bench`'s own argparse parser
with prefix matching off, so a made-up, renamed or abbreviated flag fails. Task, suite and method names
given to `run --tasks/--methods` and `show` must be registered (placeholders such as `mymethod` aside).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from gabril_bench.cli.main import build_parser
from gabril_bench.errors import GabrilBenchError

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "examples").glob("*/README.md")),
        ROOT / "experiments" / "README.md"]
#: Method names the docs use for a plugin the reader writes or installs (not registered here).
PLUGIN_PLACEHOLDERS = {"mymethod", "smooth-bc", "$method"}
_BLOCK = re.compile(r"^```bash[^\n]*\n(.*?)^```", re.S | re.M)
_SEPARATORS = {"&&", "||", "|", ";"}


def doc_commands(text: str) -> list[str]:
    """The `gabril-bench ...` commands of the ```bash blocks in ``text``, one string each."""
    out = []
    for block in _BLOCK.findall(text):
        block = re.sub(r"\\\n", " ", block)  # continuation lines
        for line in block.splitlines():
            line = re.sub(r"<[^>]*>", "PLACEHOLDER", line.strip().removeprefix("$ "))
            if "gabril-bench" not in line or line.startswith("#"):
                continue
            tokens = shlex.split(line, comments=True)
            segment: list[str] = []
            for tok in [*tokens, ";"]:
                if tok in _SEPARATORS:
                    if segment and segment[0] == "gabril-bench":
                        out.append(shlex.join(segment))
                    segment = []
                else:
                    segment.append(tok)
    return out


def expand(command: str) -> list[list[str]]:
    """Argument lists for one documented command: synopsis groups included, one list per alternative."""
    args, alternatives = [], 1
    depth = 0
    for tok in shlex.split(command)[1:]:
        if depth == 0 and tok.startswith("["):
            depth, tok = 1, tok[1:]
        if depth and tok.endswith("]") and tok.count("[") < tok.count("]"):
            depth, tok = 0, tok[:-1]
        if tok in ("...", ""):
            continue
        tok = tok.removesuffix("...")
        choices = tok.split("|")  # `markdown|csv|latex`, `method|task|suite`: one command per choice
        alternatives = max(alternatives, len(choices))
        args.append(choices)
    return [[c[min(i, len(c) - 1)] for c in args] for i in range(alternatives)]


def _strict(parser: argparse.ArgumentParser) -> None:
    """No prefix matching: `--dry` must not pass for `--dry-run`."""
    parser.allow_abbrev = False
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _strict(sub)


def problems(command: str, parser: argparse.ArgumentParser) -> list[str]:
    """Why ``command`` does not parse (or names an unregistered plugin); empty when it is fine."""
    found = []
    for argv in expand(command):
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                ns = parser.parse_args(argv)
        except SystemExit as exc:
            if exc.code:
                found.append(f"{shlex.join(argv)}: {err.getvalue().strip().splitlines()[-1]}")
            continue
        try:
            _check_names(ns)
        except GabrilBenchError as exc:
            found.append(f"{shlex.join(argv)}: {exc}")
    return found


def _check_names(ns: argparse.Namespace) -> None:
    from gabril_bench.cli.describe import lookup
    from gabril_bench.runner.grid import parse_method_expr, parse_task_expr, split_top_level

    if ns.command == "run":
        if ns.tasks and not ns.tasks.isupper():
            parse_task_expr(ns.tasks)
        if ns.methods:
            kept = [m for m in split_top_level(ns.methods) if m.split("[")[0].lower() not in PLUGIN_PLACEHOLDERS]
            if kept:
                parse_method_expr(",".join(kept))
    elif ns.command == "show" and not ns.name.isupper() and ns.name.split("[")[0] not in PLUGIN_PLACEHOLDERS:
        if ns.kind == "method":
            parse_method_expr(ns.name)
        else:
            lookup(f"{ns.kind}s", ns.name)


@pytest.fixture(scope="module")
def parser() -> argparse.ArgumentParser:
    p = build_parser()
    _strict(p)
    return p


def test_the_docs_show_many_commands():
    per_file = {str(path.relative_to(ROOT)): doc_commands(path.read_text()) for path in DOCS}
    assert sum(len(v) for v in per_file.values()) >= 50, per_file
    assert len(per_file["README.md"]) >= 15


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_documented_command_parses(path, parser):
    bad = [p for command in doc_commands(path.read_text()) for p in problems(command, parser)]
    assert not bad, "documented commands the CLI does not accept:\n" + "\n".join(bad)


@pytest.mark.parametrize("command, expected", [
    ("gabril-bench run --tasks ci --frobnicate", "unrecognized arguments: --frobnicate"),
    ("gabril-bench run --tasks ci --dry", "unrecognized arguments: --dry"),  # no prefix matching
    ("gabril-bench report STORE --methods bc", "unrecognized arguments: --methods"),
    ("gabril-bench run --tasks no-such-suite", "unknown task or suite"),
    ("gabril-bench show method gabrill", "unknown method 'gabrill'"),
    ("gabril-bench list [methods|tasks|suite]", "invalid choice: 'suite'"),
])
def test_a_drifted_command_fails(parser, command, expected):
    found = problems(command, parser)
    assert found and expected in found[-1], found


def test_extraction_and_synopsis_expansion():
    text = ("```bash\npython -m venv .venv && gabril-bench run --tasks quickstart -j 2   # note\n"
            "gabril-bench explain <cell key> --out DIR \\\n  --frames 8\n```\n"
            "```text\ngabril-bench not-a-command\n```\n")
    assert doc_commands(text) == ["gabril-bench run --tasks quickstart -j 2",
                                  "gabril-bench explain PLACEHOLDER --out DIR --frames 8"]
    assert expand("gabril-bench list [methods|tasks|suites] [--all]") == [
        ["list", "methods", "--all"], ["list", "tasks", "--all"], ["list", "suites", "--all"]]
    assert expand('gabril-bench run --methods "bc,gabril[lam=1,10]" [--dry-run] ... -j 2') == [
        ["run", "--methods", "bc,gabril[lam=1,10]", "--dry-run", "-j", "2"]]
    assert expand("gabril-bench report [--format markdown|csv|latex]")[2] == ["report", "--format", "latex"]
    assert expand("gabril-bench data import PATH... [--data-root DIR]") == [
        ["data", "import", "PATH", "--data-root", "DIR"]]

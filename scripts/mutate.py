"""A small AST mutation tester: does a targeted test selection notice deliberate changes to one module?

Usage::

    python scripts/mutate.py gabril_bench/gaze/masks.py tests/gaze/test_masks.py [more tests ...]
        [--max 40] [--seed 0] [--timeout 300] [--work /tmp/gb-mutate] [--json out.json]

The checkout (tracked and untracked, not ignored, files) is copied to ``--work`` once, so the working tree is
never modified. In the copy, each mutant replaces the module with ``ast.unparse`` of the mutated tree and the
tests run with ``python -m pytest -x -q`` from the copy's root (``gabril_bench_methods`` and
``gabril_bench_tasks`` are symlinked there, so the copy's code shadows the editable install). A mutant is
*killed* when the tests fail (or time out), *survived* when they pass. The unmutated module, unparsed the same
way, must pass first.

Operators (one change per mutant): arithmetic ``+ - * / // **`` swapped (``+``<->``-``, ``*``<->``/``,
``//``->``/``, ``**``->``*``), comparisons swapped (``<``<->``<=``, ``>``<->``>=``, ``==``<->``!=``,
``in``<->``not in``, ``is``<->``is not``), ``and``<->``or``, unary ``-``/``not`` dropped, numeric constants
changed (int ``n``->``n+1``, float ``0.0``->``1.0`` else ``x*2``), ``True``<->``False``, method calls
``.detach()``/``.abs()``/``.clone()`` dropped, ``.mean``<->``.sum`` and ``.max``<->``.min`` swapped.
Docstrings and type annotations are not mutated. With more candidates than ``--max``, a random sample (seeded)
is tested and the report says so.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import random
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div,
              ast.Pow: ast.Mult}
CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
            ast.NotEq: ast.Eq, ast.In: ast.NotIn, ast.NotIn: ast.In, ast.Is: ast.IsNot, ast.IsNot: ast.Is}
DROP_CALLS = ("detach", "abs", "clone")
SWAP_CALLS = {"mean": "sum", "sum": "mean", "max": "min", "min": "max", "amax": "amin", "amin": "amax"}


@dataclass
class Mutant:
    index: int
    line: int
    description: str
    status: str = "pending"  # killed, survived, timeout
    seconds: float = 0.0


def _skip_ids(tree: ast.AST) -> set[int]:
    """Nodes never mutated: docstrings and annotations."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Module)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                skip.add(id(body[0].value))
        annotations = []
        if isinstance(node, ast.AnnAssign):
            annotations.append(node.annotation)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            annotations.append(node.returns)
            args = node.args
            annotations += [a.annotation for a in (*args.posonlyargs, *args.args, *args.kwonlyargs,
                                                    args.vararg, args.kwarg) if a is not None]
        for ann in annotations:
            if ann is not None:
                skip.update(id(n) for n in ast.walk(ann))
    return skip


def candidates(tree: ast.AST) -> list[tuple[int, int, str]]:
    """``(node position in ast.walk order, line, description)`` of every possible mutant."""
    skip = _skip_ids(tree)
    out = []
    for pos, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        line = getattr(node, "lineno", 0)
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in BINOP_SWAP:
            out.append((pos, line, f"{type(node.op).__name__} -> {BINOP_SWAP[type(node.op)].__name__}"))
        elif isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in CMP_SWAP:
                    out.append((pos, line, f"compare#{i} {type(op).__name__} -> {CMP_SWAP[type(op)].__name__}"))
        elif isinstance(node, ast.BoolOp):
            out.append((pos, line, f"{type(node.op).__name__} -> {'Or' if isinstance(node.op, ast.And) else 'And'}"))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
            out.append((pos, line, f"drop unary {type(node.op).__name__}"))
        elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
            out.append((pos, line, f"{node.value} -> {not node.value}"))
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            out.append((pos, line, f"constant {node.value!r} -> {_new_constant(node.value)!r}"))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr in DROP_CALLS and not node.args:
                out.append((pos, line, f"drop .{node.func.attr}()"))
            elif node.func.attr in SWAP_CALLS:
                out.append((pos, line, f".{node.func.attr} -> .{SWAP_CALLS[node.func.attr]}"))
    return out


def _new_constant(value: int | float) -> int | float:
    if isinstance(value, int):
        return value + 1
    return 1.0 if value == 0.0 else value * 2


class _Apply(ast.NodeTransformer):
    """Apply the mutant at ``target`` (its position in ``ast.walk`` order of the original tree)."""

    def __init__(self, target_node: ast.AST, description: str):
        self.target = target_node
        self.description = description

    def visit(self, node: ast.AST) -> ast.AST:
        if node is not self.target:
            return self.generic_visit(node)
        d = self.description
        if isinstance(node, (ast.BinOp, ast.AugAssign)):
            node.op = BINOP_SWAP[type(node.op)]()
        elif isinstance(node, ast.Compare):
            i = int(d.split()[0].split("#")[1])
            node.ops[i] = CMP_SWAP[type(node.ops[i])]()
        elif isinstance(node, ast.BoolOp):
            node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        elif isinstance(node, ast.UnaryOp):
            return node.operand
        elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
            node.value = not node.value
        elif isinstance(node, ast.Constant):
            node.value = _new_constant(node.value)
        elif isinstance(node, ast.Call) and d.startswith("drop"):
            return node.func.value  # x.detach() -> x
        elif isinstance(node, ast.Call):
            node.func.attr = SWAP_CALLS[node.func.attr]
        return node


def mutated_source(source: str, pos: int, description: str) -> str:
    tree = ast.parse(source)
    target = list(ast.walk(tree))[pos]
    new = _Apply(target, description).visit(copy.copy(tree))
    return ast.unparse(ast.fix_missing_locations(new)) + "\n"


def prepare_copy(work: Path) -> None:
    """Copy the checkout's non-ignored files to ``work`` and shadow the editable install's package names."""
    if work.exists():
        shutil.rmtree(work)
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.splitlines()
    for name in files:
        src = REPO / name
        if src.is_file():
            dst = work / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    for alias, folder in (("gabril_bench_methods", "methods"), ("gabril_bench_tasks", "tasks")):
        (work / alias).symlink_to(work / folder, target_is_directory=True)


def run_tests(work: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    t0 = time.time()
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    try:
        out = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                             cwd=work, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.time() - t0
    return ("survived" if out.returncode == 0 else "killed"), time.time() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("module", help="module path relative to the repository root")
    ap.add_argument("tests", nargs="+", help="pytest selection, relative to the repository root")
    ap.add_argument("--max", type=int, default=40, help="test at most this many mutants (random sample)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per test run (a timeout is a kill)")
    ap.add_argument("--work", default="/tmp/gb-mutate", help="scratch copy of the checkout")
    ap.add_argument("--json", default=None, help="write the per-mutant results here")
    ap.add_argument("--lines", default=None, help="only mutate lines A-B (e.g. 20-48)")
    args = ap.parse_args(argv)
    work = Path(args.work)
    prepare_copy(work)
    target = work / args.module
    original = target.read_text()
    tree = ast.parse(original)
    cands = candidates(tree)
    if args.lines:
        lo, hi = (int(v) for v in args.lines.split("-"))
        cands = [c for c in cands if lo <= c[1] <= hi]
    total = len(cands)
    sample = sorted(random.Random(args.seed).sample(cands, args.max)) if total > args.max else cands
    target.write_text(ast.unparse(tree) + "\n")
    status, secs = run_tests(work, args.tests, args.timeout)
    if status != "survived":
        print(f"the unmutated (unparsed) module fails its tests ({status}); fix that first", file=sys.stderr)
        return 2
    print(f"{args.module}: {total} candidate mutants, testing {len(sample)}; baseline run {secs:.0f} s", flush=True)
    mutants = []
    try:
        for i, (pos, line, desc) in enumerate(sample):
            target.write_text(mutated_source(original, pos, desc))
            status, secs = run_tests(work, args.tests, args.timeout)
            m = Mutant(i, line, desc, status, round(secs, 1))
            mutants.append(m)
            print(f"  [{i + 1}/{len(sample)}] line {line}: {desc}: {status} ({secs:.0f} s)", flush=True)
    finally:
        target.write_text(original)
    survived = [m for m in mutants if m.status == "survived"]
    rate = len(survived) / len(mutants) if mutants else 0.0
    print(f"{args.module}: {len(survived)}/{len(mutants)} survived ({100 * rate:.0f} %); "
          f"{total} candidates, {'sampled' if total > len(sample) else 'all tested'}")
    for m in survived:
        print(f"  SURVIVED line {m.line}: {m.description}")
    if args.json:
        Path(args.json).write_text(json.dumps({"module": args.module, "tests": args.tests, "candidates": total,
                                               "tested": len(mutants), "seed": args.seed,
                                               "mutants": [asdict(m) for m in mutants]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

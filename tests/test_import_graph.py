"""The framework's package graph climbs only down, and no package uses another's private names.

The nodes are the framework's packages (``gabril_bench.runner.store`` belongs to ``runner``) and its top-level
modules (``gabril_bench.method`` is ``method``); ``gabril_bench`` itself (``__version__``) is ``__init__``.
An edge is an import, read from the source (AST): module level, inside functions and methods, under
``TYPE_CHECKING``, relative ones resolved (``from .. import registry`` is ``registry``),
``importlib.import_module("literal")`` and ``"gabril_bench.module:attribute"`` factory strings too, so a lazy
import or a string path hides nothing. The test imports nothing.

:data:`LAYERS` lists the layers from the top down. A node imports only from its own layer or the layers below it,
never from a layer above; inside a layer the first test keeps the imports acyclic. Every node is in exactly one
layer, so a new package or top-level module must be placed. The layers:

1. ``cli``: the ``gabril-bench`` command line; it parses arguments and calls the layers below.
2. ``report``: tables, plots, explanations and regression checks, read from a finished store.
3. ``runner``, ``testing``: running a grid (cells, the store, executors, plans, restoring a stored policy), and
   the conformance kit a method author runs against one method (its checks and its proof plugins).
4. ``pretrain``: the gaze predictor and VQ-VAE trained before a cell's method.
5. ``training``: the training loop of one method: data, budgets, precision, validation, checkpoints.
6. ``method``, ``training_view``, ``stats``: the Method API a plugin implements, the view of the training data
   its ``prepare`` is given, and the statistics of results (method columns, aggregates, degenerate flags,
   scaling studies).
7. ``envs``, ``data``, ``gaze``, ``nets``: environments and evaluation, demonstration data, gaze masks and
   their alignment, network building blocks.
8. ``registry``, ``task``, ``params``, ``requirements``, ``cell_spec``, ``extensions``: the plugin registry,
   the entry-point groups, and the declarative values plugins and cells are made of.
9. ``errors``, ``atomic``, ``notes``, ``progress``, ``termination``, ``__init__``: the leaves every layer may use
   (error classes, atomic writes, one-line notes, progress lines, stop signals as an exception, the version).
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gabril_bench"
ROOT_NAME = "gabril_bench"
#: ``"gabril_bench.module:attribute"``: a factory path that :func:`gabril_bench.registry.load_object` imports.
FACTORY = re.compile(r"gabril_bench(?:\.\w+)+:[\w.]+")

#: The layers from the top down (see the module docstring for what each is).
LAYERS: list[set[str]] = [
    {"cli"},
    {"report"},
    {"runner", "testing"},
    {"pretrain"},
    {"training"},
    {"method", "training_view", "stats"},
    {"envs", "data", "gaze", "nets"},
    {"registry", "task", "params", "requirements", "cell_spec", "extensions"},
    {"errors", "atomic", "notes", "progress", "termination", "__init__"},
]


@dataclass(frozen=True)
class Import:
    """One use of a framework module in one file: the module, and the names taken from it."""

    source: str  # the importing module, dotted
    target: str  # the imported module, dotted
    names: tuple[str, ...]  # ``from target import names``, or ``target.name`` read off a module (empty: the module)
    where: str  # file:line

    def __str__(self) -> str:
        taken = f" ({', '.join(self.names)})" if self.names else ""
        return f"{self.where}: {node_of(self.source)} -> {node_of(self.target)} [{self.target}{taken}]"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    """Every framework module, dotted name -> file."""
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def node_of(module: str) -> str:
    """The graph node of a framework module: its package under ``gabril_bench``, or the top-level module."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _framework(module: str) -> bool:
    return module == ROOT_NAME or module.startswith(ROOT_NAME + ".")


def _literal(node: ast.AST) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` for a chain of attribute reads on a name, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute) and (base := _dotted(node.value)):
        return f"{base}.{node.attr}"
    return None


def imports_of(path: Path, known: set[str]) -> list[Import]:
    """Every use of a framework module in ``path``. ``from m import x`` names ``m.x`` when that is a module
    (``from .. import registry``), else ``m`` taking ``x``; ``alias._name`` read off an imported module takes
    ``_name`` from it."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    rel = path.relative_to(PACKAGE.parent)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: list[Import] = []
    aliases: dict[str, str] = {}  # a name bound to a framework module in this file -> the module

    def add(target: str, names: tuple[str, ...], line: int) -> None:
        if _framework(target):
            out.append(Import(name, target, names, f"{rel}:{line}"))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, (), node.lineno)
                if alias.asname:
                    aliases[alias.asname] = alias.name
                else:
                    aliases[alias.name.split(".")[0]] = alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            taken = []
            for alias in node.names:
                if f"{base}.{alias.name}" in known:
                    add(f"{base}.{alias.name}", (), node.lineno)
                    aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
                else:
                    taken.append(alias.name)
            if taken:
                add(base, tuple(taken), node.lineno)
        elif isinstance(node, ast.Call) and node.args and (text := _literal(node.args[0])) is not None:
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called == "import_module":
                add(text, (), node.lineno)
        if (text := _literal(node)) is not None and FACTORY.fullmatch(text):
            module, _, attr = text.partition(":")
            add(module, (attr.split(".")[0],), node.lineno)
    for node in ast.walk(tree):  # private names read off a module object: ``tables._display``
        if isinstance(node, ast.Attribute) and _is_private(node.attr) and (chain := _dotted(node.value)):
            head, _, rest = chain.partition(".")
            module = ".".join(filter(None, [aliases.get(head, ""), rest]))
            if module in known:
                add(module, (node.attr,), node.lineno)
    return out


def all_imports() -> list[Import]:
    """Every use of a framework module in every framework file."""
    mods = modules()
    known = set(mods)
    return [imp for path in mods.values() for imp in imports_of(path, known)]


def package_graph(imports: list[Import]) -> dict[str, dict[str, list[Import]]]:
    """``node -> node it imports -> the imports that make the edge`` (uses inside one node left out)."""
    graph: dict[str, dict[str, list[Import]]] = {node_of(m): {} for m in modules()}
    for imp in imports:
        a, b = node_of(imp.source), node_of(imp.target)
        if a != b:
            graph.setdefault(a, {}).setdefault(b, []).append(imp)
            graph.setdefault(b, {})
    return graph


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle as ``[a, b, ..., a]``, or None (depth-first, nodes and edges visited in sorted order)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        path.append(v)
        for w in sorted(edges.get(v, ())):
            if state.get(w) == 1:
                return path[path.index(w):] + [w]
            if w not in state and (found := visit(w)):
                return found
        path.pop()
        state[v] = 2
        return None

    for v in sorted(edges):
        if v not in state and (found := visit(v)):
            return found
    return None


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uses(imports: list[Import]) -> list[str]:
    """Uses of a ``_private`` name (or a ``_private`` module) of another framework package."""
    bad = []
    for imp in imports:
        if node_of(imp.source) == node_of(imp.target):
            continue
        private = [n for n in imp.names if _is_private(n)] + [p for p in imp.target.split(".") if _is_private(p)]
        if private:
            bad.append(f"{imp} uses {', '.join(private)}")
    return bad


def layer_violations(graph: dict[str, dict[str, list[Import]]], layers: list[set[str]]) -> list[str]:
    """The nodes no layer places, then the imports of a layer above the importer's."""
    rank = {node: i for i, layer in enumerate(layers) for node in layer}
    bad = [f"{node} is in no layer (place it in LAYERS)" for node in sorted(graph) if node not in rank]
    for a, targets in sorted(graph.items()):
        for b, imps in sorted(targets.items()):
            if a in rank and b in rank and rank[b] < rank[a]:
                bad += [f"{imp} (layer {rank[a] + 1} imports layer {rank[b] + 1})" for imp in imps]
    return bad


def test_the_package_graph_has_no_cycle():
    graph = package_graph(all_imports())
    cycle = find_cycle({a: set(t) for a, t in graph.items()})
    assert cycle is None, "package import cycle " + " -> ".join(cycle) + " (move the shared code down): " + "; ".join(
        str(imp) for a, b in zip(cycle, cycle[1:]) for imp in graph[a][b])


def test_every_import_goes_down_the_layers():
    bad = layer_violations(package_graph(all_imports()), LAYERS)
    assert not bad, "imports that climb LAYERS (move the code down to where it belongs, or pass it in): " + "; ".join(
        bad)


def test_no_private_name_crosses_packages():
    bad = private_uses(all_imports())
    assert not bad, "private names used across packages (make them public where they belong): " + "; ".join(bad)


def test_each_node_is_in_one_layer_and_every_layer_names_real_nodes():
    placed = [node for layer in LAYERS for node in layer]
    assert len(placed) == len(set(placed)), "a node is in two layers"
    unknown = set(placed) - set(package_graph(all_imports()))
    assert not unknown, f"LAYERS names nodes that do not exist: {sorted(unknown)}"


def test_the_checks_see_lazy_relative_literal_and_private_uses(tmp_path, monkeypatch):
    root = tmp_path / "gabril_bench"
    for pkg in ("runner", "report"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "registry.py").write_text("")
    (root / "report" / "tables.py").write_text("from ..runner import store\n")
    (root / "runner" / "store.py").write_text(
        "import importlib\nfrom .. import registry\n\n\ndef f():\n    from ..report.tables import _display\n"
        "    importlib.import_module('gabril_bench.report')\n    return 'gabril_bench.report.tables:show'\n\n\n"
        "def g():\n    from ..report import tables as t\n    return t._render\n")
    monkeypatch.setitem(globals(), "PACKAGE", root)
    imports = all_imports()
    assert sorted(str(i) for i in imports) == [
        "gabril_bench/report/tables.py:1: report -> runner [gabril_bench.runner.store]",
        "gabril_bench/runner/store.py:12: runner -> report [gabril_bench.report.tables]",
        "gabril_bench/runner/store.py:13: runner -> report [gabril_bench.report.tables (_render)]",
        "gabril_bench/runner/store.py:2: runner -> registry [gabril_bench.registry]",
        "gabril_bench/runner/store.py:6: runner -> report [gabril_bench.report.tables (_display)]",
        "gabril_bench/runner/store.py:7: runner -> report [gabril_bench.report]",
        "gabril_bench/runner/store.py:8: runner -> report [gabril_bench.report.tables (show)]"]
    graph = package_graph(imports)
    assert find_cycle({a: set(t) for a, t in graph.items()}) == ["report", "runner", "report"]
    assert sorted(b.rsplit(" uses ", 1)[1] for b in private_uses(imports)) == ["_display", "_render"]
    bad = layer_violations(graph, [{"report"}, {"runner"}, {"registry"}])
    assert bad[0] == "__init__ is in no layer (place it in LAYERS)"
    assert sorted(b.split(": ")[0] for b in bad[1:]) == [f"gabril_bench/runner/store.py:{n}" for n in (12, 13, 6, 7, 8)]
    assert layer_violations(graph, [{"runner"}, {"report", "registry", "__init__"}]) == [
        "gabril_bench/report/tables.py:1: report -> runner [gabril_bench.runner.store] (layer 2 imports layer 1)"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None

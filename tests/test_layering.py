"""The framework does not import its plugins: tasks and methods depend on ``gabril_bench``, never the reverse.

A task family owns its code (``tasks/`` installs as ``gabril_bench_tasks``, ``methods/`` as
``gabril_bench_methods``); what the framework needs from a task it gets through the declared hooks of
:class:`gabril_bench.task.Task` and the registration functions (such as
:func:`gabril_bench.requirements.register_checker`). The imports are read from the source (AST), module level and
inside functions, relative ones resolved, so the test imports nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gabril_bench"
#: The task plugins, and the framework's former driving package (its code now lives in them).
TASK_PACKAGES = ("gabril_bench_tasks", "gabril_bench.driving")
METHOD_PACKAGES = ("gabril_bench_methods",)


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_names(path: Path) -> set[str]:
    """Every module ``path`` imports (``from m import x`` counts as ``m`` and ``m.x``), relative ones made absolute."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{alias.name}" for alias in node.names if alias.name != "*"}
    return out


def _within(module: str, packages: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in packages)


def framework_plugin_imports(packages: tuple[str, ...] = TASK_PACKAGES + METHOD_PACKAGES) -> dict[str, list[str]]:
    """``file (relative to the repository) -> the modules of ``packages`` it imports``, for every file under
    gabril_bench/."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        bad = sorted(m for m in imported_names(path) if _within(m, packages))
        if bad:
            found[str(path.relative_to(PACKAGE.parent))] = bad
    return found


def _message(found: dict[str, list[str]]) -> str:
    return ("the framework imports plugin code (use a declared gabril_bench.task.Task hook or a registration "
            "function instead): " + "; ".join(f"{path}: {', '.join(mods)}" for path, mods in found.items()))


def test_framework_imports_no_task_or_method_package():
    found = framework_plugin_imports(TASK_PACKAGES)
    assert not found, _message(found)


def test_framework_imports_no_method_package():
    found = framework_plugin_imports(METHOD_PACKAGES)
    assert not found, _message(found)


def test_the_check_sees_relative_and_function_level_imports(tmp_path, monkeypatch):
    # A relative import inside a function, resolved against the file's package, is caught.
    pkg = tmp_path / "gabril_bench" / "runner"
    pkg.mkdir(parents=True)
    (tmp_path / "gabril_bench" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "x.py").write_text("def f():\n    from ..driving.embedded import scenarios\n")
    (pkg / "y.py").write_text("import gabril_bench.report.driving\nfrom .. import registry\n")
    monkeypatch.setitem(globals(), "PACKAGE", tmp_path / "gabril_bench")
    assert framework_plugin_imports(TASK_PACKAGES) == {
        "gabril_bench/runner/x.py": ["gabril_bench.driving.embedded", "gabril_bench.driving.embedded.scenarios"]}

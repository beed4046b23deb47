"""Every import of the project's own modules names a module that exists, counting imports inside functions.

After code moves (the synthetic Atari generator from ``gabril_bench/synthetic`` to ``tasks/atari/synthetic``),
an import left behind inside a rarely called function fails only when that function runs. The imports are
read from the source (AST), relative ones resolved, so the test is cheap and imports nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Installed package name -> its source folder (pyproject.toml's package-dir).
PACKAGES = {"gabril_bench": ROOT / "gabril_bench", "gabril_bench_methods": ROOT / "methods",
            "gabril_bench_tasks": ROOT / "tasks"}
#: Folders whose files import the packages (scripts/, experiments/ and tests/ import them absolutely).
SOURCES = (*PACKAGES.values(), ROOT / "scripts", ROOT / "experiments", ROOT / "tests")


def _package_of(path: Path) -> str | None:
    """The dotted package ``path`` belongs to, for resolving its relative imports (None outside the packages)."""
    for name, folder in PACKAGES.items():
        if path.is_relative_to(folder):
            return ".".join([name, *path.parent.relative_to(folder).parts])
    return None


def _exists(module: str) -> bool:
    top, *rest = module.split(".")
    folder = PACKAGES[top].joinpath(*rest)
    return folder.with_suffix(".py").is_file() or (folder / "__init__.py").is_file()


def missing_imports(path: Path) -> list[str]:
    """The project modules ``path`` imports that have no source file. ``from m import x`` checks ``m`` only:
    ``x`` may be a submodule or an attribute, which the source alone does not tell."""
    package = _package_of(path)
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            mods = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if package is None:
                    continue
                parts = package.split(".")
                mods = [".".join(parts[: len(parts) - (node.level - 1)] + ([node.module] if node.module else []))]
            else:
                mods = [node.module or ""]
        else:
            continue
        found += [m for m in mods if m.split(".")[0] in PACKAGES and not _exists(m)]
    return found


def test_every_project_import_names_an_existing_module():
    stale = {str(p.relative_to(ROOT)): bad for folder in SOURCES for p in sorted(folder.rglob("*.py"))
             if (bad := missing_imports(p))}
    assert not stale, "imports of modules that do not exist (moved?): " + "; ".join(
        f"{path}: {', '.join(mods)}" for path, mods in stale.items())


def test_the_check_sees_function_level_and_relative_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "gabril_bench" / "cli"
    pkg.mkdir(parents=True)
    (tmp_path / "gabril_bench" / "__init__.py").write_text("")
    (tmp_path / "gabril_bench" / "errors.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "data.py").write_text("from ..errors import X\n\ndef f():\n    from ..synthetic.cli import register\n"
                                 "    import gabril_bench.synthetic.bundle\n")
    monkeypatch.setitem(PACKAGES, "gabril_bench", tmp_path / "gabril_bench")
    assert missing_imports(pkg / "data.py") == ["gabril_bench.synthetic.cli", "gabril_bench.synthetic.bundle"]

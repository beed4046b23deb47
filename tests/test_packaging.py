"""pyproject.toml lists every package explicitly (methods/ and tasks/ install under other names)."""

from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
MAPPING = {"gabril_bench": "gabril_bench", "methods": "gabril_bench_methods", "tasks": "gabril_bench_tasks"}


def test_every_package_is_listed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = set()
    for folder, name in MAPPING.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([name, *rel.parts]))
    missing = sorted(found - listed)
    assert not missing, f"add these to [tool.setuptools] packages in pyproject.toml: {missing}"


def test_package_data_files_exist():
    assert (ROOT / "gabril_bench/report/reference/paper_tables.yaml").is_file()
    assert list((ROOT / "gabril_bench/envs/glyphs").glob("*.npz"))

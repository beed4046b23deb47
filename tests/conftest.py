"""Shared fixtures: installed test plugins, tiny GABRIL-format datasets, isolated data roots."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
EXAMPLES = Path(__file__).parents[1] / "examples"


@pytest.fixture(autouse=True)
def _isolated_data_root(tmp_path_factory, monkeypatch):
    """Tests never read or write the user's data cache."""
    if "GABRIL_BENCH_DATA" not in __import__("os").environ or True:
        root = tmp_path_factory.getbasetemp() / "data-root"
        monkeypatch.setenv("GABRIL_BENCH_DATA", str(root))
    yield


def _pip_install_target(package: str | Path, target: Path) -> Path:
    """Install a package for real (pip, wheel build) into ``target``: a fixture name, or a source folder."""
    source = package if isinstance(package, Path) else FIXTURES / package
    if not (target / ".done").exists():
        subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                        "--target", str(target), str(source)], check=True)
        (target / ".done").write_text("ok")
    return target


@pytest.fixture(scope="session")
def dummy_plugin_path(tmp_path_factory) -> Path:
    return _pip_install_target("gb_dummy_plugin", tmp_path_factory.getbasetemp() / "site-dummy")


@pytest.fixture(scope="session")
def duplicate_plugin_path(tmp_path_factory) -> Path:
    return _pip_install_target("gb_duplicate_plugin", tmp_path_factory.getbasetemp() / "site-duplicate")


@pytest.fixture(scope="session")
def example_plugin_path(tmp_path_factory) -> Path:
    """The documented example plugin (examples/gabril-bench-example-plugin), installed as a user would."""
    return _pip_install_target(EXAMPLES / "gabril-bench-example-plugin", tmp_path_factory.getbasetemp() / "site-example")


@pytest.fixture
def with_sys_path(monkeypatch):
    """Add folders to sys.path and forget loaded entry points, undone afterwards."""
    from gabril_bench import registry

    def add(*paths: Path) -> None:
        for p in paths:
            monkeypatch.syspath_prepend(str(p))
        registry.reset_all()

    yield add
    registry.reset_all()

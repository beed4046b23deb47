"""Import the repository's scripts and studies (``scripts/*.py``, ``experiments/<topic>/*.py``) in tests; those
folders are not packages."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def load_script(path: str) -> ModuleType:
    """The file at ``path`` (relative to the repository root, e.g. ``experiments/driving/driving_openloop.py``)
    as a fresh module."""
    file = ROOT / path
    spec = importlib.util.spec_from_file_location(file.stem, file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

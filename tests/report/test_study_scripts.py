"""The phenomenon-study scripts run on a real (smoke) store (``study_store``, tests/report/conftest.py) and report
every configuration they find."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

STUDY = Path(__file__).parents[2] / "experiments" / "phenomenon"


def _script(name: str, *args: str, data: Path) -> str:
    import os

    out = subprocess.run([sys.executable, str(STUDY / name), *args], capture_output=True, text=True,
                         env=dict(os.environ, GABRIL_BENCH_DATA=str(data)), timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_phenomenon_table_lists_the_three_configurations(study_store):
    store, data = study_store
    text = _script("phenomenon_table.py", str(store), data=data)
    for row in ("| bc normal |", "| bc confounded |", "| gabril confounded |", "| bc confounded repeat |"):
        assert row in text, text
    assert "n=2" in text and "not run" not in text

"""``experiments/synthetic_data/expert_quality_compare.py``: which games a planner variant plays worse than the
reference."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "synthetic_data" / "expert_quality_compare.py"


def _write(path: Path, returns: dict[str, list[float]]) -> None:
    rows = [{"game": g, "policy": "expert", "episode": e, "return": r}
            for g, rs in returns.items() for e, r in enumerate(rs)]
    rows.append({"game": "A", "policy": "random", "episode": 0, "return": 0.0})  # ignored
    path.write_text(json.dumps(rows))


def test_flags_only_games_lower_by_more_than_two_standard_errors(tmp_path):
    base, var = tmp_path / "base.json", tmp_path / "var.json"
    _write(base, {"A": [100, 110, 90], "B": [50, 60, 40], "C": [10, 10, 10]})
    # population std 8.165 in A and B, so SE = sqrt(2 * 66.67 / 3) = 6.67: A is 30 lower (z = -4.5, lower), B is
    # 5 lower (z = -0.75, noise); C is higher
    _write(var, {"A": [70, 80, 60], "B": [45, 55, 35], "C": [20, 20, 20]})
    out = subprocess.run([sys.executable, str(SCRIPT), str(base), str(var)], capture_output=True, text=True,
                         check=True).stdout
    assert "| A | 100.0 ± 8.2 | 70.0 ± 8.2 | 0.70 | -4.5 | yes |" in out
    assert "| B | 50.0 ± 8.2 | 45.0 ± 8.2 | 0.90 | -0.8 |  |" in out
    assert "lower (z < -2) on 1 of 3: A" in out

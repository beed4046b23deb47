"""The phenomenon-study scripts run on a real (smoke) store and report every configuration they find."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gabril_bench.cli.main import main
from gabril_bench.testing.datasets import write_random_play_dataset

SCRIPTS = Path(__file__).parents[2] / "scripts"
SMOKE = ["--seeds", "0-1", "--budget", "smoke", "--eval-episodes", "2", "--eval-max-steps", "30", "--quiet",
         "--no-report"]


@pytest.fixture(scope="module")
def study_store(tmp_path_factory):
    data = tmp_path_factory.mktemp("study-data")
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    store = tmp_path_factory.mktemp("study") / "store"
    common = ["--store", str(store), "--data-root", str(data), *SMOKE]
    assert main(["run", "--methods", "bc", "--tasks", "Breakout-normal-v0,Breakout-confounded-v0", *common]) == 0
    assert main(["run", "--methods", "gabril", "--tasks", "Breakout-confounded-v0", *common]) == 0
    return store, data


def _script(name: str, *args: str, data: Path) -> str:
    import os

    out = subprocess.run([sys.executable, str(SCRIPTS / name), *args], capture_output=True, text=True,
                         env=dict(os.environ, GABRIL_BENCH_DATA=str(data)), timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_phenomenon_table_lists_the_three_configurations(study_store):
    store, data = study_store
    text = _script("phenomenon_table.py", str(store), data=data)
    for row in ("| bc normal |", "| bc confounded |", "| gabril confounded |", "| bc confounded repeat |"):
        assert row in text, text
    assert "n=2" in text and "not run" not in text


def test_cross_eval_and_digit_attention_cover_the_confounded_cells(study_store):
    store, data = study_store
    cross = _script("cross_eval.py", str(store), "--episodes", "1", "--max-steps", "20", data=data)
    assert "| Breakout | bc |" in cross and "| Breakout | gabril |" in cross and "n=2" in cross
    attention = _script("digit_attention.py", str(store), "--frames", "4", data=data)
    assert "| Breakout | bc |" in attention and "| Breakout | gabril |" in attention

"""A synthetic Atari cell's identity names the generator's version; if the generator cannot be imported the
task says so and how to fix it, instead of keying the cell under a placeholder version."""

import sys

import pytest

from gabril_bench import registry
from gabril_bench.errors import ConfigError
from gabril_bench.task import DataRequest


def test_identity_refuses_a_missing_generator(monkeypatch, tmp_path):
    task = registry.tasks.get("Seaquest-normal-v0").load("quick")
    request = DataRequest(num_episodes=None, budget="quick", data_root=str(tmp_path))
    assert task.data_identity(request)["generator"]  # the installed generator names its version
    # None in sys.modules makes the import raise ImportError, as a broken install would.
    monkeypatch.setitem(sys.modules, "gabril_bench_tasks.atari.synthetic.generate", None)
    with pytest.raises(ConfigError, match="cannot be imported.*Reinstall"):
        task.data_identity(request)

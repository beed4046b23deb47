"""``--precision``: fp32 is the default and untouched; bf16 autocast trains, and is its own cell."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from gabril_bench.errors import ConfigError
from gabril_bench.runner.grid import expand_grid
from gabril_bench.testing import tiny_demo, tiny_info
from gabril_bench.training import precision
from gabril_bench.training.budgets import OptimConfig, get_budget
from gabril_bench.training.data import build_training_data
from gabril_bench.training.engine import autocast_for, train_method

OPTIM = OptimConfig(lr=1e-3, batch_size=16, lr_step_epochs=100)
BUDGET = dataclasses.replace(get_budget("smoke"), epochs=2, max_updates_per_epoch=None)


def _train(name: str, precision: str):
    from gabril_bench import registry

    info = tiny_info("atari", num_actions=4)
    data = build_training_data(tiny_demo("atari", num_actions=4), info, seed=0)
    spec = registry.methods.get(name)
    torch.manual_seed(0)
    # gabril with the human-mask target: no gaze-predictor artefact needed (the Atari default is teacher)
    values = {"target": "reg"} if name == "gabril" else {}
    method = spec.load()(spec.params.resolve(values, domain="atari"), info, None)
    result = train_method(method, data, optim=OPTIM, budget=BUDGET, seed=0, device=torch.device("cpu"),
                          progress=False, precision=precision)
    return method, result


@pytest.mark.parametrize("name", ["bc", pytest.param("gabril", marks=pytest.mark.slow)])  # gabril: slow run only
def test_bf16_trains_with_finite_losses_and_fp32_weights(name, monkeypatch):
    monkeypatch.setenv(precision.FORCE_BF16_ENV, "1")  # really bf16, also on a CPU without native bf16
    method, result = _train(name, "bf16")
    assert result.updates > 0 and all(torch.isfinite(torch.tensor(v)) for v in result.final_logs.values())
    assert all(p.dtype == torch.float32 for p in method.parameters())  # autocast keeps the master weights fp32
    reference, _ = _train(name, "fp32")
    # different arithmetic, so different weights: the option really changes what runs
    assert any(not torch.equal(a, b) for a, b in zip(method.state_dict().values(), reference.state_dict().values()))


def test_bf16_falls_back_to_fp32_without_native_kernels(monkeypatch):
    """On an AVX2-only CPU bf16 autocast runs reference kernels (about 10x slower than fp32): train fp32."""
    monkeypatch.setattr(precision, "native_bf16", lambda device_type: False)
    monkeypatch.delenv(precision.FORCE_BF16_ENV, raising=False)
    precision._warn_fallback.cache_clear()
    cpu = torch.device("cpu")
    with pytest.warns(RuntimeWarning, match="no native bfloat16"):
        assert precision.effective_precision(cpu, "bf16") == "fp32"
    assert precision.effective_precision(cpu, "fp32") == "fp32"
    precision._warn_fallback.cache_clear()  # the warning is given once per process
    with pytest.warns(RuntimeWarning):
        method, _ = _train("bc", "bf16")
    reference, _ = _train("bc", "fp32")
    assert all(torch.equal(a, b) for a, b in zip(method.state_dict().values(), reference.state_dict().values()))
    monkeypatch.setenv(precision.FORCE_BF16_ENV, "1")
    assert precision.effective_precision(cpu, "bf16") == "bf16"
    monkeypatch.setattr(precision, "native_bf16", lambda device_type: True)
    monkeypatch.delenv(precision.FORCE_BF16_ENV)
    assert precision.effective_precision(cpu, "bf16") == "bf16"


def test_unknown_precision_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown precision 'fp8'"):
        autocast_for(torch.device("cpu"), "fp8")
    with pytest.raises(ConfigError, match="choose fp32"):
        expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False, precision="fp8")


def test_precision_and_epochs_are_part_of_the_cell_identity_only_when_given():
    plain = expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False)[0]
    fp32 = expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False, precision="fp32")[0]
    bf16 = expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False, precision="bf16")[0]
    longer = expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False, epochs=3)[0]
    assert plain.key == fp32.key and "train" not in plain.identity()  # old stores keep their keys
    assert len({plain.key, bf16.key, longer.key}) == 3
    assert bf16.identity()["train"] == {"precision": "bf16"} and longer.identity()["train"] == {"epochs": 3}
    with pytest.raises(ConfigError, match="positive integer"):
        expand_grid("Breakout-normal-v0", "bc", "0", "smoke", with_data_identity=False, epochs=0)


def test_report_keeps_overridden_cells_in_their_own_column():
    import pandas as pd

    from gabril_bench.stats.columns import method_columns, order_methods

    df = pd.DataFrame({"method": ["bc", "bc", "gabril"], "params_hash": ["a", "a", "b"],
                       "params": ["{}", "{}", "{}"], "domain": ["atari"] * 3,
                       "train": ["", '{"precision": "bf16"}', ""]})
    labels = method_columns(df).tolist()
    assert labels == ["bc", "bc@precision=bf16", "gabril"]
    assert order_methods(labels) == ["bc", "bc@precision=bf16", "gabril"]

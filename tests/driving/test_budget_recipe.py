"""The quick budget's demonstration recipe: 20 demonstrations per route, DART noise and contiguous brake phases."""

import dataclasses

import pytest

pytest.importorskip("highway_env")

from gabril_bench import registry  # noqa: E402
from gabril_bench.task import DataRequest  # noqa: E402


def test_quick_demonstrates_with_noise_and_brake_phases_and_other_budgets_do_not():
    spec = registry.tasks.get("driving-seen-intersection-v0")
    quick = spec.load("quick")
    identity = quick.data_identity(DataRequest(budget="quick"))
    assert identity["episodes_per_route"] == 20
    assert identity["key"]["demo_noise"]["preset"] == "dart"
    assert identity["key"]["expert_brake"]["encoding"] == "hysteresis"
    assert quick.info().extra["demo_noise"] == "dart" and quick.info().extra["expert_brake"] == "hysteresis"
    for budget in ("smoke", "paper"):
        other = spec.load(budget).data_identity(DataRequest(budget=budget))
        # the expert's own driving: the keys of data made before the recipe existed
        assert "demo_noise" not in other["key"] and "expert_brake" not in other["key"]
    # for_budget configures a copy: the task it was called on keeps the expert's own driving
    task = spec.load()
    assert task.for_budget("quick").demo_noise == "dart" and task.demo_noise == "none"


def test_task_options_override_the_recipe():
    base = registry.tasks.get("driving-seen-highway-v0")
    plain = dataclasses.replace(base, name="driving-seen-highway-plain-test-v0",
                                options={**base.options, "demo_noise": "none", "expert_brake": "pwm"})
    identity = plain.load("quick").data_identity(DataRequest(budget="quick"))
    assert "demo_noise" not in identity["key"] and "expert_brake" not in identity["key"]
    counted = dataclasses.replace(base, name="driving-seen-highway-ep5-test-v0",
                                  options={**base.options, "num_episodes": 5})
    from gabril_bench.runner.data_request import data_request_for
    from gabril_bench.training.budgets import get_budget

    request = data_request_for(counted, get_budget("quick"), None)
    assert counted.load("quick").data_identity(request)["episodes_per_route"] == 5


def test_at_quick_the_mixed_model_shares_the_demonstration_count_among_its_routes():
    request = DataRequest(budget="quick")
    mixed = registry.tasks.get("driving-mixed-v0").load("quick").data_identity(request)
    assert len(mixed["train_routes"]) == 4 and mixed["episodes_per_route"] == 5
    paper = registry.tasks.get("driving-mixed-v0").load("paper").data_identity(DataRequest(budget="paper"))
    assert paper["episodes_per_route"] == 20  # the official count, per route

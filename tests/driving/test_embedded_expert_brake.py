"""The demonstrating expert's brake encodings: pulse-width modulation (default) and hysteresis (option)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv  # noqa: E402
from gabril_bench_tasks.driving.embedded.expert import ExpertDriver  # noqa: E402
from gabril_bench_tasks.driving.embedded.generate import cache_key  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402

from gabril_bench.errors import ConfigError  # noqa: E402


def _drive(encoding: str, seed: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    env = EmbeddedDrivingEnv(get_scenario("intersection", "seen"), render=False)
    env.reset(seed)
    expert = ExpertDriver(env, brake_encoding=encoding)
    brakes, expected, speeds = [], [], []
    while not env.done:
        control = expert.act()
        brakes.append(control[2])
        expected.append(expert.expected_brake)
        speeds.append(env.ego.speed)
        env.step(control)
    return np.array(brakes), np.array(expected), np.array(speeds)


def _phases(brakes: np.ndarray) -> int:
    return int(np.sum(np.diff(np.concatenate([[0.0], brakes])) > 0.5))


def test_hysteresis_brakes_in_contiguous_phases_whose_labels_are_the_state_s():
    pwm, pwm_expected, _ = _drive("pwm")
    hyst, hyst_expected, speeds = _drive("hysteresis")
    assert set(np.unique(hyst)) <= {0.0, 1.0}
    np.testing.assert_array_equal(hyst, hyst_expected)  # no duty cycle: the label is what a fit should predict
    assert np.any((pwm_expected > 0) & (pwm_expected < 1))  # PWM: a duty cycle between full brakes
    assert _phases(hyst[speeds > 0.3]) < _phases(pwm[speeds > 0.3])  # fewer, longer braking phases


def test_unknown_brake_encodings_are_refused_with_the_choices():
    env = EmbeddedDrivingEnv(get_scenario("merge", "seen"), render=False)
    env.reset(400)
    with pytest.raises(ValueError, match="brake_encoding must be one of pwm, hysteresis"):
        ExpertDriver(env, brake_encoding="abs")


def test_the_encoding_is_in_the_cache_key_only_when_not_the_default():
    assert cache_key("seen", 0, None, expert_brake="pwm") == cache_key("seen", 0, None)
    assert cache_key("seen", 0, None, expert_brake="hysteresis")["expert_brake"]["encoding"] == "hysteresis"


def test_the_task_option_is_checked():
    from gabril_bench import registry
    from gabril_bench.task import DataRequest

    base = registry.tasks.get("driving-seen-intersection-v0")
    hyst = dataclasses.replace(base, name="driving-hyst-test-v0", options={**base.options, "expert_brake": "hysteresis"})
    request = DataRequest(budget="quick")
    assert hyst.load().data_identity(request) != base.load().data_identity(request)
    with pytest.raises(ConfigError, match="expert_brake must be one of pwm, hysteresis"):
        dataclasses.replace(base, name="driving-bad-test-v0", options={**base.options, "expert_brake": "abs"}).load()

"""Embedded driving: execution noise in synthetic demonstrations (DART-style; labels stay the expert's)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gabril_bench_tasks.driving.embedded import POLICY_HZ
from gabril_bench_tasks.driving.embedded.demo_noise import ExecutionNoise, NoisyExecution, noise_preset

from gabril_bench.errors import ConfigError


def _control(throttle: float = 0.0, steer: float = 0.0, brake: float = 0.0) -> np.ndarray:
    return np.array([throttle, steer, brake, 0, 0, 0, 0], dtype=np.float32)


def test_a_late_reaction_holds_the_throttle_and_drops_the_brake_for_the_drawn_delay():
    noise = ExecutionNoise(late_prob=1.0, late_s=(0.5, 0.5), steer_sigma=0.0)
    run = NoisyExecution(noise, np.random.default_rng(0))
    for _ in range(20):  # cruising: executed as given
        out = run(_control(throttle=0.4))
        assert out[0] == pytest.approx(0.4) and out[2] == 0.0
    braking = _control(brake=1.0)
    executed = [run(braking) for _ in range(10)]
    late = int(0.5 * POLICY_HZ)
    for out in executed[:late]:  # the driver reacts late: no brake, the previous throttle held
        assert out[2] == 0.0 and out[0] == pytest.approx(0.4)
    for out in executed[late:]:
        assert out[2] == 1.0 and out[0] == 0.0
    # the next brake within onset_gap_s belongs to the same braking phase: no second lapse
    run(_control(throttle=0.2))
    assert run(braking)[2] == 1.0


def test_without_late_reactions_the_brake_is_executed_and_the_input_is_not_modified():
    run = NoisyExecution(ExecutionNoise(late_prob=0.0, steer_sigma=0.0), np.random.default_rng(0))
    c = _control(throttle=0.0, steer=0.3, brake=1.0)
    out = run(c)
    np.testing.assert_array_equal(out, c)
    assert out is not c


def test_steering_drift_is_a_zero_mean_process_with_the_stated_spread():
    noise = ExecutionNoise(late_prob=0.0, steer_sigma=0.05, steer_tau_s=0.5)
    run = NoisyExecution(noise, np.random.default_rng(1))
    offsets = np.array([run(_control())[1] for _ in range(40_000)])
    assert abs(offsets.mean()) < 0.01
    assert offsets.std() == pytest.approx(0.05, rel=0.1)
    lag = int(noise.steer_tau_s * POLICY_HZ)  # correlated over the time constant: exp(-1) at tau
    corr = np.corrcoef(offsets[:-lag], offsets[lag:])[0, 1]
    assert corr == pytest.approx(np.exp(-1), abs=0.05)


def test_presets_and_a_clear_error_for_unknown_names():
    assert noise_preset("none") is None and noise_preset(None) is None
    assert noise_preset("dart") == ExecutionNoise()
    with pytest.raises(ValueError, match="demo_noise must be one of none, dart"):
        noise_preset("gaussian")


pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.generate import cache_key, generate_episode  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402


def test_no_noise_keeps_the_cache_key_and_noise_changes_it():
    plain = cache_key("seen", 0, None)
    assert cache_key("seen", 0, None, demo_noise="none") == plain  # data made before the option keep their folder
    noisy = cache_key("seen", 0, None, demo_noise="dart")
    assert noisy != plain and noisy["demo_noise"]["preset"] == "dart"


def test_noisy_demonstrations_record_the_experts_controls_at_the_perturbed_states():
    spec = get_scenario("intersection", "seen")
    plain = generate_episode(spec, 200, max_demo_steps=60)
    noisy = generate_episode(spec, 200, max_demo_steps=60, demo_noise="dart")
    again = generate_episode(spec, 200, max_demo_steps=60, demo_noise="dart")
    np.testing.assert_array_equal(noisy["actions"], again["actions"])  # deterministic per seed
    np.testing.assert_array_equal(noisy["frames"], again["frames"])
    assert not np.array_equal(noisy["frames"], plain["frames"])  # the car drove another path
    # the labels are the expert's decisions (binary brakes, throttle in [0, 1]), taken at the states it reached
    a = noisy["actions"]
    assert set(np.unique(a[:, 2])) <= {0.0, 1.0} and ((a[:, 0] >= 0) & (a[:, 0] <= 1)).all()
    assert not np.array_equal(a[:, 1], plain["actions"][:, 1])


def test_the_task_option_is_checked_and_enters_the_data_identity():
    from gabril_bench import registry
    from gabril_bench.task import DataRequest

    base = registry.tasks.get("driving-seen-highway-v0")
    plain = base.load()
    noisy = dataclasses.replace(base, name="driving-seen-highway-noisy-test-v0",
                                options={**base.options, "demo_noise": "dart"}).load()
    request = DataRequest(budget="quick")
    assert noisy.data_identity(request) != plain.data_identity(request)
    assert "demo_noise" not in plain.data_identity(request)["key"]
    assert noisy.info().extra["demo_noise"] == "dart"
    bad = dataclasses.replace(base, name="driving-seen-highway-bad-test-v0",
                              options={**base.options, "demo_noise": "loud"})
    with pytest.raises(ConfigError, match="demo_noise must be one of none, dart"):
        bad.load()

"""The confounded embedded driving variant: the previous control on every frame, in demos and in evaluation."""

from __future__ import annotations

import numpy as np
import pytest

from gabril_bench import registry

SCENARIOS = ("intersection", "merge", "highway", "roundabout")


def _panel(rgb_or_gray: np.ndarray) -> np.ndarray:
    from gabril_bench_tasks.driving.embedded.env import INDICATOR_BOX

    r0, r1, c0, c1 = INDICATOR_BOX
    return rgb_or_gray[..., r0:r1, c0:c1] if rgb_or_gray.ndim == 2 else rgb_or_gray[r0:r1, c0:c1]


def _expected_gray(control: np.ndarray) -> np.ndarray:
    from gabril_bench_tasks.driving.embedded.env import draw_control_indicator, to_gray

    return _panel(to_gray(draw_control_indicator(np.zeros((180, 320, 3), np.uint8), control)))


def test_registered_confounded_tasks_and_suites():
    names = registry.tasks.names()
    for split in ("seen", "unseen"):
        for s in (*SCENARIOS, "mixed"):
            assert f"driving-{split}-{s}-confounded-v0" in names
    assert "driving-mixed-confounded-v0" in names
    suite = registry.suites.get("driving-confounded")
    assert set(suite.tasks) == {f"driving-seen-{s}-{v}v0" for s in SCENARIOS for v in ("", "confounded-")}
    assert registry.suites.get("driving-mixed-confounded").tasks == ("driving-mixed-confounded-v0",)


def test_indicator_encodes_the_control():
    brake = _expected_gray(np.array([0, 0, 1, 0, 0, 0, 0], np.float32))
    full = _expected_gray(np.array([1, 0, 0, 0, 0, 0, 0], np.float32))
    left = _expected_gray(np.array([0, -1, 0, 0, 0, 0, 0], np.float32))
    idle = _expected_gray(np.zeros(7, np.float32))
    assert not np.array_equal(brake, idle) and not np.array_equal(full, idle) and not np.array_equal(left, idle)
    assert (full > 200).sum() > (idle > 200).sum()  # the throttle bar lights up


def test_demonstrations_show_the_previous_control_and_get_their_own_data_identity(tmp_path):
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.env import to_gray
    from gabril_bench_tasks.driving.embedded.generate import cache_dir, generate_episode
    from gabril_bench_tasks.driving.embedded.scenarios import get_scenario

    spec = get_scenario("merge", "seen")
    ep = generate_episode(spec, 200, max_demo_steps=25, confounded=True)
    plain = generate_episode(spec, 200, max_demo_steps=25)
    assert np.array_equal(ep["actions"], plain["actions"])  # the expert does not read the frames
    gray = to_gray(ep["frames"])
    assert np.array_equal(_panel(gray[0]), _expected_gray(np.zeros(7, np.float32)))
    for t in range(1, len(gray)):
        assert np.array_equal(_panel(gray[t]), _expected_gray(ep["actions"][t - 1])), t
    assert not np.array_equal(_panel(to_gray(plain["frames"][5])), _panel(gray[5]))
    assert cache_dir("seen", out_dir=tmp_path, confounded=True) != cache_dir("seen", out_dir=tmp_path)


def test_evaluation_shows_the_agents_previous_control():
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.env import decode_policy_output

    task = registry.tasks.get("driving-seen-highway-confounded-v0").load()
    info = task.info()
    assert info.confounded is False and info.extra["confounded"] is True  # no Atari digit from the trainer
    seen: list[np.ndarray] = []
    raws: list[np.ndarray] = []
    rng = np.random.default_rng(0)

    def policy(obs: np.ndarray) -> np.ndarray:
        seen.append(obs[0, -1].copy())
        raw = rng.uniform(-0.2, 1.0, (len(obs), 7)).astype(np.float32)
        raws.append(raw[0])
        return raw

    task.evaluate(policy, episodes=1, seed=0, max_steps=12, progress=False)
    assert np.array_equal(_panel(seen[0]), _expected_gray(np.zeros(7, np.float32)))
    for t in range(1, len(seen)):
        assert np.array_equal(_panel(seen[t]), _expected_gray(decode_policy_output(raws[t - 1]))), t
    normal = registry.tasks.get("driving-seen-highway-v0").load()
    from gabril_bench.task import DataRequest

    assert task.data_identity(DataRequest(budget="smoke")) != normal.data_identity(DataRequest(budget="smoke"))

"""Embedded driving: the synthetic gaze model."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv  # noqa: E402
from gabril_bench_tasks.driving.embedded.expert import ExpertDriver  # noqa: E402
from gabril_bench_tasks.driving.embedded.gaze_model import SyntheticDrivingGaze, to_carla_gaze  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402


def _record(name: str, seed: int, steps: int):
    env = EmbeddedDrivingEnv(get_scenario(name, "seen"))
    env.reset(seed)
    ex = ExpertDriver(env)
    gaze = SyntheticDrivingGaze(np.random.default_rng(seed))
    samples, vehicles = [], []
    while not env.done and env.steps < steps:
        c = ex.act()
        samples.append(gaze.step(ex.targets, env.renderer))
        pts = np.array([v.position for v in env.road.vehicles if v is not env.ego])
        vehicles.append(env.renderer.world_to_normalized(pts))
        env.step(c)
    return samples, vehicles


def test_gaze_in_range_with_blinks_and_near_vehicles():
    samples, vehicles = _record("highway", 401, 120)
    xy = np.array([s[:2] for s in samples])
    valid = np.array([s[2] for s in samples])
    assert ((xy >= 0) & (xy <= 1)).all()
    assert 0.8 < valid.mean() < 1.0  # some blinks / dropouts, mostly valid
    rng = np.random.default_rng(0)
    scale = np.array([320.0, 180.0])

    def near(points):
        hits = []
        for p, vs in zip(points, vehicles):
            inview = vs[(vs >= 0).all(1) & (vs <= 1).all(1)] if len(vs) else vs
            hits.append(len(inview) and np.min(np.linalg.norm((inview - p) * scale, axis=1)) < 20.0)
        return float(np.mean(hits))

    gaze_near = near(xy[valid])
    random_near = np.mean([near(rng.uniform(0, 1, (valid.sum(), 2))) for _ in range(3)])
    assert gaze_near > 1.5 * random_near + 0.05, (gaze_near, random_near)


def test_fixations_dwell_200_to_600_ms():
    gaze = SyntheticDrivingGaze(np.random.default_rng(1))
    steps = [gaze._dwell_steps() for _ in range(500)]
    assert min(steps) >= 2 and max(steps) <= 6  # 10 Hz


def test_carla_encoding_holds_the_last_valid_sample():
    enc = to_carla_gaze([(0.2, 0.3, False), (0.4, 0.5, True), (0.9, 0.9, False), (0.6, 0.7, True)])
    assert enc == [(0.5, 0.5, 0), (0.4, 0.5, 1), (0.4, 0.5, 1), (0.6, 0.7, 3)]

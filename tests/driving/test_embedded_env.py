"""Embedded driving: rendering, observations, route metrics."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.env import (  # noqa: E402
    EGO_X,
    EmbeddedDrivingEnv,
    to_gray,
)
from gabril_bench_tasks.driving.embedded.scenarios import EGO_COLOR, get_scenario  # noqa: E402

COAST = np.zeros(7, np.float32)


@pytest.fixture(scope="module")
def merge_env():
    env = EmbeddedDrivingEnv(get_scenario("merge", "seen"))
    env.reset(400)
    return env


def test_observation_shape_dtype_and_not_black(merge_env):
    obs = merge_env.observation()
    assert obs.shape == (2, 180, 320) and obs.dtype == np.uint8
    assert (obs[0] == obs[1]).all()  # first frame repeated at reset
    rgb = merge_env.last_rgb
    assert rgb.shape == (180, 320, 3) and rgb.dtype == np.uint8
    assert rgb.mean() > 40 and rgb.std() > 10  # not the all-black SDL dummy output
    np.testing.assert_array_equal(to_gray(rgb), obs[-1])
    np.testing.assert_array_equal(to_gray(rgb), (rgb.astype(np.int64).sum(-1) // 3).astype(np.uint8))


def test_forward_view_puts_the_ego_at_its_anchor(merge_env):
    env = merge_env
    xy = env.renderer.world_to_normalized(np.asarray([env.ego.position]))[0]
    np.testing.assert_allclose(xy, [EGO_X, 0.5], atol=0.01)
    px = (np.array([EGO_X * 320, 90])).astype(int)
    patch = env.last_rgb[px[1] - 2:px[1] + 3, px[0] - 4:px[0] + 5].reshape(-1, 3)
    assert (np.abs(patch.astype(int) - EGO_COLOR).sum(1) < 30).mean() > 0.5
    ahead = env.renderer.world_to_normalized(np.asarray([env.ego.position + [30.0, 0.0]]))[0]
    assert ahead[0] > xy[0] + 0.3  # the road ahead is to the right


def test_step_stacks_frames_and_moves(merge_env):
    env = merge_env
    x0 = env.ego.position.copy()
    for _ in range(3):
        obs, done, info = env.step(np.array([0.5, 0, 0, 0, 0, 0, 0], np.float32))
    assert not done and obs.shape == (2, 180, 320)
    assert env.ego.position[0] > x0[0] + 3 and env.route_completion > 0
    assert not (obs[0] == obs[1]).all()


def test_unseen_visual_conditions_change_the_image():
    means = {}
    for split in ("seen", "unseen"):
        env = EmbeddedDrivingEnv(get_scenario("intersection", split))
        env.reset(401)
        means[split] = env.observation()[-1].mean()
    assert means["unseen"] < 0.6 * means["seen"]  # night


def test_leaving_the_road_is_an_infraction_and_ends_the_run():
    env = EmbeddedDrivingEnv(get_scenario("highway", "seen"), render=False)
    env.reset(402)
    done = False
    while not done:
        _, done, _ = env.step(np.array([0.6, 1.0, 0, 0, 0, 0, 0], np.float32))  # full right lock
    run = env.route_run()
    assert run.infractions.get("collisions_layout", 0) + run.infractions.get("collisions_vehicle", 0) >= 1
    assert run.driving_score < 0.65 * max(run.route_completion, 1e-9) + 1e-6
    assert "outside_route_lanes" in run.infractions


def test_standing_still_times_out():
    spec = get_scenario("roundabout", "seen")
    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(400)
    done = False
    while not done:
        _, done, _ = env.step(np.array([0, 0, 1, 0, 0, 0, 0], np.float32))
    assert env.steps == spec.max_steps and env.route_run().infractions.get("route_timeout") == 1
    assert env.route_run().driving_score < 5

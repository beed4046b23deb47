"""``experiments/driving/driving_openloop.py``: the open-loop comparison of a policy's raw outputs with the
expert's labels."""

from __future__ import annotations

import numpy as np
import pytest
from _script_loader import load_script

pytest.importorskip("highway_env")


@pytest.fixture(scope="module")
def openloop():
    return load_script("experiments/driving/driving_openloop.py")


def _controls(rows):
    out = np.zeros((len(rows), 7), np.float32)
    out[:, :3] = rows
    return out


def test_metrics_count_brakes_through_the_official_threshold(openloop):
    label = _controls([[0.5, 0.1, 0], [0, 0, 1], [0, 0, 1], [0.2, -0.1, 0]])
    pred = _controls([[0.4, 0.1, 0.9], [0, 0, 0.85], [0.1, 0, 0.3], [0.2, 0.1, 0.0]])
    m = openloop.metrics(pred, label)
    assert m["frames"] == 4 and m["braking"] == 2
    assert m["brake_recall"] == pytest.approx(0.5)  # 0.85 > 0.8, 0.3 is not
    assert m["brake_mean"] == pytest.approx(0.575)
    assert m["false_brake"] == pytest.approx(0.5)  # the 0.9 on a frame where the expert does not brake
    assert m["throttle_mae"] == pytest.approx((0.1 + 0 + 0.1 + 0) / 4)
    assert m["steer_mae"] == pytest.approx(0.2 / 4)


def test_held_out_runs_feed_the_cells_frames_and_score_a_policy_that_never_acts(openloop):
    """The held-out side drives the expert and shows the policy its frames at the cell's size, two stacked."""
    from gabril_bench import registry

    task = registry.tasks.get("driving-seen-intersection-v0").load("smoke")  # it halts at the stop line
    shapes = []

    def idle(obs):
        shapes.append(obs.shape)
        return np.zeros((len(obs), 7), np.float32)

    m = openloop.held_out_side(idle, task, [230])
    assert shapes and all(shape[1:] == (2, 45, 80) for shape in shapes)
    assert sum(shape[0] for shape in shapes) == m["frames"] > 100
    assert m["braking"] > 0 and m["brake_recall"] == 0.0 and m["false_brake"] == 0.0
    assert m["throttle_mae"] > 0.05  # the expert drives; a policy that outputs zeros misses all of it

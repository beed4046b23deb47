"""The trivial-policy floor of the embedded driving backend: blind policies score low, the expert high.

The default test drives every scenario (seen and unseen) with a few blind policies at 2 runs each; the slow one
runs the committed table's policies (``experiments/driving/driving_floor.py``) at its 8 runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from gabril_bench_tasks.driving.embedded.floor import (
    EXPERT_MIN,
    FLOOR_MAX,
    KNOWN_VIOLATIONS,
    FloorPolicy,
    constant,
    default_policies,
    floor_table,
    floor_violations,
    go_stop_go,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _all_specs():
    from gabril_bench_tasks.driving.embedded.scenarios import scenarios

    return list(scenarios("seen")) + list(scenarios("unseen"))


def test_violations_are_reported():
    """The check itself can fail: a blind policy above the floor and an expert below its minimum are named."""
    pols = [FloorPolicy("expert", "expert"), FloorPolicy("throttle 0.6", "blind", lambda: constant(0.6)),
            FloorPolicy("route steer", "route-steer", throttle=0.4)]
    table = {"expert": {"seen-merge": [95.0, 80.0]}, "throttle 0.6": {"seen-merge": [40.0, 30.0]},
             "route steer": {"seen-merge": [99.0, 99.0]}}
    bad = floor_violations(table, pols)
    assert len(bad) == 2
    assert any("throttle 0.6" in b and "35.0" in b for b in bad)
    assert any("expert" in b and "87.5" in b for b in bad)
    skipped = floor_violations(table, pols, skip={("throttle 0.6", "seen-merge")})
    assert len(skipped) == 1 and "expert" in skipped[0]  # a skipped (known) cell is left out, nothing else
    table["expert"]["seen-merge"] = [95.0, 95.0]
    table["throttle 0.6"]["seen-merge"] = [20.0, 30.0]
    assert floor_violations(table, pols) == []  # the reference row (route steer) is not held to the floor


def test_blind_policies_stay_below_the_floor():
    pytest.importorskip("highway_env")
    import torch

    torch.set_num_threads(1)
    pols = [FloorPolicy("throttle 0.6", "blind", lambda: constant(0.6)),
            FloorPolicy("go 4 s, brake 4 s, go", "blind", lambda: go_stop_go(0.5, 40, 40)),
            FloorPolicy("expert replay (other seed)", "replay")]
    table = floor_table(_all_specs(), pols, runs=2)
    assert floor_violations(table, pols, skip=KNOWN_VIOLATIONS) == []
    for name, cells in table.items():
        worst = max(np.mean(v) for k, v in cells.items() if (name, k) not in KNOWN_VIOLATIONS)
        assert worst <= FLOOR_MAX, name


@pytest.mark.slow
def test_committed_floor_at_eight_runs():
    """The committed table's claim at its own 8 runs (about 8 minutes on 2 cores). Fewer runs are not a check of
    it: an open-loop replay either collides or completes, so a 3-run mean swings by 30 (the unseen highway's replay
    scores 33.0 on seeds 400-402 and 21.9 on 400-407)."""
    pytest.importorskip("highway_env")
    import torch

    torch.set_num_threads(1)
    pols = default_policies()
    table = floor_table(_all_specs(), pols, runs=8, jobs=2)
    assert floor_violations(table, pols, skip=KNOWN_VIOLATIONS) == []
    assert min(np.mean(v) for v in table["expert"].values()) >= EXPERT_MIN


def test_brake_labels_are_learnable_through_the_official_decoder():
    """The expert brakes by pulse-width modulation; a perfect MSE fit of those labels predicts the duty cycle,
    which the 0.8 threshold turns into "no brake" for moderate decelerations. Driving with exactly that brake still
    completes the routes (the speed control closes the loop): an exact fit of the labels is drivable (a finite
    learner may still fall short of it)."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    pols = [FloorPolicy("expert", "expert"), FloorPolicy("decoded", "expert-decoded")]
    table = floor_table([SCENARIOS["seen-highway"], SCENARIOS["seen-intersection"]], pols, runs=1)
    for key, scores in table["decoded"].items():
        assert np.mean(scores) >= EXPERT_MIN, (key, scores, table["expert"][key])


def test_forked_floor_table_equals_the_sequential_one():
    """-j 2 splits the route runs over a fork; runs are deterministic per seed, so the table is the same."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    pols = [FloorPolicy("throttle 0.6", "blind", lambda: constant(0.6)),
            FloorPolicy("go 4 s, brake 4 s, go", "blind", lambda: go_stop_go(0.5, 40, 40))]
    specs = [SCENARIOS["seen-intersection"], SCENARIOS["unseen-highway"]]
    one = floor_table(specs, pols, runs=2)
    two = floor_table(specs, pols, runs=2, jobs=2)
    assert two == one
    assert len({s for cells in one.values() for v in cells.values() for s in v}) > 1  # not one constant score

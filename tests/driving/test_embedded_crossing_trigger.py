"""The seen intersection's timed crossing traffic: entering the junction without yielding meets priority traffic.

On the first version of the scene a blind creep (constant throttle 0.1) completed half its runs: priority
traffic was sparse and braked for an ego that had entered its lane. Now, once the ego approaches its stop line,
cars with right of way are timed to reach its path when it would, and they do not brake for it in the junction.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gabril_bench_tasks.driving.embedded.floor import FloorPolicy, constant, run_floor_policy, wait_then_go

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

# Fingerprints of the scenarios before the change: only the seen intersection's may differ (its data are new;
# every other scenario keeps its cached demonstrations). The seen merge changed later on its own: its ego start
# jitter went from 15 to 30 m (2026-12-23, so that an open-loop replay misses the gap; docs/driving.md), and the
# seen highway got a braking leader (2026-12-24, for the same reason).
FINGERPRINTS_BEFORE = {
    "seen-merge": "026e2826d553ea7c", "seen-highway": "8909560f941c7b1c", "seen-roundabout": "0046a987632451c0",
    "unseen-intersection": "a7ae50039ff37918", "unseen-merge": "1c5ab0b269977817",
    "unseen-highway": "ae0caba7a35d17a1", "unseen-roundabout": "036f553f26fbe01d",
}


def test_only_the_seen_intersection_has_timed_crossing_traffic():
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    assert SCENARIOS["seen-intersection"].crossing_trigger and SCENARIOS["seen-intersection"].priority_ignores_ego
    for key, fp in FINGERPRINTS_BEFORE.items():
        spec = SCENARIOS[key]
        assert not spec.crossing_trigger and not spec.priority_ignores_ego, key
        assert "crossing_trigger" not in spec.to_dict()
        assert spec.fingerprint() == fp, key
    assert SCENARIOS["seen-intersection"].fingerprint() != "9ffcbf8e0ee8d5ed"  # the first scene's
    assert SCENARIOS["seen-merge"].fingerprint() != "7c18e3c7769b9d7a"  # the merge with a 15 m start jitter
    assert SCENARIOS["seen-highway"].fingerprint() != "da5d192bb5450143"  # the highway without a braking leader


def test_trigger_is_refused_on_a_turning_route():
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    spec = dataclasses.replace(SCENARIOS["unseen-intersection"], crossing_trigger=True)
    with pytest.raises(ValueError, match="straight-on route only"):
        EmbeddedDrivingEnv(spec, render=False).reset(400)


@pytest.mark.parametrize("seed", [403, 405])
def test_a_blind_creep_meets_the_crossing_cars(seed):
    """Seeds on which the creep completed the first scene (DS 68 and 76); the expert still completes them."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    spec = SCENARIOS["seen-intersection"]
    creep = run_floor_policy(FloorPolicy("throttle 0.1", "blind", lambda: constant(0.1)), spec, seed)["route_run"]
    assert "collided with a vehicle" in creep.status, creep.status
    assert creep.driving_score < 30.0
    expert = run_floor_policy(FloorPolicy("expert", "expert"), spec, seed)["route_run"]
    assert expert.status == "Completed" and expert.driving_score >= 90.0, (expert.status, expert.driving_score)


def test_a_blind_wait_then_go_meets_them_too():
    """A blind 'wait 5 s, then throttle 0.4' completed 3 of 8 runs on the first scene (DS 38.3); the timed cars
    now account for the ego speeding up."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import SCENARIOS

    spec = SCENARIOS["seen-intersection"]
    pol = FloorPolicy("wait 5 s, then throttle 0.4", "blind", lambda: wait_then_go(50, 0.4))
    scores = [run_floor_policy(pol, spec, seed)["route_run"].driving_score for seed in range(400, 408)]
    assert np.mean(scores) <= 30.0, scores


def _junction_network():
    from gabril_bench_tasks.driving.embedded.scenarios import _stub
    from highway_env.envs.intersection_env import IntersectionEnv

    stub = _stub(np.random.default_rng(0))
    IntersectionEnv._make_road(stub)
    return stub.road.network


def test_crossing_geometry_is_read_from_the_lane_network():
    """The conflict points come from highway-env's junction (lane width 4, approaches 100 m, stop lines 11 m
    from the centre): the ego's path x = 2 crosses the eastbound lane (y = 2) 100 + 13 m along it and the
    westbound lane (y = -2) 100 + 9 m along it."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import JUNCTION_HALF_WIDTH, crossing_geometry

    geometry = crossing_geometry(_junction_network(), ("ir0", "il2", 0))
    assert geometry.stop_line_y == JUNCTION_HALF_WIDTH
    got = [(c.lane_index, c.exit_node, c.s_conflict, c.conflict_y) for c in geometry.lanes]
    assert got == [(("o1", "ir1", 0), "o3", 113.0, 2.0), (("o3", "ir3", 0), "o1", 109.0, -2.0)]


@pytest.mark.parametrize("ego_lane", [("ir0", "il1", 0), ("ir1", "il3", 0)])
def test_crossing_geometry_refuses_other_ego_paths(ego_lane):
    """A turning junction lane, or one that does not run towards -y, has no conflict points of this kind."""
    pytest.importorskip("highway_env")
    from gabril_bench_tasks.driving.embedded.scenarios import crossing_geometry

    with pytest.raises(ValueError, match="crossing_trigger needs"):
        crossing_geometry(_junction_network(), ego_lane)

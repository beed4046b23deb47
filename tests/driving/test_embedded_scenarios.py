"""Embedded driving: scenario catalogue, seen/unseen differences, controls mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded import EVAL_START_SEED  # noqa: E402
from gabril_bench_tasks.driving.embedded.env import (  # noqa: E402
    A_BRAKE,
    A_THROTTLE,
    K_DRAG,
    STEER_MAX,
    control_to_dynamics,
    decode_policy_output,
)
from gabril_bench_tasks.driving.embedded.scenarios import (  # noqa: E402
    BY_ROUTE_ID,
    SCENARIO_NAMES,
    build_scene,
    get_scenario,
    scenarios,
    training_scenario,
)


def test_catalogue_pairs_every_seen_route_with_an_unseen_variant():
    seen, unseen = scenarios("seen"), scenarios("unseen")
    assert [s.name for s in seen] == [s.name for s in unseen] == list(SCENARIO_NAMES)
    for s, u in zip(seen, unseen):
        assert s.paired_with == u.route_id and u.paired_with == s.route_id
        assert training_scenario(u) is s and training_scenario(s) is s
        assert s.visual == "clear" and u.visual != "clear"  # weather/lighting stand-in
    assert len(BY_ROUTE_ID) == 8 and EVAL_START_SEED == 400


def test_unseen_variants_differ_as_documented():
    s, u = get_scenario("intersection", "seen"), get_scenario("intersection", "unseen")
    assert (s.maneuver, u.maneuver) == ("straight", "left") and u.visual == "night"
    s, u = get_scenario("merge", "seen"), get_scenario("merge", "unseen")
    assert (s.lanes, u.lanes) == (2, 3) and u.density > s.density and u.visual == "rain"
    s, u = get_scenario("highway", "seen"), get_scenario("highway", "unseen")
    assert (s.lanes, u.lanes) == (3, 4) and (s.hazards, u.hazards) == (2, 2) and u.scaling < s.scaling
    assert u.density > s.density and u.visual == "fog"
    s, u = get_scenario("roundabout", "seen"), get_scenario("roundabout", "unseen")
    assert (s.maneuver, u.maneuver) == ("north", "west") and u.visual == "dusk"
    with pytest.raises(ValueError, match="scenarios"):
        get_scenario("parking", "seen")


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_scenes_build_deterministically(name):
    spec = get_scenario(name, "unseen")
    a = build_scene(spec, np.random.default_rng(5))
    b = build_scene(spec, np.random.default_rng(5))
    assert a.route_length > 80 and len(a.polyline) == len(a.arc)
    pa = np.array([v.position for v in a.road.vehicles])
    pb = np.array([v.position for v in b.road.vehicles])
    assert pa.shape == pb.shape and np.allclose(pa, pb)
    assert a.ego in a.road.vehicles


def test_unseen_layouts_really_differ():
    s = build_scene(get_scenario("merge", "seen"), np.random.default_rng(0))
    u = build_scene(get_scenario("merge", "unseen"), np.random.default_rng(0))
    assert len(s.road.network.graph["a"]["b"]) == 2 and len(u.road.network.graph["a"]["b"]) == 3
    s = build_scene(get_scenario("intersection", "seen"), np.random.default_rng(0))
    u = build_scene(get_scenario("intersection", "unseen"), np.random.default_rng(0))
    assert s.route_lanes[-1] != u.route_lanes[-1]


def test_decode_policy_output_is_the_official_carla_decoding():
    raw = np.array([[1.7, -3.0, 0.81, 0.6, 0.2, 0.9, 2.7], [-0.5, 0.3, 0.79, 0.4, 0.7, 0.0, -1.2]])
    out = decode_policy_output(raw)
    assert out.shape == (2, 7) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], [1.0, -1.0, 1.0, 1.0, 0.0, 0.0, 2.0])
    np.testing.assert_allclose(out[1], [0.0, 0.3, 0.0, 0.0, 1.0, 0.0, -1.0], atol=1e-6)
    soft = decode_policy_output(raw, binary_brake=False)
    assert soft[1, 2] == pytest.approx(0.79)
    with pytest.raises(ValueError, match="7 entries"):
        decode_policy_output(np.zeros((2, 3)))


def test_control_mapping():
    a, d = control_to_dynamics(np.array([1, 0, 0, 0, 0, 0, 0], np.float32), 10.0)
    assert a == pytest.approx(A_THROTTLE - K_DRAG * 10.0) and d == 0.0
    a, _ = control_to_dynamics(np.array([0, 0, 1, 0, 0, 0, 0], np.float32), 10.0)
    assert a == pytest.approx(-A_BRAKE - K_DRAG * 10.0)
    a, _ = control_to_dynamics(np.array([0, 0, 0, 1, 0, 0, 0], np.float32), 10.0)  # hand brake = full brake
    assert a == pytest.approx(-A_BRAKE - K_DRAG * 10.0)
    _, d = control_to_dynamics(np.array([0, 0.5, 0, 0, 0, 0, 0], np.float32), 10.0)
    assert d == pytest.approx(0.5 * STEER_MAX) and STEER_MAX == pytest.approx(math.pi / 4)

"""Leaderboard 2.0 driving score, worked by hand."""

import math

import pytest
from gabril_bench_tasks.driving_common.score import (
    DEFAULT_SCORING,
    INFRACTION_KEYS,
    SCORINGS,
    RouteRun,
    aggregate_route_runs,
    driving_score,
    infraction_penalty,
    min_speed_penalty_for,
    parse_min_speed_message,
    parse_outside_lanes_message,
)


def test_no_infractions_ds_equals_route_completion():
    assert infraction_penalty({}) == 1.0
    assert driving_score(73.5, {}) == 73.5
    empty = {k: [] for k in INFRACTION_KEYS}
    assert driving_score(73.5, empty) == 73.5


def test_one_vehicle_collision_at_rc_80():
    # 80 * 0.6
    assert driving_score(80.0, {"collisions_vehicle": 1}) == pytest.approx(48.0)
    # the same event given as a list of event messages
    msg = ["Agent collided against object with type=vehicle.tesla.model3 and id=201 at (x=1, y=2, z=0)"]
    assert driving_score(80.0, {"collisions_vehicle": msg}) == pytest.approx(48.0)


def test_two_pedestrian_collisions():
    # 0.5 * 0.5
    assert infraction_penalty({"collisions_pedestrian": 2}) == pytest.approx(0.25)
    assert driving_score(100.0, {"collisions_pedestrian": 2}) == pytest.approx(25.0)


def test_each_fixed_factor():
    expected = {
        "collisions_pedestrian": 0.5, "collisions_vehicle": 0.6, "collisions_layout": 0.65, "red_light": 0.7,
        "stop_infraction": 0.8, "scenario_timeouts": 0.7, "yield_emergency_vehicle_infractions": 0.7,
    }
    for key, factor in expected.items():
        assert infraction_penalty({key: 1}) == pytest.approx(factor), key


def test_mixed_with_no_penalty_keys():
    # layout 0.65 * red light 0.7 * stop 0.8 = 0.364; route_dev / vehicle_blocked / route_timeout: no factor
    inf = {"collisions_layout": 1, "red_light": 1, "stop_infraction": 1, "route_dev": 1, "vehicle_blocked": 1,
           "route_timeout": ["Route timeout."]}
    assert infraction_penalty(inf) == pytest.approx(0.364)
    assert driving_score(90.0, inf) == pytest.approx(32.76)


def test_min_speed_percentages():
    # 1 - 0.3*(1 - 0.5) = 0.85 ; 1 - 0.3*(1 - 0.8) = 0.94 ; product 0.799
    inf = {"min_speed_infractions": [50.0, 80.0]}
    assert infraction_penalty(inf) == pytest.approx(0.799)
    assert driving_score(100.0, inf) == pytest.approx(79.9)
    # Bench2Drive's statistics manager leaves the min-speed penalty unused
    assert driving_score(100.0, inf, min_speed_penalty=False) == pytest.approx(100.0)
    # messages are parsed for their percentage
    msgs = ["Average speed is 50.0% of the surrounding traffic's one", "Average speed is 80% of the surrounding traffic's one"]
    assert infraction_penalty({"min_speed_infractions": msgs}) == pytest.approx(0.799)


def test_min_speed_checkpoints_at_or_above_100_carry_no_factor():
    # The official MinimumSpeedRouteTest records an event only below 100 % (Bench2Drive's records every
    # checkpoint): scoring a Bench2Drive file officially must not turn a fast checkpoint into a bonus.
    assert infraction_penalty({"min_speed_infractions": [100.0, 120.0, 50.0]}) == pytest.approx(0.85)
    assert driving_score(80.0, {"min_speed_infractions": [130.0]}) == pytest.approx(80.0)
    assert min_speed_penalty_for("official") is True and min_speed_penalty_for("bench2drive") is False
    assert SCORINGS == ("official", "bench2drive") and DEFAULT_SCORING == "official"
    with pytest.raises(ValueError, match="official"):
        min_speed_penalty_for("b2d")


def test_outside_lanes_percentage():
    # 1 - 10/100 = 0.9 ; 50 * 0.9 = 45
    assert driving_score(50.0, {"outside_route_lanes": [10.0]}) == pytest.approx(45.0)
    msg = "Agent went outside its route lanes for about 12.3 meters (10.0% of the completed route)"
    assert driving_score(50.0, {"outside_route_lanes": [msg]}) == pytest.approx(45.0)


def test_clipped_at_zero():
    # 1 - 150/100 = -0.5 -> RC * IP < 0 -> 0
    assert infraction_penalty({"outside_route_lanes": [150.0]}) == pytest.approx(-0.5)
    assert driving_score(80.0, {"outside_route_lanes": [150.0]}) == 0.0


def test_unknown_key_names_key_and_valid_ones():
    with pytest.raises(ValueError) as err:
        driving_score(100.0, {"collision_vehicle": 1})
    assert "collision_vehicle" in str(err.value)
    assert "collisions_vehicle" in str(err.value) and "route_timeout" in str(err.value)


def test_bad_values_rejected():
    with pytest.raises(ValueError, match="percentage"):
        infraction_penalty({"outside_route_lanes": 2})  # a count cannot be scored
    assert infraction_penalty({"outside_route_lanes": 0}) == 1.0
    with pytest.raises(ValueError):
        infraction_penalty({"collisions_vehicle": -1})
    with pytest.raises(ValueError):
        infraction_penalty({"collisions_vehicle": "one"})
    with pytest.raises(ValueError):
        infraction_penalty({"min_speed_infractions": ["not a min speed message"]})
    with pytest.raises(ValueError):
        driving_score(float("nan"), {})


def test_message_parsers():
    assert parse_outside_lanes_message(
        "Agent went outside its route lanes for about 12.3 meters (7.45% of the completed route)") == (12.3, 7.45)
    assert parse_min_speed_message("Average speed is 45.3% of the surrounding traffic's one") == 45.3
    assert parse_min_speed_message("Average agent speed is 45.3 of the surrounding traffic's one") == 45.3


def _run(rc, length_m, infractions, status="Completed"):
    return RouteRun(route_id="r", seed=0, route_completion=rc, infractions=infractions, route_length_m=length_m,
                    status=status)


def test_aggregate_mean_and_sample_std():
    runs = [
        _run(40.0, 1000.0, {"route_dev": 1}, "Failed - Agent deviated from the route"),  # DS 40, IP 1
        _run(100.0, 2000.0, {"collisions_vehicle": 1}),  # DS 60, IP 0.6
        _run(80.0, 500.0, {}, "Failed - Agent crashed"),  # DS 80, IP 1
    ]
    agg = aggregate_route_runs(runs)
    assert agg["n_runs"] == 3
    assert agg["driving_score"]["mean"] == pytest.approx(60.0)
    assert agg["driving_score"]["std"] == pytest.approx(20.0)  # sqrt((400 + 0 + 400) / 2)
    assert agg["route_completion"]["mean"] == pytest.approx(220.0 / 3)
    # deviations -100/3, 80/3, 20/3 -> sum of squares 16800/9, / 2 -> sqrt(933.33)
    assert agg["route_completion"]["std"] == pytest.approx(math.sqrt(16800 / 9 / 2))
    assert agg["infraction_penalty"]["mean"] == pytest.approx(2.6 / 3)
    assert agg["infraction_penalty"]["std"] == pytest.approx(math.sqrt(12) / 15)
    assert agg["status_counts"]["Completed"] == 1


def test_aggregate_per_km():
    runs = [
        _run(40.0, 1000.0, {"route_dev": 1}),  # 0.4 km
        _run(100.0, 2000.0, {"collisions_vehicle": 1}),  # 2.0 km
        _run(80.0, 500.0, {}),  # 0.4 km
    ]
    agg = aggregate_route_runs(runs)
    assert agg["km_driven"] == pytest.approx(2.8)
    assert agg["infraction_counts"]["collisions_vehicle"] == 1
    assert agg["infraction_counts"]["total"] == 2
    assert agg["infractions_per_km"]["collisions_vehicle"] == pytest.approx(1 / 2.8)
    assert agg["infractions_per_km"]["route_dev"] == pytest.approx(1 / 2.8)
    assert agg["infractions_per_km"]["total"] == pytest.approx(2 / 2.8)
    assert agg["infractions_per_km"]["red_light"] == 0.0
    assert agg["total_length_m"] == pytest.approx(3500.0)


def test_aggregate_single_run_and_empty():
    agg = aggregate_route_runs([_run(50.0, 1000.0, {})])
    assert agg["driving_score"] == {"mean": 50.0, "std": 0.0}  # the leaderboard writes 0 for one route
    # zero km driven: the leaderboard floors the divisor at 0.001 km
    agg0 = aggregate_route_runs([_run(0.0, 1000.0, {"collisions_layout": 1})])
    assert agg0["infractions_per_km"]["collisions_layout"] == pytest.approx(1000.0)
    with pytest.raises(ValueError):
        aggregate_route_runs([])


def test_route_run_properties_and_episode_result():
    run = RouteRun(route_id="3100", seed=400, route_completion=80.0, infractions={"collisions_vehicle": 1},
                   route_length_m=1000.0, duration_game_s=12.5)
    assert run.driving_score == pytest.approx(48.0)
    assert run.infraction_penalty == pytest.approx(0.6)
    assert run.km_driven == pytest.approx(0.8)
    ep = run.to_episode_result(3)
    assert ep.episode == 3 and ep.eval_seed == 400 and ep.length == 250
    assert ep.score == pytest.approx(48.0)
    assert ep.extra["infractions"]["collisions_vehicle"] == 1
    assert run.to_dict()["driving_score"] == pytest.approx(48.0)

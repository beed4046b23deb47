"""Parsing Leaderboard 2.0 results files (written here in the evaluator's format)."""

import json

import pytest
from gabril_bench_tasks.carla.leaderboard_results import parse_results, parse_route_name, parse_route_record
from gabril_bench_tasks.driving_common.score import INFRACTION_KEYS, aggregate_route_runs

from gabril_bench.errors import DataFormatError


def infractions(**events):
    out = {key: [] for key in INFRACTION_KEYS}
    out.update(events)
    return out


def record(index, route, status, rc, penalty, composed, length, infr, game=30.0, system=95.0):
    return {
        "index": index, "route_id": f"RouteScenario_{route}_rep0", "scenario_name": "ParkingCutIn_1",
        "weather_id": "W1", "save_name": f"RouteScenario_{route}_rep0_Town05_x", "town_name": "Town05",
        "status": status, "num_infractions": sum(len(v) for v in infr.values()), "infractions": infr,
        "scores": {"score_route": rc, "score_penalty": penalty, "score_composed": composed},
        "meta": {"route_length": length, "duration_game": game, "duration_system": system},
    }


COLLISION = "Agent collided against object with type=vehicle.lincoln.mkz_2020 and id=3571 at (x=-37.21, y=21.96, z=0.04)"
RECORDS = [
    # 0.6 * (1 - 0.3*(1 - 0.8921)) * (1 - 0.3*(1 - 0.9521)) = 0.572235094 ; RC 100 -> 57.223509
    record(0, 24759, "Completed", 100.0, 0.572235, 57.223509, 412.345, infractions(
        collisions_vehicle=[COLLISION],
        min_speed_infractions=["Average speed is 89.21% of the surrounding traffic's one",
                               "Average speed is 95.21% of the surrounding traffic's one"])),
    # agent crash (the official agent giving up): 1 - 0.0745 = 0.9255 ; 35.5 * 0.9255 = 32.85525
    record(1, 3100, "Failed - Agent crashed", 35.5, 0.9255, 32.85525, 905.0, infractions(
        outside_route_lanes=["Agent went outside its route lanes for about 12.3 meters (7.45% of the completed route)"],
    ), game=50.05),
    # blocked after running a stop sign: 60 * 0.8 = 48
    record(2, 2416, "Failed - Agent got blocked", 60.0, 0.8, 48.0, 500.0, infractions(
        stop_infraction=["Agent ran a stop with id=1234 at (x=10.0, y=20.0, z=0.0)"],
        vehicle_blocked=["Agent got blocked at (x=11.0, y=21.0, z=0.0)"])),
    # a simulation crash before the agent moved
    record(3, 3472, "Failed - Simulation crashed", 0.0, 1.0, 0.0, 1210.0, infractions(), game=0.0, system=4.0),
]


def results_file(tmp_path, records, name="results.json"):
    data = {
        "_checkpoint": {
            "global_record": {"index": -1, "route_id": -1, "status": "Failed",
                              "scores_mean": {"score_composed": 34.519690, "score_route": 48.875, "score_penalty": 0.824434},
                              "meta": {"total_length": 3027.345, "exceptions": []}},
            "progress": [len(records), len(records)],
            "records": records,
        },
        "entry_status": "Finished", "eligible": True, "sensors": ["carla_camera"], "values": [], "labels": [],
    }
    path = tmp_path / name
    path.write_text(json.dumps(data, indent=2))
    return path


def test_parse_realistic_file(tmp_path):
    res = parse_results(results_file(tmp_path, RECORDS), seed=400)
    assert res.entry_status == "Finished" and res.eligible is True and res.progress == [4, 4]
    assert res.sensors == ["carla_camera"] and res.global_record["status"] == "Failed"
    assert [r.route_id for r in res.runs] == ["24759", "3100", "2416", "3472"]
    assert all(r.seed == 400 and r.repetition == 0 for r in res.runs)
    assert all(r.score_check == "ok" for r in res.runs), [r.score_check_detail for r in res.runs]
    assert res.mismatches == []

    a, b, c, d = res.runs
    assert a.infractions["min_speed_infractions"] == [89.21, 95.21]
    assert a.infractions["collisions_vehicle"] == [COLLISION]
    assert a.driving_score == pytest.approx(57.223509, abs=1e-5)
    assert a.route_length_m == 412.345 and a.duration_game_s == 30.0 and a.duration_system_s == 95.0
    assert a.extra["save_name"].startswith("RouteScenario_24759") and a.extra["town_name"] == "Town05"
    assert b.agent_crashed and b.status == "Failed - Agent crashed"
    assert b.infractions["outside_route_lanes"] == [7.45] and b.outside_lanes_m == 12.3
    assert b.driving_score == pytest.approx(32.85525)
    assert c.driving_score == pytest.approx(48.0) and c.infraction_counts()["vehicle_blocked"] == 1
    assert d.driving_score == 0.0 and d.reported_driving_score == 0.0

    agg = aggregate_route_runs(res.runs)
    assert agg["driving_score"]["mean"] == pytest.approx((57.2235094 + 32.85525 + 48.0 + 0.0) / 4)
    # km driven: 0.412345*1 + 0.905*0.355 + 0.5*0.6 + 0 = 1.033620
    assert agg["km_driven"] == pytest.approx(0.412345 + 0.905 * 0.355 + 0.3)
    assert agg["infraction_counts"]["total"] == 6
    assert agg["outside_route_lanes_km"] == pytest.approx(0.0123)
    assert agg["status_counts"]["Failed - Agent crashed"] == 1


def test_bench2drive_unused_min_speed(tmp_path):
    # Bench2Drive records a min-speed event at every checkpoint (even above 100%) but does not score it.
    rec = record(0, 1852, "Perfect", 100.0, 1.0, 100.0, 700.0, infractions(min_speed_infractions=[
        "Average speed is 120.5% of the surrounding traffic's one", "Average speed is 80.0% of the surrounding traffic's one"]))
    run = parse_results(results_file(tmp_path, [rec])).runs[0]
    assert run.score_check == "ok-bench2drive"  # the file was scored the Bench2Drive way ...
    # ... but the default rescoring is the official runner's: the 80 % checkpoint costs 1 - 0.3 * 0.2 = 0.94
    # (the 120.5 % one passed, and the official criterion records no event for it)
    assert run.min_speed_penalty is True and run.scoring == "official"
    assert run.driving_score == pytest.approx(94.0) and run.infraction_penalty == pytest.approx(0.94)
    assert run.to_episode_result(0).extra["scoring"] == "official"
    b2d = parse_results(results_file(tmp_path, [rec]), scoring="bench2drive").runs[0]
    assert b2d.score_check == "ok-bench2drive" and b2d.scoring == "bench2drive"
    assert b2d.driving_score == 100.0 and b2d.to_episode_result(0).extra["scoring"] == "bench2drive"


def test_official_file_rescored_the_bench2drive_way():
    rec = RECORDS[0]  # an official file: 100 x 0.6 x two min-speed factors = 57.223509
    run = parse_route_record(rec)
    assert run.score_check == "ok" and run.driving_score == pytest.approx(57.223509, abs=1e-5)
    b2d = parse_route_record(rec, scoring="bench2drive")
    assert b2d.score_check == "ok" and b2d.driving_score == pytest.approx(60.0)
    with pytest.raises(ValueError, match="bench2drive"):
        parse_route_record(rec, scoring="leaderboard")


def test_mismatch_flagged_not_raised(tmp_path):
    rec = record(0, 25857, "Completed", 90.0, 0.6, 60.0, 300.0, infractions(collisions_vehicle=[COLLISION]))
    with pytest.warns(RuntimeWarning, match="25857"):
        run = parse_route_record(rec, seed=401)
    assert run.score_check == "mismatch" and "54.0" in run.score_check_detail
    assert run.driving_score == pytest.approx(54.0) and run.reported_driving_score == 60.0


def test_unchecked_and_unknown_keys():
    rec = {"route_id": "RouteScenario_18305_rep1", "status": "Failed", "infractions": {"new_kind": ["x"]},
           "scores": {"score_route": 10.0}, "meta": {}}
    with pytest.warns(RuntimeWarning, match="new_kind"):
        run = parse_route_record(rec)
    assert run.route_id == "18305" and run.repetition == 1
    assert run.extra["unknown_infractions"] == {"new_kind": ["x"]}
    assert run.score_check == "unchecked" and run.driving_score == 10.0


def test_format_errors(tmp_path):
    empty = tmp_path / "empty.json"
    empty.write_text("")
    with pytest.raises(DataFormatError, match="empty"):
        parse_results(empty)
    with pytest.raises(DataFormatError, match="cannot read"):
        parse_results(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataFormatError, match="not valid JSON"):
        parse_results(bad)
    other = tmp_path / "other.json"
    other.write_text("{}")
    with pytest.raises(DataFormatError, match="_checkpoint"):
        parse_results(other)
    rec = record(0, 1, "Failed", 50.0, 1.0, 50.0, 1.0, infractions(outside_route_lanes=["went off somewhere"]))
    with pytest.raises(DataFormatError, match="outside_route_lanes"):
        parse_route_record(rec)
    with pytest.raises(DataFormatError, match="route_id"):
        parse_route_record({"status": "Perfect"})


def test_route_names():
    assert parse_route_name("RouteScenario_24759_rep0") == ("24759", 0)
    assert parse_route_name("RouteScenario_3100_rep3") == ("3100", 3)
    assert parse_route_name("RouteScenario_3100") == ("3100", 0)
    assert parse_route_name("custom") == ("custom", 0)

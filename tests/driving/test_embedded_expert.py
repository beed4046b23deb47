"""Embedded driving: the expert completes routes collision-free; a random policy does not."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv, decode_policy_output  # noqa: E402
from gabril_bench_tasks.driving.embedded.expert import run_expert  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402


def _random_run(spec, seed):
    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(seed)
    rng = np.random.default_rng(seed)
    done = False
    while not done:
        raw = np.array([rng.uniform(0, 1), rng.uniform(-1, 1), rng.uniform(0, 1), 0, 0, 0, 0])
        _, done, _ = env.step(decode_policy_output(raw))
    return env.route_run()


@pytest.mark.parametrize("name", ["intersection", "merge"])
def test_expert_completes_a_seen_route_without_collision(name):
    spec = get_scenario(name, "seen")
    run = run_expert(EmbeddedDrivingEnv(spec, render=False), 400)["route_run"]
    assert run.status == "Completed", run.status
    assert not run.infractions.get("collisions_vehicle") and not run.infractions.get("collisions_layout")
    assert run.driving_score > 85
    rnd = _random_run(spec, 400)
    assert rnd.driving_score < run.driving_score - 50


def test_expert_stops_and_yields_at_the_junction():
    """The expert halts at the stop line (no stop infraction) and waits there while traffic crosses."""
    from gabril_bench_tasks.driving.embedded.expert import ExpertDriver

    spec = get_scenario("intersection", "seen")
    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(401)
    ex = ExpertDriver(env)
    yielded = 0
    while not env.done:
        c = ex.act()
        yielded += ex.state.yielding
        env.step(c)
    run = env.route_run()
    assert run.route_completion == 100.0 and "stop_infraction" not in run.infractions
    assert yielded > 0 and ex.state.stopped == [True]


def test_running_the_stop_sign_is_an_infraction():
    import dataclasses

    # without the braking leader, which a blind throttle rear-ends before the line
    spec = dataclasses.replace(get_scenario("intersection", "seen"), leader_stops=0)
    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(400)
    while not env.done and env.stats.progress < 70:
        env.step(np.array([0.3, 0, 0, 0, 0, 0, 0], np.float32))
    assert env.infractions().get("stop_infraction") == 1


@pytest.mark.slow
@pytest.mark.parametrize("split", ["seen", "unseen"])
def test_expert_scores_per_scenario(split):
    from gabril_bench_tasks.driving.embedded.evaluate import route_runs_for, run_expert_routes, summarize
    from gabril_bench_tasks.driving.embedded.scenarios import scenarios

    for spec in scenarios(split):
        agg = summarize(run_expert_routes(route_runs_for([spec], 6)))
        assert agg["driving_score"]["mean"] > (85 if split == "seen" else 70), (spec.key, agg["driving_score"])


def test_expert_yields_to_a_ring_car_crossing_its_lane(monkeypatch):
    """On seed 407 of the unseen roundabout a car in the inner ring lane leaves by an exit the ego passes, across
    the ego's outer lane: the expert keeps behind it and completes the route; without the crossing check
    (``_ring_exit_crossing``) the same run is a collision, so the test can fail."""
    from gabril_bench_tasks.driving.embedded.expert import ExpertDriver

    spec = get_scenario("roundabout", "unseen")
    run = run_expert(EmbeddedDrivingEnv(spec, render=False), 407)["route_run"]
    assert run.status == "Completed", run.status
    assert not run.infractions.get("collisions_vehicle"), run.infractions

    monkeypatch.setattr(ExpertDriver, "_ring_exit_crossing", lambda self, o, lane, s_local, u: None)
    blind = run_expert(EmbeddedDrivingEnv(spec, render=False), 407)["route_run"]
    assert blind.infractions.get("collisions_vehicle"), blind.infractions

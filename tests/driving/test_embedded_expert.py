"""Embedded driving: the expert completes routes collision-free; a random policy does not."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench.driving.embedded.env import EmbeddedDrivingEnv, decode_policy_output  # noqa: E402
from gabril_bench.driving.embedded.expert import run_expert  # noqa: E402
from gabril_bench.driving.embedded.scenarios import get_scenario  # noqa: E402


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


def test_expert_yields_at_the_junction():
    """With crossing traffic the expert stops at the line at least once over a few seeds."""
    from gabril_bench.driving.embedded.expert import ExpertDriver

    spec = get_scenario("intersection", "seen")
    yielded = 0
    for seed in (400, 401, 402):
        env = EmbeddedDrivingEnv(spec, render=False)
        env.reset(seed)
        ex = ExpertDriver(env)
        while not env.done:
            c = ex.act()
            yielded += ex.state.yielding
            env.step(c)
        assert env.route_run().route_completion == 100.0
    assert yielded > 0


@pytest.mark.slow
@pytest.mark.parametrize("split", ["seen", "unseen"])
def test_expert_scores_per_scenario(split):
    from gabril_bench.driving.embedded.evaluate import route_runs_for, run_expert_routes, summarize
    from gabril_bench.driving.embedded.scenarios import scenarios

    for spec in scenarios(split):
        agg = summarize(run_expert_routes(route_runs_for([spec], 6)))
        assert agg["driving_score"]["mean"] > (85 if split == "seen" else 70), (spec.key, agg["driving_score"])

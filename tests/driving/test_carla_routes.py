"""The paper's Bench2Drive routes and seeds."""

import pytest
from gabril_bench_tasks.driving_common import routes


def test_route_tables():
    assert routes.route_ids("seen") == ("24759", "25857", "24211", "3100", "2416", "3472", "25863", "26408",
                                        "27494", "24258")
    assert routes.route_ids("unseen") == ("18305", "1852", "24224", "3099", "3184", "3464", "27529", "26401",
                                          "2215", "25951")
    for seen, unseen in zip(routes.SEEN_ROUTES, routes.UNSEEN_ROUTES):
        assert seen.paired_with == unseen.route_id and unseen.paired_with == seen.route_id
        assert seen.scenario == unseen.scenario
    assert routes.get_route(3100).town == "Town12" and routes.get_route("3100").scenario == "CrossingBicycleFlow"
    assert routes.get_route("24224").town == "Town02" and routes.get_route("24224").split == "unseen"
    with pytest.raises(ValueError, match="24759"):
        routes.get_route("1")
    with pytest.raises(ValueError):
        routes.routes("train")


def test_seeds():
    eps = routes.training_episodes()
    assert len(eps) == 200 and eps[0] == ("24759", 200) and eps[19] == ("24759", 219) and eps[20] == ("25857", 200)
    runs = routes.test_runs("unseen")
    assert len(runs) == 40 and runs[:4] == [("18305", 400), ("18305", 401), ("18305", 402), ("18305", 403)]
    assert routes.test_runs("seen", runs_per_route=1) == [(r, 400) for r in routes.route_ids("seen")]
    with pytest.raises(ValueError):
        routes.test_runs("seen", runs_per_route=0)

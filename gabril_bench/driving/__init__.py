"""Driving (CARLA Leaderboard 2.0 / Bench2Drive) support: scoring, routes, agent adapter and launcher.

The score and route tables are pure Python and imported directly; the CARLA-side modules
(:mod:`.carla_config`, :mod:`.carla_agent`, :mod:`.carla_launcher`, :mod:`.leaderboard_results`) load on
first use of one of their names. Nothing here imports ``carla``, torch or cv2.
"""

from __future__ import annotations

import importlib
from typing import Any

from .routes import (
    SEEN_ROUTES,
    TEST_START_SEED,
    TRAIN_SEEDS,
    UNSEEN_ROUTES,
    Bench2DriveRoute,
    get_route,
    route_ids,
    test_runs,
    training_episodes,
)
from .score import (
    FIXED_PENALTIES,
    INFRACTION_KEYS,
    PERCENTAGE_PENALTIES,
    RouteRun,
    aggregate_route_runs,
    driving_score,
    infraction_penalty,
)

_LAZY = {
    "CarlaConfig": "carla_config",
    "load_carla_config": "carla_config",
    "check_carla_server": "carla_config",
    "AgentOptions": "carla_agent",
    "DrivingPolicyAdapter": "carla_agent",
    "StandaloneGabrilAgent": "carla_agent",
    "build_command": "carla_launcher",
    "build_env": "carla_launcher",
    "launch_route": "carla_launcher",
    "LeaderboardResults": "leaderboard_results",
    "parse_results": "leaderboard_results",
    "parse_route_record": "leaderboard_results",
}

__all__ = [
    "FIXED_PENALTIES", "INFRACTION_KEYS", "PERCENTAGE_PENALTIES", "RouteRun", "aggregate_route_runs",
    "driving_score", "infraction_penalty",
    "Bench2DriveRoute", "SEEN_ROUTES", "UNSEEN_ROUTES", "TRAIN_SEEDS", "TEST_START_SEED", "get_route",
    "route_ids", "test_runs", "training_episodes",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value

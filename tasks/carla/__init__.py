"""CARLA/Bench2Drive tasks: the paper's 10 seen and 10 unseen routes (needs a CARLA server).

Light module. Each task trains one model on the GABRIL CARLA demonstrations of all 10 seen routes (the
paper's single mixed model, 200 episodes) and evaluates it on its own route through the Leaderboard 2.0 /
Bench2Drive evaluator, seeds from 400. Without a configured, reachable server these tasks are listed as
unavailable and skipped in grids (see docs/driving.md, section CARLA).
"""

from gabril_bench.driving.routes import SEEN_ROUTES, UNSEEN_ROUTES
from gabril_bench.registry import SuiteSpec, TaskSpec

VERSION = "v0"


def task_id(split: str, route_id: str) -> str:
    return f"carla-{split}-route{route_id}-{VERSION}"


TASKS = [
    TaskSpec(
        name=task_id(route.split, route.route_id),
        version=VERSION,
        summary=f"CARLA Bench2Drive route {route.route_id} ({route.town}, {route.scenario}), {route.split}",
        factory="gabril_bench_tasks.carla.task:CarlaRouteTask",
        domain="driving",
        options={"route": route.route_id, "split": route.split, "town": route.town, "scenario": route.scenario,
                 "backend": "carla"},
        requires=("carla-server",),
        tags=("driving", "carla", route.split),
    )
    for route in SEEN_ROUTES + UNSEEN_ROUTES
]

SUITES = [
    SuiteSpec(name=f"driving-{split}-carla", version=VERSION,
              summary=f"CARLA/Bench2Drive, the paper's 10 {split} routes (needs a CARLA server)",
              tasks=tuple(task_id(split, r.route_id) for r in routes), seeds=(0,), budget="paper")
    for split, routes in (("seen", SEEN_ROUTES), ("unseen", UNSEEN_ROUTES))
]

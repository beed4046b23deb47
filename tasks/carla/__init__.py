"""CARLA/Bench2Drive tasks: the paper's 10 seen and 10 unseen routes (needs a CARLA server).

Light module. The paper's protocol is the default: ``carla-mixed-v0`` trains **one** model per method and seed
on the GABRIL CARLA demonstrations of all 10 seen routes (200 episodes) and evaluates it through the Leaderboard
2.0 / Bench2Drive evaluator on route runs of both splits: per split, run e drives route ``e % 10`` with seed
``400 + seed + e // 10``, ``min(eval episodes, 40)`` runs (the paper's 40 seen + 40 unseen at the paper budget;
the grid cell records the total, see ``CarlaProtocolTask.eval_rows``).
Suite ``driving-carla``.

Option: one task per route, ``carla-<split>-route<id>-v0`` (the same 200-episode training, repeated per task,
evaluated on that route only; suites ``driving-seen-carla`` and ``driving-unseen-carla``).

Without a configured, reachable server these tasks are listed as unavailable and skipped in grids (see
docs/driving.md, section CARLA).
"""

from gabril_bench_tasks.driving_common.routes import SEEN_ROUTES, UNSEEN_ROUTES

from gabril_bench.registry import SuiteSpec, TaskSpec
from gabril_bench.requirements import register_checker

VERSION = "v0"
PROTOCOL_TASK = f"carla-mixed-{VERSION}"
#: Route runs per split in the paper (40 seen, 40 unseen).
PAPER_RUNS_PER_SPLIT = 40


def _carla_server() -> tuple[bool, str]:
    """The ``carla-server`` requirement of these tasks: a configured, reachable server (see :mod:`.config`)."""
    from .config import check_carla_server

    return check_carla_server()


# The framework knows a requirement by name only; the tasks that declare it say how to check it.
register_checker("carla-server", _carla_server)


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
TASKS.append(TaskSpec(
    name=PROTOCOL_TASK,
    version=VERSION,
    summary="CARLA Bench2Drive, the paper's protocol: one model on the 10 seen routes, evaluated on seen and "
            "unseen route runs",
    factory="gabril_bench_tasks.carla.task:CarlaProtocolTask",
    domain="driving",
    options={"split": "seen+unseen", "scenario": "mixed", "backend": "carla",
             "runs_per_split": PAPER_RUNS_PER_SPLIT},
    requires=("carla-server",),
    tags=("driving", "carla", "seen", "unseen", "mixed"),
))

SUITES = [
    SuiteSpec(name="driving-carla", version=VERSION,
              summary="CARLA/Bench2Drive, the paper's protocol (default): one model per method and seed, evaluated "
                      "on 40 seen and 40 unseen route runs (needs a CARLA server)",
              tasks=(PROTOCOL_TASK,), seeds=(0,), budget="paper"),
    *(SuiteSpec(name=f"driving-{split}-carla", version=VERSION,
                summary=f"CARLA/Bench2Drive, one task per {split} route (10 trainings; needs a CARLA server)",
                tasks=tuple(task_id(split, r.route_id) for r in routes), seeds=(0,), budget="paper")
      for split, routes in (("seen", SEEN_ROUTES), ("unseen", UNSEEN_ROUTES))),
]

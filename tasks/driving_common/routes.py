"""The paper's Bench2Drive routes: 10 seen (training) routes and 10 unseen routes, plus the seed conventions.

Source: the official GABRIL-CARLA ``Task_to_Route['Mixed_']`` and ``routes/bench2drive220.xml`` (see
docs/fidelity.md#routes-and-seeds). Each unseen route has the scenario type of the seen route it is
paired with, in another town or under other weather and lighting. Light module: no heavy imports.
"""

from __future__ import annotations

from dataclasses import dataclass

ROUTES_XML_NAME = "bench2drive220.xml"  # Bench2Drive: leaderboard/data/bench2drive220.xml

#: Demonstration seeds per training route (20 episodes per route, 200 in all, route-major).
TRAIN_SEEDS: tuple[int, ...] = tuple(range(200, 220))

#: "start seed for test" of the official ``Task_to_Route``, for both the seen and the unseen split.
TEST_START_SEED = 400

#: Runs per route in the paper: 40 on the seen routes and 40 on the unseen routes, over 10 routes each.
PAPER_TEST_RUNS_PER_ROUTE = 4


@dataclass(frozen=True)
class Bench2DriveRoute:
    """One route of ``bench2drive220.xml`` as the paper uses it."""

    route_id: str
    town: str
    scenario: str
    split: str  # "seen" (training and seen-route test) or "unseen"
    paired_with: str  # the route of the other split with the same scenario type


_TABLE = (
    # seen id, town, scenario, unseen id, unseen town
    ("24759", "Town05", "ParkingCutIn", "18305", "Town12"),
    ("25857", "Town05", "AccidentTwoWays", "1852", "Town12"),
    ("24211", "Town01", "DynamicObjectCrossing", "24224", "Town02"),
    ("3100", "Town12", "CrossingBicycleFlow", "3099", "Town12"),
    ("2416", "Town12", "VanillaNonSignalizedTurnEncounterStopsign", "3184", "Town12"),
    ("3472", "Town13", "VehicleOpensDoorTwoWays", "3464", "Town13"),
    ("25863", "Town07", "PedestrianCrossing", "27529", "Town04"),
    ("26408", "Town06", "MergerIntoSlowTrafficV2", "26401", "Town06"),
    ("27494", "Town04", "BlockedIntersection", "2215", "Town12"),
    ("24258", "Town07", "HazardAtSideLaneTwoWays", "25951", "Town04"),
)

#: Seen routes, in the official training order (``Task_to_Route['Mixed_']``).
SEEN_ROUTES: tuple[Bench2DriveRoute, ...] = tuple(
    Bench2DriveRoute(seen, town, scenario, "seen", unseen) for seen, town, scenario, unseen, _ in _TABLE
)
#: Unseen routes, in the order of the seen routes they are paired with.
UNSEEN_ROUTES: tuple[Bench2DriveRoute, ...] = tuple(
    Bench2DriveRoute(unseen, utown, scenario, "unseen", seen) for seen, _, scenario, unseen, utown in _TABLE
)
ALL_ROUTES: tuple[Bench2DriveRoute, ...] = SEEN_ROUTES + UNSEEN_ROUTES
_BY_ID = {r.route_id: r for r in ALL_ROUTES}
SPLITS = ("seen", "unseen")


def get_route(route_id: str | int) -> Bench2DriveRoute:
    """The route with this Bench2Drive id; ValueError naming the known ids otherwise."""
    try:
        return _BY_ID[str(route_id)]
    except KeyError:
        raise ValueError(
            f"route {route_id!r} is not one of the paper's Bench2Drive routes; known: {', '.join(_BY_ID)}"
        ) from None


def routes(split: str) -> tuple[Bench2DriveRoute, ...]:
    """The routes of ``split`` ("seen" or "unseen")."""
    if split == "seen":
        return SEEN_ROUTES
    if split == "unseen":
        return UNSEEN_ROUTES
    raise ValueError(f"unknown route split {split!r}; choose one of {', '.join(SPLITS)}")


def route_ids(split: str) -> tuple[str, ...]:
    return tuple(r.route_id for r in routes(split))


def training_episodes() -> list[tuple[str, int]]:
    """(route_id, seed) of the 200 demonstrations, route-major, as the official loader orders them."""
    return [(r.route_id, s) for r in SEEN_ROUTES for s in TRAIN_SEEDS]


def test_runs(
    split: str, runs_per_route: int = PAPER_TEST_RUNS_PER_ROUTE, start_seed: int = TEST_START_SEED
) -> list[tuple[str, int]]:
    """(route_id, seed) of an evaluation on ``split``, route-major.

    Route r gets seeds ``start_seed, start_seed+1, ..., start_seed+runs_per_route-1``. The official repo
    only records the start seed (400); this per-route enumeration is our assumption (the paper's 40 runs
    per split are reproduced by the default of 4 runs per route).
    """
    if runs_per_route < 1:
        raise ValueError(f"runs_per_route must be >= 1, got {runs_per_route}")
    return [(r.route_id, start_seed + i) for r in routes(split) for i in range(runs_per_route)]


test_runs.__test__ = False  # a helper, not a pytest test, even when imported into a test module

"""Route scenarios of the embedded driving backend, and the scene builders (highway-env roads and traffic).

Each scenario stands in for a Bench2Drive scenario type of the paper's routes (docs/fidelity.md#routes-and-seeds):

======================  ===================================================  ==============================================
scenario                what the driver must attend to                       Bench2Drive stand-in for
======================  ===================================================  ==============================================
``intersection``        unsignalised 4-way junction; the ego is on the minor  VanillaNonSignalizedTurnEncounterStopsign,
                        road: stop at the stop line, yield to crossing        BlockedIntersection, CrossingBicycleFlow
                        priority traffic
``merge``               on-ramp: find a gap in slow main-road traffic and     MergerIntoSlowTrafficV2
                        merge before the ramp ends (a barrier closes it)
``highway``             multi-lane road: follow slow leaders, overtake, and  HazardAtSideLane, AccidentTwoWays,
                        change lanes around a broken-down car in the ego lane ParkingCutIn (cut-ins by traffic)
``roundabout``          enter a two-lane roundabout yielding to circulating   (junction yielding, turn encounters)
                        traffic, take the assigned exit
======================  ===================================================  ==============================================

The **seen** split is the setting of the training demonstrations (evaluated on new seeds, from 400 as the
official "start seed for test"). The **unseen** split pairs every seen scenario with a held-out variant, as the
paper pairs every seen route with an unseen route of the same scenario type in another town and weather:

* ``intersection``: a left turn across oncoming traffic instead of straight on (gaps needed in both directions),
  sparser traffic without the timed crossing cars, ``night``.
* ``merge``: a three-lane main road (two in the seen variant), denser and faster traffic, ``rain``.
* ``highway``: four lanes (three seen), denser traffic, ``fog`` and a zoomed-out
  rendering (3.2 px/m instead of 4.0).
* ``roundabout``: the third exit (west, three quarters round) instead of the second (north), 20 % denser
  circulating traffic, ``dusk`` (another road palette and a warm tint).

Route ids are ours (Bench2Drive ids belong to CARLA towns): 101-104 seen, 201-204 unseen.

Every scenario needs the observation (the trivial-policy floor, :mod:`.floor`): the ego's start is jittered
per seed, braking leaders (intersection, merge, roundabout, seen highway) halt at seed-drawn times, on the merge the car ahead
brakes to a halt at seed-drawn delays once the ego is on the main road, the highway's broken-down cars are placed
per seed, on the seen intersection priority cars are timed to the ego's approach (``crossing_trigger``), and
routes run on well past the conflict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import POLICY_HZ, SIMULATION_HZ

LaneIndex = tuple[str, str, int]

SCENARIO_NAMES = ("intersection", "merge", "highway", "roundabout")
SPLITS = ("seen", "unseen")
VISUALS = ("clear", "night", "rain", "fog", "dusk", "inverted")

# Colours (RGB). Grayscale is the channel mean, so the levels below are what a policy sees.
EGO_COLOR = (60, 230, 250)  # mean 180
NPC_COLOR = (230, 200, 40)  # mean 156
HAZARD_COLOR = (240, 60, 40)  # mean 113: a broken-down car


@dataclass(frozen=True)
class ScenarioSpec:
    """One route of the embedded backend (a scenario in one split).

    Attributes:
        name: scenario name (``intersection``, ``merge``, ``highway``, ``roundabout``).
        split: ``seen`` or ``unseen``.
        route_id: numeric id used for the ``route_<id>`` folders of the CARLA layout.
        paired_with: route id of the same scenario in the other split.
        bench2drive: the Bench2Drive scenario types it stands in for.
        lanes: main-road lanes (merge, highway).
        maneuver: intersection ``straight``/``left``/``right``; roundabout exit ``north``/``west``/``east``.
        density: traffic density multiplier (spawn rates and 1/spacing).
        traffic_speed: (low, high) initial/target speed of traffic [m/s].
        cruise_speed: the expert's desired speed [m/s].
        hazards: broken-down cars on the route (highway).
        visual: rendering condition, one of :data:`VISUALS` (stand-ins for weather and lighting).
        scaling: rendering scale [px/m].
        time_limit_s: route timeout [s of simulated time].
        start_jitter: the ego starts up to this many metres before or after its nominal start (seed-drawn), and
            at 50-100 % of its nominal speed, so that open-loop steering or speed profiles miss the route.
        leader_stops: emergency stops of a leader placed ahead of the ego on its route, at seed-drawn times
            (0: no such leader). Driving blind into it is a rear-end collision.
        leader_gap: (low, high) metres between the ego and that leader at the start.
        merge_brakes: (merge) once the ego has merged into the main road, the car ahead of it brakes to a halt
            this many times, at seed-drawn delays (the first 1-4 s after the merge): a merge or a speed profile
            replayed without watching the car ahead rear-ends it.
        run_out: (merge) metres of main road on the route after the end of the acceleration lane.
        priority_ignores_ego: (intersection) priority traffic does not brake for the ego once the ego is inside
            the junction: it has right of way and expects the stop sign to be obeyed, so entering without
            yielding is a collision whenever priority traffic is near (a blind creep across used to be braked
            for, and survived half its runs).
        crossing_trigger: (intersection, straight on) once the ego's front is within :data:`CROSSING_TRIGGER_M`
            of its stop line and it moves, :data:`CROSSING_PLATOON` priority cars per direction are placed so that
            the first reaches the ego's path when the ego would, timed with its current speed and acceleration (a
            CARLA-style triggered scenario): a car that does not halt at the line meets them; one that halts lets
            them pass, as every yielding driver does.
    """

    name: str
    split: str
    route_id: int
    paired_with: int
    summary: str
    bench2drive: str
    lanes: int = 1
    maneuver: str = "straight"
    density: float = 1.0
    traffic_speed: tuple[float, float] = (8.0, 10.0)
    cruise_speed: float = 9.0
    hazards: int = 0
    visual: str = "clear"
    scaling: float = 4.0
    time_limit_s: float = 40.0
    start_jitter: float = 15.0
    leader_stops: int = 0
    leader_gap: tuple[float, float] = (18.0, 30.0)
    merge_brakes: int = 0
    run_out: float = 140.0
    priority_ignores_ego: bool = False
    crossing_trigger: bool = False

    @property
    def key(self) -> str:
        return f"{self.split}-{self.name}"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for name in ("priority_ignores_ego", "crossing_trigger"):
            if not d[name]:
                del d[name]  # off: the scenarios without them keep their fingerprints (and cached data)
        d["traffic_speed"] = list(self.traffic_speed)
        d["leader_gap"] = list(self.leader_gap)
        return d

    def fingerprint(self) -> str:
        """Hash of every field (part of the generator's cache key)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit_s * POLICY_HZ))


_SEEN = (
    ScenarioSpec("intersection", "seen", 101, 201,
                 "unsignalised junction, straight on from the minor road, yield to crossing traffic",
                 "VanillaNonSignalizedTurnEncounterStopsign / BlockedIntersection / CrossingBicycleFlow",
                 maneuver="straight", density=1.2, traffic_speed=(8.0, 10.0), cruise_speed=9.0, time_limit_s=65.0,
                 leader_stops=2, priority_ignores_ego=True, crossing_trigger=True),
    ScenarioSpec("merge", "seen", 102, 202,
                 "on-ramp merge into slow two-lane traffic before the ramp ends",
                 "MergerIntoSlowTrafficV2", lanes=2, density=1.6, traffic_speed=(11.0, 15.0), cruise_speed=15.0,
                 time_limit_s=60.0, leader_stops=2, merge_brakes=2, run_out=300.0, start_jitter=30.0),
    ScenarioSpec("highway", "seen", 103, 203,
                 "three-lane road: follow, overtake slow traffic, pass a broken-down car in the ego lane",
                 "HazardAtSideLane / AccidentTwoWays / ParkingCutIn", lanes=3, density=1.0,
                 traffic_speed=(13.0, 19.0), cruise_speed=22.0, hazards=2, time_limit_s=40.0, leader_stops=2),
    ScenarioSpec("roundabout", "seen", 104, 204,
                 "two-lane roundabout: yield to circulating traffic, second exit (north)",
                 "junction yielding / turn encounters", maneuver="north", density=1.0, traffic_speed=(8.0, 10.0),
                 cruise_speed=9.0, time_limit_s=45.0, leader_stops=3),
)

_UNSEEN = (
    dataclasses.replace(_SEEN[0], split="unseen", route_id=201, paired_with=101, maneuver="left", density=0.5, time_limit_s=65.0,
                        start_jitter=25.0, priority_ignores_ego=False, crossing_trigger=False,
                        visual="night",
                        summary="unsignalised junction, left turn across oncoming traffic, night"),
    dataclasses.replace(_SEEN[1], split="unseen", route_id=202, paired_with=102, lanes=3, density=2.0,
                        traffic_speed=(13.0, 17.0), cruise_speed=18.0, visual="rain", start_jitter=15.0,
                        summary="on-ramp merge into denser, faster three-lane traffic, rain"),
    dataclasses.replace(_SEEN[2], split="unseen", route_id=203, paired_with=103, lanes=4, density=1.4, hazards=2,
                        visual="fog", scaling=3.2, leader_stops=0,
                        summary="four-lane road, denser traffic, two broken-down cars, fog, zoomed-out view"),
    dataclasses.replace(_SEEN[3], split="unseen", route_id=204, paired_with=104, maneuver="west", density=1.2, time_limit_s=50.0,
                        visual="dusk", summary="roundabout, third exit (west), denser circulating traffic, dusk"),
)

SCENARIOS: dict[str, ScenarioSpec] = {s.key: s for s in _SEEN + _UNSEEN}
BY_ROUTE_ID: dict[int, ScenarioSpec] = {s.route_id: s for s in _SEEN + _UNSEEN}


def get_scenario(name: str, split: str = "seen") -> ScenarioSpec:
    """The scenario ``name`` of ``split``; ValueError naming the choices otherwise."""
    key = f"{split}-{name}"
    if key not in SCENARIOS:
        raise ValueError(f"unknown embedded driving scenario {name!r} in split {split!r}; scenarios: "
                         f"{', '.join(SCENARIO_NAMES)}; splits: {', '.join(SPLITS)}")
    return SCENARIOS[key]


def scenarios(split: str) -> tuple[ScenarioSpec, ...]:
    """The scenarios of a split, in the order of :data:`SCENARIO_NAMES`."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
    return tuple(SCENARIOS[f"{split}-{n}"] for n in SCENARIO_NAMES)


def training_scenario(spec: ScenarioSpec) -> ScenarioSpec:
    """The seen scenario whose demonstrations train a model evaluated on ``spec`` (itself when seen)."""
    return spec if spec.split == "seen" else BY_ROUTE_ID[spec.paired_with]


# ============================================================================ scene building
@dataclass
class Scene:
    """A built scene: the road with its traffic, the ego vehicle and the route it must drive."""

    road: Any
    ego: Any
    route_lanes: list[LaneIndex]  # lanes of the route, in order (the progress polyline follows their centres)
    plan: list[LaneIndex]  # lanes the expert initially follows (== route_lanes except for lane changes)
    polyline: np.ndarray  # (M, 2) route centre line, from the ego start to the goal, ~1 m apart
    arc: np.ndarray  # (M,) arc length along the polyline
    lane_start_s: dict[int, float]  # route_lanes index -> arc length where that lane starts
    route_length: float
    lateral_tolerance: float  # metres from the route centre line still "on the route" (multi-lane roads)
    zones: list[dict[str, float]] = field(default_factory=list)  # yield zones {enter, exit} in route arc length
    spawner: Callable[[Any, np.random.Generator], None] | None = None
    info: dict[str, Any] = field(default_factory=dict)


def lane_coordinates(lane, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised ``lane.local_coordinates`` for ``(N, 2)`` points (straight, sine and circular lanes)."""
    from highway_env.road.lane import CircularLane, SineLane, StraightLane

    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if isinstance(lane, StraightLane):
        delta = p - lane.start
        lon = delta @ lane.direction
        lat = delta @ lane.direction_lateral
        if isinstance(lane, SineLane):
            lat = lat - lane.amplitude * np.sin(lane.pulsation * lon + lane.phase)
        return lon, lat
    if isinstance(lane, CircularLane):
        delta = p - lane.center
        phi = np.arctan2(delta[:, 1], delta[:, 0])
        phi = lane.start_phase + (phi - lane.start_phase + np.pi) % (2 * np.pi) - np.pi
        r = np.linalg.norm(delta, axis=1)
        return lane.direction * (phi - lane.start_phase) * lane.radius, lane.direction * (lane.radius - r)
    out = np.array([lane.local_coordinates(q) for q in p], dtype=np.float64).reshape(-1, 2)
    return out[:, 0], out[:, 1]


class _LaneTable:
    """All lanes of a network as arrays, for a vectorised ``get_closest_lane_index`` (same result as
    highway-env's loop over ``distance_with_heading``; it is called for every vehicle on every sub-step)."""

    def __init__(self, net) -> None:
        from highway_env.road.lane import CircularLane, SineLane, StraightLane

        self.index: list[LaneIndex] = []
        kinds, rows = [], []
        for _from, tos in net.graph.items():
            for _to, lanes in tos.items():
                for _id, lane in enumerate(lanes):
                    self.index.append((_from, _to, _id))
                    if isinstance(lane, StraightLane):
                        sine = isinstance(lane, SineLane)
                        kinds.append(1 if sine else 0)
                        rows.append((*lane.start, *lane.direction, *lane.direction_lateral, lane.length, lane.heading,
                                     lane.amplitude if sine else 0.0, lane.pulsation if sine else 0.0,
                                     lane.phase if sine else 0.0))
                    elif isinstance(lane, CircularLane):
                        kinds.append(2)
                        rows.append((*lane.center, lane.radius, lane.start_phase, lane.direction, lane.length,
                                     0.0, 0.0, 0.0, 0.0, 0.0))
                    else:
                        raise TypeError(f"unsupported lane type {type(lane).__name__}")
        self.kind = np.array(kinds)
        self.rows = np.array(rows, dtype=np.float64)
        self.straight = np.flatnonzero(self.kind <= 1)
        self.circular = np.flatnonzero(self.kind == 2)

    def distances(self, position: np.ndarray, heading: float | None) -> np.ndarray:
        p = np.asarray(position, dtype=np.float64)
        out = np.empty(len(self.index))
        if len(self.straight):
            r = self.rows[self.straight]
            delta = p - r[:, 0:2]
            lon = (delta * r[:, 2:4]).sum(1)
            lat = (delta * r[:, 4:6]).sum(1)
            amp, puls, phase = r[:, 8], r[:, 9], r[:, 10]
            lat = lat - amp * np.sin(puls * lon + phase)
            d = np.abs(lat) + np.maximum(lon - r[:, 6], 0) + np.maximum(-lon, 0)
            if heading is not None:
                h = r[:, 7] + np.arctan(amp * puls * np.cos(puls * lon + phase))
                d = d + np.abs((heading - h + np.pi) % (2 * np.pi) - np.pi)
            out[self.straight] = d
        if len(self.circular):
            r = self.rows[self.circular]
            delta = p - r[:, 0:2]
            sp, direction, radius = r[:, 3], r[:, 4], r[:, 2]
            phi = np.arctan2(delta[:, 1], delta[:, 0])
            phi = sp + (phi - sp + np.pi) % (2 * np.pi) - np.pi
            lon = direction * (phi - sp) * radius
            lat = direction * (radius - np.linalg.norm(delta, axis=1))
            d = np.abs(lat) + np.maximum(lon - r[:, 5], 0) + np.maximum(-lon, 0)
            if heading is not None:
                h = direction * lon / radius + sp + np.pi / 2 * direction
                d = d + np.abs((heading - h + np.pi) % (2 * np.pi) - np.pi)
            out[self.circular] = d
        return out

    def closest(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        return self.index[int(np.argmin(self.distances(position, heading)))]


def accelerate_network(net) -> None:
    """Replace ``net.get_closest_lane_index`` by the vectorised :class:`_LaneTable` lookup."""
    table = _LaneTable(net)
    net.get_closest_lane_index = table.closest
    net._lane_table = table


def _vehicle_classes():
    """NPC vehicle and road classes (defined lazily: highway-env is a heavy import)."""
    global _CLASSES
    if _CLASSES is not None:
        return _CLASSES
    from highway_env.road.road import Road as PlainRoad
    from highway_env.vehicle.behavior import IDMVehicle
    from highway_env.vehicle.kinematics import Vehicle
    from highway_env.vehicle.objects import Landmark

    class NPCVehicle(IDMVehicle):
        """IDM/MOBIL traffic. Parameters are set here, not on IDMVehicle (highway-env envs mutate that class).

        ``yield_rule(vehicle) -> distance to the stop line or None`` (set per scene) makes the vehicle stop at
        a give-way line while priority traffic is near (highway-env's RegulatedRoad is too slow for us and
        fails on multi-lane roundabouts).
        """

        color = NPC_COLOR
        ACC_MAX = 6.0
        COMFORT_ACC_MAX = 3.0
        COMFORT_ACC_MIN = -5.0
        DISTANCE_WANTED = 7.0
        TIME_WANTED = 1.2
        DELTA = 4.0
        POLITENESS = 0.3
        LANE_CHANGE_MIN_ACC_GAIN = 0.3
        LANE_CHANGE_MAX_BRAKING_IMPOSED = 2.0
        LANE_CHANGE_DELAY = 1.0
        yield_rule = None
        # ``ignores(vehicle, other) -> bool`` (set per scene): ``other`` is not a front or rear vehicle for it
        ignores = None

        def act(self, action=None) -> None:
            super().act(action)
            rule = self.yield_rule
            if rule is None or self.crashed:
                return
            d = rule(self)
            if d is None:
                return
            v = max(self.speed, 0.0)
            v0 = max(self.target_speed, 1.0)
            gap = max(d, 0.1)
            a_stop = self.COMFORT_ACC_MAX * (1 - (v / v0) ** self.DELTA - ((1.5 + v * 1.0) / gap) ** 2)
            a = min(self.action["acceleration"], a_stop)
            if self.speed <= 0.05:
                a = max(a, 0.0)  # hold still; never reverse
            self.action["acceleration"] = float(np.clip(a, -self.ACC_MAX, self.ACC_MAX))

        def step(self, dt: float) -> None:
            super().step(dt)
            if self.speed < 0.0:  # IDM braking can overshoot below zero
                self.speed = 0.0

    class BrakingLeader(NPCVehicle):
        """An NPC that drives like the others but brakes hard to a halt in seed-drawn windows ``stops``
        (``[(t_start, t_end), ...]`` in seconds since the ego's start): a leader that must be watched."""

        stops: tuple = ()
        BRAKE = 4.5
        clock = 0.0

        def act(self, action=None) -> None:
            super().act(action)
            if any(t0 <= self.clock < t1 for t0, t1 in self.stops):
                self.action["acceleration"] = -self.BRAKE if self.speed > 0.05 else 0.0

        def step(self, dt: float) -> None:
            super().step(dt)
            self.clock += dt

    class HazardVehicle(Vehicle):
        """A broken-down car: never moves."""

        color = HAZARD_COLOR

        def step(self, dt: float) -> None:  # stays put even when hit
            self.speed = 0.0
            self.action = {"steering": 0.0, "acceleration": 0.0}

    class EgoVehicle(Vehicle):
        color = EGO_COLOR

    class Road(PlainRoad):
        """highway-env's road with vectorised neighbour search and collision pre-checks (same semantics).

        highway-env's RegulatedRoad is not used: its conflict prediction dominates the run time and fails on
        multi-lane roundabouts; NPCs give way through :attr:`NPCVehicle.yield_rule` instead.
        """

        _cache = None

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            if self.network is not None:
                accelerate_network(self.network)

        def act(self) -> None:
            others = [o for o in self.vehicles + self.objects if not isinstance(o, Landmark)]
            self._cache = (others, np.array([o.position for o in others], dtype=np.float64).reshape(-1, 2))
            try:
                for vehicle in self.vehicles:
                    vehicle.act()
            finally:
                self._cache = None

        def neighbour_vehicles(self, vehicle, lane_index=None):
            lane_index = lane_index or vehicle.lane_index
            if not lane_index:
                return None, None
            if self._cache is None:
                others = [o for o in self.vehicles + self.objects if not isinstance(o, Landmark)]
                pts = np.array([o.position for o in others], dtype=np.float64).reshape(-1, 2)
            else:
                others, pts = self._cache
            lane = self.network.get_lane(lane_index)
            s = lane.local_coordinates(vehicle.position)[0]
            if not others:
                return None, None
            lon, lat = lane_coordinates(lane, pts)
            on = (np.abs(lat) <= lane.width_at(0.0) / 2 + 1) & (lon >= -lane.VEHICLE_LENGTH) & (
                lon < lane.length + lane.VEHICLE_LENGTH)
            v_front = v_rear = None
            s_front = s_rear = None
            ignores = getattr(vehicle, "ignores", None)
            for k in np.flatnonzero(on):
                o = others[k]
                if o is vehicle or (ignores is not None and ignores(vehicle, o)):
                    continue
                s_v = lon[k]
                if s <= s_v and (s_front is None or s_v <= s_front):
                    s_front, v_front = s_v, o
                if s_v < s and (s_rear is None or s_v > s_rear):
                    s_rear, v_rear = s_v, o
            return v_front, v_rear

        def step(self, dt: float) -> None:
            for vehicle in self.vehicles:
                vehicle.step(dt)
            vs = self.vehicles
            if not vs:
                return
            pv = np.array([v.position for v in vs], dtype=np.float64)
            diag = np.array([v.diagonal for v in vs])
            speed = np.array([abs(v.speed) for v in vs])
            d = np.linalg.norm(pv[:, None, :] - pv[None, :, :], axis=-1)
            reach = (diag[:, None] + diag[None, :]) / 2 + speed[:, None] * dt + 0.5
            ii, jj = np.nonzero(np.triu(d <= reach, k=1))
            for i, j in zip(ii.tolist(), jj.tolist()):
                vs[i].handle_collisions(vs[j], dt)
            if self.objects:
                po = np.array([o.position for o in self.objects], dtype=np.float64)
                do = np.linalg.norm(pv[:, None, :] - po[None, :, :], axis=-1)
                dobj = np.array([o.diagonal for o in self.objects])
                ii, jj = np.nonzero(do <= (diag[:, None] + dobj[None, :]) / 2 + speed[:, None] * dt + 0.5)
                for i, j in zip(ii.tolist(), jj.tolist()):
                    vs[i].handle_collisions(self.objects[j], dt)

    _CLASSES = {"npc": NPCVehicle, "hazard": HazardVehicle, "ego": EgoVehicle, "road": Road,
                "leader": BrakingLeader}
    return _CLASSES


_CLASSES: dict[str, Any] | None = None


def build_scene(spec: ScenarioSpec, rng: np.random.Generator) -> Scene:
    """Build the road, traffic and ego vehicle of ``spec`` with the random generator ``rng``."""
    builders = {"intersection": _build_intersection, "merge": _build_merge, "highway": _build_highway,
                "roundabout": _build_roundabout}
    return builders[spec.name](spec, rng)


def _stub(rng):
    from types import SimpleNamespace

    return SimpleNamespace(config={"show_trajectories": False, "neighbour_vehicles_connected_lanes": False},
                           np_random=rng)


def _polyline(road, lanes: list[LaneIndex], s_begin: float, s_end: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Centre line of ``lanes`` from ``s_begin`` on the first to ``s_end`` on the last (1 m spacing)."""
    pts: list[np.ndarray] = []
    starts: dict[int, float] = {}
    total = 0.0
    prev = None
    for i, idx in enumerate(lanes):
        lane = road.network.get_lane(idx)
        a = s_begin if i == 0 else 0.0
        b = s_end if i == len(lanes) - 1 else lane.length
        n = max(2, int(np.ceil((b - a) / 1.0)) + 1)
        seg = np.array([lane.position(s, 0.0) for s in np.linspace(a, b, n)])
        if prev is not None:
            total += float(np.linalg.norm(seg[0] - prev[-1]))
        starts[i] = total
        if pts:
            seg_arc = total + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))])
        else:
            seg_arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))])
        pts.append(np.column_stack([seg, seg_arc]))
        total = float(seg_arc[-1])
        prev = seg
    allp = np.concatenate(pts)
    return allp[:, :2].copy(), allp[:, 2].copy(), starts


def _start(spec: ScenarioSpec, rng: np.random.Generator, nominal: float, speed_factor: float) -> tuple[float, float]:
    """(start position along the first lane, start speed) of the ego: nominal +- ``spec.start_jitter`` metres,
    50-100 % of ``speed_factor * cruise_speed``."""
    s0 = nominal + rng.uniform(-spec.start_jitter, spec.start_jitter)
    return s0, spec.cruise_speed * speed_factor * rng.uniform(0.5, 1.0)


def _stop_windows(rng: np.random.Generator, n: int, first: tuple[float, float]) -> tuple:
    """``n`` halts of 1-3 s, the first starting within ``first`` seconds, each next 4-12 s after the previous."""
    stops, t = [], rng.uniform(*first)
    for _ in range(n):
        d = rng.uniform(1.0, 3.0)
        stops.append((t, t + d))
        t += d + rng.uniform(4.0, 12.0)
    return tuple(stops)


def _add_leader(spec: ScenarioSpec, road, rng: np.random.Generator, ego, lane_index: LaneIndex, s_ego: float,
                destination: str | None, yield_rule: Callable | None = None, route: list | None = None):
    """Put a :class:`BrakingLeader` ``spec.leader_gap`` m ahead of the ego on ``lane_index`` with ``spec.leader_stops``
    emergency stops of 1-3 s, the first within 1.5-8 s, the next 4-12 s after the previous one ends.
    ``route`` (lane indices) overrides the planned route to ``destination``."""
    if spec.leader_stops <= 0:
        return None
    cls = _vehicle_classes()["leader"]
    lead = cls.make_on_lane(road, lane_index, longitudinal=s_ego + rng.uniform(*spec.leader_gap),
                            speed=max(float(ego.speed), 3.0))
    lead.target_speed = spec.cruise_speed * rng.uniform(0.85, 1.05)
    lead.stops = _stop_windows(rng, spec.leader_stops, (1.5, 8.0))
    if yield_rule is not None:
        lead.yield_rule = yield_rule
    if destination is not None:
        lead.plan_route_to(destination)
    if route is not None:
        lead.route = list(route)
    road.vehicles = [v for v in road.vehicles if v is ego or np.linalg.norm(v.position - lead.position) >= 10.0]
    road.vehicles.append(lead)
    return lead


def _remove_near(road, ego, radius: float) -> None:
    road.vehicles = [v for v in road.vehicles if v is ego or np.linalg.norm(v.position - ego.position) >= radius]


def _spawn_npc(road, rng, lane_index: LaneIndex, longitudinal: float, speed: float, destination: str | None,
               min_gap: float = 12.0, yield_rule: Callable | None = None):
    cls = _vehicle_classes()["npc"]
    v = cls.make_on_lane(road, lane_index, longitudinal=longitudinal, speed=speed)
    if yield_rule is not None:
        v.yield_rule = yield_rule
    for other in road.vehicles:
        if np.linalg.norm(other.position - v.position) < min_gap:
            return None
    if destination is not None:
        v.plan_route_to(destination)
    v.randomize_behavior()
    road.vehicles.append(v)
    return v


def _clear_finished(road, ego, exit_nodes: tuple[str, ...] = ()) -> None:
    """Drop traffic that crashed among itself or reached the end of an exit lane (keeps the ego)."""
    keep = []
    for v in road.vehicles:
        if v is ego:
            keep.append(v)
            continue
        if isinstance(v, _vehicle_classes()["hazard"]):
            keep.append(v)
            continue
        if v.crashed:
            continue
        li = getattr(v, "lane_index", None)
        if li is not None and li[1] in exit_nodes and v.lane.local_coordinates(v.position)[0] > v.lane.length - 8:
            continue
        keep.append(v)
    road.vehicles = keep


def _warm_up(road, seconds: float, spawner: Callable | None, rng) -> None:
    """Run the traffic alone so the scene starts in steady state."""
    sub = SIMULATION_HZ // POLICY_HZ
    for _ in range(int(seconds * POLICY_HZ)):
        for _ in range(sub):
            road.act()
            road.step(1.0 / SIMULATION_HZ)
        if spawner is not None:
            spawner(road, rng)


# ---------------------------------------------------------------------------- intersection
_INTERSECTION_EXITS = {"straight": 2, "left": 1, "right": 3}
BRAKE_COMMIT = 5.0  # m/s^2: an NPC that would need more than this to stop at its line goes on
# highway-env's junction: stop lines 11 m from the centre on every approach (lane width 4, right-turn radius 9);
# the timed crossing traffic reads it from the lane network (`crossing_geometry`), which a test checks against this
JUNCTION_HALF_WIDTH = 11.0
CROSSING_TRIGGER_M = 20.0  # ego front to its stop line from which the timed crossing cars are placed
CROSSING_MIN_SPEED = 2.0  # m/s: the trigger waits until the ego moves (it times the cars to the ego's speed)
# Cars per direction, this far apart: closer than IDM's desired gap, so they slow down as a queue and block the
# junction for several seconds (a blind halt of fixed length then rarely ends in a gap)
CROSSING_PLATOON = 4
CROSSING_SPACING_M = 16.0
PRIORITY_APPROACHES = (1, 3)  # highway-env's priority road runs west-east: approaches o1 and o3


@dataclass(frozen=True)
class CrossingLane:
    """One priority approach's straight path across the junction, as the timed crossing cars drive it."""

    lane_index: tuple  # the approach lane the cars are placed on
    exit_node: str  # where they drive to (straight on)
    s_conflict: float  # metres from the start of the approach lane to the ego's path
    conflict_y: float  # the y of the point where it crosses the ego's path


@dataclass(frozen=True)
class CrossingGeometry:
    """Where the ego's straight-on path meets the priority traffic, read from the lane network."""

    stop_line_y: float  # the ego's stop line (the start of its junction lane); the ego drives towards -y
    lanes: tuple[CrossingLane, ...]


def crossing_geometry(network, ego_junction_lane: tuple) -> CrossingGeometry:
    """The conflict points of the ego's straight junction lane with each priority approach's straight path.

    The timed crossing traffic is defined for an ego that crosses the junction straight on, southbound (the
    route ``o0 -> ir0 -> il2``), and priority paths that run along x; any other layout raises ``ValueError``
    rather than placing cars at the wrong distance."""
    from highway_env.road.lane import StraightLane

    def straight(index, axis: int):
        lane = network.get_lane(index)
        if not isinstance(lane, StraightLane) or abs(abs(float(lane.direction[axis])) - 1.0) > 1e-9:
            raise ValueError(f"crossing_trigger needs a straight junction lane along {'xy'[axis]} at {index}, "
                             f"found {type(lane).__name__} heading {np.round(lane.heading_at(0.0), 3)} rad")
        return lane

    ego_lane = straight(ego_junction_lane, axis=1)
    if float(ego_lane.direction[1]) > 0.0:
        raise ValueError(f"crossing_trigger needs the ego to drive towards -y across the junction, not along "
                         f"{ego_lane.direction.tolist()} ({ego_junction_lane})")
    # highway-env places its lanes with rotation matrices (coordinates off by 1e-15); the layout is in whole
    # metres, so positions are rounded to a micrometre and the cars' timing does not carry that noise
    def metres(x) -> float:
        return round(float(x), 6)

    ego_x, stop_line_y = (metres(c) for c in ego_lane.start)
    lanes = []
    for a in PRIORITY_APPROACHES:
        approach_index = (f"o{a}", f"ir{a}", 0)
        through = straight((f"ir{a}", f"il{(a + 2) % 4}", 0), axis=0)
        conflict_y = metres(through.start[1])
        s_in_junction = through.local_coordinates(np.array([ego_x, conflict_y]))[0]
        lanes.append(CrossingLane(approach_index, f"o{(a + 2) % 4}",
                                  metres(network.get_lane(approach_index).length + s_in_junction), conflict_y))
    return CrossingGeometry(stop_line_y, tuple(lanes))


def _stop_distance(v, lane) -> float:
    s, _ = lane.local_coordinates(v.position)
    return lane.length - s - v.LENGTH / 2


def _intersection_yield_rule(road, headway: float = 3.0, junction_radius: float = 30.0) -> Callable:
    """Minor-road NPCs (south/north approaches) give way to priority (west-east) traffic less than ``headway``
    seconds from the junction and to vehicles in the junction within ``junction_radius`` metres."""
    net = road.network
    minor = {("o0", "ir0"), ("o2", "ir2")}
    major = {("o1", "ir1"), ("o3", "ir3")}
    ego_cls = _vehicle_classes()["ego"]

    def rule(v) -> float | None:
        li = v.lane_index
        if li is None or li[:2] not in minor:
            return None
        lane = net.get_lane(li)
        d = _stop_distance(v, lane)
        if d > 25.0 or d < -1.0 or d < v.speed ** 2 / (2 * BRAKE_COMMIT) - 0.5:
            return None
        for o in road.vehicles:
            ol = getattr(o, "lane_index", None)
            if o is v or ol is None:
                continue
            if ol[0].startswith("ir") and np.linalg.norm(o.position - v.position) < junction_radius:
                return d  # someone is in the junction
            if ol[:2] in major:
                lo = net.get_lane(ol)
                if lo.length - lo.local_coordinates(o.position)[0] < 5.0 + headway * max(o.speed, 0.0):
                    return d  # priority traffic less than ~3 s away
            elif ol[:2] in minor and ol[:2] != li[:2] and isinstance(o, ego_cls):
                lo = net.get_lane(ol)
                if lo.length - lo.local_coordinates(o.position)[0] < 15.0 + 3.0 * max(o.speed, 0.0):
                    return d  # the ego is at the opposite line: let it go first (no two-way standoff)
        return None

    return rule


def _ignore_ego_in_junction(ego_ref: list, half_width: float = JUNCTION_HALF_WIDTH) -> Callable:
    """``NPCVehicle.ignores`` for priority traffic: the ego does not count as a vehicle ahead while its centre is
    inside the junction square (past the stop line), so a car with right of way drives on into an ego that
    entered without yielding. The ego halted at its line is outside the square and still seen."""

    def ignores(vehicle, other) -> bool:
        if not ego_ref or other is not ego_ref[0]:
            return False
        x, y = other.position
        return abs(x) < half_width and abs(y) < half_width

    return ignores


def _time_to_cover(d: float, v: float, a: float) -> float:
    """Seconds to drive ``d`` metres from speed ``v`` at a constant acceleration ``a`` >= 0."""
    if a <= 1e-6:
        return d / v
    return (-v + math.sqrt(v * v + 2.0 * a * d)) / a


def _crossing_trigger(road, ego, geometry: CrossingGeometry, speeds: Sequence[float],
                      ignores: Callable | None) -> Callable[[], None]:
    """The timed crossing platoons of ``ScenarioSpec.crossing_trigger``; call every step (fires once)."""
    cls = _vehicle_classes()["npc"]
    fired: list[bool] = []
    ego_half = float(ego.LENGTH) / 2

    def fire() -> None:
        y = float(ego.position[1])  # the straight-on ego drives towards -y
        to_line = y - ego_half - geometry.stop_line_y
        # fires on the ego's way in, once it moves: a car halted before the line triggers it when it goes on
        if fired or to_line > CROSSING_TRIGGER_M or to_line < -1.0 or float(ego.speed) < CROSSING_MIN_SPEED:
            return
        fired.append(True)
        v_ego = float(ego.speed)
        # an ego speeding up (a blind 'wait, then go') is timed with its acceleration; one braking as if it held on
        a_ego = float(np.clip(ego.action.get("acceleration", 0.0), 0.0, 4.0))
        for crossing, v in zip(geometry.lanes, speeds):
            t = _time_to_cover(y - crossing.conflict_y, v_ego, a_ego)  # when the ego's centre reaches that lane
            lane = road.network.get_lane(crossing.lane_index)
            v_car = float(min(v, crossing.s_conflict / t))  # a slow ego gets slower cars rather than none
            for k in range(CROSSING_PLATOON):
                s0 = crossing.s_conflict - v_car * t - k * CROSSING_SPACING_M
                if s0 < 0.0:
                    break
                if s0 > lane.length - 1.0:
                    continue  # that car would already be in the junction
                car = cls.make_on_lane(road, crossing.lane_index, longitudinal=s0, speed=v_car)
                car.target_speed = v_car
                car.plan_route_to(crossing.exit_node)
                if ignores is not None:
                    car.ignores = ignores
                # the timed car replaces traffic where it is placed
                road.vehicles = [o for o in road.vehicles
                                 if o is ego or np.linalg.norm(o.position - car.position) >= 10.0]
                road.vehicles.append(car)

    return fire


def _build_intersection(spec: ScenarioSpec, rng: np.random.Generator) -> Scene:
    from highway_env.envs.intersection_env import IntersectionEnv

    cls = _vehicle_classes()
    stub = _stub(rng)
    IntersectionEnv._make_road(stub)  # highway-env's junction geometry (priority road: west-east)
    road = cls["road"](network=stub.road.network, np_random=rng, record_history=False)
    lo, hi = spec.traffic_speed
    p_main = min(0.9, 0.018 * spec.density)  # per policy step, per priority approach
    p_minor = min(0.5, 0.01 * spec.density)
    rule = _intersection_yield_rule(road)
    ego_ref: list = []  # the ego, once placed (traffic is spawned before it exists)
    ignores = _ignore_ego_in_junction(ego_ref) if spec.priority_ignores_ego else None

    def spawner(road_, rng_) -> None:
        for approach, p in ((1, p_main), (3, p_main), (2, p_minor)):
            if rng_.uniform() < p:
                r = rng_.uniform()
                turn = 2 if r < 0.7 else (1 if r < 0.85 else 3)
                v = _spawn_npc(road_, rng_, (f"o{approach}", f"ir{approach}", 0), rng_.uniform(0, 6),
                               rng_.uniform(lo, hi), f"o{(approach + turn) % 4}", min_gap=14.0, yield_rule=rule)
                if v is not None and approach in (1, 3) and ignores is not None:
                    v.ignores = ignores  # priority traffic: right of way

    _warm_up(road, 8.0, spawner, rng)
    exit_corner = _INTERSECTION_EXITS[spec.maneuver]
    route_lanes = [("o0", "ir0", 0), ("ir0", f"il{exit_corner}", 0), (f"il{exit_corner}", f"o{exit_corner}", 0)]
    first = road.network.get_lane(route_lanes[0])
    s0, v0 = _start(spec, rng, 55.0, 0.8)  # 45 m before the junction (+- jitter)
    ego = cls["ego"](road, first.position(s0, 0.0), heading=first.heading_at(s0), speed=v0)
    road.vehicles.append(ego)
    ego_ref.append(ego)
    _remove_near(road, ego, 22.0)
    # no traffic behind the ego on its own approach (it would only queue behind it)
    road.vehicles = [v for v in road.vehicles if v is ego or v.lane_index[:2] != ("o0", "ir0")]
    # the leader accepts shorter gaps than other NPCs: with their rule it can wait at the line for most of the run
    _add_leader(spec, road, rng, ego, route_lanes[0], s0, route_lanes[-1][1],
                yield_rule=_intersection_yield_rule(road, headway=2.0, junction_radius=15.0))
    # a long exit: a collision in the junction costs most of the route
    poly, arc, starts = _polyline(road, route_lanes, s0, 90.0)
    zones = [{"enter": starts[1], "exit": starts[2], "stop": True}]  # stop sign on the minor road

    # drawn last, so that everything before the trigger is the scene without it
    if spec.crossing_trigger and spec.maneuver != "straight":
        raise ValueError(f"{spec.key}: crossing_trigger is defined for the straight-on route only")
    trigger = None
    if spec.crossing_trigger:
        geometry = crossing_geometry(road.network, route_lanes[1])
        trigger = _crossing_trigger(road, ego, geometry, rng.uniform(lo, hi, size=2), ignores)

    def step_spawner(road_, rng_) -> None:
        spawner(road_, rng_)
        if trigger is not None:
            trigger()
        _clear_finished(road_, ego, exit_nodes=("o0", "o1", "o2", "o3"))

    return Scene(road=road, ego=ego, route_lanes=route_lanes, plan=list(route_lanes), polyline=poly, arc=arc,
                 lane_start_s=starts, route_length=float(arc[-1]), lateral_tolerance=3.5, zones=zones,
                 spawner=step_spawner,
                 info={"kind": "intersection", "stop_lanes": [("o0", "ir0", 0), ("o2", "ir2", 0)]})


# ---------------------------------------------------------------------------- roundabout
_ROUNDABOUT_EXITS = {
    # exit name -> ring lanes after the entry (outer lane 1), then the exit lanes
    "east": ([("se", "ex", 1)], [("ex", "exs", 0), ("exs", "exr", 0)]),
    "north": ([("se", "ex", 1), ("ex", "ee", 1), ("ee", "nx", 1)], [("nx", "nxs", 0), ("nxs", "nxr", 0)]),
    "west": ([("se", "ex", 1), ("ex", "ee", 1), ("ee", "nx", 1), ("nx", "ne", 1), ("ne", "wx", 1)],
             [("wx", "wxs", 0), ("wxs", "wxr", 0)]),
}


_RING = {("se", "ex"), ("ex", "ee"), ("ee", "nx"), ("nx", "ne"), ("ne", "wx"), ("wx", "we"), ("we", "sx"),
         ("sx", "se")}
_ROUNDABOUT_ENTRIES = {("ees", "ee"), ("nes", "ne"), ("wes", "we"), ("ses", "se")}


def _inner_exit_gap(road, v, li) -> float | None:
    """A circulating NPC on the inner ring lane that leaves at the next exit crosses the outer lane: it stays
    behind vehicles ahead of or alongside it on the outer lane (and at the start of the exit), instead of
    cutting across them (highway-env lets inner-lane vehicles exit straight across the outer lane).
    Returns a gap to keep (metres) or None."""
    net = road.network
    route = list(getattr(v, "route", None) or [])[:3]
    node = next((r[0] for r in route if r[0] in (li[0], li[1]) and r[1] == r[0] + "s"), None)
    if node is None:
        return None
    prev = next(a for a, b in _RING if b == node)
    outer = net.get_lane((prev, node, 1))
    exit_lane = net.get_lane((node, node + "s", 0))
    pts = np.array([v.position] + [o.position for o in road.vehicles if o is not v], dtype=np.float64)
    lon, lat = lane_coordinates(outer, pts)
    if abs(lat[0]) < 1.5:
        return None  # already on the outer lane: go on
    elon, elat = lane_coordinates(exit_lane, pts)
    best = None
    for k in range(1, len(pts)):
        if abs(lat[k]) < 2.5 and -3.0 < lon[k] - lon[0] < 25.0:
            g = lon[k] - lon[0] - 5.0
        elif abs(elat[k]) < 3.0 and -5.0 < elon[k] < 15.0:
            g = outer.length - lon[0] + elon[k] - 5.0
        else:
            continue
        best = g if best is None else min(best, g)
    return None if best is None else max(best, 0.1)


def _roundabout_yield_rule(road, headway: float = 3.0) -> Callable:
    """Entering NPCs give way to circulating traffic less than ``headway`` seconds from their merge point;
    circulating NPCs leaving from the inner lane stay behind outer-lane traffic (:func:`_inner_exit_gap`)."""
    net = road.network

    def rule(v) -> float | None:
        li = v.lane_index
        if li is not None and li[:2] in _RING and li[2] == 0:
            return _inner_exit_gap(road, v, li)
        if li is None or li[:2] not in _ROUNDABOUT_ENTRIES:
            return None
        lane = net.get_lane(li)
        d = _stop_distance(v, lane)
        if d > 25.0 or d < -1.0 or d < v.speed ** 2 / (2 * BRAKE_COMMIT) - 0.5:
            return None
        merge = lane.position(lane.length, 0.0)
        for o in road.vehicles:
            ol = getattr(o, "lane_index", None)
            if o is v or ol is None or ol[:2] not in _RING:
                continue
            rel = merge - o.position
            dist = float(np.linalg.norm(rel))
            if dist < 8.0:
                return d
            vel = np.array([np.cos(o.heading), np.sin(o.heading)]) * o.speed
            if dist < 6.0 + headway * max(o.speed, 0.0) and float(rel @ vel) > 0:
                return d
        return None

    return rule


def _build_roundabout(spec: ScenarioSpec, rng: np.random.Generator) -> Scene:
    from highway_env.envs.roundabout_env import RoundaboutEnv

    cls = _vehicle_classes()
    stub = _stub(rng)
    RoundaboutEnv._make_road(stub)
    net = stub.road.network
    ring = _RING
    for _from, tos in net.graph.items():
        for _to, lanes in tos.items():
            for lane in lanes:
                lane.priority = 1 if (_from, _to) in ring else 0  # circulating traffic has the right of way
                lane.speed_limit = 10.0
    road = cls["road"](network=net, np_random=rng, record_history=False)
    lo, hi = spec.traffic_speed
    p_entry = min(0.6, 0.02 * spec.density)
    exits = ["exr", "nxr", "wxr", "sxr"]
    rule = _roundabout_yield_rule(road)

    def spawner(road_, rng_) -> None:
        for entry, own in (("eer", "exr"), ("ner", "nxr"), ("wer", "wxr")):
            if rng_.uniform() < p_entry:
                dest = rng_.choice([e for e in exits if e != own])
                _spawn_npc(road_, rng_, (entry, entry[0] + "es", 0), rng_.uniform(60, 90), rng_.uniform(lo, hi),
                           str(dest), min_gap=14.0, yield_rule=rule)

    # circulating vehicles to start with
    ring_list = sorted(ring)
    for _ in range(int(round(4 * spec.density))):
        a, b = ring_list[rng.integers(len(ring_list))]
        _spawn_npc(road, rng, (a, b, int(rng.integers(2))), rng.uniform(0, 10), rng.uniform(lo, hi),
                   str(rng.choice(exits)), min_gap=14.0, yield_rule=rule)
    _warm_up(road, 8.0, spawner, rng)
    ring_lanes, exit_lanes = _ROUNDABOUT_EXITS[spec.maneuver]
    route_lanes = [("ser", "ses", 0), ("ses", "se", 0)] + ring_lanes + exit_lanes
    first = road.network.get_lane(route_lanes[0])
    s0, v0 = _start(spec, rng, 88.0, 0.8)
    ego = cls["ego"](road, first.position(s0, 0.0), heading=first.heading_at(s0), speed=v0)
    road.vehicles.append(ego)
    _remove_near(road, ego, 22.0)
    road.vehicles = [v for v in road.vehicles if v is ego or v.lane_index[:2] not in {("ser", "ses"), ("ses", "se")}]
    # the leader accepts shorter gaps than other NPCs: with the 3 s rule it can wait at the entry for most of
    # the run, and the ego behind it with it
    _add_leader(spec, road, rng, ego, route_lanes[0], s0, exit_lanes[-1][1],
                yield_rule=_roundabout_yield_rule(road, headway=1.6))
    poly, arc, starts = _polyline(road, route_lanes, s0, 60.0)
    enter = starts[2] - 6.0  # give-way line: before the circulating lane, with room for a creeping front bumper
    zones = [{"enter": enter, "exit": enter + 18.0}]

    def step_spawner(road_, rng_) -> None:
        spawner(road_, rng_)
        _clear_finished(road_, ego, exit_nodes=("exr", "nxr", "wxr", "sxr"))

    return Scene(road=road, ego=ego, route_lanes=route_lanes, plan=list(route_lanes), polyline=poly, arc=arc,
                 lane_start_s=starts, route_length=float(arc[-1]), lateral_tolerance=3.5, zones=zones,
                 spawner=step_spawner, info={"kind": "roundabout"})


# ---------------------------------------------------------------------------- merge
def _merge_network(lanes: int, after: float = 150.0):
    """A main road with ``lanes`` lanes (y = 0, 4, ...) and an on-ramp joining the rightmost lane.

    Same construction idea as highway-env's merge env (straight ramp, sine transition, parallel acceleration
    lane closed by a barrier), generalised to any number of main lanes.
    """
    from highway_env.road.lane import LineType, SineLane, StraightLane
    from highway_env.road.road import RoadNetwork

    net = RoadNetwork()
    ends = [150.0, 80.0, 80.0, after]  # before, converging, merge, after
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    w = StraightLane.DEFAULT_WIDTH
    x = np.cumsum([0.0] + ends)
    for i in range(lanes):
        y = i * w
        left = c if i == 0 else s
        right = c if i == lanes - 1 else n
        right_merge = s if i == lanes - 1 else n
        net.add_lane("a", "b", StraightLane([x[0], y], [x[2], y], line_types=[left, right], speed_limit=30.0))
        net.add_lane("b", "c", StraightLane([x[2], y], [x[3], y], line_types=[left, right_merge], speed_limit=30.0))
        net.add_lane("c", "d", StraightLane([x[3], y], [x[4], y], line_types=[left, right], speed_limit=30.0))
    amplitude = 3.25
    y_ramp = (lanes - 1) * w + 6.5 + w  # ramp start line, like highway-env (2 lanes: 14.5)
    ljk = StraightLane([x[0], y_ramp], [x[1], y_ramp], line_types=[c, c], forbidden=True, speed_limit=20.0)
    lkb = SineLane(ljk.position(ends[0], -amplitude), ljk.position(ends[0] + ends[1], -amplitude), amplitude,
                   2 * np.pi / (2 * ends[1]), np.pi / 2, line_types=[c, c], forbidden=True, speed_limit=20.0)
    lbc = StraightLane(lkb.position(ends[1], 0), lkb.position(ends[1], 0) + [ends[2], 0], line_types=[n, c],
                       forbidden=True, speed_limit=20.0)
    net.add_lane("j", "k", ljk)
    net.add_lane("k", "b", lkb)
    net.add_lane("b", "c", lbc)
    return net, float(x[3])


def _merge_courtesy_rule(road, ramp_lane, right: int, ramp_end_x: float) -> Callable:
    """The first main-lane car behind an ego stuck at the end of the ramp lets it in (zipper courtesy)."""
    ego_holder: dict[str, Any] = {}

    def rule(v) -> float | None:
        ego = ego_holder.get("ego")
        li = v.lane_index
        if ego is None or li is None or li[2] != right or li[0] not in ("a", "b"):
            return None
        if ego.lane_index != ramp_lane or ego.speed > 3.0 or ramp_end_x - ego.position[0] > 30.0:
            return None
        d = ego.position[0] - v.position[0]
        if not 4.0 < d < 45.0:
            return None
        behind = [o for o in road.vehicles if o is not v and o is not ego and getattr(o, "lane_index", None)
                  and o.lane_index[2] == right and 0.0 < ego.position[0] - o.position[0] < d]
        return None if behind else d - 14.0  # stop ~14 m short of the ego position: room to merge

    rule.ego_holder = ego_holder
    return rule


def _trigger_merge_brake(road, ego, lanes: int, brakes: tuple, trigger: dict) -> None:
    """Once the ego is on a main-road lane, make the vehicle ahead of it (within 60 m) a braking leader with
    the halts ``brakes`` (seconds from now)."""
    li = ego.lane_index
    if li is None or li[0] not in ("b", "c") or li[2] >= lanes:
        return
    front, _ = road.neighbour_vehicles(ego, li)
    if front is None or not isinstance(front, _vehicle_classes()["npc"]):
        return
    if np.linalg.norm(front.position - ego.position) > 60.0:
        return
    front.__class__ = _vehicle_classes()["leader"]
    front.clock = 0.0
    front.stops = tuple(brakes)
    trigger["done"] = True
    trigger["vehicle"] = front


def _build_merge(spec: ScenarioSpec, rng: np.random.Generator) -> Scene:
    from highway_env.vehicle.objects import Obstacle

    cls = _vehicle_classes()
    net, ramp_end_x = _merge_network(spec.lanes, max(150.0, spec.run_out + 10.0))
    road_end_x = ramp_end_x + max(150.0, spec.run_out + 10.0)
    road = cls["road"](network=net, np_random=rng, record_history=False)
    ramp_lane = ("b", "c", spec.lanes)  # the acceleration lane is the last lane of edge b-c
    lbc = net.get_lane(ramp_lane)
    barrier = Obstacle(road, lbc.position(lbc.length, 0))
    road.objects.append(barrier)
    right = spec.lanes - 1
    s0, v0 = _start(spec, rng, 120.0, 0.9)
    first = net.get_lane(("j", "k", 0))
    lo, hi = spec.traffic_speed
    ego_x = first.position(s0, 0)[0]
    courtesy = _merge_courtesy_rule(road, ramp_lane, right, ramp_end_x)
    for lane_id in range(spec.lanes):
        x = (ego_x - 70.0 if spec.merge_brakes <= 0 else 0.0) + rng.uniform(0, 15)
        while x < road_end_x - 20.0:
            edge = ("a", "b") if x < 230 else (("b", "c") if x < 310 else ("c", "d"))
            lane = net.get_lane((*edge, lane_id))
            slow = 0.85 if lane_id == right else 1.0  # the merge lane is the slow one
            _spawn_npc(road, rng, (*edge, lane_id), lane.local_coordinates(np.array([x, 0.0]))[0],
                       rng.uniform(lo, hi) * slow, "d", min_gap=10.0, yield_rule=courtesy)
            x += rng.uniform(24.0, 40.0) / spec.density
    ego = cls["ego"](road, first.position(s0, 0.0), heading=first.heading_at(s0), speed=v0)
    road.vehicles.append(ego)
    courtesy.ego_holder["ego"] = ego
    # on the ramp: it merges first (at the start of the acceleration lane, traffic brakes for it), braking on the way
    _add_leader(spec, road, rng, ego, ("j", "k", 0), s0, None,
                route=[("k", "b", 0), ("b", "c", right), ("c", "d", right)])
    route_lanes = [("j", "k", 0), ("k", "b", 0), ("b", "c", right), ("c", "d", right)]
    # a long run-out after the merge: a collision while merging costs most of the route
    poly, arc, starts = _polyline(road, route_lanes, s0, spec.run_out)
    plan = [("j", "k", 0), ("k", "b", 0), ramp_lane]

    # after the merge, the car ahead brakes to a halt (a scenario triggered by the ego, as CARLA's are); the
    # delays are drawn now, so that the random stream does not depend on the policy
    brakes = _stop_windows(rng, spec.merge_brakes, (1.0, 4.0)) if spec.merge_brakes > 0 else ()
    trigger: dict[str, Any] = {"done": not brakes}

    # a steady inflow at the start of the main road, so that traffic keeps coming past the ramp (with the
    # cars placed at the start only, the road ahead of a late merge was empty)
    next_gap = {lane_id: float(rng.uniform(24.0, 40.0)) / spec.density for lane_id in range(spec.lanes)}

    def step_spawner(road_, rng_) -> None:
        _clear_finished(road_, ego, exit_nodes=("d",))
        if spec.merge_brakes > 0:
            for lane_id in range(spec.lanes):
                rear = min((float(v.position[0]) for v in road_.vehicles if v is not ego and v.lane_index is not None
                            and v.lane_index[0] == "a" and v.lane_index[2] == lane_id), default=math.inf)
                if rear > next_gap[lane_id]:
                    slow = 0.85 if lane_id == right else 1.0
                    _spawn_npc(road_, rng_, ("a", "b", lane_id), 0.0, rng_.uniform(lo, hi) * slow, "d", min_gap=10.0,
                               yield_rule=courtesy)
                    next_gap[lane_id] = float(rng_.uniform(24.0, 40.0)) / spec.density
        if not trigger["done"]:
            _trigger_merge_brake(road_, ego, spec.lanes, brakes, trigger)

    return Scene(road=road, ego=ego, route_lanes=route_lanes, plan=plan, polyline=poly, arc=arc,
                 lane_start_s=starts, route_length=float(arc[-1]), lateral_tolerance=4.0 * spec.lanes + 1.0,
                 spawner=step_spawner,
                 info={"kind": "merge", "ramp_lane": ramp_lane, "target_lane_id": right, "lanes": spec.lanes,
                       "barrier": barrier, "ramp_end_x": ramp_end_x, "merge_brake": trigger})


# ---------------------------------------------------------------------------- highway
HIGHWAY_AHEAD_M = 170.0
HIGHWAY_BEHIND_M = 60.0


def _build_highway(spec: ScenarioSpec, rng: np.random.Generator) -> Scene:
    from highway_env.road.road import RoadNetwork

    cls = _vehicle_classes()
    net = RoadNetwork.straight_road_network(spec.lanes, start=0.0, length=800.0, speed_limit=25.0,
                                            nodes_str=("0", "1"))
    road = cls["road"](network=net, np_random=rng, record_history=False)
    ego_lane_id = 1
    x0, v0 = _start(spec, rng, 100.0, 0.75)
    lo, hi = spec.traffic_speed
    hazard_x = []
    # broken-down cars at seed-drawn places: the first in the ego lane 70-170 m ahead, each next one 70-120 m
    # further in another lane (so that no fixed lane-change plan passes them all)
    hx, lane_id = x0, ego_lane_id
    for h in range(spec.hazards):
        if h > 0:
            lane_id = int((lane_id + 1 + rng.integers(spec.lanes - 1)) % spec.lanes)
        hx = hx + (rng.uniform(70.0, 170.0) if h == 0 else rng.uniform(70.0, 120.0))
        lane = net.get_lane(("0", "1", lane_id))
        hv = cls["hazard"](road, lane.position(hx, 0.0), heading=0.0, speed=0.0)
        road.vehicles.append(hv)
        hazard_x.append((lane_id, hx))
    # traffic lives in a window around the ego: spawned ahead as the ego advances, dropped far behind
    next_x = {lane_id: x0 - 60.0 + rng.uniform(0, 20) for lane_id in range(spec.lanes)}

    def fill(road_, rng_, ego_x: float) -> None:
        for lane_id in range(spec.lanes):
            while next_x[lane_id] < min(ego_x + HIGHWAY_AHEAD_M, 760.0):
                x = next_x[lane_id]
                near_ego = lane_id == ego_lane_id and abs(x - x0) < 25.0
                near_hazard = any(hl == lane_id and -8.0 < hx - x < 45.0 for hl, hx in hazard_x)
                if not (near_ego or near_hazard):
                    _spawn_npc(road_, rng_, ("0", "1", lane_id), x, rng_.uniform(lo, hi), None, min_gap=12.0)
                next_x[lane_id] = x + rng_.uniform(30.0, 55.0) / spec.density

    fill(road, rng, x0)
    lane = net.get_lane(("0", "1", ego_lane_id))
    ego = cls["ego"](road, lane.position(x0, 0.0), heading=0.0, speed=v0)
    road.vehicles.append(ego)
    _add_leader(spec, road, rng, ego, ("0", "1", ego_lane_id), x0, None)
    route_lanes = [("0", "1", ego_lane_id)]
    poly, arc, starts = _polyline(road, route_lanes, x0, x0 + 360.0)

    def step_spawner(road_, rng_) -> None:
        ex = float(ego.position[0])
        fill(road_, rng_, ex)
        road_.vehicles = [v for v in road_.vehicles
                          if v is ego or isinstance(v, cls["hazard"]) or v.position[0] > ex - HIGHWAY_BEHIND_M]
        _clear_finished(road_, ego)

    return Scene(road=road, ego=ego, route_lanes=route_lanes, plan=list(route_lanes), polyline=poly, arc=arc,
                 lane_start_s=starts, route_length=float(arc[-1]),
                 lateral_tolerance=4.0 * max(ego_lane_id, spec.lanes - 1 - ego_lane_id) + 2.0,
                 spawner=step_spawner, info={"kind": "highway", "lanes": spec.lanes, "hazards": hazard_x})

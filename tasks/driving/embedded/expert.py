"""The rule-based expert driver of the embedded backend (it reads the simulator state, not the image).

Per 0.1 s step:

* **Lateral**: pure pursuit on the centre line of the planned lanes (look-ahead 6-22 m, longer while changing
  lanes), converted to highway-env's bicycle-model wheel angle and then to CARLA ``steer``.
* **Longitudinal**: IDM towards the desired speed (cruise speed, lowered ahead of curves for 2.5 m/s^2 lateral
  acceleration), the nearest vehicle or object on the planned path (also vehicles predicted to cut in within
  1.5 s), and a virtual stop line when it must give way.
* **Stop signs** (junction): halts with the bumper at the line before anything else.
* **Yielding** (junction, roundabout): before each yield zone the expert simulates its own "go" profile and the
  other vehicles' constant-speed motion along their routes over 6 s; if they would come within 5.5 m of each
  other (with 1 s of timing slack) while the ego is in the zone, it stops at the line. It commits once past the
  line or when it can no longer stop comfortably.
* **Gap acceptance** (merge, highway): a lane change (merge into the main road; overtaking a slow leader or a
  broken-down car) starts only when the gaps to the front and rear vehicles of the target lane are safe for the
  speed difference; until then the expert adapts its speed to the gap (merge) or follows its leader.
* **Controls**: the desired acceleration becomes throttle (through the env's drag model), coasting, or a
  **binary** brake (pulse-width modulated with a sigma-delta accumulator), so the demonstrations use the same
  brake values the official CARLA agent's decoder can output (brake > 0.8 means full brake).

:meth:`ExpertDriver.act` also returns the *attention targets* the decision depended on (leader, conflicting and
monitored crossing traffic, target-lane gap vehicles, hazards, the lane ahead, the stop line), which drive the
synthetic gaze model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .env import A_BRAKE, A_THROTTLE, K_DRAG, STEER_MAX, EmbeddedDrivingEnv
from .scenarios import lane_coordinates

EGO_LENGTH = 5.0
PATH_HALF_WIDTH = 2.3  # lateral distance from the path centre that counts as "in my path" [m]
IDM_A, IDM_B, IDM_S0, IDM_T = 3.0, 3.0, 3.0, 1.2
A_LAT = 2.5  # comfortable lateral acceleration in curves [m/s^2]
HORIZON_S, DT_PRED = 6.0, 0.2
CONFLICT_RADIUS, CONFLICT_SLACK = 4.3, 0.9
A_GO = 2.8


def _circular_lane_class():
    """highway-env's ring lane class (imported lazily: highway-env is a heavy import)."""
    from highway_env.road.lane import CircularLane

    return CircularLane


@dataclass
class Target:
    """Something the expert attends to: a world position, a weight, and a stable key (vehicle id)."""

    key: Any
    position: np.ndarray
    weight: float
    kind: str


@dataclass
class ExpertState:
    plan: list
    plan_i: int = 0
    committed: list = field(default_factory=list)
    yielding: bool = False
    cooldown: float = 0.0
    changing: bool = False
    brake_acc: float = 0.0
    merged: bool = False
    clear_steps: int = 0
    stopped: list = field(default_factory=list)
    was_yielding: bool = False


#: How the expert turns a deceleration it wants into the binary brake the official decoder can reproduce:
#: ``pwm`` (pulse-width modulation of full brakes at the duty cycle needed; the default) or ``hysteresis``
#: (a full brake from a need of :data:`BRAKE_ON_NEED` until it falls below :data:`BRAKE_OFF_NEED`, coasting below:
#: contiguous braking phases whose labels are a function of the state, not a duty cycle).
BRAKE_ENCODINGS = ("pwm", "hysteresis")
BRAKE_ON_NEED = 0.3
BRAKE_OFF_NEED = 0.1


class ExpertDriver:
    """Drives :class:`EmbeddedDrivingEnv` from its simulator state. Call :meth:`act` once per step.

    ``brake_encoding``: one of :data:`BRAKE_ENCODINGS`."""

    def __init__(self, env: EmbeddedDrivingEnv, brake_encoding: str = "pwm") -> None:
        if brake_encoding not in BRAKE_ENCODINGS:
            raise ValueError(f"brake_encoding must be one of {', '.join(BRAKE_ENCODINGS)}, got {brake_encoding!r}")
        self.brake_encoding = brake_encoding
        #: E[brake label | state] of the last :meth:`act`: 1 for a full or holding brake, the duty cycle ``need`` of
        #: the pulse-width modulation otherwise (the floor's ``expert-decoded`` reference row uses it)
        self.expected_brake = 0.0
        self.env = env
        self._in_zone = False
        self._leader_gap, self._leader_speed = math.inf, 0.0
        self.scene = env.scene
        self.net = env.road.network
        self.kind = self.scene.info["kind"]
        self.state = ExpertState(plan=list(self.scene.plan), committed=[False] * len(self.scene.zones),
                                 stopped=[False] * len(self.scene.zones))
        self.targets: list[Target] = []
        self.debug: dict[str, Any] = {}

    # ------------------------------------------------------------------ path geometry
    def _lane(self, i: int):
        return self.net.get_lane(self.state.plan[i])

    def _advance_plan(self) -> float:
        """Move along the plan past finished lanes; return the ego's longitudinal coordinate on the current lane."""
        st = self.state
        pos = self.env.ego.position
        while True:
            lane = self._lane(st.plan_i)
            s, _ = lane.local_coordinates(pos)
            if s > lane.length and st.plan_i + 1 < len(st.plan):
                st.plan_i += 1
                continue
            return float(s)

    def _path_lanes(self, max_lanes: int = 4) -> list:
        st = self.state
        return [self._lane(i) for i in range(st.plan_i, min(len(st.plan), st.plan_i + max_lanes))]

    def _path_point(self, s_local: float, ds: float) -> tuple[np.ndarray, float]:
        """Position and heading ``ds`` metres ahead of local coordinate ``s_local`` along the plan."""
        lanes = self._path_lanes(6)
        s = s_local + ds
        for k, lane in enumerate(lanes):
            if s <= lane.length or k == len(lanes) - 1:
                s_c = min(s, lane.length + 40.0)
                return lane.position(s_c, 0.0), float(lane.heading_at(min(s_c, lane.length)))
            s -= lane.length
        raise AssertionError("unreachable")

    def _project(self, points: np.ndarray, s_local: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance ahead along the plan, |lateral|) of world points; +inf where not alongside the plan."""
        lanes = self._path_lanes(4)
        n = len(points)
        ahead = np.full(n, np.inf)
        lat_best = np.full(n, np.inf)
        offset = -s_local
        for k, lane in enumerate(lanes):
            lon, lat = lane_coordinates(lane, points)
            lo = -EGO_LENGTH if k == 0 else 0.0
            hi = lane.length + (40.0 if k == len(lanes) - 1 else 0.0)
            ok = (lon >= lo) & (lon <= hi) & (np.abs(lat) < lat_best)
            ahead = np.where(ok, lon + offset, ahead)
            lat_best = np.where(ok, np.abs(lat), lat_best)
            offset += lane.length
        return ahead, lat_best

    # ------------------------------------------------------------------ prediction
    def _predict(self, v, times: np.ndarray) -> np.ndarray:
        """Positions of vehicle ``v`` at ``times`` at constant speed along its lanes and route."""
        speed = max(float(getattr(v, "speed", 0.0)), 0.0)
        pos = np.asarray(v.position, dtype=np.float64)
        if speed < 0.3 or not hasattr(v, "route"):
            return np.repeat(pos[None], len(times), axis=0)
        seq = self._route_lanes_of(v)
        lanes = [self.net.get_lane(li) for li in seq]
        s0, lat0 = lanes[0].local_coordinates(pos)
        out = np.empty((len(times), 2))
        for k, t in enumerate(times):
            s = s0 + speed * t
            for j, lane in enumerate(lanes):
                if s <= lane.length or j == len(lanes) - 1:
                    out[k] = lane.position(s, lat0 if j == 0 else 0.0)
                    break
                s -= lane.length
        return out

    def _route_lanes_of(self, v) -> list:
        cur = v.lane_index
        seq = [cur]
        route = list(v.route or [])
        k = next((i for i, r in enumerate(route) if r[:2] == cur[:2]), None)
        rest = route[k + 1:] if k is not None else []
        for r in rest[:3]:
            n_next = len(self.net.graph[r[0]][r[1]])
            nid = r[2] if r[2] is not None and r[2] < n_next else (cur[2] if cur[2] < n_next else 0)
            cur = (r[0], r[1], nid)
            seq.append(cur)
        if len(seq) == 1:  # no route: keep going straight on the same lane id
            nxt = self.net.graph.get(cur[1], {})
            if len(nxt) == 1:
                to, lanes = next(iter(nxt.items()))
                seq.append((cur[1], to, cur[2] if cur[2] < len(lanes) else 0))
        return seq

    # ------------------------------------------------------------------ decisions
    def _desired_speed(self, s_local: float, v: float) -> float:
        cruise = self.env.spec.cruise_speed
        best = cruise
        prev_pos, prev_h = self._path_point(s_local, 0.0)
        for d in range(4, 44, 4):
            _, h = self._path_point(s_local, float(d))
            dh = abs((h - prev_h + np.pi) % (2 * np.pi) - np.pi)
            prev_h = h
            kappa = dh / 4.0
            if kappa > 1e-3:
                v_curve = math.sqrt(A_LAT / kappa)
                best = min(best, math.sqrt(v_curve ** 2 + 2 * 2.0 * max(d - 4.0, 0.0)))
        return max(best, 2.0)

    def _curve_speed(self, s_local: float, length: float) -> float:
        """Lowest curvature-limited speed over the next ``length`` metres of the plan."""
        best = math.inf
        _, prev_h = self._path_point(s_local, 0.0)
        for d in np.arange(3.0, max(length, 3.0) + 3.0, 3.0):
            _, h = self._path_point(s_local, float(d))
            kappa = abs((h - prev_h + np.pi) % (2 * np.pi) - np.pi) / 3.0
            prev_h = h
            if kappa > 1e-3:
                best = min(best, math.sqrt(A_LAT / kappa))
        return best

    def _idm(self, v: float, v_des: float, gap: float, v_lead: float, s0: float = IDM_S0) -> float:
        s_star = s0 + max(0.0, v * IDM_T + v * (v - v_lead) / (2 * math.sqrt(IDM_A * IDM_B)))
        return IDM_A * (1 - (v / max(v_des, 0.1)) ** 4 - (s_star / max(gap, 0.1)) ** 2)

    def _others(self, radius: float = 90.0) -> list:
        ego = self.env.ego
        out = [v for v in self.env.road.vehicles if v is not ego
               and np.linalg.norm(v.position - ego.position) < radius]
        return out

    def _leader(self, s_local: float, others: list) -> tuple[float, float, Any]:
        """(gap, speed along path, object) of the nearest thing on the planned path ahead."""
        ego = self.env.ego
        objs = others + [o for o in self.env.road.objects if np.linalg.norm(o.position - ego.position) < 90]
        if not objs:
            return math.inf, 0.0, None
        pts = np.array([o.position for o in objs])
        ahead, lat = self._project(pts, s_local)
        best = (math.inf, 0.0, None)
        _, h_path = self._path_point(s_local, 0.0)
        for k, o in enumerate(objs):
            if not (lat[k] < PATH_HALF_WIDTH and 0.0 < ahead[k] < 80.0):
                continue
            gap = ahead[k] - EGO_LENGTH
            if gap < best[0]:
                _, h_there = self._path_point(s_local, float(ahead[k]))  # path direction where it is
                sp = float(getattr(o, "speed", 0.0)) * math.cos(getattr(o, "heading", 0.0) - h_there)
                best = (gap, sp, o)
        # anything right in front of the bumper along the current heading (lane changes, corner cutting)
        u = np.array([math.cos(ego.heading), math.sin(ego.heading)])
        n_ = np.array([-u[1], u[0]])
        rel = pts - ego.position
        fwd, side = rel @ u, rel @ n_
        reach = (0.3 if self.state.changing else 2.5) + EGO_LENGTH + 0.6 * max(float(ego.speed), 0.0)
        for k, o in enumerate(objs):
            if abs(side[k]) < 1.9 and EGO_LENGTH * 0.5 < fwd[k] < reach:
                gap = fwd[k] - EGO_LENGTH
                sp = float(getattr(o, "speed", 0.0)) * math.cos(getattr(o, "heading", 0.0) - ego.heading)
                if gap < best[0]:
                    best = (gap, sp, o)
        # vehicles about to cut in (roughly parallel, predicted into the path within 1.5 s)
        # and vehicles crossing into the path just ahead within 1 s (a late starter in a junction)
        for o in others:
            dh = abs((o.heading - h_path + np.pi) % (2 * np.pi) - np.pi)
            if o.speed < 0.5 or dh > np.radians(150) or float((o.position - ego.position) @ u) < 0.0:
                continue  # (a vehicle beside or behind us entering our lane must brake for us, not we for it)
            parallel = dh <= np.radians(60)
            if not parallel and self._in_zone:
                continue  # committed inside a junction: clear it rather than stop in the crossing traffic
            ts = (0.5, 1.0, 1.5) if parallel else (0.5, 1.0)
            fut = np.array([o.position + o.speed * t * np.array([math.cos(o.heading), math.sin(o.heading)])
                            for t in ts])
            a2, l2 = self._project(fut, s_local)
            for k in range(len(ts)):
                if l2[k] < PATH_HALF_WIDTH - 0.3 and 0.0 < a2[k] < (40.0 if parallel else 15.0):
                    cur_ahead, _ = self._project(np.asarray([o.position]), s_local)
                    gap = min(a2[k], float(cur_ahead[0]) if np.isfinite(cur_ahead[0]) else a2[k]) - EGO_LENGTH
                    if gap < best[0]:
                        best = (gap, o.speed * math.cos(dh), o)
                    break
        ring_lane = self._lane(self.state.plan_i) if self.kind == "roundabout" else None
        if isinstance(ring_lane, _circular_lane_class()):  # on the ring (None elsewhere)
            for o in others:
                crossing = self._ring_exit_crossing(o, ring_lane, s_local, u)
                if crossing is not None and crossing - EGO_LENGTH < best[0]:
                    dh = (o.heading - h_path + np.pi) % (2 * np.pi) - np.pi
                    best = (crossing - EGO_LENGTH, float(o.speed) * math.cos(dh), o)
        return best

    def _ring_exit_crossing(self, o, lane, s_local: float, u: np.ndarray) -> float | None:
        """How far ahead along the plan a car beside us in the other ring lane is, when it is about to cross our
        lane (``lane``, the ring lane we are on; an inner-lane car leaving by an exit we pass, or an outer-lane one
        turning in): None otherwise. Such a car steers across our lane without signalling it by its heading, so
        the cut-in prediction above sees it only once it is in front of our bumper (seed 407 of the unseen
        roundabout was such a crash)."""
        rel = np.asarray(o.position, dtype=np.float64) - self.env.ego.position
        if float(rel @ u) < -EGO_LENGTH / 2 or float(np.linalg.norm(rel)) > 30.0 or o.lane_index is None:
            return None
        if not isinstance(self.net.get_lane(o.lane_index), _circular_lane_class()):
            return None  # only cars on the ring: one waiting at an entry gives way to us
        _, lat_o = lane_coordinates(lane, np.asarray([o.position]))
        if abs(lat_o[0]) < PATH_HALF_WIDTH or abs(lat_o[0]) > 2.5 * PATH_HALF_WIDTH:
            return None  # in our path (the leader logic's) or not in the neighbouring lane
        for idx in [getattr(o, "target_lane_index", None)] + self._route_lanes_of(o)[1:2]:
            if idx is None or idx == o.lane_index:
                continue
            dl = self.net.get_lane(idx)
            s_d, _ = dl.local_coordinates(o.position)
            _, lat_p = lane_coordinates(lane, np.asarray([dl.position(max(s_d, 0.0) + 3.0, 0.0)]))
            if abs(lat_p[0]) < PATH_HALF_WIDTH or np.sign(lat_p[0]) != np.sign(lat_o[0]):
                ahead, _ = self._project(np.asarray([o.position]), s_local)
                return float(ahead[0]) if np.isfinite(ahead[0]) else None
        return None

    def _zone_conflict(self, zone: dict, s_route: float, s_local: float, v: float, others: list,
                       leader) -> tuple[bool, list]:
        """Would going now put the ego in the zone together with another vehicle? Also the watched vehicles."""
        times = np.arange(0.0, HORIZON_S + 1e-9, DT_PRED)
        v_cross = min(self._desired_speed(s_local, v), 9.0, self._curve_speed(s_local, zone["exit"] - s_route))
        if leader is not None and self._leader_gap < 25.0 and self._leader_speed > 1.0:
            v_cross = min(v_cross, max(self._leader_speed, 2.0))  # a slow leader keeps us in the zone longer
        sp = np.minimum(v + A_GO * times, max(v_cross, v))
        dist = np.concatenate([[0.0], np.cumsum((sp[1:] + sp[:-1]) / 2 * DT_PRED)])
        front = s_route + EGO_LENGTH / 2 + dist
        rear = s_route - EGO_LENGTH / 2 + dist
        in_zone = (front >= zone["enter"] - 1.0) & (rear <= zone["exit"])
        if not in_zone.any():
            return False, []
        ego_pts = np.array([self._path_point(s_local, float(d))[0] for d in dist[in_zone]])
        t_in = times[in_zone]
        watched = []
        conflict = False
        # things physically on our path ahead are the leader logic's business
        pts = np.array([o.position for o in others]) if others else np.zeros((0, 2))
        ahead, lat = self._project(pts, s_local) if len(pts) else (np.zeros(0), np.zeros(0))
        for k, o in enumerate(others):
            if o is leader or (lat[k] < PATH_HALF_WIDTH and ahead[k] > -EGO_LENGTH and ahead[k] < 1.0):
                continue
            if float(getattr(o, "speed", 0.0)) < 0.5:
                continue  # waiting vehicles (they give way to us); parked ones in the path are the leader's job
            fut = self._predict(o, times)
            d = np.linalg.norm(ego_pts[:, None, :] - fut[None, :, :], axis=-1)
            close = (np.abs(t_in[:, None] - times[None, :]) <= CONFLICT_SLACK) & (d < CONFLICT_RADIUS)
            near_zone = np.min(np.linalg.norm(fut - ego_pts.mean(axis=0), axis=1)) < 25.0
            if close.any():
                conflict = True
                watched.append((o, 3.0))
            elif near_zone:
                watched.append((o, 1.2))
        return conflict, watched

    def _lane_gaps(self, lane_index, s_ego_on: float, others: list) -> tuple[float, float, Any, float, float, Any]:
        """(front gap, front speed, front, rear gap, rear speed, rear) on a lane (edge-continuous straight lanes)."""
        lane = self.net.get_lane(lane_index)
        f = (math.inf, 0.0, None)
        r = (math.inf, 0.0, None)
        if not others:
            return (*f, *r)
        pts = np.array([o.position for o in others])
        lon, lat = lane_coordinates(lane, pts)
        for k, o in enumerate(others):
            if abs(lat[k]) > 2.6:
                continue
            d = lon[k] - s_ego_on
            if d >= 0 and d - EGO_LENGTH < f[0]:
                f = (d - EGO_LENGTH, float(o.speed), o)
            elif d < 0 and -d - EGO_LENGTH < r[0]:
                r = (-d - EGO_LENGTH, float(o.speed), o)
        return (*f, *r)

    def _beyond_busy(self, lane_index, others: list) -> bool:
        """Is someone alongside in the lane beyond the target lane (it might move into the same gap)?"""
        _from, _to, lid = lane_index
        if not 0 <= lid < len(self.net.graph[_from][_to]):
            return False
        lane = self.net.get_lane(lane_index)
        s_ego, _ = lane.local_coordinates(self.env.ego.position)
        if not others:
            return False
        lon, lat = lane_coordinates(lane, np.array([o.position for o in others]))
        toward = 1.0 if lid < self.state.plan[self.state.plan_i][2] else -1.0  # lateral direction to the target
        for k, o in enumerate(others):
            if abs(lat[k]) < 2.5 and abs(lon[k] - s_ego) < 12.0:
                v_lat = o.speed * math.sin(o.heading - lane.heading_at(lon[k]))
                if toward * v_lat > 0.1:
                    return True  # it is already moving over
        return False

    @staticmethod
    def _gap_ok(v: float, fg: float, fs: float, rg: float, rs: float) -> bool:
        front_ok = fg > max(6.0, 0.6 * v) + max(0.0, v - fs) * 1.5
        rear_ok = rg > 5.0 + max(0.0, rs - v) * 2.5 + 0.3 * rs
        return front_ok and rear_ok

    # ------------------------------------------------------------------ main
    def act(self) -> np.ndarray:
        """The next CARLA control ``(7,)``; :attr:`targets` holds what the decision attended to."""
        env, st = self.env, self.state
        ego = env.ego
        v = max(float(ego.speed), 0.0)
        st.cooldown = max(0.0, st.cooldown - 0.1)
        s_local = self._advance_plan()
        others = self._others()
        targets: list[Target] = []
        v_des = self._desired_speed(s_local, v)
        s_route, _ = env._route_projection(np.asarray(ego.position, dtype=np.float64))
        self._in_zone = any(st.committed[zi] and s_route < z["exit"] + EGO_LENGTH
                            for zi, z in enumerate(self.scene.zones))
        gap, v_lead, leader = self._leader(s_local, others)
        self._leader_gap, self._leader_speed = gap, v_lead
        # keep room to steer around stopped things (broken-down cars, a queue at a line)
        static = type(leader).__name__ in ("HazardVehicle", "Obstacle")
        if self.kind == "highway" and leader is not None and not static and abs(v_lead) < 0.5:
            static = True  # a car halted behind a broken-down one: keep room to steer around it as well
        s0 = 7.0 if leader is not None and abs(v_lead) < 0.5 and static else IDM_S0
        a = self._idm(v, v_des, gap, v_lead, s0=s0) if leader is not None else self._idm(v, v_des, math.inf, 0.0)
        if leader is not None and gap < 60:
            targets.append(Target(id(leader), np.array(leader.position), 3.0 if gap < 35 else 1.5,
                                  "hazard" if type(leader).__name__ == "HazardVehicle" else "leader"))

        if self._in_zone and gap > 8.0 and v < v_des - 0.5:
            a = max(a, 1.5)  # do not dawdle in the junction
        # ---- yield zones
        st.yielding = False
        for zi, zone in enumerate(self.scene.zones):
            if st.committed[zi]:
                continue
            d_line = zone["enter"] - s_route - EGO_LENGTH / 2
            if d_line > 45.0:
                continue
            conflict, watched = self._zone_conflict(zone, s_route, s_local, v, others, leader)
            # hysteresis: after a conflict, go only once it has been clear for 0.3 s
            st.clear_steps = 0 if conflict else st.clear_steps + 1
            blocked = conflict or (st.was_yielding and st.clear_steps < 3)
            if zone.get("stop") and not st.stopped[zi]:
                if v < 0.2 and d_line < 2.0:
                    st.stopped[zi] = True  # halted at the stop line
                else:
                    blocked = True
            for o, w in watched:
                targets.append(Target(id(o), np.array(o.position), w, "crossing"))
            stop_line_pos, _ = self._path_point(s_local, d_line + EGO_LENGTH / 2)
            targets.append(Target(("line", zi), stop_line_pos, 1.0, "stop_line"))
            can_stop = v ** 2 / (2 * 4.5) < d_line + 0.5
            if d_line < -0.5:
                if blocked and d_line > -3.0 and v < 3.0:
                    st.yielding = True  # crept over the line and traffic comes: hold here
                    a = min(a, -A_BRAKE)
                else:
                    st.committed[zi] = True
                continue
            if blocked and can_stop:
                st.yielding = True
                a = min(a, self._idm(v, v_des, max(d_line, 0.05), 0.0, s0=0.5))
            elif not can_stop and d_line < 3.0:
                st.committed[zi] = True
        st.was_yielding = st.yielding

        # ---- lane changes
        if self.kind == "merge":
            a = self._merge_logic(s_local, v, v_des, a, others, targets)
        elif self.kind == "highway":
            self._highway_logic(s_local, v, v_des, gap, v_lead, leader, others, targets)

        # hazards in view
        for o in others:
            if getattr(o, "speed", 1.0) < 0.2 and type(o).__name__ == "HazardVehicle":
                if np.linalg.norm(o.position - ego.position) < 70:
                    targets.append(Target(id(o), np.array(o.position), 2.0, "hazard"))

        # ---- lateral: pure pursuit
        s_local = self._advance_plan()
        ld = float(np.clip(3.0 + 0.7 * v, 5.0, 20.0))
        if st.changing:
            ld = max(ld, 1.3 * v, 9.0)
        target_pt, _ = self._path_point(s_local, ld)
        vec = target_pt - ego.position
        alpha = math.atan2(vec[1], vec[0]) - ego.heading
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        dist = max(float(np.linalg.norm(vec)), 1.0)
        kappa = 2 * math.sin(alpha) / dist
        beta = math.asin(float(np.clip(kappa * EGO_LENGTH / 2, -0.95, 0.95)))
        delta = math.atan(2 * math.tan(beta))
        steer = float(np.clip(delta / STEER_MAX, -1.0, 1.0))
        if st.changing:
            lane = self._lane(st.plan_i)
            _, lat = lane.local_coordinates(ego.position)
            if abs(lat) < 0.6:
                st.changing = False
        look_pt, _ = self._path_point(s_local, max(12.0, 1.6 * v))
        targets.append(Target("lane_ahead", look_pt, 1.4, "lane"))
        far_pt, _ = self._path_point(s_local, max(30.0, 2.5 * v))
        targets.append(Target("lane_far", far_pt, 0.6, "lane"))
        # background: other traffic in view
        for o in others:
            if np.linalg.norm(o.position - ego.position) < 60 and all(t.key != id(o) for t in targets):
                targets.append(Target(id(o), np.array(o.position), 0.35, "traffic"))
        self.targets = targets
        self.debug = {"v_des": v_des, "gap": gap, "a": a, "yielding": st.yielding, "plan": st.plan[st.plan_i]}
        return self._encode(a, steer, v)

    def _encode(self, a: float, steer: float, v: float) -> np.ndarray:
        st = self.state
        a = float(np.clip(a, -A_BRAKE - 1.0, A_THROTTLE))
        a_coast = -K_DRAG * v
        throttle = brake = 0.0
        # the brake label's expectation given the state: what an MSE fit of the demonstrations converges to
        self.expected_brake = 0.0
        if a >= a_coast:
            throttle = float(np.clip((a - a_coast) / A_THROTTLE, 0.0, 1.0))
            st.brake_acc = 0.0
        elif v < 0.3:
            brake = self.expected_brake = 1.0  # hold still
            st.brake_acc = 0.0
        else:
            need = (a_coast - a) / A_BRAKE
            if self.brake_encoding == "hysteresis":
                # st.brake_acc holds 1 while a braking phase lasts
                braking = need > (BRAKE_OFF_NEED if st.brake_acc >= 1.0 else BRAKE_ON_NEED)
                st.brake_acc = 1.0 if braking else 0.0
                brake = self.expected_brake = float(braking)
            elif need > 0.6:
                brake = self.expected_brake = 1.0
                st.brake_acc = 0.0
            else:
                self.expected_brake = need
                st.brake_acc += need
                if st.brake_acc >= 0.5:
                    brake = 1.0
                    st.brake_acc -= 1.0
        return np.array([throttle, steer, brake, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)

    # ------------------------------------------------------------------ scenario logic
    def _merge_logic(self, s_local, v, v_des, a, others, targets) -> float:
        st = self.state
        info = self.scene.info
        if st.merged:
            if st.changing:  # abort if someone moves into the same gap from the far side
                tid = info["target_lane_id"]
                lane_t = self.net.get_lane(("b", "c", tid))
                s_e, lat_e = lane_t.local_coordinates(self.env.ego.position)
                if abs(lat_e) > 1.5 and others:
                    lon, lat = lane_coordinates(lane_t, np.array([o.position for o in others]))
                    if np.any((np.abs(lat) < 2.6) & (np.abs(lon - s_e) < 8.0)):
                        st.plan, st.plan_i = [info["ramp_lane"]], 0
                        st.merged = False
                        st.changing = False
            return a
        ramp = info["ramp_lane"]
        tid = info["target_lane_id"]
        cur = st.plan[st.plan_i]
        on_ramp_lane = cur == ramp
        lane_b = self.net.get_lane(("b", "c", tid))
        s_on, _ = lane_b.local_coordinates(self.env.ego.position)
        fg, fs, fo, rg, rs, ro = self._lane_gaps(("b", "c", tid), s_on, others)
        near_merge = on_ramp_lane or (cur[:2] == ("k", "b") and s_local > self.net.get_lane(cur).length - 25)
        if near_merge:
            for o, w in ((fo, 2.5), (ro, 2.5)):
                if o is not None:
                    targets.append(Target(id(o), np.array(o.position), w, "gap"))
        if on_ramp_lane and self._gap_ok(v, fg, fs, rg, rs) and not self._beyond_busy(("b", "c", tid - 1), others):
            st.plan = [("b", "c", tid), ("c", "d", tid)]
            st.plan_i = 0
            st.changing = True
            st.merged = True
            return a
        if near_merge:
            # adapt the speed to slot in: behind a car alongside, ahead of a slow one behind
            if fo is not None and fg < 10.0:
                a = min(a, self._idm(v, v_des, fg + EGO_LENGTH - 8.0, fs))
            elif ro is not None and rg < 8.0 and fg > 20.0 and self._leader_gap > 25.0:
                a = max(a, 1.5)
        return a

    def _highway_logic(self, s_local, v, v_des, gap, v_lead, leader, others, targets) -> None:
        st = self.state
        if st.changing or st.cooldown > 0 or leader is None:
            return
        slow = gap < 55.0 and (v_lead < v_des - 2.5 or v_lead < 0.5)
        if not slow:
            return
        cur = st.plan[st.plan_i]
        lanes = self.scene.info["lanes"]
        best = None
        for nid in (cur[2] - 1, cur[2] + 1):
            if not 0 <= nid < lanes:
                continue
            li = (cur[0], cur[1], nid)
            lane = self.net.get_lane(li)
            s_on, _ = lane.local_coordinates(self.env.ego.position)
            fg, fs, fo, rg, rs, ro = self._lane_gaps(li, s_on, others)
            for o in (fo, ro):
                if o is not None:
                    targets.append(Target(id(o), np.array(o.position), 1.5, "gap"))
            better = fg > gap + 15.0 or (fs > v_lead + 1.5 and fg > 15.0)
            beyond = (cur[0], cur[1], nid + (nid - cur[2]))
            if better and self._gap_ok(v, fg, fs, rg, rs) and not self._beyond_busy(beyond, others):
                score = min(fs if fo is not None else 40.0, 40.0) + min(fg, 100.0) / 10.0 + (0.5 if nid < cur[2] else 0)
                if best is None or score > best[0]:
                    best = (score, li)
        if best is not None:
            st.plan = [best[1]]
            st.plan_i = 0
            st.changing = True
            st.cooldown = 3.0


def run_expert(env: EmbeddedDrivingEnv, seed: int, *, record: bool = False, gaze=None) -> dict[str, Any]:
    """Drive one route with the expert; with ``record`` also return frames (RGB), controls, gaze and targets."""
    env.reset(seed)
    expert = ExpertDriver(env)
    frames, controls, gaze_rows = [], [], []
    while not env.done:
        control = expert.act()
        if record:
            frames.append(env.last_rgb.copy())
            controls.append(control)
            if gaze is not None:
                gaze_rows.append(gaze.step(expert.targets, env.renderer))
        env.step(control)
    out: dict[str, Any] = {"route_run": env.route_run(), "steps": env.steps}
    if record:
        out.update(frames=np.stack(frames), controls=np.stack(controls), gaze=gaze_rows,
                   stats=env.stats_json())
    return out

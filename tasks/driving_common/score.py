"""The CARLA Leaderboard 2.0 driving score, recomputed from route completion and infractions.

This reproduces the arithmetic of Leaderboard 2.0's ``statistics_manager`` (as shipped in the official
GABRIL-CARLA repository) without importing CARLA:

* per route: ``DS = max(RC * IP, 0)`` where ``RC`` is the route completion in percent (0-100) and the
  infraction penalty ``IP`` starts at 1.0;
* each fixed-penalty event multiplies ``IP`` by its factor (:data:`FIXED_PENALTIES`);
* percentage events (:data:`PERCENTAGE_PENALTIES`) multiply ``IP`` by
  ``1 - (1 - value) * (1 - pct/100)`` ("decreases": min speed, value 0.7, i.e. ``1 - 0.3*(1 - pct/100)``) or
  ``1 - (1 - value) * pct/100`` ("increases": outside route lanes, value 0, i.e. ``1 - pct/100``);
* ``route_dev``, ``vehicle_blocked`` and ``route_timeout`` end the route but carry no factor.

Scoring rules (:data:`SCORINGS`):

* ``"official"`` (the default): as the official GABRIL-CARLA runner scores, its Leaderboard 2.0
  ``statistics_manager`` applying the min-speed penalty. Its ``MinimumSpeedRouteTest`` records a min-speed
  event only for a checkpoint below its success value of 100 %, so an event at or above 100 % (which
  Bench2Drive's criterion also records) carries no factor here;
* ``"bench2drive"``: Bench2Drive's copy of the statistics manager, which marks the min-speed penalty
  ``'unused'`` (``min_speed_penalty=False``).

Pure Python: no numpy, no CARLA.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

#: Fixed-penalty infractions (Leaderboard 2.0 record key -> multiplicative factor per event).
FIXED_PENALTIES: dict[str, float] = {
    "collisions_pedestrian": 0.5,
    "collisions_vehicle": 0.6,
    "collisions_layout": 0.65,
    "red_light": 0.7,
    "stop_infraction": 0.8,
    "scenario_timeouts": 0.7,
    "yield_emergency_vehicle_infractions": 0.7,
}

#: Percentage infractions: key -> (value, kind). "decreases": the ideal percentage is 100;
#: "increases": the ideal percentage is 0.
PERCENTAGE_PENALTIES: dict[str, tuple[float, str]] = {
    "outside_route_lanes": (0.0, "increases"),
    "min_speed_infractions": (0.7, "decreases"),
}

#: Scoring rules: the official runner's (min-speed penalty applied; the default) and Bench2Drive's (dropped).
SCORINGS: tuple[str, ...] = ("official", "bench2drive")
DEFAULT_SCORING = "official"

#: The official MinimumSpeedRouteTest's success value: checkpoints at or above it record no event.
MIN_SPEED_SUCCESS_PCT = 100.0


def min_speed_penalty_for(scoring: str) -> bool:
    """Whether ``scoring`` (one of :data:`SCORINGS`) applies the min-speed penalty; ValueError otherwise."""
    if scoring not in SCORINGS:
        raise ValueError(f"unknown driving scoring {scoring!r}; choose one of {', '.join(SCORINGS)}")
    return scoring == "official"


#: Infractions that stop the route (and set its status) but multiply nothing.
NO_PENALTY_KEYS: tuple[str, ...] = ("route_dev", "vehicle_blocked", "route_timeout")

#: Every key of a Leaderboard 2.0 route record's ``infractions`` dict, in the record's order.
INFRACTION_KEYS: tuple[str, ...] = (
    "collisions_layout",
    "collisions_pedestrian",
    "collisions_vehicle",
    "red_light",
    "stop_infraction",
    "outside_route_lanes",
    "min_speed_infractions",
    "yield_emergency_vehicle_infractions",
    "scenario_timeouts",
    "route_dev",
    "vehicle_blocked",
    "route_timeout",
)

# Event messages written by ScenarioRunner's criteria (Leaderboard 2.0 / Bench2Drive):
#   "Agent went outside its route lanes for about 12.3 meters (7.45% of the completed route)"
#   "Average speed is 45.3% of the surrounding traffic's one"
# (an older ScenarioRunner wrote "Average agent speed is 45.3 of the surrounding traffic's one").
_NUM = r"([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)"
OUTSIDE_LANES_RE = re.compile(r"outside its route lanes for about\s+" + _NUM + r"\s+meters\s*\(\s*" + _NUM + r"\s*%")
MIN_SPEED_RE = re.compile(r"Average (?:agent )?speed is\s+" + _NUM + r"\s*%?")


def parse_outside_lanes_message(message: str) -> tuple[float, float]:
    """``(meters, percentage)`` from an outside-route-lanes event message; ValueError if it does not match."""
    m = OUTSIDE_LANES_RE.search(message)
    if m is None:
        raise ValueError(f"not an outside-route-lanes message: {message!r}")
    return float(m.group(1)), float(m.group(2))


def parse_min_speed_message(message: str) -> float:
    """The percentage of a min-speed event message; ValueError if it does not match."""
    m = MIN_SPEED_RE.search(message)
    if m is None:
        raise ValueError(f"not a min-speed message: {message!r}")
    return float(m.group(1))


def _percentages(key: str, value: Any) -> list[float]:
    """The event percentages of a percentage infraction (numbers, or event message strings)."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        if int(value) == 0:
            return []
        raise ValueError(
            f"infraction {key!r} is a percentage infraction: give the list of event percentages "
            f"(or event messages), not a count ({value!r})"
        )
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise ValueError(f"infraction {key!r}: expected a list of percentages, got {value!r}")
    out: list[float] = []
    for item in value:
        if isinstance(item, str):
            pct = parse_outside_lanes_message(item)[1] if key == "outside_route_lanes" else parse_min_speed_message(item)
        elif isinstance(item, numbers.Real) and not isinstance(item, bool):
            pct = float(item)
        else:
            raise ValueError(f"infraction {key!r}: event {item!r} is neither a percentage nor an event message")
        if not math.isfinite(pct):
            raise ValueError(f"infraction {key!r}: percentage {pct!r} is not finite")
        out.append(pct)
    return out


def infraction_count(key: str, value: Any) -> int:
    """Number of events of one infraction entry: an int count, or the length of a list of events."""
    if isinstance(value, bool):
        raise ValueError(f"infraction {key!r}: expected a count or a list of events, got {value!r}")
    if isinstance(value, numbers.Integral):
        if int(value) < 0:
            raise ValueError(f"infraction {key!r}: negative count {value!r}")
        return int(value)
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise ValueError(f"infraction {key!r}: expected a count or a list of events, got {value!r}")
    return len(list(value))


def _check_key(key: str) -> None:
    if key not in INFRACTION_KEYS:
        raise ValueError(
            f"unknown infraction key {key!r}; valid Leaderboard 2.0 keys are: {', '.join(INFRACTION_KEYS)}"
        )


def infraction_penalty(
    infractions: Mapping[str, int | Sequence[float] | Sequence[str]], *, min_speed_penalty: bool = True
) -> float:
    """The Leaderboard 2.0 infraction penalty (IP) of one route.

    ``infractions`` maps Leaderboard 2.0 record keys (:data:`INFRACTION_KEYS`) to an event count (int) or
    a list of events. Fixed-penalty keys accept either; the two percentage keys need the per-event
    percentages (floats, 0-100) or the event message strings they are parsed from. Missing keys mean no
    events. ``min_speed_penalty=False`` ignores min-speed events, as Bench2Drive's statistics manager does;
    with it on, a min-speed event at or above :data:`MIN_SPEED_SUCCESS_PCT` carries no factor (the official
    criterion would not have recorded it). Unknown keys raise ValueError.
    """
    penalty = 1.0
    for key, value in infractions.items():
        _check_key(key)
        if key in FIXED_PENALTIES:
            penalty *= FIXED_PENALTIES[key] ** infraction_count(key, value)
        elif key in PERCENTAGE_PENALTIES:
            pcts = _percentages(key, value)
            if key == "min_speed_infractions" and not min_speed_penalty:
                continue
            factor_value, kind = PERCENTAGE_PENALTIES[key]
            for pct in pcts:
                if key == "min_speed_infractions" and pct >= MIN_SPEED_SUCCESS_PCT:
                    continue  # a passed checkpoint: no event in the official criterion
                if kind == "decreases":
                    penalty *= 1.0 - (1.0 - factor_value) * (1.0 - pct / 100.0)
                else:
                    penalty *= 1.0 - (1.0 - factor_value) * pct / 100.0
        else:  # route_dev, vehicle_blocked, route_timeout: validated, no factor
            infraction_count(key, value)
    return penalty


def driving_score(
    route_completion: float,
    infractions: Mapping[str, int | Sequence[float] | Sequence[str]],
    *,
    min_speed_penalty: bool = True,
) -> float:
    """Leaderboard 2.0 driving score of one route: ``max(route_completion * IP, 0)``.

    ``route_completion`` is in percent (0-100), as in the record's ``score_route``; the result is on the
    same 0-100 scale. See :func:`infraction_penalty` for ``infractions``.
    """
    rc = float(route_completion)
    if not math.isfinite(rc):
        raise ValueError(f"route completion must be a finite number, got {route_completion!r}")
    return max(rc * infraction_penalty(infractions, min_speed_penalty=min_speed_penalty), 0.0)


@dataclass
class RouteRun:
    """One evaluated route run (one route, one repetition, one seed).

    ``infractions`` uses Leaderboard 2.0 keys: counts or event lists for fixed-penalty and no-penalty
    keys, lists of percentages for ``outside_route_lanes`` and ``min_speed_infractions``.
    ``reported_*`` hold what the leaderboard wrote (``score_composed``, ``score_penalty``); ``score_check``
    says whether :attr:`driving_score` reproduces it (``"ok"``, ``"ok-bench2drive"`` when it matches only
    with the min-speed penalty off, ``"mismatch"``, or ``"unchecked"``).
    """

    route_id: str
    seed: int | None
    route_completion: float
    infractions: dict[str, Any] = field(default_factory=dict)
    route_length_m: float = 0.0
    status: str = ""
    duration_game_s: float = 0.0
    duration_system_s: float = 0.0
    repetition: int = 0
    min_speed_penalty: bool = True
    reported_driving_score: float | None = None
    reported_infraction_penalty: float | None = None
    score_check: str = "unchecked"
    score_check_detail: str = ""
    outside_lanes_m: float | None = None  # metres driven outside the route lanes, when the message gives it
    infraction_messages: dict[str, list[str]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def infraction_penalty(self) -> float:
        return infraction_penalty(self.infractions, min_speed_penalty=self.min_speed_penalty)

    @property
    def driving_score(self) -> float:
        return driving_score(self.route_completion, self.infractions, min_speed_penalty=self.min_speed_penalty)

    @property
    def scoring(self) -> str:
        """The scoring rule this run's :attr:`driving_score` follows (one of :data:`SCORINGS`)."""
        return "official" if self.min_speed_penalty else "bench2drive"

    @property
    def km_driven(self) -> float:
        """Route length (km) times the completed fraction, as the leaderboard's per-km statistics use it."""
        return self.route_length_m / 1000.0 * self.route_completion / 100.0

    @property
    def agent_crashed(self) -> bool:
        return "Agent crashed" in self.status

    def infraction_counts(self) -> dict[str, int]:
        """Events per Leaderboard 2.0 key (all keys present, zeros included)."""
        counts = {key: 0 for key in INFRACTION_KEYS}
        for key, value in self.infractions.items():
            _check_key(key)
            counts[key] = len(_percentages(key, value)) if key in PERCENTAGE_PENALTIES else infraction_count(key, value)
        return counts

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["driving_score"] = self.driving_score
        d["infraction_penalty"] = self.infraction_penalty
        return d

    def to_episode_result(self, episode: int, *, fps: float = 20.0):
        """This run as a :class:`gabril_bench.task.EpisodeResult` (score = driving score, length = ticks)."""
        from gabril_bench.task import EpisodeResult

        return EpisodeResult(
            episode=episode,
            eval_seed=-1 if self.seed is None else int(self.seed),
            score=self.driving_score,
            length=int(round(self.duration_game_s * fps)),
            extra={
                "route_id": self.route_id,
                "route_completion": self.route_completion,
                "infraction_penalty": self.infraction_penalty,
                "infractions": self.infraction_counts(),
                "status": self.status,
                "route_length_m": self.route_length_m,
                "score_check": self.score_check,
                "scoring": self.scoring,
            },
        )


def _mean_std(values: Sequence[float]) -> dict[str, float]:
    n = len(values)
    mean = sum(values) / n
    # Sample std (ddof=1); with a single run the leaderboard writes 0, and so do we.
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "std": std}


def aggregate_route_runs(runs: Sequence[RouteRun]) -> dict[str, Any]:
    """Aggregate route runs like the leaderboard's global record.

    Returns ``n_runs``; ``driving_score``, ``route_completion`` and ``infraction_penalty`` as
    ``{"mean", "std"}`` (std is the sample std, ddof=1; 0.0 for a single run, as the leaderboard writes);
    ``km_driven`` = sum of ``route_length_m/1000 * RC/100`` (floored at 0.001 km for the per-km division,
    as the leaderboard does); ``infraction_counts`` (per key and ``"total"``); ``infractions_per_km``
    (events per km driven, per key and ``"total"``, every key counted by events, including
    ``outside_route_lanes``); ``outside_route_lanes_km`` (what the leaderboard reports for that key: km
    driven outside the lanes, summed from the event messages; None when no run carries the metres);
    ``total_length_m`` and ``status_counts``.
    """
    if not runs:
        raise ValueError("aggregate_route_runs needs at least one route run")
    ds = [r.driving_score for r in runs]
    rc = [float(r.route_completion) for r in runs]
    ip = [r.infraction_penalty for r in runs]
    km = sum(r.km_driven for r in runs)
    km_div = max(km, 0.001)
    counts = {key: 0 for key in INFRACTION_KEYS}
    for r in runs:
        for key, n in r.infraction_counts().items():
            counts[key] += n
    total = sum(counts.values())
    per_km = {key: n / km_div for key, n in counts.items()}
    per_km["total"] = total / km_div
    meters = [r.outside_lanes_m for r in runs if r.outside_lanes_m is not None]
    status_counts: dict[str, int] = {}
    for r in runs:
        status_counts[r.status] = status_counts.get(r.status, 0) + 1
    return {
        "n_runs": len(runs),
        "driving_score": _mean_std(ds),
        "route_completion": _mean_std(rc),
        "infraction_penalty": _mean_std(ip),
        "km_driven": km,
        "total_length_m": sum(r.route_length_m for r in runs),
        "infraction_counts": {**counts, "total": total},
        "infractions_per_km": per_km,
        "outside_route_lanes_km": (sum(meters) / 1000.0) if meters else None,
        "status_counts": status_counts,
    }

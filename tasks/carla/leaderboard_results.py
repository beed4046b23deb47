"""Read the results JSON that the Leaderboard 2.0 / Bench2Drive evaluator writes (``--checkpoint``).

Layout (``statistics_manager.Results.to_json``)::

    {"_checkpoint": {"global_record": {...}, "progress": [i, n],
                     "records": [{"route_id": "RouteScenario_24759_rep0", "index": 0, "status": "...",
                                  "num_infractions": 1, "infractions": {"collisions_vehicle": ["..."], ...},
                                  "scores": {"score_route": ..., "score_penalty": ..., "score_composed": ...},
                                  "meta": {"route_length": ..., "duration_game": ..., "duration_system": ...},
                                  ...}, ...]},
     "entry_status": "Finished", "eligible": true, "sensors": [...], "values": [...], "labels": [...]}

Each record becomes a :class:`~gabril_bench_tasks.driving_common.score.RouteRun`. Infractions are lists of event
messages; the percentages of ``outside_route_lanes`` and ``min_speed_infractions`` are parsed from them.
The driving score is recomputed with :func:`~gabril_bench_tasks.driving_common.score.driving_score` and compared
with ``score_composed``: a difference is flagged in ``RouteRun.score_check`` (and warned about), never
raised. A match only with the min-speed penalty off (a file written by Bench2Drive's statistics manager) is
accepted as ``"ok-bench2drive"``. Either way the run is then **scored by ``scoring``**, not by the rule the
file used: ``"official"`` (the default: the official GABRIL-CARLA runner's statistics manager, min-speed
penalty applied) or ``"bench2drive"`` (min-speed penalty dropped). ``RouteRun.scoring`` records which.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gabril_bench_tasks.driving_common.score import (
    DEFAULT_SCORING,
    INFRACTION_KEYS,
    RouteRun,
    driving_score,
    infraction_penalty,
    min_speed_penalty_for,
    parse_min_speed_message,
    parse_outside_lanes_message,
)

from gabril_bench.errors import DataFormatError

_ROUTE_ID_RE = re.compile(r"^RouteScenario_(?P<id>.+?)(?:_rep(?P<rep>\d+))?$")

#: Absolute tolerances of the recomputation check. The outside-lanes percentage in the event message is
#: rounded to 2 decimals while the leaderboard penalised the unrounded value, hence not exact.
DS_TOLERANCE = 0.01  # driving-score points (0-100 scale)
IP_TOLERANCE = 2e-4


@dataclass
class LeaderboardResults:
    """A parsed results file."""

    runs: list[RouteRun]
    global_record: dict[str, Any] = field(default_factory=dict)
    entry_status: str | None = None
    eligible: bool | None = None
    progress: list[int] = field(default_factory=list)
    sensors: list[str] = field(default_factory=list)
    path: Path | None = None

    @property
    def mismatches(self) -> list[RouteRun]:
        return [r for r in self.runs if r.score_check == "mismatch"]


def parse_route_name(name: Any) -> tuple[str, int]:
    """``"RouteScenario_24759_rep0"`` -> ``("24759", 0)``; other names are kept whole (repetition 0)."""
    text = str(name)
    m = _ROUTE_ID_RE.match(text)
    if m is None:
        return text, 0
    return m.group("id"), int(m.group("rep") or 0)


def _number(value: Any, what: str, default: float | None = None) -> float | None:
    if value is None:
        return default
    if isinstance(value, bool):
        raise DataFormatError(f"{what} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise DataFormatError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise DataFormatError(f"{what} is not finite: {value!r}")
    return number


def _messages(key: str, value: Any, where: str) -> list[str] | int:
    if isinstance(value, list):
        return [str(v) for v in value]
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value  # a count (some tools write counts instead of messages)
    raise DataFormatError(f"{where}: infractions[{key!r}] must be a list of event messages, got {value!r}")


def _check_score(run: RouteRun, composed: float | None, penalty: float | None, scoring: str) -> None:
    """Say in ``run.score_check`` which rule reproduces the file's scores; then score ``run`` by ``scoring``."""
    run.min_speed_penalty = min_speed_penalty_for(scoring)
    if composed is None and penalty is None:
        run.score_check, run.score_check_detail = "unchecked", "the record has no scores"
        return

    def agrees(min_speed: bool) -> tuple[bool, float, float]:
        ip = infraction_penalty(run.infractions, min_speed_penalty=min_speed)
        ds = driving_score(run.route_completion, run.infractions, min_speed_penalty=min_speed)
        ok = (composed is None or abs(ds - composed) <= DS_TOLERANCE) and (
            penalty is None or abs(ip - penalty) <= IP_TOLERANCE
        )
        return ok, ds, ip

    ok, ds, ip = agrees(True)
    if ok:
        run.score_check = "ok"
        return
    has_min_speed = bool(run.infractions.get("min_speed_infractions"))
    if has_min_speed:
        ok_b2d, _, _ = agrees(False)
        if ok_b2d:
            run.score_check = "ok-bench2drive"
            run.score_check_detail = ("matches with the min-speed penalty unused (Bench2Drive statistics manager); "
                                      f"scored by the {scoring!r} rule")
            return
    run.score_check = "mismatch"
    run.score_check_detail = (
        f"recomputed DS {ds:.6f} / IP {ip:.6f} (Leaderboard 2.0 rules) but the file says "
        f"score_composed={composed} / score_penalty={penalty}"
    )
    warnings.warn(f"route {run.route_id} (rep {run.repetition}): {run.score_check_detail}", RuntimeWarning,
                  stacklevel=3)


def parse_route_record(record: Mapping[str, Any], *, seed: int | None = None,
                       scoring: str = DEFAULT_SCORING) -> RouteRun:
    """One ``_checkpoint.records[]`` entry -> :class:`RouteRun` (score checked, then scored by ``scoring``)."""
    min_speed_penalty_for(scoring)  # fail on an unknown rule before reading anything
    if not isinstance(record, Mapping):
        raise DataFormatError(f"a route record must be a JSON object, got {type(record).__name__}")
    route_name = record.get("route_id")
    if route_name is None:
        raise DataFormatError(f"route record without 'route_id': {sorted(record)}")
    route_id, repetition = parse_route_name(route_name)
    where = f"route record {route_name!r}"
    scores = record.get("scores") or {}
    meta = record.get("meta") or {}
    if not isinstance(scores, Mapping) or not isinstance(meta, Mapping):
        raise DataFormatError(f"{where}: 'scores' and 'meta' must be JSON objects")
    rc = _number(scores.get("score_route"), f"{where}: scores.score_route", 0.0)
    assert rc is not None

    raw_infractions = record.get("infractions") or {}
    if not isinstance(raw_infractions, Mapping):
        raise DataFormatError(f"{where}: 'infractions' must be a JSON object")
    infractions: dict[str, Any] = {}
    messages: dict[str, list[str]] = {}
    unknown: dict[str, Any] = {}
    outside_m: float | None = None
    for key, value in raw_infractions.items():
        if key not in INFRACTION_KEYS:
            unknown[key] = value
            continue
        events = _messages(key, value, where)
        if isinstance(events, int):
            if events and key in ("outside_route_lanes", "min_speed_infractions"):
                raise DataFormatError(f"{where}: {key!r} needs event messages (their percentages), got a count")
            infractions[key] = events
            continue
        messages[key] = events
        try:
            if key == "outside_route_lanes":
                parsed = [parse_outside_lanes_message(m) for m in events]
                infractions[key] = [pct for _, pct in parsed]
                if parsed:
                    outside_m = (outside_m or 0.0) + sum(m for m, _ in parsed)
            elif key == "min_speed_infractions":
                infractions[key] = [parse_min_speed_message(m) for m in events]
            else:
                infractions[key] = list(events)
        except ValueError as exc:
            raise DataFormatError(f"{where}: cannot read the percentage of a {key!r} event: {exc}") from None
    if unknown:
        warnings.warn(f"{where}: infraction keys not in Leaderboard 2.0 ignored: {sorted(unknown)}",
                      RuntimeWarning, stacklevel=2)

    known_fields = {"route_id", "status", "infractions", "scores", "meta"}
    extra = {k: v for k, v in record.items() if k not in known_fields}
    if unknown:
        extra["unknown_infractions"] = unknown
    run = RouteRun(
        route_id=route_id,
        seed=seed,
        route_completion=rc,
        infractions=infractions,
        route_length_m=_number(meta.get("route_length"), f"{where}: meta.route_length", 0.0) or 0.0,
        status=str(record.get("status", "")),
        duration_game_s=_number(meta.get("duration_game"), f"{where}: meta.duration_game", 0.0) or 0.0,
        duration_system_s=_number(meta.get("duration_system"), f"{where}: meta.duration_system", 0.0) or 0.0,
        repetition=repetition,
        reported_driving_score=_number(scores.get("score_composed"), f"{where}: scores.score_composed"),
        reported_infraction_penalty=_number(scores.get("score_penalty"), f"{where}: scores.score_penalty"),
        outside_lanes_m=outside_m,
        infraction_messages=messages,
        extra=extra,
    )
    _check_score(run, run.reported_driving_score, run.reported_infraction_penalty, scoring)
    return run


def read_results_json(path: str | Path) -> dict[str, Any]:
    """Load a results file; DataFormatError if it is missing, empty or not a results object."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DataFormatError(f"cannot read the leaderboard results {path}: {exc}") from None
    if not text.strip():
        raise DataFormatError(
            f"the leaderboard results {path} are empty: the evaluator stopped before writing any statistics "
            f"(see its log next to the file)"
        )
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"the leaderboard results {path} are not valid JSON: {exc}") from None
    if not isinstance(data, dict) or "_checkpoint" not in data:
        raise DataFormatError(f"{path} is not a Leaderboard 2.0 results file (no '_checkpoint' object)")
    return data


def parse_results(source: str | Path | Mapping[str, Any], *, seed: int | None = None,
                  scoring: str = DEFAULT_SCORING) -> LeaderboardResults:
    """Parse a results file (path) or its loaded JSON into :class:`LeaderboardResults`.

    ``seed`` is attached to every run (the file itself does not record the traffic-manager seed);
    ``scoring`` ("official" or "bench2drive") is the rule every run is scored by.
    """
    path: Path | None = None
    if isinstance(source, Mapping):
        data = source
    else:
        path = Path(source)
        data = read_results_json(path)
    checkpoint = data.get("_checkpoint")
    if not isinstance(checkpoint, Mapping):
        raise DataFormatError("results: '_checkpoint' must be a JSON object")
    records = checkpoint.get("records") or []
    if not isinstance(records, list):
        raise DataFormatError("results: '_checkpoint.records' must be a list")
    runs = [parse_route_record(r, seed=seed, scoring=scoring) for r in records]
    global_record = checkpoint.get("global_record") or {}
    return LeaderboardResults(
        runs=runs,
        global_record=dict(global_record) if isinstance(global_record, Mapping) else {},
        entry_status=data.get("entry_status"),
        eligible=data.get("eligible"),
        progress=list(checkpoint.get("progress") or []),
        sensors=list(data.get("sensors") or []),
        path=path,
    )

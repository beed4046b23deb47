"""The gaze-regulariser settings a report states in its header: GABRIL's target and lambda per method.

The official code's defaults differ from the paper's description (Atari GABRIL regularises towards a
pretrained predictor's masks, "Teacher", where the paper describes the human masks; CARLA uses lambda 10
where the paper states 1e-4), so a table of GABRIL numbers is only readable with these settings beside it.
"""

from __future__ import annotations

import json
from typing import Any

#: How each target reads in a header.
TARGETS = {"teacher": "teacher (the gaze predictor's masks on every frame)", "reg": "reg (human gaze masks)"}


def _params(value: Any) -> dict[str, Any]:
    if isinstance(value, dict):
        return value
    try:
        out = json.loads(value) if value else {}
    except (TypeError, ValueError):
        return {}
    return out if isinstance(out, dict) else {}


def gaze_settings(block) -> list[str]:
    """One description per (method, target, lambda[, GMD mask source]) among ``block``'s episode rows.

    Only methods whose parameters have a GABRIL ``target`` are described (GABRIL, GMD + GABRIL,
    OREO + GABRIL); rows without a ``params`` column give nothing."""
    if "params" not in block or "method" not in block:
        return []
    seen: dict[tuple, str] = {}
    for method, raw in zip(block["method"], block["params"]):
        p = _params(raw)
        if "target" not in p:
            continue
        key = (method, p.get("target"), p.get("lam"), p.get("gmd_source"))
        if key in seen:
            continue
        text = f"{method}: target {TARGETS.get(p['target'], p['target'])}, lambda {p.get('lam'):g}"
        if p.get("gmd_source"):
            text += f", GMD masks {p['gmd_source']}"
        seen[key] = text
    return [seen[k] for k in sorted(seen, key=lambda k: tuple(str(x) for x in k))]


def gaze_settings_line(block) -> str:
    """``"gaze regulariser: gabril: target teacher (...), lambda 10; ..."``, or ``""`` when none applies."""
    parts = gaze_settings(block)
    return "gaze regulariser: " + "; ".join(parts) if parts else ""

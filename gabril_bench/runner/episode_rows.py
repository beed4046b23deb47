"""One stored row per evaluation episode: the columns every report, check and plot reads.

Kept apart from :mod:`gabril_bench.runner.cell` so that the final evaluation and the intermediate ones
(:mod:`gabril_bench.runner.intermediate`) write the same rows without importing each other.
"""

from __future__ import annotations

from typing import Any


def episode_row(spec: dict, tspec, demo, ep) -> dict[str, Any]:
    """The row of evaluation episode ``ep`` of the cell ``spec`` (task spec ``tspec``, demonstrations ``demo``)."""
    import json

    return {
        "cell": spec["key"], "task": spec["task"], "domain": tspec.domain,
        "game": _first(tspec.options, ("game", "scenario", "route"), spec["task"]),
        # a task evaluated on several splits (the driving protocol tasks) tags each run with its split
        "variant": str((ep.extra or {}).get("split") or _first(tspec.options, ("variant", "split"), "")),
        "method": spec["method"], "params_hash": spec["params_hash"], "params": json.dumps(spec["params"], sort_keys=True),
        "budget": spec["budget"], "train": json.dumps(spec["train"], sort_keys=True) if spec.get("train") else "",
        "train_seed": int(spec["seed"]), "episode": int(ep.episode),
        "eval_seed": int(ep.eval_seed), "score": float(ep.score), "length": int(ep.length),
        "data_source": demo.meta.get("source", "unknown"), "extra": json.dumps(ep.extra, sort_keys=True, default=str),
    }


def _first(options: dict, keys: tuple[str, ...], default: Any) -> Any:
    for key in keys:
        if options.get(key) not in (None, ""):
            return str(options[key])
    return default

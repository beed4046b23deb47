"""A result store filled with hand-made done cells (no training), for report, plot and check tests."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from gabril_bench import registry
from gabril_bench.runner.grid import budget_identity
from gabril_bench.runner.store import ResultStore


def add_cell(store: ResultStore, task: str, method: str, seed: int, scores: list[float], *,
             params: dict | None = None, budget: str = "smoke", extra: dict | None = None) -> str:
    """One done cell with the given per-episode scores; returns its key."""
    tspec = registry.tasks.get(task) if task in registry.tasks else None
    opts = tspec.options if tspec else {}
    domain = tspec.domain if tspec else "atari"
    if params is None:
        params = registry.methods.get(method).params.resolve({}, domain=domain).canonical()
    key = f"{task}-{method}-{json.dumps(params, sort_keys=True)}-{seed}"
    key = "c" + str(abs(hash(key)) % 10**15).zfill(15)
    phash = "p" + str(abs(hash((method, json.dumps(params, sort_keys=True)))) % 10**9)
    store.write_spec(key, {"key": key, "task": task, "method": method, "params": params, "seed": seed,
                           "budget": budget, "eval": {"episodes": len(scores), "max_steps": 30},
                           "label": f"{task} / {method} / seed {seed}", "params_hash": phash,
                           "domain": domain, "task_options": dict(opts), **budget_identity(budget, None, domain)})
    rows = [{"cell": key, "task": task, "domain": domain,
             "game": opts.get("game", opts.get("scenario", task)),
             "variant": opts.get("variant", opts.get("split", "")), "method": method, "params_hash": phash,
             "params": json.dumps(params, sort_keys=True), "budget": budget, "train_seed": seed, "episode": e,
             "eval_seed": seed + 1000 * e, "score": float(s), "length": 30, "data_source": "test",
             "extra": json.dumps(extra or {})} for e, s in enumerate(scores)]
    store.write_episodes(key, pd.DataFrame(rows))
    fake_policy(store, key)
    store.write_status(key, state="done", attempts=1, finished=0.0)
    return key


def fake_policy(store: ResultStore, key: str) -> None:
    """A stand-in ``policy.pt`` (a zip file, as ``torch.save`` writes): a done cell needs its policy."""
    import zipfile

    with zipfile.ZipFile(store.policy_path(key), "w") as zf:
        zf.writestr("fake/data.pkl", b"")


def fake_store(root: Path, spec: dict[tuple[str, str], list[list[float]]], **kw) -> ResultStore:
    """{(task, method): [[episode scores of seed 0], ...]} -> a store of done cells."""
    store = ResultStore(root)
    for (task, method), seeds in spec.items():
        for seed, scores in enumerate(seeds):
            add_cell(store, task, method, seed, scores, **kw)
    return store

"""A stand-in for ``execute_cell`` that trains nothing: the runner, plan and store logic run for real, in
milliseconds, and every computation is counted (to check that a cell is computed at most once)."""

from __future__ import annotations

import hashlib
import io
import zipfile

import pandas as pd

from gabril_bench.atomic import atomic_write_bytes


class FakeExecute:
    """``execute_cell(spec, store, ...)`` writing a small policy.pt and deterministic episode rows."""

    def __init__(self):
        self.calls: list[str] = []

    def __call__(self, spec, store, *, progress=True, device=None):
        key = spec["key"]
        self.calls.append(key)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("policy/data.pkl", key.encode())
        atomic_write_bytes(store.policy_path(key), buf.getvalue())
        rows = [{"cell": key, "task": spec["task"], "domain": spec.get("domain", "atari"), "game": "Breakout",
                 "variant": "normal", "method": spec["method"], "params_hash": spec["params_hash"],
                 "params": "{}", "budget": spec["budget"], "train": "", "train_seed": int(spec["seed"]),
                 "episode": e, "eval_seed": int(spec["seed"]) + 1000 * e,
                 "score": float(int(hashlib.sha256(f"{key}{e}".encode()).hexdigest()[:4], 16) % 100),
                 "length": 30, "data_source": "test", "extra": "{}", "top_action": e % 3, "top_action_share": 0.5}
                for e in range(int(spec["eval"]["episodes"]))]
        return pd.DataFrame(rows), {"data_source": "test"}


def tree(root) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for folders): equal trees are byte-identical."""
    from pathlib import Path

    root = Path(root)
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}

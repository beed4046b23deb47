"""Regression checks for method authors: ``gabril-bench check --against BASELINE``.

A baseline is a result store (a folder with ``cells/``) or a compact file written by
``gabril-bench check --write-baseline FILE`` (``.json``, or ``.csv`` with one row per training seed).
Both hold per-seed scores (a seed's mean over its evaluation episodes), per task and method setting.

For every (task, method setting) of the baseline, in the report's units:

* **score**: fail when ``new_mean < base_mean - allowed``, with
  ``allowed = max(abs_tol, rel_tol * |base_mean|, k * SE)`` and ``SE`` the standard error of the difference
  of the two means from the pooled variance over seeds (``sqrt(s_p^2 (1/n_new + 1/n_base))``), so noisy
  methods get room in proportion to their seed spread and exact reruns leave none needed;
* **ABC** (``--metric abc`` or ``both``; needs BC in both): fail when
  ``ABC_new < ABC_base - abc_tol`` (ABC = (Score(M) - Score(BC)) / Score(BC) per game, as a fraction).

A setting in the baseline but absent from the new results fails too (``--allow-missing`` to skip it);
settings without a baseline are listed as ``new``. Only drops fail: improvements are reported, not
flagged. Settings are matched by task, method and parameter hash; the budget should match (a note says
when it does not).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..stats.bootstrap import difference_standard_error

BASELINE_FORMAT = "gabril-bench-baseline"
BASELINE_VERSION = 1
KEY = ["task", "method", "params_hash"]


@dataclass(frozen=True)
class Tolerance:
    """How far below the baseline a result may fall (score units of the report; ABC as a fraction)."""

    abs_tol: float = 0.0
    rel_tol: float = 0.1
    k: float = 2.0
    abc_tol: float = 0.25

    def describe(self) -> str:
        return (f"score: fail if new mean < baseline mean - max({self.abs_tol:g}, {self.rel_tol:g} x |baseline mean|, "
                f"{self.k:g} x SE of the difference over seeds); ABC: fail if new ABC < baseline ABC - "
                f"{100 * self.abc_tol:g} percentage points")


# ------------------------------------------------------------------------------------------ baseline
def per_seed_frame(df: pd.DataFrame) -> pd.DataFrame:
    """Per-seed scores with the identifying columns (one row per task, method setting and seed)."""
    from .tables import _default_params, _param_label

    if df.empty:
        return pd.DataFrame(columns=[*KEY, "label", "domain", "variant", "game", "budget", "train_seed", "score",
                                     "episodes"])
    if "domain" not in df.columns:
        df = df.assign(domain="atari")
    # labels always name non-default parameters (a baseline may hold one setting, the new run several)
    defaults = {(m, d): _default_params(m, d) for m, d in df[["method", "domain"]].drop_duplicates().itertuples(
        index=False)}
    df = df.assign(label=[_param_label(m, p, defaults[(m, d)]) for m, p, d in zip(df["method"], df["params"],
                                                                                 df["domain"])])
    return (df.groupby([*KEY, "label", "domain", "variant", "game", "budget", "train_seed"], as_index=False)
              .agg(score=("score", "mean"), episodes=("score", "size")))


def write_baseline(df: pd.DataFrame, path: str | Path, *, source: str = "") -> Path:
    """Write the compact baseline of per-episode rows ``df`` to ``path`` (.json or .csv)."""
    seeds = per_seed_frame(df)
    if seeds.empty:
        raise ConfigError("nothing to write: the store has no finished cells")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        seeds.to_csv(path, index=False)
        return path
    blob = {"format": BASELINE_FORMAT, "version": BASELINE_VERSION, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                           time.gmtime()),
            "source": source, "unit": "per-seed mean score over evaluation episodes; checkpoint: final epoch",
            "rows": seeds.to_dict(orient="records")}
    path.write_text(json.dumps(blob, indent=1, default=_jsonable) + "\n")
    return path


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return str(v)


def load_baseline(ref: str | Path) -> pd.DataFrame:
    """Per-seed baseline scores from a store folder, a .json or a .csv baseline file."""
    p = Path(ref)
    if p.is_dir():
        from ..runner.store import ResultStore

        df = ResultStore(p).collect()
        if df.empty:
            raise ConfigError(f"baseline store {p} has no finished cells")
        return per_seed_frame(df)
    if not p.is_file():
        raise ConfigError(f"baseline {ref!r} not found: pass a result store folder or a file written by "
                          "`gabril-bench check --write-baseline FILE`")
    if p.suffix.lower() == ".csv":
        out = pd.read_csv(p, dtype={"params_hash": str})
    else:
        blob = json.loads(p.read_text())
        if blob.get("format") != BASELINE_FORMAT:
            raise ConfigError(f"{p} is not a gabril-bench baseline (no format: {BASELINE_FORMAT!r})")
        out = pd.DataFrame(blob["rows"])
    missing = {*KEY, "train_seed", "score"} - set(out.columns)
    if missing:
        raise ConfigError(f"baseline {p} lacks columns {sorted(missing)}; rewrite it with --write-baseline")
    for col, default in (("label", None), ("domain", "atari"), ("variant", ""), ("game", ""), ("budget", "")):
        if col not in out.columns:
            out[col] = out["method"] if col == "label" else default
    return out


# ------------------------------------------------------------------------------------------ compare
@dataclass
class CheckRow:
    task: str
    label: str
    metric: str  # score | abc
    status: str  # ok | FAIL | missing | new | skipped
    base_mean: float = float("nan")
    new_mean: float = float("nan")
    base_sd: float = float("nan")
    new_sd: float = float("nan")
    base_seeds: int = 0
    new_seeds: int = 0
    allowed: float = float("nan")
    note: str = ""

    @property
    def delta(self) -> float:
        return self.new_mean - self.base_mean


@dataclass
class CheckResult:
    rows: list[CheckRow]
    tolerance: Tolerance
    notes: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[CheckRow]:
        return [r for r in self.rows if r.status in ("FAIL", "missing")]

    @property
    def ok(self) -> bool:
        return not self.failed


def _sd(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1)) if x.size > 1 else float("nan")


def _abc(block: pd.DataFrame, key: tuple, bc_key: tuple | None) -> float:
    if bc_key is None:
        return float("nan")
    m = block.loc[block["_k"] == key, "score"].mean()
    b = block.loc[block["_k"] == bc_key, "score"].mean()
    return float((m - b) / b) if b and np.isfinite(b) and b != 0 else float("nan")


def compare(new: pd.DataFrame, base: pd.DataFrame, tol: Tolerance = Tolerance(), *, metric: str = "score",
            allow_missing: bool = False, methods: list[str] | None = None) -> CheckResult:
    """Compare per-seed frames (see :func:`per_seed_frame`) of new results against the baseline."""
    if metric not in ("score", "abc", "both"):
        raise ConfigError(f"unknown --metric {metric!r}; use score, abc or both")
    new, base = new.copy(), base.copy()
    if methods:
        wanted = {m.lower() for m in methods}
        new, base = new[new["method"].str.lower().isin(wanted | {"bc"})], base[base["method"].str.lower().isin(
            wanted | {"bc"})]
    for df in (new, base):
        df["params_hash"] = df["params_hash"].astype(str)
        df["_k"] = list(zip(df["task"], df["method"], df["params_hash"]))
    notes = []
    nb, bb = sorted(set(new["budget"].astype(str))), sorted(set(base["budget"].astype(str)))
    if nb and bb and nb != bb:
        notes.append(f"budgets differ: new {nb}, baseline {bb}")
    rows: list[CheckRow] = []
    labels = {**dict(zip(base["_k"], base["label"])), **dict(zip(new["_k"], new["label"]))}
    base_keys, new_keys = set(base["_k"]), set(new["_k"])
    for key in sorted(base_keys | new_keys, key=lambda k: (k[0], labels.get(k, k[1]))):
        task, label = key[0], labels.get(key, key[1])
        b = base.loc[base["_k"] == key, "score"].to_numpy(float)
        n = new.loc[new["_k"] == key, "score"].to_numpy(float)
        if metric in ("score", "both"):
            row = CheckRow(task, label, "score", "ok", float(b.mean()) if b.size else np.nan,
                           float(n.mean()) if n.size else np.nan, _sd(b), _sd(n), b.size, n.size)
            if key not in new_keys:
                row.status = "skipped" if allow_missing else "missing"
                row.note = "in the baseline, not in the new results"
            elif key not in base_keys:
                row.status, row.note = "new", "no baseline for this setting"
            else:
                row.allowed = max(tol.abs_tol, tol.rel_tol * abs(row.base_mean), tol.k * difference_standard_error(n, b))
                if row.new_mean < row.base_mean - row.allowed - 1e-12:
                    row.status = "FAIL"
                elif row.new_mean > row.base_mean + row.allowed + 1e-12:
                    row.note = "better than the baseline"
            rows.append(row)
        if metric in ("abc", "both") and key[1] != "bc" and key in base_keys and key in new_keys:
            bc_b = next((k for k in base_keys if k[0] == task and k[1] == "bc"), None)
            bc_n = next((k for k in new_keys if k[0] == task and k[1] == "bc"), None)
            ab, an = _abc(base, key, bc_b), _abc(new, key, bc_n)
            row = CheckRow(task, label, "abc", "ok", ab, an, base_seeds=b.size, new_seeds=n.size, allowed=tol.abc_tol)
            if not (np.isfinite(ab) and np.isfinite(an)):
                row.status, row.note = "skipped", "ABC undefined (no BC results, or Score(BC) = 0)"
            elif an < ab - tol.abc_tol - 1e-12:
                row.status = "FAIL"
            rows.append(row)
    return CheckResult(rows, tol, notes)


def render_check(result: CheckResult, fmt: str = "markdown") -> str:
    """A readable table; failures first."""
    order = {"FAIL": 0, "missing": 1, "ok": 2, "new": 3, "skipped": 4}
    rows = sorted(result.rows, key=lambda r: (order.get(r.status, 9), r.task, r.label, r.metric))

    def num(v: float, pct: bool = False) -> str:
        if v is None or not np.isfinite(v):
            return "-"
        return f"{100 * v:.1f}%" if pct else f"{v:.2f}"

    header = ["status", "task", "method", "metric", "baseline", "new", "delta", "allowed drop", "seeds (base/new)",
              "note"]
    table = []
    for r in rows:
        pct = r.metric == "abc"
        base = num(r.base_mean, pct) + (f" ± {num(r.base_sd)}" if np.isfinite(r.base_sd) and not pct else "")
        new = num(r.new_mean, pct) + (f" ± {num(r.new_sd)}" if np.isfinite(r.new_sd) and not pct else "")
        table.append([r.status, r.task, r.label, r.metric, base, new, num(r.delta, pct), num(r.allowed, pct),
                      f"{r.base_seeds}/{r.new_seeds}", r.note])
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        csv.writer(buf).writerows([header, *table])
        return buf.getvalue()
    widths = [max(len(str(x)) for x in col) for col in zip(header, *table)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    out = [line(header), line(["-" * w for w in widths]), *(line(r) for r in table), "",
           f"tolerance: {result.tolerance.describe()}",
           "scores: per-seed means over evaluation episodes, mean ± sd over seeds; checkpoint: final epoch"]
    out += [f"note: {n}" for n in result.notes]
    n_fail = len(result.failed)
    out.append(f"result: {'FAILED' if n_fail else 'passed'} ({n_fail} of {len(result.rows)} checks outside tolerance)")
    return "\n".join(out) + "\n"

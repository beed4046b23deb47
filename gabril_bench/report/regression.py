"""Regression checks for method authors: ``gabril-bench check --against BASELINE``.

A baseline is a result store (a folder with ``cells/``) or a compact file written by
``gabril-bench check --write-baseline FILE`` (``.json``, or ``.csv`` with one row per training seed).
Both hold, per task, method setting and training seed, the signals the check compares (the report's units):

* ``score``: the seed's mean episode score;
* ``val_acc``, ``val_ce``: held-out action accuracy and cross-entropy of the policy output (Atari), or
  ``val_action_mse`` (driving), from the final epoch (:mod:`gabril_bench.training.validation`);
* ``val_act_acc`` (``val_act_mse``): the same accuracy (MSE) of the action ``act()`` plays;
* ``val_gaze_alignment``: Pearson correlation of attention and human gaze on held-out frames, compared only
  for methods that declare gaze (any gaze requirement), whose purpose it is.

The held-out signals come from thousands of decisions of one fixed split, so their seed spread is small
(BC on the ``ci`` budget: val_acc 0.59 +- 0.015) where episode scores at small budgets vary by their whole
size: they are what catches a broken method on a CI budget.

For every (task, method setting, signal) of the baseline, a drop (a rise for ``val_ce`` and the MSEs, where
lower is better) fails when it exceeds ``allowed = max(floor, k * SE)``, ``SE`` the standard error of the
difference of the two means from the pooled variance over seeds (``sqrt(s_p^2 (1/n_new + 1/n_base))``), and
``floor`` per signal: score ``max(abs_tol, rel_tol * |base|)``; accuracies ``acc_tol``; cross-entropy and
MSEs ``loss_tol * |base|``; alignment ``align_tol``. The floors cover float differences between machines (CPU
results are bitwise equal only on one instruction set and thread count). **ABC** (``--metric abc``, or
named with others; needs BC in both) fails when ``ABC_new < ABC_base - abc_tol``.

A setting in the baseline but absent from the new results fails (``--allow-missing`` to skip it); settings
without a baseline are listed as ``new``; a signal the baseline lacks (a file written before it existed) is
``skipped`` with a note. Improvements never fail. Settings are matched by task, method and parameter hash;
the budget should match (a note says when it does not).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..stats.bootstrap import difference_standard_error

BASELINE_FORMAT = "gabril-bench-baseline"
BASELINE_VERSION = 2  # 2: per-seed held-out signals and the gaze flag beside the score
KEY = ["task", "method", "params_hash"]


@dataclass(frozen=True)
class Signal:
    """One compared quantity: its column, whether higher is better, and which tolerance floor it takes."""

    name: str
    higher_is_better: bool
    floor: str  # score | acc | loss | align
    gaze_only: bool = False


SIGNALS: dict[str, Signal] = {s.name: s for s in (
    Signal("score", True, "score"),
    Signal("val_acc", True, "acc"),
    Signal("val_ce", False, "loss"),
    Signal("val_act_acc", True, "acc"),
    Signal("val_action_mse", False, "loss"),
    Signal("val_act_mse", False, "loss"),
    Signal("val_gaze_alignment", True, "align", gaze_only=True),
)}
VALIDATION_SIGNALS = tuple(n for n in SIGNALS if n != "score")
#: ``--metric`` groups; a comma list of signal names (and ``abc``) is accepted too.
METRIC_GROUPS = {"all": ("score", *VALIDATION_SIGNALS), "validation": VALIDATION_SIGNALS, "score": ("score",),
                 "abc": ("abc",), "both": ("score", "abc")}


def parse_metrics(text: str) -> tuple[str, ...]:
    """A comma list of groups (``all``, ``validation``, ``score``, ``abc``, ``both``) and signal names."""
    names: list[str] = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if item not in METRIC_GROUPS and item not in SIGNALS:
            raise ConfigError(f"unknown --metric entry {item!r} in {text!r}; use groups {sorted(METRIC_GROUPS)} "
                              f"or signals {sorted(SIGNALS)}, comma separated (e.g. all,abc)")
        for name in METRIC_GROUPS.get(item, (item,)):
            if name not in names:
                names.append(name)
    if not names:
        raise ConfigError("--metric is empty; use e.g. all, validation, score or abc")
    return tuple(names)


@dataclass(frozen=True)
class Tolerance:
    """How far a result may move the wrong way (report units; accuracies and alignment as fractions)."""

    abs_tol: float = 0.0
    rel_tol: float = 0.1
    k: float = 2.0
    abc_tol: float = 0.25
    acc_tol: float = 0.03
    loss_tol: float = 0.05
    align_tol: float = 0.05

    def floor(self, signal: Signal, base_mean: float) -> float:
        if signal.floor == "score":
            return max(self.abs_tol, self.rel_tol * abs(base_mean))
        if signal.floor == "acc":
            return self.acc_tol
        if signal.floor == "loss":
            return self.loss_tol * abs(base_mean)
        return self.align_tol

    def describe(self) -> str:
        return (f"a signal fails if it moves the wrong way by more than max(floor, {self.k:g} x SE of the "
                f"difference over seeds); floors: score max({self.abs_tol:g}, {self.rel_tol:g} x |baseline|), "
                f"accuracies {self.acc_tol:g}, cross-entropy/MSE {self.loss_tol:g} x baseline, gaze alignment "
                f"{self.align_tol:g}; ABC: fail if new ABC < baseline ABC - {100 * self.abc_tol:g} percentage "
                "points")


# ------------------------------------------------------------------------------------------ baseline
def _declares_gaze(method: str) -> bool:
    """Whether a registered method declares any gaze requirement (False for an unknown name)."""
    from .. import registry

    if method not in registry.methods:
        return False
    req = registry.methods.get(method).requirements
    return bool(req.train_gaze or req.gaze_predictor or req.test_gaze_predictor or req.test_gaze)


def per_seed_frame(df: pd.DataFrame, validation: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per-seed signals with the identifying columns (one row per task, method setting and seed).

    ``df`` holds per-episode rows (``ResultStore.collect``); ``validation`` the per-cell held-out metrics
    (:func:`gabril_bench.report.validation.validation_rows`), merged by cell when given.
    """
    from ..stats.columns import default_params, param_label

    ident = [*KEY, "label", "domain", "variant", "game", "budget", "train_seed"]
    if df.empty:
        return pd.DataFrame(columns=[*ident, "gaze", "score", "episodes", *VALIDATION_SIGNALS])
    if "domain" not in df.columns:
        df = df.assign(domain="atari")
    # labels always name non-default parameters (a baseline may hold one setting, the new run several)
    defaults = {(m, d): default_params(m, d) for m, d in df[["method", "domain"]].drop_duplicates().itertuples(
        index=False)}
    df = df.assign(label=[param_label(m, p, defaults[(m, d)]) for m, p, d in zip(df["method"], df["params"],
                                                                                 df["domain"])])
    agg = {"score": ("score", "mean"), "episodes": ("score", "size")}
    if "cell" in df.columns:
        agg["cell"] = ("cell", "first")
    out = df.groupby(ident, as_index=False).agg(**agg)
    out["gaze"] = [_declares_gaze(m) for m in out["method"]]
    if validation is not None and not validation.empty and "cell" in out.columns:
        cols = [c for c in VALIDATION_SIGNALS if c in validation.columns]
        out = out.merge(validation[["cell", *cols]], on="cell", how="left")
    for col in VALIDATION_SIGNALS:
        if col not in out.columns:
            out[col] = math.nan
    return out


def store_seed_frame(store) -> pd.DataFrame:
    """:func:`per_seed_frame` of a result store's done cells, with their held-out metrics."""
    from .validation import validation_rows

    return per_seed_frame(store.collect(), validation_rows(store))


def write_baseline(df: pd.DataFrame, path: str | Path, *, source: str = "",
                   validation: pd.DataFrame | None = None) -> Path:
    """Write the compact baseline of per-episode rows ``df`` (and per-cell ``validation``) to ``path``."""
    seeds = per_seed_frame(df, validation).drop(columns=["cell"], errors="ignore")
    if seeds.empty:
        raise ConfigError("nothing to write: the store has no finished cells")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        seeds.to_csv(path, index=False)
        return path
    blob = {"format": BASELINE_FORMAT, "version": BASELINE_VERSION, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                           time.gmtime()),
            "source": source, "unit": "per training seed: mean score over evaluation episodes and the final "
                                      "epoch's held-out metrics; checkpoint: final epoch",
            "rows": [{k: _jsonable(v) for k, v in row.items()} for row in seeds.to_dict(orient="records")]}
    path.write_text(json.dumps(blob, indent=1) + "\n")
    return path


def _jsonable(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None  # standard JSON: NaN (not computed) as null
    return v if isinstance(v, str) or v is None else str(v)


def load_baseline(ref: str | Path) -> pd.DataFrame:
    """Per-seed baseline signals from a store folder, a .json or a .csv baseline file."""
    p = Path(ref)
    if p.is_dir():
        from ..runner.store import ResultStore

        store = ResultStore(p)
        out = store_seed_frame(store)
        if out.empty:
            raise ConfigError(f"baseline store {p} has no finished cells")
        return out
    if not p.is_file():
        raise ConfigError(f"baseline {ref!r} not found: pass a result store folder or a file written by "
                          "`gabril-bench check --write-baseline FILE`")
    try:
        if p.suffix.lower() == ".csv":
            out = pd.read_csv(p, dtype={"params_hash": str})
        else:
            blob = json.loads(p.read_text())
            if not isinstance(blob, dict) or blob.get("format") != BASELINE_FORMAT:
                raise ConfigError(f"{p} is not a gabril-bench baseline (no format: {BASELINE_FORMAT!r})")
            out = pd.DataFrame(blob.get("rows") or [])
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError, a CSV pandas cannot parse
        raise ConfigError(f"baseline {p} cannot be read ({type(exc).__name__}: {exc}); rewrite it with "
                          "`gabril-bench check --write-baseline`") from None
    missing = {*KEY, "train_seed", "score"} - set(out.columns)
    if missing:
        raise ConfigError(f"baseline {p} lacks columns {sorted(missing)}; rewrite it with --write-baseline")
    for col, default in (("label", None), ("domain", "atari"), ("variant", ""), ("game", ""), ("budget", "")):
        if col not in out.columns:
            out[col] = out["method"] if col == "label" else default
    if "gaze" not in out.columns:
        out["gaze"] = [_declares_gaze(m) for m in out["method"]]
    for col in VALIDATION_SIGNALS:
        out[col] = pd.to_numeric(out[col], errors="coerce") if col in out.columns else math.nan
    return out


# ------------------------------------------------------------------------------------------ compare
@dataclass
class CheckRow:
    task: str
    label: str
    metric: str  # a signal name, or abc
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


def _signal_row(sig: Signal, task: str, label: str, b: np.ndarray, n: np.ndarray, tol: Tolerance) -> CheckRow:
    """Compare one signal of one setting (both sides present and finite)."""
    row = CheckRow(task, label, sig.name, "ok", float(b.mean()), float(n.mean()), _sd(b), _sd(n), b.size, n.size)
    row.allowed = max(tol.floor(sig, row.base_mean), tol.k * difference_standard_error(n, b))
    worse = -row.delta if sig.higher_is_better else row.delta
    if worse > row.allowed + 1e-12:
        row.status = "FAIL"
        row.note = ("lower" if sig.higher_is_better else "higher") + " than the baseline by more than allowed"
    elif -worse > row.allowed + 1e-12:
        row.note = "better than the baseline"
    return row


def compare(new: pd.DataFrame, base: pd.DataFrame, tol: Tolerance = Tolerance(), *, metric: str = "all",
            allow_missing: bool = False, methods: list[str] | None = None) -> CheckResult:
    """Compare per-seed frames (see :func:`per_seed_frame`) of new results against the baseline.

    ``metric`` picks the signals (:func:`parse_metrics`). With ``methods``, only those methods are checked;
    BC results are still read, to compute ABC.
    """
    wanted_signals = parse_metrics(metric)
    new, base = new.copy(), base.copy()
    for df in (new, base):
        df["params_hash"] = df["params_hash"].astype(str)
        df["_k"] = list(zip(df["task"], df["method"], df["params_hash"]))
        for col in VALIDATION_SIGNALS:
            if col not in df.columns:
                df[col] = math.nan
        if "gaze" not in df.columns:
            df["gaze"] = [_declares_gaze(m) for m in df["method"]]
    checked = {m.lower() for m in methods} if methods else None
    notes = []
    nb, bb = sorted(set(new["budget"].astype(str))), sorted(set(base["budget"].astype(str)))
    if nb and bb and nb != bb:
        notes.append(f"budgets differ: new {nb}, baseline {bb}")
    # signals the new results have but the baseline lacks (a file written before they were recorded)
    absent = [c for c in wanted_signals if c in VALIDATION_SIGNALS and new[c].notna().any() and base[c].isna().all()]
    if absent and len(base):
        notes.append(f"the baseline holds no {', '.join(absent)} (written before they were recorded): rewrite it "
                     "with `gabril-bench check --write-baseline` to compare them")
    rows: list[CheckRow] = []
    labels = {**dict(zip(base["_k"], base["label"])), **dict(zip(new["_k"], new["label"]))}
    base_keys, new_keys = set(base["_k"]), set(new["_k"])
    keys = base_keys | new_keys
    if checked is not None:
        keys = {k for k in keys if k[1].lower() in checked}
    for key in sorted(keys, key=lambda k: (k[0], labels.get(k, k[1]))):
        task, label = key[0], labels.get(key, key[1])
        bblock, nblock = base[base["_k"] == key], new[new["_k"] == key]
        if key not in new_keys or key not in base_keys:
            status = ("skipped" if allow_missing else "missing") if key not in new_keys else "new"
            note = "in the baseline, not in the new results" if key not in new_keys else "no baseline for this setting"
            rows.append(CheckRow(task, label, "setting", status, base_seeds=len(bblock), new_seeds=len(nblock),
                                 note=note))
            continue
        gaze = bool(bblock["gaze"].any() or nblock["gaze"].any())
        for name in wanted_signals:
            if name == "abc":
                continue
            sig = SIGNALS[name]
            if sig.gaze_only and not gaze:
                continue
            b = bblock[name].to_numpy(float)
            n = nblock[name].to_numpy(float)
            b, n = b[np.isfinite(b)], n[np.isfinite(n)]
            if not b.size and not n.size:
                continue  # a signal this domain or method does not have
            if not b.size or not n.size:
                side = "baseline" if not b.size else "new results"
                rows.append(CheckRow(task, label, name, "skipped", base_seeds=b.size, new_seeds=n.size,
                                     note=f"not recorded in the {side}"))
                continue
            rows.append(_signal_row(sig, task, label, b, n, tol))
        if "abc" in wanted_signals and key[1] != "bc":
            bc_b = next((k for k in base_keys if k[0] == task and k[1] == "bc"), None)
            bc_n = next((k for k in new_keys if k[0] == task and k[1] == "bc"), None)
            ab, an = _abc(base, key, bc_b), _abc(new, key, bc_n)
            row = CheckRow(task, label, "abc", "ok", ab, an, base_seeds=len(bblock), new_seeds=len(nblock),
                           allowed=tol.abc_tol)
            if not (np.isfinite(ab) and np.isfinite(an)):
                row.status, row.note = "skipped", "ABC undefined (no BC results, or Score(BC) = 0)"
            elif an < ab - tol.abc_tol - 1e-12:
                row.status = "FAIL"
            rows.append(row)
    return CheckResult(rows, tol, notes)


def render_check(result: CheckResult, fmt: str = "markdown") -> str:
    """A readable table; failures first, and a closing line naming the signals that failed."""
    order = {"FAIL": 0, "missing": 1, "ok": 2, "new": 3, "skipped": 4}
    rows = sorted(result.rows, key=lambda r: (order.get(r.status, 9), r.task, r.label, r.metric))

    def num(v: float, pct: bool = False, digits: int = 2) -> str:
        if v is None or not np.isfinite(v):
            return "-"
        return f"{100 * v:.1f}%" if pct else f"{v:.{digits}f}"

    header = ["status", "task", "method", "signal", "baseline", "new", "delta", "allowed", "seeds (base/new)",
              "note"]
    table = []
    for r in rows:
        pct = r.metric == "abc"
        digits = 2 if r.metric in ("score", "abc", "setting") else 3
        base = num(r.base_mean, pct, digits) + (f" ± {num(r.base_sd, False, digits)}" if np.isfinite(r.base_sd)
                                                 and not pct else "")
        new = num(r.new_mean, pct, digits) + (f" ± {num(r.new_sd, False, digits)}" if np.isfinite(r.new_sd)
                                               and not pct else "")
        table.append([r.status, r.task, r.label, r.metric, base, new, num(r.delta, pct, digits),
                      num(r.allowed, pct, digits), f"{r.base_seeds}/{r.new_seeds}", r.note])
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
           "signals: per-seed values, mean ± sd over seeds; score: mean over evaluation episodes; val_*: held-out "
           "samples, final epoch (val_ce and MSEs: lower is better); checkpoint: final epoch"]
    out += [f"note: {n}" for n in result.notes]
    failed = result.failed
    if failed:
        which = sorted({r.metric if r.status == "FAIL" else "missing setting" for r in failed})
        out.append(f"result: FAILED ({len(failed)} of {len(result.rows)} checks outside tolerance; failed: "
                   f"{', '.join(which)})")
    else:
        out.append(f"result: passed ({len(result.rows)} checks)")
    return "\n".join(out) + "\n"

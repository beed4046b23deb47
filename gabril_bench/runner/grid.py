"""Grid expansion: tasks x methods x seeds -> cells with stable keys.

Method expressions: ``all``, a comma list, and brackets for parameter grids::

    bc,gabril[lam=1,10]            -> bc, gabril(lam=1), gabril(lam=10)
    gabril[lam=1,10,beta=20,50]    -> 4 combinations (a token with '=' starts a new key)
    gabril[preset=official-atari]

Task expressions: suite names, task ids and shell-style globs (``*-confounded-v0``), comma separated.
Seeds: ``0-7``, ``0,3,5`` or ``2``.
"""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from functools import cached_property, lru_cache
from typing import Any

from .. import registry
from ..errors import ConfigError, GabrilBenchError
from ..training.budgets import DOMAIN_OPTIM, Budget, get_budget, optim_for, resolve_budget

#: The most seeds one run takes: a plan holds one row per cell, so a typo such as ``0-100000000`` must be
#: refused before anything is expanded (split a larger study over several runs).
MAX_SEEDS = 10_000
#: The largest seed: every generator a cell seeds (numpy, torch, the emulator) takes a 32-bit seed.
MAX_SEED = 2**32 - 1
#: The most cells one run plans (tasks x method variants x seeds), checked before any cell is built.
MAX_CELLS = 100_000


def split_top_level(text: str, sep: str = ",") -> list[str]:
    """Split on ``sep`` outside brackets."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
            if depth < 0:
                raise ConfigError(f"unbalanced ']' in {text!r}")
        if ch == sep and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    if depth != 0:
        raise ConfigError(f"unbalanced '[' in {text!r}")
    parts.append("".join(cur).strip())
    return [p for p in parts if p]


_METHOD_RE = re.compile(r"^([A-Za-z0-9_.+-]+)(?:\[(.*)\])?$")


def parse_method_expr(expr: str) -> list[tuple[str, dict[str, Any]]]:
    """``"bc,gabril[lam=1,10]"`` -> ``[("bc", {}), ("gabril", {"lam": "1"}), ("gabril", {"lam": "10"})]``."""
    out: list[tuple[str, dict[str, Any]]] = []
    for item in split_top_level(expr):
        if item.lower() == "all":
            out.extend((spec.name, {}) for spec in registry.methods.all())
            continue
        m = _METHOD_RE.match(item)
        if not m:
            raise ConfigError(f"cannot parse method expression {item!r}; expected name or name[key=v1,v2]")
        name, inner = m.group(1), m.group(2)
        registry.methods.get(name)  # fail early on unknown names
        grid: dict[str, list[str]] = {}
        last = None
        for token in (t.strip() for t in (inner or "").split(",") if t.strip()):
            if "=" in token:
                last, _, value = token.partition("=")
                last = last.strip()
                grid.setdefault(last, []).append(value.strip())
            elif last is None:
                raise ConfigError(f"in {item!r}: value {token!r} has no key; write key=value")
            else:
                grid[last].append(token)
        keys = list(grid)
        combos = math.prod(len(grid[k]) for k in keys)
        if combos > MAX_CELLS:  # counted before itertools.product builds any of them
            raise ConfigError(f"{name}[...] asks for {combos:,} parameter combinations; one run plans at most "
                              f"{MAX_CELLS:,} cells (split the grid over several runs)")
        for combo in itertools.product(*(grid[k] for k in keys)):
            out.append((name, dict(zip(keys, combo))))
    if not out:
        raise ConfigError("no methods selected")
    return out


def parse_task_expr(expr: str) -> list[str]:
    """Resolve suites, task ids and globs into an ordered, de-duplicated list of task ids."""
    names: list[str] = []
    all_tasks = registry.tasks.names()
    for item in split_top_level(expr):
        if item in registry.suites:
            names.extend(registry.suites.get(item).tasks)
        elif any(ch in item for ch in "*?["):
            hits = [t for t in all_tasks if fnmatch.fnmatch(t, item)]
            if not hits:
                raise ConfigError(f"task pattern {item!r} matches no registered task (see `gabril-bench list tasks`)")
            names.extend(hits)
        elif item in registry.tasks:
            names.append(registry.tasks.get(item).name)
        else:
            suites = ", ".join(registry.suites.names())
            raise ConfigError(
                f"unknown task or suite {item!r}. Suites: {suites}. See `gabril-bench list tasks`."
            )
    seen: set[str] = set()
    return [n for n in names if not (n in seen or seen.add(n))]


_SEED_RE = re.compile(r"[0-9]+")  # ASCII digits only: int() would also take other scripts' digits


def _short(text: str, limit: int = 40) -> str:
    """``text`` cut to ``limit`` characters for an error line (a pasted expression can be megabytes)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _seed_value(text: str, part: str) -> int:
    if len(text) > len(str(MAX_SEED)) or int(text) > MAX_SEED:
        raise ConfigError(f"seed {_short(text)} in {_short(part)!r} is too large; seeds are integers from 0 "
                          f"to {MAX_SEED}")
    return int(text)


def _check_seed_count(count: int, shown: str) -> None:
    if count > MAX_SEEDS:
        raise ConfigError(f"seeds {shown} are {count:,} seeds; one run takes at most {MAX_SEEDS:,} "
                          "(split the range over several runs)")


def parse_seeds(expr: str | int | list[int]) -> list[int]:
    """``"0-7"``, ``"0,3,5"``, an int or a list of ints -> the sorted, distinct seeds.

    Seeds are integers from 0 to :data:`MAX_SEED`, at most :data:`MAX_SEEDS` of them. Ranges are counted
    (overlaps merged) before any is expanded, so ``0-100000000`` is refused at once, in constant memory.
    """
    if isinstance(expr, (list, tuple)):
        out = set()
        for s in expr:
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED:
                raise ConfigError(f"seed {_short(repr(s))} is not an integer from 0 to {MAX_SEED}; seeds must be "
                                  "non-negative integers")
            out.add(int(s))
        _check_seed_count(len(out), "given as a list")
        return sorted(out)
    if isinstance(expr, bool) or not isinstance(expr, (int, str)):
        raise ConfigError(f"cannot use {_short(repr(expr))} as seeds; use e.g. 0-7 or 0,3,5")
    if isinstance(expr, int):
        return parse_seeds([expr])
    ranges: list[tuple[int, int]] = []
    for part in split_top_level(expr):
        lo_text, dash, hi_text = part.partition("-")
        lo_text, hi_text = lo_text.strip(), hi_text.strip()
        if _SEED_RE.fullmatch(lo_text) and (not dash or _SEED_RE.fullmatch(hi_text)):
            lo = _seed_value(lo_text, part)
            hi = _seed_value(hi_text, part) if dash else lo
            if hi < lo:
                raise ConfigError(f"seed range {_short(part)!r} is empty; write LOW-HIGH with LOW <= HIGH")
            ranges.append((lo, hi))
        elif part.startswith("-"):
            raise ConfigError(f"seed {_short(part)!r} is negative; seeds must be non-negative integers "
                              "(e.g. 0-7 or 0,3,5)")
        else:
            raise ConfigError(f"cannot parse seeds {_short(part)!r}; use e.g. 0-7 or 0,3,5")
    merged: list[list[int]] = []
    for lo, hi in sorted(ranges):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    _check_seed_count(sum(hi - lo + 1 for lo, hi in merged), _short(expr))
    return [s for lo, hi in merged for s in range(lo, hi + 1)]


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def short_hash(obj: Any, n: int = 16) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:n]


def budget_identity(budget: str, train: Mapping[str, Any] | None, domain: str | None) -> dict[str, Any]:
    """What a cell trains under, resolved: ``budget_resolved`` (every :class:`Budget` field after the ``train``
    overrides) and ``optim`` (the domain's optimiser config for that budget, None for a domain without one).

    Part of every cell's identity, so that changing a budget's definition gives new keys instead of silently
    reusing results made under the old one.
    """
    return resolved_budget_identity(resolve_budget(budget, train), domain)


def resolved_budget_identity(resolved: Budget, domain: str | None) -> dict[str, Any]:
    """:func:`budget_identity` of a budget already resolved (a :class:`Cell` resolves its own once)."""
    config = optim_for(domain, resolved) if domain in DOMAIN_OPTIM else None
    fields, optim = _as_dicts(resolved, config)
    return {"budget_resolved": dict(fields), "optim": dict(optim) if optim is not None else None}


@lru_cache(maxsize=512)
def _as_dicts(resolved, config) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The identity's dicts of a (frozen) budget and optimiser config, made once per pair: ``asdict`` deep-copies
    and a plan computes thousands of keys. Callers get copies (their fields are scalars)."""
    fields = asdict(resolved)
    for late in ("threads", "eval_every", "cpu_kernels"):  # added later: budgets that leave them unset keep their earlier identity
        if fields.get(late) is None:
            fields.pop(late, None)
    return fields, (asdict(config) if config is not None else None)


def stale_reason(spec: Mapping[str, Any]) -> str | None:
    """Why a stored cell spec no longer matches this code (None: it matches): its budget or its method version.

    A spec is stale when its recorded ``budget_resolved``/``optim`` differ from the current resolution of its
    budget name and overrides, when it records none (stores made before budgets were part of the identity),
    or when its budget no longer exists; or when it was made with another version of its method (see
    :func:`version_stale_reason`). Specs without a ``budget`` (hand-made ones) are not judged.
    """
    name = spec.get("budget")
    if name is None:
        return None
    if "budget_resolved" not in spec:
        return f"made under an older definition of budget {name!r}"
    domain = spec.get("domain")
    if domain is None and spec.get("task") in registry.tasks:
        domain = registry.tasks.get(spec["task"]).domain
    try:
        current = budget_identity(name, spec.get("train"), domain)
    except GabrilBenchError:
        return f"made under budget {name!r}, which this version does not define"
    recorded = {"budget_resolved": spec.get("budget_resolved"), "optim": spec.get("optim")}
    if canonical_json(recorded) != canonical_json(current):  # canonical: JSON round trips turn tuples into lists
        return f"made under an older definition of budget {name!r}"
    return version_stale_reason(spec)


@lru_cache(maxsize=64)
def installed_version(distribution: str) -> str | None:
    """The installed version of a distribution (None when it is not installed as one)."""
    from importlib import metadata

    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def version_stale_reason(spec: Mapping[str, Any]) -> str | None:
    """Why a spec was made with another version of its method than the one installed here, or None.

    Judged from what the spec records: the method's registered ``method_version`` and the installed version
    of the distribution that provides it (``method_distribution`` / ``method_distribution_version``, recorded
    since spec version 2). Methods not registered here, and older specs without a recorded distribution
    version, are not judged on it.
    """
    method = spec.get("method")
    if not method or method not in registry.methods:
        return None
    mspec = registry.methods.get(method)
    recorded = spec.get("method_version")
    if recorded is not None and str(recorded) != str(mspec.version):
        return f"made with method {method} version {recorded} (version {mspec.version} is installed)"
    dist, made_with = spec.get("method_distribution"), spec.get("method_distribution_version")
    if dist and made_with is not None:
        now = installed_version(dist)
        if now is not None and now != made_with:
            return f"made with {dist} {made_with} ({dist} {now} is installed)"
    return None


@dataclass(frozen=True)
class Cell:
    """One (task, method+params, seed) run under a budget. ``key`` hashes the identity only.

    The identity holds the budget's name and overrides and also the budget they resolve to and the optimiser
    config (:func:`budget_identity`), so a change to a budget's definition changes the keys.
    """

    task: str
    task_version: str
    method: str
    method_version: str
    params: dict[str, Any]
    seed: int
    budget: str
    eval: dict[str, Any]
    data: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)  # budget overrides (``epochs``); empty = the budget's

    def identity(self) -> dict[str, Any]:
        """The fields that make the cell what it is (hashed into ``key``, recorded in spec.json)."""
        ident = {"task": self.task, "task_version": self.task_version, "method": self.method,
                 "method_version": self.method_version, "params": self.params, "seed": self.seed,
                 "budget": self.budget, "eval": self.eval, "data": self.data}
        if self.train:  # only when set (an empty dict would change nothing else)
            ident["train"] = self.train
        ident.update(resolved_budget_identity(self.resolved_budget, registry.tasks.get(self.task).domain))
        return ident

    # Cached: a plan reads the key of thousands of cells several times each. Cells are frozen and their
    # dicts are never changed after they are made (dataclasses.replace gives a new cell, with no cache).
    @cached_property
    def resolved_budget(self) -> Budget:
        """The cell's budget with its ``train`` overrides applied, resolved once per cell."""
        return resolve_budget(self.budget, self.train)

    @cached_property
    def key(self) -> str:
        return short_hash(self.identity())

    @property
    def params_hash(self) -> str:
        return short_hash({"method": self.method, "params": self.params}, 10)

    def label(self) -> str:
        params = ",".join(f"{k}={v}" for k, v in sorted(self.params.items()) if self._non_default(k))
        name = f"{self.method}[{params}]" if params else self.method
        return f"{self.task} / {name} / seed {self.seed}"

    def _non_default(self, key: str) -> bool:
        spec = registry.methods.get(self.method)
        defaults = spec.params.resolve({}, domain=registry.tasks.get(self.task).domain).canonical()
        return defaults.get(key) != self.params.get(key)


def task_eval_rows(tspec: Any, episodes: int) -> int:
    """Result rows of a cell of ``tspec`` when the budget (or ``--eval-episodes``) asks for ``episodes``.

    The task class's ``eval_rows(spec, episodes)`` (:class:`gabril_bench.task.Task`; default ``episodes``): a
    task that evaluates one model on several splits runs ``episodes`` route runs per split (the driving
    protocol tasks). The cell records the rows, its evaluation is asked for them, and a done cell is complete
    when it holds that many.
    """
    return int(registry.load_object(tspec.factory).eval_rows(tspec, int(episodes)))


def uses_gaze_predictor(mspec: Any, params: Any) -> bool:
    """Whether a method trains with (or plays with) the pretrained gaze predictor under ``params``.

    Imports the method (and torch): called only when a predictor override asks.
    """
    return bool(mspec.load().requirements_for(params).gaze_predictor)


#: ``--lr-schedule`` names -> :attr:`Budget.scale_lr_schedule`.
LR_SCHEDULES = {"scaled": True, "first-epochs": False}


def expand_grid(tasks: str, methods: str, seeds: str | int | list[int], budget: str,
                *, eval_episodes: int | None = None, eval_max_steps: int | None = None,
                data_root: str | None = None, with_data_identity: bool = True,
                epochs: int | None = None, precision: str | None = None,
                eval_every: int | None = None, predictor_epochs: int | None = None,
                lr_schedule: str | None = None, cpu_kernels: str | None = None) -> list[Cell]:
    """All cells of the grid; methods incompatible with a task's domain are skipped.

    ``epochs`` overrides the budget's training epochs and ``precision`` its training precision (``fp32`` or
    ``bf16``; each budget has its own default); the resolved budget is part of each cell's identity.
    ``eval_every`` also evaluates every that many epochs (:mod:`gabril_bench.runner.intermediate`; default:
    the budget's ``eval_every``); only then does the cell's ``eval`` identity hold ``"every"``.
    ``predictor_epochs`` overrides the budget's gaze predictor epochs (Atari scale, as the budget field) only
    in the cells whose method uses the predictor (their ``train`` holds it); the other cells keep their keys. ``lr_schedule`` overrides the budget's
    StepLR timing: ``scaled`` (the official halving with its period scaled to the budget's epochs, so a short
    run sees the whole decay) or ``first-epochs`` (the official period, so a short run is the first epochs of
    the official schedule); only a change is an override. ``cpu_kernels`` (``native`` or ``avx2``,
    :mod:`gabril_bench.runner.cpu_kernels`) likewise.
    """
    for name, value in (("eval_episodes", eval_episodes), ("eval_max_steps", eval_max_steps)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(f"{name} must be a positive integer, got {value!r}; leave it out for the budget's value")
    if eval_every is not None and (isinstance(eval_every, bool) or not isinstance(eval_every, int) or eval_every < 1):
        raise ConfigError(f"eval_every must be a positive number of epochs, got {eval_every!r}")
    train: dict[str, Any] = {}
    if epochs is not None:
        if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
            raise ConfigError(f"epochs must be a positive integer, got {epochs!r}")
        train["epochs"] = int(epochs)
    if predictor_epochs is not None and (isinstance(predictor_epochs, bool) or not isinstance(predictor_epochs, int)
                                         or predictor_epochs < 1):
        raise ConfigError(f"predictor_epochs must be a positive integer, got {predictor_epochs!r}")
    if precision is not None:
        if precision not in ("fp32", "bf16"):
            raise ConfigError(f"unknown precision {precision!r}; choose fp32 or bf16")
        if precision != get_budget(budget).precision:  # only a change is an override
            train["precision"] = precision
    if lr_schedule is not None:
        if lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"unknown lr_schedule {lr_schedule!r}; choose {' or '.join(LR_SCHEDULES)}")
        scaled = LR_SCHEDULES[lr_schedule]
        if scaled != get_budget(budget).scale_lr_schedule:  # only a change is an override
            train["scale_lr_schedule"] = scaled
    if cpu_kernels is not None:
        from ..training.budgets import normalise_cpu_kernels

        if normalise_cpu_kernels(cpu_kernels) != get_budget(budget).cpu_kernels:  # only a change is an override
            train["cpu_kernels"] = normalise_cpu_kernels(cpu_kernels)
    b = resolve_budget(budget, train)
    every = eval_every if eval_every is not None else b.eval_every  # the budget's own checkpoints, unless given
    evaluation_extra = {"every": int(every)} if every else {}
    task_names = parse_task_expr(tasks)
    method_items = parse_method_expr(methods)
    seed_list = parse_seeds(seeds)
    variants = sum(1 for t in task_names for name, _ in method_items
                   if registry.tasks.get(t).domain in registry.methods.get(name).requirements.domains)
    if variants * len(seed_list) > MAX_CELLS:  # counted before any cell (and its key) is built
        raise ConfigError(f"the grid has {variants * len(seed_list):,} cells ({variants:,} task x method pairs x "
                          f"{len(seed_list):,} seeds); one run plans at most {MAX_CELLS:,} (split it over "
                          "several runs)")
    cells: list[Cell] = []
    for task_name in task_names:
        tspec = registry.tasks.get(task_name)
        data_identity: dict[str, Any] = {}
        if with_data_identity:
            from .data_request import data_request_for

            task = tspec.load(b)
            data_identity = task.data_identity(data_request_for(tspec, b, data_root))
        for name, values in method_items:
            mspec = registry.methods.get(name)
            if tspec.domain not in mspec.requirements.domains:
                continue
            resolved = mspec.params.resolve(values, domain=tspec.domain)
            params = resolved.canonical()
            cell_train = train
            if predictor_epochs is not None and uses_gaze_predictor(mspec, resolved):
                cell_train = {**train, "predictor_epochs": int(predictor_epochs)}
            for seed in seed_list:
                cells.append(Cell(
                    task=tspec.name, task_version=tspec.version, method=mspec.name,
                    method_version=mspec.version, params=params, seed=seed, budget=b.name,
                    eval={"episodes": task_eval_rows(tspec, b.eval_episodes if eval_episodes is None
                                                     else int(eval_episodes)),
                          "max_steps": b.eval_max_steps if eval_max_steps is None else int(eval_max_steps),
                          **evaluation_extra},
                    data=data_identity, train=cell_train,
                ))
    return cells

"""What a grid will cost here, before it runs: per-update and per-step costs times the plan.

``gabril-bench run`` (and ``--dry-run``) prints, before anything runs, an estimated compute time:

    cells x (updates x seconds per update  +  evaluation steps x seconds per step)

The costs come from this machine's measurements, cached in ``<data root>/costs.json`` per host, device and
torch version, where there are some; else from the shipped table (:mod:`.cost_table`) for this CPU kind
(:mod:`.hardware`). A plan says which. Measuring (a few BC updates of the task's frame size at the
budget's precision on one thread; a few hundred steps of an ALE environment) happens only on ``gabril-bench
calibrate`` and at the start of a ``run`` that really runs, never on ``--dry-run``; a run on a busy machine
(load average above half the cores) does not measure, as the figures would be overestimates.

Training costs are per thread: a cell on T threads is counted at 1/T of the one-thread time. Updates
come from the budget and the data size (episodes x step cap, an upper bound: episodes may end earlier);
evaluation steps from the budget's episodes x step cap (also an upper bound), once per evaluated checkpoint
(``--eval-every`` adds checkpoints). That is a BC-equivalent cell.

The per-update figure is a microbenchmark; a real cell also gathers its batches, validates every epoch,
plays its policy at evaluation and shares the machine with its sibling workers, and methods that do more
per update than BC (several encoder passes, a gaze predictor at test time) cost more. So every cell that
runs whole here (and whose estimate is a minute or more) records its actual over estimated seconds
(:func:`record_finished_cell`) under its domain, budget and method setting (:func:`method_setting`: the
method and its non-default parameters, as ``gabril[target=reg]``), and later plans multiply each cell by
the median of the last :data:`KEPT_CELL_RATIOS` of its own setting (:func:`finished_cell_correction`), else
of its method's default setting. A method with no finished cell here takes BC's ratio times its shipped
cost relative to BC (:data:`.cost_table.METHOD_CELL_FACTORS`, per setting where one was measured); a
method with neither (a plugin's) is counted as BC, and the printout names it as a floor. Pretraining a
gaze predictor or VQ-VAE (once per data slice, shared by the cells) is counted once per artefact the store
does not hold yet (:mod:`.pretrain_estimate`).
"""

from __future__ import annotations

import json
import math
import os
import socket
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import cost_table
from .data_request import training_samples  # noqa: F401 - re-exported: the estimate's data size
from .hardware import KIND_WORDS, cpu_kind, precision_here

#: A plan above this many compute-hours here asks for confirmation (whatever the machine's load).
CONFIRM_HOURS = 3.0
DRIVING_STEPS_PER_SECOND = cost_table.DRIVING_STEPS_PER_SECOND
#: Batch of a measured update (the CPU budgets' batch, as the shipped table).
MEASURE_BATCH = 64
#: When costs are measured: never (a plan), when none is cached (a run), or always (calibrate).
MEASURE_MODES = ("never", "missing", "always")


@dataclass
class PlanEstimate:
    cells: int
    seconds: float  # compute seconds, summed over cells (each on its own worker)
    notes: list[str]
    source: str = ""  # where the costs came from, one phrase (cost_source_phrase)
    cell_seconds: list[float] = field(default_factory=list)  # each estimated cell's seconds, in plan order
    pretrain_seconds: float = 0.0  # part of ``seconds``: the artefacts trained before the cells that need them
    pretrain_artefacts: int = 0  # how many artefacts that is (distinct ones build side by side)

    def wall_seconds(self, workers: int) -> float:
        """Wall time on ``workers`` local workers: the pretraining, then the cells handed out in plan order
        to whichever worker frees first.

        Pretraining counts as a prefix, spread over as many workers as there are artefacts: a cell that
        needs an artefact another worker is building waits for it (pretrain/artefacts.py). So 3 cells on 2
        workers take two rounds, not 1.5, and one predictor holds both workers for its whole training."""
        workers = max(1, workers)
        if not self.cell_seconds:
            return self.seconds / workers
        free = [0.0] * workers
        for seconds in self.cell_seconds:
            free[free.index(min(free))] += seconds
        side_by_side = max(1, min(workers, self.pretrain_artefacts))
        return self.pretrain_seconds / side_by_side + max(free)


def cache_file() -> Path:
    """``<data root>/costs.json``: this machine's measured costs."""
    from ..data.roots import data_root

    return data_root(None) / "costs.json"


def _torch_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("torch")
    except metadata.PackageNotFoundError:
        return "none"


def machine_key(what: str, **parts: Any) -> str:
    """A cache key: the measurement and this machine (host, cores, torch version); no torch import."""
    ident = {"host": socket.gethostname(), "cpus": os.cpu_count(), "torch": _torch_version(), **parts}
    return what + ":" + json.dumps(ident, sort_keys=True)


def busy_load() -> float | None:
    """The 1-minute load average when it exceeds half the cores (a measurement then overestimates), else None."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        return None
    return load if load > (os.cpu_count() or 1) / 2 else None


@dataclass
class Costs:
    """Where one plan's costs come from; remembers which sources it used, for the plan to say."""

    measure: str = "never"
    kind: str = field(default_factory=cpu_kind)
    used: set[str] = field(default_factory=set)  # "cached", "measured", "shipped"
    loaded: list[float] = field(default_factory=list)  # load averages of measurements taken under load
    skipped_load: float | None = None  # a measurement this run skipped: the machine was busy
    measured: list[tuple[str, float, float]] = field(default_factory=list)  # (what, seconds, shipped seconds)
    _table: dict | None = None
    _fresh: dict[str, float] = field(default_factory=dict)  # measured by this object: not measured twice
    unreadable: bool = False  # costs.json exists but could not be read (then a finished cell leaves it as it is)
    shipped_kinds: set[str] = field(default_factory=set)  # CPU kinds whose shipped rows were used (--cpu-kernels)

    def __post_init__(self) -> None:
        if self.measure not in MEASURE_MODES:
            raise ValueError(f"measure must be one of {MEASURE_MODES}")

    def _read(self) -> dict:
        if self._table is None:
            path = cache_file()
            try:
                table = json.loads(path.read_text()) if path.is_file() else {}
            except (OSError, ValueError):
                table, self.unreadable = {}, True
            self._table = table if isinstance(table, dict) else {}
        return self._table

    def _write(self, key: str, seconds: float, load: float | None) -> None:
        self.put(key, {"seconds": seconds, "busy": load})

    def put(self, key: str, entry: dict[str, Any]) -> None:
        """Store ``entry`` (stamped with the time) under ``key`` in ``costs.json``; a cache that cannot be
        written only costs a measurement next time."""
        from ..atomic import atomic_write_bytes

        table = self._read()
        table[key] = {**entry, "measured": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        path = cache_file()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, json.dumps(table, indent=1).encode())
        except OSError:
            pass

    def get(self, key: str, what: str, measure: Callable[[], float], shipped: Callable[[], float]) -> float:
        """The cached figure of ``key``, a fresh measurement (by the mode), else the shipped figure."""
        if key in self._fresh:
            return self._fresh[key]
        entry = self._read().get(key)
        valid = (isinstance(entry, dict) and isinstance(entry.get("seconds"), (int, float))
                 and math.isfinite(entry["seconds"]) and entry["seconds"] > 0)
        stale = not valid or entry.get("busy") is not None  # a figure taken under load is retaken when idle
        if self.measure == "always" or (self.measure == "missing" and stale):
            load = busy_load()
            if self.measure == "always" or load is None:
                value = self._fresh[key] = float(measure())
                self._write(key, value, load)
                self.used.add("measured")
                self.measured.append((what, value, shipped()))
                if load is not None:
                    self.loaded.append(load)
                return value
            self.skipped_load = load
        if valid:
            self.used.add("cached")
            if entry.get("busy") is not None:
                self.loaded.append(float(entry["busy"]))
            return float(entry["seconds"])
        self.used.add("shipped")
        return shipped()


def seconds_per_sample(obs_shape: tuple[int, ...], domain: str, precision: str, threads: int | None,
                       device: str = "cpu", costs: Costs | None = None, kernels: str | None = None) -> float:
    """Training cost of one sample (BC forward, loss and backward, Adam step) on ``threads`` threads;
    ``kernels``: the budget's ``cpu_kernels`` (None: native; ``avx2``: :mod:`.cpu_kernels`)."""
    costs = costs or Costs()
    pinned = kernels is not None and not device.startswith("cuda")
    # AVX2 kernels have no native bf16: such a cell trains fp32, as on an AVX2-only machine
    used = "fp32" if pinned else precision_here(device, precision)
    parts = {"kernels": kernels} if pinned else {}  # native keys stay as they were before kernels were chosen
    kind = kernels if pinned else costs.kind
    # cached and shipped as the seconds of one update of batch MEASURE_BATCH on one thread
    update = costs.get(machine_key("bc-update", shape=list(obs_shape), domain=domain, precision=used,
                                   batch=MEASURE_BATCH, threads=1, device=device, **parts),
                       f"BC update, {domain} frames {'x'.join(map(str, obs_shape))}, {used}, batch {MEASURE_BATCH}, "
                       f"1 thread" + (f", {kernels.upper()} kernels" if pinned else ""),
                       lambda: _measure_update(obs_shape, domain, used, device),
                       lambda: _shipped_row(costs, kind, domain, used, math.prod(obs_shape[-2:])))
    per_sample = update / MEASURE_BATCH
    if device.startswith("cuda"):
        return per_sample  # threads do not speed a GPU's update
    return per_sample / max(1, threads or os.cpu_count() or 1)


def _shipped_row(costs: Costs, kind: str, domain: str, used: str, pixels: int) -> float:
    """The shipped update seconds of CPU kind ``kind``, remembered for the plan's source phrase."""
    costs.shipped_kinds.add(kind)
    return cost_table.update_seconds(kind, domain, used, pixels)


def _measure_update(obs_shape: tuple[int, ...], domain: str, precision: str, device: str) -> float:
    """Seconds of one BC update of batch :data:`MEASURE_BATCH` on one thread, measured here."""
    import torch

    from .. import registry
    from ..method import Artefacts
    from ..task import TaskInfo
    from ..training.engine import autocast_for, torch_threads

    bc = registry.methods.get("bc")  # the registered BC: the framework imports no method package
    with torch_threads(1):
        info = TaskInfo(domain=domain, obs_shape=tuple(obs_shape), num_actions=4 if domain == "atari" else 2,
                        discrete=domain == "atari")
        model = bc.load()(bc.params(), info, Artefacts()).to(device).to(memory_format=torch.channels_last)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        n = MEASURE_BATCH
        x = torch.rand(n, *obs_shape, device=device).contiguous(memory_format=torch.channels_last)
        y = torch.randint(4, (n,), device=device) if domain == "atari" else torch.rand(n, 2, device=device)
        dev = torch.device(device)

        def step() -> None:
            with autocast_for(dev, precision):
                loss = model.action_loss(model(x).float(), y)
            opt.zero_grad()
            loss.backward()
            opt.step()

        for _ in range(2):
            step()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        start, count = time.perf_counter(), 0
        while count < 3 or time.perf_counter() - start < 0.5:
            step()
            count += 1
        if dev.type == "cuda":
            torch.cuda.synchronize()
        return (time.perf_counter() - start) / count


def seconds_per_atari_step(costs: Costs | None = None) -> float:
    """Seconds per agent step of the protocol's ALE environment (4 frames), random actions, no policy."""
    costs = costs or Costs()
    return costs.get(machine_key("atari-step"), "Atari evaluation step (no policy)", lambda: _measure_atari_step(),
                     lambda: cost_table.atari_step_seconds(costs.kind))


def _measure_atari_step() -> float:
    """Seconds per step of Breakout's protocol env with random actions, measured here (about a second)."""
    import numpy as np

    from ..envs.atari import make_atari_env

    env = make_atari_env("Breakout")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start, n = time.perf_counter(), 0
    while n < 100 or time.perf_counter() - start < 0.5:
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
        n += 1
    env.close()
    return (time.perf_counter() - start) / n


def estimate_plan(cells: list, *, data_root: str | None, device: str = "cpu", threads: int | None = None,
                  costs: Costs | None = None, store_root: str | Path | None = None) -> PlanEstimate:
    """Compute seconds of ``cells`` (the ones to run) here, their pretraining included; ``threads``: each
    cell's torch threads where its budget does not fix them (None: all cores); ``store_root``: the store
    whose trained artefacts are not counted again. See the module docstring for the sources."""
    from .. import registry
    from ..training.budgets import optim_for
    from .pretrain_estimate import artefacts_to_train

    costs = costs or Costs()
    total, notes, unknown = 0.0, [], 0
    per_cell: list[float] = []
    memo: dict[tuple, float | None] = {}
    factors: dict[tuple[str, str, str], MethodFactor] = {}
    settings: dict[tuple[str, str, str], str] = {}
    for cell in cells:
        tspec = registry.tasks.get(cell.task)
        budget = cell.resolved_budget
        key = (cell.task, cell.budget, json.dumps(cell.train, sort_keys=True, default=str),
               json.dumps(cell.eval, sort_keys=True, default=str))
        if key not in memo:
            memo[key] = _cell_seconds(tspec, budget, cell, data_root, device, optim_for, threads, costs)
        if memo[key] is None:
            unknown += 1
            continue
        setting = (cell.method, json.dumps(cell.params, sort_keys=True, default=str), tspec.domain)
        if setting not in settings:  # resolving a method's defaults once per setting, not per cell
            settings[setting] = method_setting(cell.method, cell.params, tspec.domain)
        where = (tspec.domain, correction_budget(budget), settings[setting])
        if where not in factors:
            factors[where] = method_factor(*where, costs)
        per_cell.append(memo[key] * factors[where].factor)
        total += per_cell[-1]
    if unknown:
        notes.append(f"{unknown} cells not estimated (data size unknown before loading, or a CARLA server)")
    notes.extend(_factor_notes(factors))
    pretraining = artefacts_to_train(cells, data_root=data_root, store_root=store_root)
    for pending in pretraining.pending:  # updates x batch x a BC update's per-sample cost x the artefact's factor
        pretraining.seconds += pending.samples * cost_table.PRETRAIN_SAMPLE_FACTORS[pending.kind] * seconds_per_sample(
            pending.obs_shape, pending.domain, "fp32", pending.threads or threads, device, costs,
            kernels=pending.kernels)
    total += pretraining.seconds
    if (note := pretraining.note(format_duration)) is not None:
        notes.append(note)
    return PlanEstimate(len(cells), total, notes, source=cost_source_phrase(costs, device), cell_seconds=per_cell,
                        pretrain_seconds=pretraining.seconds, pretrain_artefacts=len(pretraining.pending))


@dataclass(frozen=True)
class MethodFactor:
    """What one method's cells are multiplied by: ``factor`` times the BC-equivalent estimate, and whence."""

    factor: float
    #: "learned" (its own cells finished here), "shipped" (BC's ratio here, or 1, times the shipped cost
    #: relative to BC) or "floor" (counted as BC: no measurement of the method anywhere)
    source: str
    cells: int = 0  # finished cells behind a learned factor, or behind BC's ratio for the others


def method_setting(method: str, params: dict[str, Any], domain: str) -> str:
    """The name a method's cost is kept under: ``method`` alone at its default parameters for ``domain``,
    else ``method[k=v,...]`` naming the ones that differ (GABRIL's ``target=reg`` costs more than its
    default teacher target); just ``method`` where its defaults cannot be resolved here."""
    from ..stats.columns import default_params, param_label

    return param_label(method, json.dumps(params, sort_keys=True, default=str), default_params(method, domain))


def _base_method(setting: str) -> str:
    return setting.split("[", 1)[0]


def method_factor(domain: str, budget: str, method: str, costs: Costs | None = None) -> MethodFactor:
    """The correction of the cells of ``method`` (a :func:`method_setting`) of ``domain`` and ``budget``:
    its own learned ratio, else its method's default setting's, else BC's times the shipped factor of the
    setting or of its method (see the module docstring)."""
    costs = costs or Costs()
    base = _base_method(method)
    for setting in dict.fromkeys((method, base)):
        own = finished_cell_correction(domain, budget, costs, method=setting)
        if own is not None:
            return MethodFactor(own[0], "learned", own[1])
    bc = finished_cell_correction(domain, budget, costs, method="bc")
    ratio, n = bc if bc is not None else (1.0, 0)
    if method == "bc":
        return MethodFactor(ratio, "learned" if bc else "shipped", n)
    table = cost_table.METHOD_CELL_FACTORS.get(domain, {})
    relative = table.get(method, table.get(base))
    if relative is None:
        return MethodFactor(ratio, "floor", n)
    return MethodFactor(ratio * relative, "shipped", n)


def _factor_notes(factors: dict[tuple[str, str, str], MethodFactor]) -> list[str]:
    """The plan's lines on its method corrections: what was learned here, and which methods are a floor."""
    notes = []
    learned = [(b, m, f) for (_, b, m), f in sorted(factors.items()) if f.source == "learned"]
    if learned:
        notes.append("corrected by the cells finished here (" + ", ".join(
            f"{b} {m}: x{f.factor:.2f} from {f.cells} cell{'s' * (f.cells != 1)}" for b, m, f in learned) + ")")
    shipped = sorted({m for (_, _, m), f in factors.items() if f.source == "shipped" and m != "bc"})
    if shipped:
        notes.append(f"{', '.join(shipped)}: BC's cost times the shipped cost relative to BC "
                     "(until a cell of each finishes here)")
    floor = sorted({m for (_, _, m), f in factors.items() if f.source == "floor"})
    if floor:
        notes.append(f"{', '.join(floor)}: counted as BC (no cost measured for {'it' if len(floor) == 1 else 'them'}"
                     "; a floor until a cell finishes here)")
    return notes


#: Cells whose estimate is below this many seconds do not teach the correction (fixed costs dominate them).
MIN_LEARNING_SECONDS = 60.0
#: How many finished cells per (domain, budget) the correction keeps (the most recent).
KEPT_CELL_RATIOS = 10


def correction_budget(budget) -> str:
    """The budget name a cell's learned ratio is kept under: ``paper-cpu``, or ``paper-cpu@avx2`` for a cell
    pinned to AVX2 kernels (its updates cost another machine's, so it must not teach the native ratio)."""
    kernels = getattr(budget, "cpu_kernels", None)
    return f"{budget.name}@{kernels}" if kernels else budget.name


def _correction_key(domain: str, budget: str, method: str) -> str:
    return machine_key("finished-cells", domain=domain, budget=budget, method=method)


def record_finished_cell(domain: str, budget: str, predicted: float, actual: float, *, method: str = "bc") -> None:
    """Keep ``actual / predicted`` of a cell that ran whole here, for later plans of the same domain, budget
    and method setting (``method``: a :func:`method_setting`; ``predicted``: the BC-equivalent estimate,
    before any correction).

    The per-update figure is a microbenchmark of BC's step on random tensors: a real cell also gathers its
    batches, validates every epoch, plays its policy at evaluation and shares the machine with its sibling
    workers. The ratio measures all of that at once. Not recorded while the machine is oversubscribed
    (:func:`oversubscribed`). Best effort: a cache that cannot be written is skipped.
    """
    if not (predicted >= MIN_LEARNING_SECONDS and math.isfinite(actual) and actual > 0) or oversubscribed():
        return
    costs = Costs()
    kept = _kept_ratios(costs, domain, budget, method)[-(KEPT_CELL_RATIOS - 1):]
    if costs.unreadable:  # not overwritten for a cell's sake: the damage stays for the user to see
        return
    costs.put(_correction_key(domain, budget, method), {"ratios": kept + [round(actual / predicted, 4)]})


def _kept_ratios(costs: Costs, domain: str, budget: str, method: str) -> list[float]:
    entry = costs._read().get(_correction_key(domain, budget, method))
    ratios = entry.get("ratios", []) if isinstance(entry, dict) else []
    return [float(r) for r in ratios if isinstance(r, (int, float)) and r > 0]


def oversubscribed() -> bool:
    """Whether more is running here than there are cores (1-minute load average above cores + 0.5): a cell
    timed then measures the other work as well, so it teaches no correction (a run's own workers, one per
    core, stay below it)."""
    try:
        return os.getloadavg()[0] > (os.cpu_count() or 1) + 0.5
    except (OSError, AttributeError):  # no load average on this platform: nothing to judge by
        return False


def finished_cell_correction(domain: str, budget: str, costs: Costs | None = None, *,
                             method: str = "bc") -> tuple[float, int] | None:
    """(median actual / estimated seconds, cells) of the cells of ``domain``, ``budget`` and ``method``
    finished here."""
    ratios = _kept_ratios(costs or Costs(), domain, budget, method)
    return (float(statistics.median(ratios)), len(ratios)) if ratios else None


def predicted_cell_seconds(tspec, budget, evaluation: dict[str, Any], *, data_root: str | None, device: str,
                           threads: int | None) -> float | None:
    """The plan's estimate of one cell (before any correction), for a cell described by its parts."""
    from types import SimpleNamespace

    from ..training.budgets import optim_for

    return _cell_seconds(tspec, budget, SimpleNamespace(eval=evaluation), data_root, device, optim_for, threads,
                         Costs())


def cost_source_phrase(costs: Costs, device: str = "cpu") -> str:
    """Which costs a plan used, in words: ``shipped costs for an AVX2-only CPU (no cached measurement ...)``."""
    kind = KIND_WORDS.get(costs.kind, costs.kind)
    shipped = f"shipped costs for {kind}"
    pinned = sorted(costs.shipped_kinds - {costs.kind})  # --cpu-kernels avx2 prices cells as an AVX2 machine's
    if pinned:
        shipped += "".join(f" (as {KIND_WORDS.get(k, k)} for its {k.upper()} kernels)" for k in pinned)
    if device.startswith("cuda"):
        shipped += " (no shipped GPU figures: CPU ones, an upper bound)"
    if costs.skipped_load is not None:
        why = f"this machine is busy (load average {costs.skipped_load:.1f} on {os.cpu_count()} cores): not measured now"
    else:
        why = "no cached measurement here; run 'gabril-bench calibrate' to measure"
    here = f"this machine's measured costs ({kind})"
    if costs.loaded:
        here += f" (measured under load average {max(costs.loaded):.1f}: an overestimate)"
    if costs.used <= {"cached", "measured"} and costs.used:
        return here
    if "shipped" in costs.used and costs.used & {"cached", "measured"}:
        return f"{here}, and {shipped} where none is cached ({why})"
    return f"{shipped} ({why})"


def format_duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _cell_seconds(tspec, budget, cell, data_root, device, optim_for, threads, costs) -> float | None:
    from .data_request import data_request_for
    from .intermediate import checkpoint_epochs

    if tspec.domain not in ("atari", "driving"):
        return None
    task = tspec.load(budget)
    request = data_request_for(tspec, budget, data_root)
    hint = task.cost_hint(request)
    if hint is not None and not hint.estimable:  # e.g. route runs on a CARLA server
        return None
    try:
        ident = task.data_identity(request)
        info = task.info()
    except Exception:  # a task that cannot describe its data here is not estimated
        return None
    samples = training_samples(ident, budget, hint)
    if samples is None:
        return None
    optim = optim_for(tspec.domain, budget)
    per_epoch = math.ceil(samples / optim.batch_size)
    if budget.max_updates_per_epoch is not None:
        per_epoch = min(per_epoch, budget.max_updates_per_epoch)
    train = budget.epochs * per_epoch * optim.batch_size * seconds_per_sample(
        tuple(info.obs_shape), tspec.domain, budget.precision, budget.threads or threads, device, costs,
        kernels=budget.cpu_kernels)
    episodes = int(cell.eval.get("episodes", budget.eval_episodes))
    every = cell.eval.get("every")  # --eval-every: the intermediate checkpoints are evaluated too
    evaluations = 1 + len(checkpoint_epochs(budget.epochs, int(every) if every else None))
    steps = evaluations * episodes * int(cell.eval.get("max_steps", budget.eval_max_steps))
    step_cost = seconds_per_atari_step(costs) if tspec.domain == "atari" else 1.0 / DRIVING_STEPS_PER_SECOND
    return train + steps * step_cost

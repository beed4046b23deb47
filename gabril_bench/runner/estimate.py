"""What a grid will cost here, before it runs: measured per-update and per-step costs times the plan.

``gabril-bench run`` (and ``--dry-run``) prints, before anything runs, the budget, each task's data source,
the store, device and precision, the number of cells and an estimated compute time. The estimate is

    cells x (updates x seconds per update  +  evaluation steps x seconds per step)

with both rates *measured on this machine* the first time they are needed (a few BC updates of the task's
observation shape at the budget's precision and thread count; a few hundred steps of an ALE environment)
and cached in ``<data cache>/costs.json`` per host, device, torch version and thread count (a measurement
taken while the load average exceeded half the cores is used once and measured again next time). Updates come
from the budget and the data size (episodes x step cap, an upper bound: episodes may end earlier);
evaluation steps from the budget's episodes x step cap (also an upper bound). Methods that do more per
update than BC (several encoder passes, a gaze predictor) cost more: the figure is a BC-equivalent floor,
and the printout says so.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Driving evaluation: the embedded simulator's documented rate with rendering (docs/driving.md: 25-60
#: steps/s); measuring it needs the simulator's start-up, so the slow end is used.
DRIVING_STEPS_PER_SECOND = 25.0
#: A plan above this many compute-hours on this machine asks for confirmation.
CONFIRM_HOURS = 3.0


@dataclass
class PlanEstimate:
    cells: int
    seconds: float  # compute seconds, summed over cells (one worker each)
    notes: list[str]
    busy: bool = False  # measured while the machine was busy: an overestimate, not grounds to ask

    def wall_seconds(self, workers: int) -> float:
        return self.seconds / max(1, workers)


def _cache_file() -> Path:
    from ..data.roots import data_root

    return data_root(None) / "costs.json"


def _machine_key(what: str, **parts: Any) -> str:
    import torch

    ident = {"host": socket.gethostname(), "cpus": os.cpu_count(), "torch": torch.__version__, **parts}
    return what + ":" + json.dumps(ident, sort_keys=True)


def _busy() -> float | None:
    """The 1-minute load average when it exceeds half the cores (a measurement then overestimates), else None."""
    load = os.getloadavg()[0]
    return load if load > (os.cpu_count() or 1) / 2 else None


def _cached(key: str, measure) -> float:
    """A cached measurement, re-measured when the cached one was taken on a busy machine."""
    path = _cache_file()
    try:
        table = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        table = {}
    entry = table.get(key)
    if isinstance(entry, dict) and entry.get("busy") is None and "seconds" in entry:
        return float(entry["seconds"])
    value = float(measure())
    table[key] = {"seconds": value, "busy": _busy(), "measured": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    try:  # a cache that cannot be written only costs a re-measurement next time
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(table, indent=1))
        os.replace(tmp, path)
    except OSError:
        pass
    return value


def seconds_per_sample(obs_shape: tuple[int, ...], domain: str, precision: str, threads: int | None,
                       device: str = "cpu") -> float:
    """Measured training cost of one sample (BC forward, loss and backward, Adam step) at batch 32."""
    import torch

    threads = threads or torch.get_num_threads()

    def measure() -> float:
        from gabril_bench_methods.bc import BCParams
        from gabril_bench_methods.bc.model import BC

        from ..method import Artefacts
        from ..task import TaskInfo
        from ..training.engine import autocast_for, torch_threads

        with torch_threads(threads):
            info = TaskInfo(domain=domain, obs_shape=tuple(obs_shape), num_actions=4 if domain == "atari" else 2,
                            discrete=domain == "atari")
            model = BC(BCParams(), info, Artefacts()).to(device).to(memory_format=torch.channels_last)
            opt = torch.optim.Adam(model.parameters(), lr=1e-3)
            x = torch.rand(32, *obs_shape, device=device).contiguous(memory_format=torch.channels_last)
            y = (torch.randint(4, (32,), device=device) if domain == "atari" else torch.rand(32, 2, device=device))
            dev = torch.device(device)

            def step() -> None:
                with autocast_for(dev, precision):
                    loss = model.action_loss(model(x).float(), y)
                opt.zero_grad()
                loss.backward()
                opt.step()

            for _ in range(2):
                step()
            start, n = time.perf_counter(), 0
            while n < 3 or time.perf_counter() - start < 0.5:
                step()
                n += 1
            return (time.perf_counter() - start) / (n * 32)

    return _cached(_machine_key("train", shape=list(obs_shape), domain=domain, precision=precision,
                                threads=threads, device=device), measure)


def seconds_per_atari_step() -> float:
    """Measured seconds per agent step of the protocol's ALE environment (4 frames), random actions."""

    def measure() -> float:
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

    return _cached(_machine_key("atari-step"), measure)


def training_samples(ident: dict[str, Any], budget) -> float | None:
    """An upper bound of a cell's training samples per epoch from its data identity (None: unknown)."""
    if ident.get("source") == "synthetic" and "max_steps" in ident:  # Atari
        return 0.95 * ident["episodes"] * ident["max_steps"]
    if ident.get("source") == "synthetic" and "episodes_per_route" in ident:  # embedded driving
        cap = ident.get("max_demo_steps")
        if cap is None:  # whole routes (quick and paper budgets): at most each route's step limit
            from ..driving.embedded.scenarios import BY_ROUTE_ID

            cap = max((BY_ROUTE_ID[r].max_steps for r in ident.get("train_routes", []) if r in BY_ROUTE_ID),
                      default=500)
        return 0.95 * ident["episodes_per_route"] * len(ident.get("train_routes", [1])) * cap
    if ident.get("source") == "real" and ident.get("bytes"):
        return 0.95 * ident["bytes"] / (84 * 84)  # uint8 84x84 frames dominate a GABRIL Atari file
    return None


def estimate_plan(cells: list, *, data_root: str | None, device: str = "cpu") -> PlanEstimate:
    """Compute seconds of ``cells`` (the ones to run) on this machine; see the module docstring."""
    from .. import registry
    from ..training.budgets import optim_for, resolve_budget

    total, notes, unknown = 0.0, [], 0
    memo: dict[tuple, float | None] = {}
    for cell in cells:
        tspec = registry.tasks.get(cell.task)
        budget = resolve_budget(cell.budget, cell.train)
        key = (cell.task, cell.budget, json.dumps(cell.train, sort_keys=True, default=str),
               json.dumps(cell.eval, sort_keys=True, default=str))
        if key not in memo:
            memo[key] = _cell_seconds(tspec, budget, cell, data_root, device, optim_for)
        if memo[key] is None:
            unknown += 1
        else:
            total += memo[key]
    if unknown:
        notes.append(f"{unknown} cells not estimated (data size unknown before loading, or a CARLA server)")
    notes.append("BC-equivalent: methods with several encoder passes or a gaze predictor take longer")
    busy = _busy()
    if busy is not None:
        notes.append(f"measured under load average {busy:.1f} on {os.cpu_count()} cores: an overestimate")
    return PlanEstimate(len(cells), total, notes, busy=busy is not None)


def _cell_seconds(tspec, budget, cell, data_root, device, optim_for) -> float | None:
    from .data_request import data_request_for

    if tspec.domain not in ("atari", "driving") or "carla" in tspec.name.lower():
        return None
    task = tspec.load(budget)
    request = data_request_for(tspec, budget, data_root)
    try:
        ident = task.data_identity(request)
        info = task.info()
    except Exception:  # a task that cannot describe its data here is not estimated
        return None
    samples = training_samples(ident, budget)
    if samples is None:
        return None
    optim = optim_for(tspec.domain, budget)
    per_epoch = math.ceil(samples / optim.batch_size)
    if budget.max_updates_per_epoch is not None:
        per_epoch = min(per_epoch, budget.max_updates_per_epoch)
    train = budget.epochs * per_epoch * optim.batch_size * seconds_per_sample(
        tuple(info.obs_shape), tspec.domain, budget.precision, budget.threads, device)
    episodes = int(cell.eval.get("episodes", budget.eval_episodes))
    steps = episodes * int(cell.eval.get("max_steps", budget.eval_max_steps))
    step_cost = seconds_per_atari_step() if tspec.domain == "atari" else 1.0 / DRIVING_STEPS_PER_SECOND
    return train + steps * step_cost


def format_duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"

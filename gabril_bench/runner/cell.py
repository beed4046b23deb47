"""``run_cell``: the stateless unit of work every executor calls.

It reads the cell's spec from the store, trains the method, evaluates it, and writes the per-episode
rows and the status. Any exception (including a NaN loss) marks the cell ``failed`` with its reason;
the grid goes on.
"""

from __future__ import annotations

import os
import platform
import socket
import subprocess
import time
import traceback
from functools import lru_cache
from pathlib import Path
from typing import Any

from .. import __version__, registry
from ..task import DataRequest
from ..training.budgets import Budget, resolve_budget
from .grid import Cell
from .store import STATUS_DONE, STATUS_FAILED, STATUS_RUNNING, ResultStore


@lru_cache(maxsize=1)
def git_commit() -> str:
    """The suite's git commit (``unknown`` outside a checkout)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def data_request_for(task_spec, budget: Budget, data_root: str | None) -> DataRequest:
    opts = task_spec.options
    return DataRequest(
        data_root=Path(data_root) if data_root else None,
        num_episodes=opts.get("num_episodes", budget.num_episodes),
        gaze_fraction=float(opts.get("gaze_fraction", 1.0)),
        budget=budget.name,
    )


def resolved_spec(cell: Cell, data_root: str | None) -> dict[str, Any]:
    """Everything needed to run the cell again, plus provenance."""
    mspec = registry.methods.get(cell.method)
    tspec = registry.tasks.get(cell.task)
    return {
        **cell.identity(),
        "key": cell.key,
        "params_hash": cell.params_hash,
        "label": cell.label(),
        "domain": tspec.domain,
        "task_options": tspec.options,
        "method_distribution": mspec.distribution,
        "task_distribution": tspec.distribution,
        "data_root": data_root,
        "suite_version": __version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
    }


def _versions() -> dict[str, str]:
    import numpy
    import torch

    out = {"torch": torch.__version__, "numpy": numpy.__version__}
    try:
        import ale_py

        out["ale_py"] = ale_py.__version__
    except ImportError:
        pass
    return out


def run_cell(store_root: str | Path, key: str, *, progress: bool = True, device: str | None = None) -> str:
    """Run one cell whose spec is in the store; returns the final state (done or failed)."""
    store = ResultStore(store_root)
    if not store.try_lock(key):
        return STATUS_RUNNING
    try:
        return _run_locked(store, key, progress=progress, device=device)
    finally:
        store.unlock(key)


def _run_locked(store: ResultStore, key: str, *, progress: bool, device: str | None) -> str:
    spec = store.read_spec(key)
    attempts = int(store.read_status(key).get("attempts", 0)) + 1
    started = time.time()
    store.write_status(key, state=STATUS_RUNNING, attempts=attempts, host=socket.gethostname(),
                       pid=os.getpid(), started=started, error=None)
    try:
        frame, extra = execute_cell(spec, store, progress=progress, device=device)
        store.write_episodes(key, frame)
        store.write_status(key, state=STATUS_DONE, finished=time.time(), seconds=time.time() - started,
                           versions=_versions(), **extra)
        # Done: the final policy.pt supersedes the resumable training state.
        from ..training.train_state import STATE_FILE, remove_train_state

        remove_train_state(store.cell_dir(key) / STATE_FILE)
        return STATUS_DONE
    except Exception as exc:  # the grid goes on; the reason is kept
        store.write_status(key, state=STATUS_FAILED, finished=time.time(), seconds=time.time() - started,
                           error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
        return STATUS_FAILED


def cell_budget(spec: dict[str, Any]) -> Budget:
    """The spec's budget with its overrides (``train``) applied: the same resolution as the cell's identity."""
    return resolve_budget(spec["budget"], spec.get("train"))


def execute_cell(spec: dict[str, Any], store: ResultStore, *, progress: bool = True,
                 device: str | None = None):
    """Train and evaluate; returns (per-episode DataFrame, status extras)."""
    import pandas as pd
    import torch

    from ..errors import UnavailableError
    from ..method import Artefacts
    from ..training.budgets import optim_for
    from ..training.data import build_training_data
    from ..training.engine import default_device, policy_fn, train_method
    from ..training.train_state import STATE_FILE
    from ..training.validation import finite_or_none

    budget = cell_budget(spec)
    tspec = registry.tasks.get(spec["task"])
    mspec = registry.methods.get(spec["method"])
    task = tspec.load()
    ok, reason = task.availability()
    if not ok:
        raise UnavailableError(reason)
    info = task.info()
    request = data_request_for(tspec, budget, spec.get("data_root"))
    demo = task.load_demos(request, progress=progress)
    data = build_training_data(demo, info, seed=int(spec["seed"]), gaze_fraction=request.gaze_fraction)
    method_cls = mspec.load()
    params = mspec.params.resolve(spec["params"])
    needs = method_cls.requirements_for(params)
    dev = torch.device(device) if device else default_device()
    artefacts = Artefacts()
    if needs.gaze_predictor or needs.vqvae:
        from ..pretrain.artefacts import build_artefacts

        artefacts = build_artefacts(needs, task=task, tspec=tspec, demo=demo, info=info, budget=budget,
                                    request=request, store=store, device=dev, progress=progress)
    torch.manual_seed(int(spec["seed"]))
    method = method_cls(params, info, artefacts)
    cell_dir = store.cell_dir(spec["key"])
    # Per-epoch training state in the cell folder: a preempted, killed or requeued attempt resumes from it.
    result = train_method(method, data, optim=optim_for(info.domain, budget), budget=budget,
                          seed=int(spec["seed"]), device=dev, progress=progress,
                          log_path=cell_dir / "train_log.csv", state_path=cell_dir / STATE_FILE,
                          state_tag=spec["key"], precision=budget.precision)
    save_checkpoint(cell_dir / "policy.pt", method, spec)
    policy = policy_fn(method, dev)
    policy.checkpoint_path = str(cell_dir / "policy.pt")  # for evaluators that run the policy out of process
    episodes = task.evaluate(policy, episodes=int(spec["eval"]["episodes"]),
                             seed=int(spec["seed"]), max_steps=int(spec["eval"]["max_steps"]), progress=progress)
    from ..report.degenerate import cell_flags

    rows = [episode_row(spec, tspec, demo, ep) for ep in episodes]
    frame = pd.DataFrame(rows)
    extra = {"train_seconds": result.seconds, "updates": result.updates,
             "samples_per_second": result.samples_per_second, "final_losses": result.final_logs,
             "data_source": demo.meta.get("source", "unknown"), "device": str(dev),
             "resumed_from_epoch": result.resumed_from_epoch, "epochs": budget.epochs,
             "precision": budget.precision,
             # the final epoch's held-out metrics (NaN -> null: status.json stays standard JSON)
             "validation": finite_or_none(result.validation), "validation_seconds": result.validation_seconds,
             # degenerate results (constant action/score), so status.json shows them without recomputing
             "degenerate": cell_flags(frame)}
    return frame, extra


def episode_row(spec: dict, tspec, demo, ep) -> dict[str, Any]:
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


def save_checkpoint(path: Path, method, spec: dict) -> None:
    """Final policy weights with the full cell spec (written atomically)."""
    import io

    import torch

    from .store import atomic_write_bytes

    buf = io.BytesIO()
    torch.save({"state_dict": method.state_dict(), "spec": spec}, buf)
    atomic_write_bytes(path, buf.getvalue())

"""Slurm executor through submitit (``gabril-bench run --executor slurm ...``).

* All pending cells go out as **one job array** (``executor.map_array``), one array task per cell, at most
  ``slurm_array_parallelism`` running at once (``--slurm-array-parallelism``).
* Each array task runs :class:`CellJob`, a submitit ``Checkpointable``: on preemption or at the time limit
  Slurm signals the task, :meth:`CellJob.checkpoint` releases the cell (status back to ``pending``, lock
  removed, ``preemptions`` counted) and returns the same call, which submitit requeues. The requeued task
  **resumes from the cell's checkpoint**: the engine saves the full training state after every epoch
  (``train_state.pt`` in the cell folder: weights, optimiser, StepLR, generator and RNG states), so at most
  the epoch in flight is recomputed, and the result is bitwise that of an uninterrupted run. A cell whose
  training had finished and that was preempted during evaluation skips straight to evaluation.
* The launcher submits and returns (``--slurm-wait`` to block until the array ends). It can die at any
  point: the store has every spec, every finished cell, and the job ids (``<store>/slurm/<time>.json``).
  Rerunning the same ``gabril-bench run`` skips done cells and cells whose lock a live job holds.
* ``cluster``: ``None`` = submitit's auto-detection (Slurm when ``sbatch`` exists), ``"local"`` = submitit's
  local executor (one process per cell on this machine; used by the tests), ``"debug"`` = in this process.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .executors import Executor, apply_env, forwarded_env, store_states

try:  # the executor is loaded only when chosen; without submitit it explains how to install it
    from submitit.helpers import Checkpointable as _Checkpointable
except ImportError:  # pragma: no cover - exercised only without the distributed extra
    _Checkpointable = object


class CellJob(_Checkpointable):
    """One array task: ``run_cell(store_root, key)``; requeued unchanged on preemption/timeout."""

    def __init__(self, env: dict[str, str] | None = None, cwd: str | None = None, device: str | None = None):
        self.env = dict(env or {})
        self.cwd = cwd
        self.device = device

    def __call__(self, store_root: str, key: str) -> str:
        apply_env(self.env)
        if self.cwd and os.path.isdir(self.cwd):
            os.chdir(self.cwd)
        from .cell import run_cell

        return run_cell(store_root, key, progress=False, device=self.device)

    def checkpoint(self, store_root: str, key: str):  # noqa: D401 - submitit's hook
        """Release the cell this process holds, then resubmit the same call (submitit requeues it)."""
        from submitit.helpers import DelayedSubmission

        from ..training.train_state import STATE_FILE, read_summary
        from .store import STATUS_RUNNING, ResultStore, read_json

        store = ResultStore(store_root)
        try:
            owner = read_json(store.lock_path(key))
        except (OSError, ValueError):
            owner = {}
        if owner.get("host") == socket.gethostname() and int(owner.get("pid", -1)) == os.getpid():
            status = store.read_status(key)
            if status.get("state") == STATUS_RUNNING:
                saved = read_summary(store.cell_dir(key) / STATE_FILE) or {}
                epoch = int(saved.get("epoch", 0)) if saved.get("tag") == key else 0
                where = f"resumes after epoch {epoch}" if epoch else "restarts (no epoch finished yet)"
                store.write_status(key, state="pending", preempted=time.time(),
                                   preemptions=int(status.get("preemptions", 0)) + 1, checkpoint_epoch=epoch,
                                   error=f"preempted or timed out; requeued ({where})")
            store.unlock(key)
        return DelayedSubmission(self, store_root, key)


class SlurmExecutor(Executor):
    """Job arrays through submitit; see the module docstring."""

    name = "slurm"

    def __init__(self, folder: str | Path | None = None, cluster: str | None = None, partition: str | None = None,
                 time_min: int = 60, cpus_per_task: int = 2, gpus_per_node: int = 0, mem_gb: float | None = None,
                 array_parallelism: int = 64, wait: bool = False, extra: dict[str, Any] | None = None,
                 device: str | None = None, max_num_timeout: int = 3):
        self.folder = folder
        self.cluster = cluster
        self.partition = partition
        self.time_min = int(time_min)
        self.cpus_per_task = int(cpus_per_task)
        self.gpus_per_node = int(gpus_per_node)
        self.mem_gb = mem_gb
        self.array_parallelism = int(array_parallelism)
        self.wait = wait
        self.extra = dict(extra or {})
        self.device = device
        self.max_num_timeout = max_num_timeout
        self.jobs: list = []

    def make_executor(self, folder: Path):
        try:
            import submitit
        except ImportError:
            raise ConfigError("the slurm executor needs submitit: pip install 'gabril-bench[distributed]' "
                              "(or pip install submitit)") from None
        executor = submitit.AutoExecutor(folder=str(folder), cluster=self.cluster,
                                         slurm_max_num_timeout=self.max_num_timeout,
                                         local_max_num_timeout=self.max_num_timeout)
        params: dict[str, Any] = {"timeout_min": self.time_min, "cpus_per_task": self.cpus_per_task,
                                  "name": "gabril-bench", "slurm_array_parallelism": self.array_parallelism}
        if self.gpus_per_node:
            params["gpus_per_node"] = self.gpus_per_node
        if self.mem_gb:
            params["mem_gb"] = self.mem_gb
        if self.partition:
            params["slurm_partition"] = self.partition
        # --slurm-extra KEY=VALUE: any sbatch option submitit knows (e.g. account, qos, constraint)
        for k, v in self.extra.items():
            params[k if k.startswith(("slurm_", "local_")) else f"slurm_{k}"] = v
        executor.update_parameters(**params)
        return executor

    def run(self, store_root: Path, keys: Sequence[str], *, progress: bool = True) -> dict[str, str]:
        from ..atomic import atomic_write_json

        keys = list(keys)
        if not keys:
            return {}
        store_root = Path(store_root).resolve()
        folder = Path(self.folder).resolve() if self.folder else store_root / "slurm" / "logs"
        executor = self.make_executor(folder)
        job = CellJob(forwarded_env(), os.getcwd(), self.device)
        jobs = executor.map_array(job, [str(store_root)] * len(keys), keys)
        self.jobs = jobs
        manifest = {"submitted": time.time(), "host": socket.gethostname(), "cluster": executor.cluster,
                    "folder": str(folder), "jobs": {k: j.job_id for k, j in zip(keys, jobs)}}
        atomic_write_json(store_root / "slurm" / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.json", manifest)
        if progress:
            first = jobs[0].job_id.split("_")[0] if jobs else "-"
            print(f"slurm: submitted {len(jobs)} cells as array {first} ({executor.cluster}); logs in {folder}",
                  flush=True)
        if not self.wait:
            states = store_states(store_root, keys)
            return {k: ("submitted" if s == "pending" else s) for k, s in states.items()}
        for i, (key, j) in enumerate(zip(keys, jobs), 1):
            try:
                j.result()
            except Exception as exc:  # the cell's own failures are in its status; this is the job's
                if progress:
                    print(f"slurm: job {j.job_id} for cell {key}: {type(exc).__name__}: {str(exc)[:300]}",
                          flush=True)
            if progress:
                print(f"[{i}/{len(keys)}] job {j.job_id} finished", flush=True)
        return store_states(store_root, keys)

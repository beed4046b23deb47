"""Local process pool executor (``gabril-bench run -j N`` / ``--executor pool``).

* ``concurrent.futures.ProcessPoolExecutor`` with the **spawn** start method (CUDA and forked torch do
  not mix), one cell per task; workers are reused between cells (imports paid once per worker).
* GPUs: when ``torch.cuda.device_count() > 0``, worker *i* sees only GPU ``i mod n_gpus``
  (``CUDA_VISIBLE_DEVICES`` is set in the worker before torch loads). The launcher's own
  ``CUDA_VISIBLE_DEVICES`` list is respected.
* CPU threads per worker: ``max(1, cpus // N)`` (``torch.set_num_threads`` and ``OMP_NUM_THREADS``), so N
  workers do not oversubscribe the machine.
* A worker that dies (OOM killer, segfault) breaks the pool: the cells it held are left to the store's
  stale-lock rule, the pool is rebuilt once, and the cells that had not finished are tried again.
* A launcher asked to stop (Ctrl-C, SIGTERM, SIGHUP; see :mod:`gabril_bench.termination`) stops its workers
  before it exits: each releases its cell's lock and leaves its training state, so the next run resumes the
  cell at once, and no orphan goes on training. Without this a SIGTERM to the launcher alone left the workers
  running their cells to the end, their locks held.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from ..errors import StoreError
from ..termination import TERMINATING_SIGNALS, Terminated
from .executors import Executor, GridProgress, apply_env, cell_label, forwarded_env, store_states


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def visible_gpu_ids() -> list[str]:
    """GPU ids as the launcher sees them (entries of its CUDA_VISIBLE_DEVICES, else 0..n-1)."""
    try:
        import torch

        count = torch.cuda.device_count()
    except Exception:  # no torch or a broken driver: CPU only
        count = 0
    if count <= 0:
        return []
    visible = os.environ.get("CUDA_VISIBLE_DEVICES", "").strip()
    if visible:
        ids = [v.strip() for v in visible.split(",") if v.strip()]
        return ids[:count]
    return [str(i) for i in range(count)]


# --------------------------------------------------------------------------------- worker side
_WORKER: dict = {}
#: What stops a worker: Ctrl-C (it reaches every process of the terminal) and the polite kills.
_WORKER_STOP_SIGNALS = (signal.SIGINT, *TERMINATING_SIGNALS)


def _init_worker(slots, gpu_ids: list[str], threads: int, env: dict[str, str],
                 notes_seen: set[str] | None = None) -> None:
    """Runs once in each spawned worker, before torch is imported there."""
    apply_env(env)
    if notes_seen is not None:  # the launcher shows warnings as notes: so do its workers, minus those it said
        from .. import notes

        notes.install(notes_seen)
    slot = slots.get()
    _WORKER["slot"] = slot
    if gpu_ids:
        os.environ["CUDA_VISIBLE_DEVICES"] = gpu_ids[slot % len(gpu_ids)]
    else:
        os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["MKL_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)
    _WORKER["threads"] = threads
    for sig in _WORKER_STOP_SIGNALS:
        signal.signal(sig, _worker_stop)


def _worker_stop(signum: int, _frame: object) -> None:
    """A stop signal in a worker (Ctrl-C reaches every process of the terminal; the launcher sends SIGTERM).

    Mid-cell it raises :class:`Terminated`, so that the cell's ``finally`` releases its lock; the worker then
    runs no further cell and leaves when the pool shuts down. Between cells it just ends. Later signals do
    nothing, so that they cannot cut that unwinding short (a handler that does nothing, not SIG_IGN: a signal
    already on its way when the handler changes would raise "ignored due to race condition").
    """
    for sig in _WORKER_STOP_SIGNALS:
        signal.signal(sig, _ignore_signal)
    _WORKER["stopping"] = True
    if _WORKER.get("busy"):
        raise Terminated(signum)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(128 + signum)


def _ignore_signal(_signum: int, _frame: object) -> None:
    pass


#: What a worker reports for a cell it was stopped in, or did not start because it was stopping.
STOPPED = "stopped"


def _pool_task(store_root: str, key: str, device: str | None, progress: bool = False) -> tuple[str, str, int]:
    from ..progress import line_mode
    from .cell import run_cell

    if _WORKER.get("stopping"):  # a cell already queued to this worker when the stop came: not started
        return key, STOPPED, os.getpid()
    _WORKER["busy"] = True
    try:
        # Workers share the launcher's terminal or log: their epoch lines say whose they are, and draw no bars.
        with line_mode(f"  [{cell_label(store_root, key)}] "):
            state = run_cell(store_root, key, progress=progress, device=device)
    except Terminated:  # the cell's lock is released by now; its training state stays for the next run
        state = STOPPED
    finally:
        _WORKER["busy"] = False
    return key, state, os.getpid()


def stop_workers(timeout_s: float = 60.0) -> int:
    """Ask every worker process of this launcher to stop (SIGTERM), wait up to ``timeout_s`` for them to
    release their cells, then kill what is left (its lock goes stale as after a crash); returns how many
    were stopped."""
    import multiprocessing as mp
    import time

    workers = mp.active_children()
    for proc in workers:
        proc.terminate()
    deadline = time.monotonic() + timeout_s
    for proc in workers:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(5)
    return len(workers)


# --------------------------------------------------------------------------------- launcher side
def _launcher_notes() -> set[str] | None:
    """The notes the launcher has shown, when it shows warnings as notes (the command line), else None."""
    from .. import notes

    return notes.seen_texts() if notes.installed() else None


class PoolExecutor(Executor):
    """Cells on ``jobs`` local worker processes."""

    name = "pool"

    def __init__(self, jobs: int | None = None, device: str | None = None, threads: int | None = None,
                 max_tasks_per_child: int | None = None, max_restarts: int = 1):
        self.jobs = jobs
        self.device = device
        self.threads = threads
        self.max_tasks_per_child = max_tasks_per_child
        self.max_restarts = max_restarts
        self.worker_pids: set[int] = set()

    def plan_workers(self, n_cells: int) -> tuple[int, list[str], int]:
        """(workers, gpu ids, threads per worker) for ``n_cells`` cells."""
        gpus = visible_gpu_ids()
        jobs = self.jobs or (len(gpus) if gpus else available_cpus())
        workers = max(1, min(int(jobs), n_cells))
        threads = self.threads or max(1, available_cpus() // workers)
        return workers, gpus, threads

    def run(self, store_root: Path, keys: Sequence[str], *, progress: bool = True) -> dict[str, str]:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        keys = list(keys)
        if not keys:
            return {}
        store_root = Path(store_root).resolve()
        workers, gpus, threads = self.plan_workers(len(keys))
        if progress:
            where = f"GPUs {','.join(gpus)}" if gpus else "CPU"
            print(f"pool: {workers} workers x {threads} threads on {where}; {len(keys)} cells", flush=True)
        ctx = mp.get_context("spawn")
        results: dict[str, str] = {}
        remaining = list(keys)
        env = forwarded_env()
        restarts = 0
        done_count = 0
        tracker = GridProgress(len(keys))
        while remaining:
            slots = ctx.Queue()
            for i in range(workers):
                slots.put(i)
            kwargs = {}
            if self.max_tasks_per_child:
                kwargs["max_tasks_per_child"] = self.max_tasks_per_child
                # a replacement worker needs a slot of its own
                for i in range(workers, workers + len(remaining)):
                    slots.put(i)
            broken = False
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                     initargs=(slots, gpus, threads, env, _launcher_notes()), **kwargs) as pool, \
                    _stopping_workers_on_exit(pool, progress):
                futures = {pool.submit(_pool_task, str(store_root), key, self.device, progress): key
                           for key in remaining}
                for fut in as_completed(futures):
                    key = futures[fut]
                    try:
                        _, state, pid = fut.result()
                        self.worker_pids.add(pid)
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except StoreError:  # the store cannot be written: stop (its cells stay pending), one line
                        pool.shutdown(wait=False, cancel_futures=True)
                        raise
                    except Exception as exc:  # run_cell records failures itself; this is infrastructure
                        state = "failed"
                        if progress:
                            print(f"pool: cell {key} raised in the worker: {type(exc).__name__}: {exc}", flush=True)
                    results[key] = state
                    done_count += 1
                    tracker.finished(state)
                    if progress:
                        print(f"[{done_count}/{len(keys)}] {state:<7} {cell_label(store_root, key)}  |  "
                              f"{tracker.line()}", flush=True)
            remaining = [k for k in remaining if k not in results]
            if not broken or not remaining:
                break
            if restarts >= self.max_restarts:
                if progress:
                    print(f"pool: a worker died again; {len(remaining)} cells left for the next run", flush=True)
                break
            restarts += 1
            if progress:
                print(f"pool: a worker died; restarting the pool for {len(remaining)} cells", flush=True)
        # The store is the truth (a cell another worker held shows as running, a dead one as pending).
        return store_states(store_root, keys)


class _stopping_workers_on_exit:
    """When the launcher is stopped (Ctrl-C, :class:`Terminated`), cancel the queued cells and stop the workers
    before the pool's own exit, which would otherwise wait for every queued cell to run."""

    def __init__(self, pool, progress: bool):
        self.pool, self.progress = pool, progress

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, Terminated)):
            self.pool.shutdown(wait=False, cancel_futures=True)
            stopped = stop_workers()
            if self.progress:
                print(f"pool: stopped {stopped} workers; their cells keep their training state", flush=True)
        return False

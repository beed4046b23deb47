"""``run_cell``: the stateless unit of work every executor calls.

It reads the cell's spec from the store, trains the method, evaluates it, and writes the per-episode
rows and the status. Any exception (including a NaN loss or non-finite final weights) marks the cell
``failed`` with its reason; the grid goes on. A cell is computed at most once however many workers share
the store: its state is read again under its lock, and a cell another worker finished meanwhile is skipped.
Before the policy is evaluated the training data's human gaze is poisoned (see
:meth:`gabril_bench.training.data.TrainingData.poison_gaze`), so no policy can read it at test time.
A store that cannot be written (read-only, full disk, an I/O error on one of its own files) is not the
method's failure: the run stops with one :class:`StoreIOError` line and the cell stays ``pending``. While
the cell runs, a heartbeat thread keeps its lock fresh (see :mod:`.locks`), so that other workers can tell a
live owner from a dead one on any host.
"""

from __future__ import annotations

import errno
import os
import platform
import socket
import subprocess
import time
import traceback
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import __version__, registry
from ..atomic import atomic_write_bytes, clean_temp_files
from ..cell_spec import CellSpec
from ..errors import DamagedCellError, StoreError, StoreIOError
from .cell_context import resolve_cell
from .data_request import cell_budget, data_request_for  # noqa: F401 - re-exported: callers import them here
from .episode_rows import episode_row  # noqa: F401 - re-exported: callers import it here
from .grid import Cell, installed_version
from .store import STATUS_DAMAGED, STATUS_DONE, STATUS_FAILED, STATUS_PENDING, STATUS_RUNNING, ResultStore

if TYPE_CHECKING:
    from ..training.context import ResolvedCell

#: Version of the spec.json layout: 2 records the method's distribution version.
SPEC_VERSION = 2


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


def resolved_spec(cell: Cell, data_root: str | None) -> dict[str, Any]:
    """Everything needed to run the cell again, plus provenance: the spec.json document of ``cell``."""
    return cell_spec(cell, data_root).to_json()


def cell_spec(cell: Cell, data_root: str | None) -> CellSpec:
    """The :class:`CellSpec` of ``cell``: its identity, key and label, and provenance (versions, commit)."""
    mspec = registry.methods.get(cell.method)
    tspec = registry.tasks.get(cell.task)
    doc = {
        **cell.identity(),
        "key": cell.key,
        "params_hash": cell.params_hash,
        "label": cell.label(),
        "domain": tspec.domain,
        "task_options": tspec.options,
        "method_distribution": mspec.distribution,
        # the installed version of the method's distribution: a store reused after an upgrade shows it stale
        "method_distribution_version": installed_version(mspec.distribution) if mspec.distribution else None,
        "spec_version": SPEC_VERSION,
        "task_distribution": tspec.distribution,
        "data_root": data_root,
        "suite_version": __version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
    }
    return CellSpec(**doc, missing=frozenset() if "train" in doc else frozenset({"train"}))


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
    """Run one cell whose spec is in the store; returns the final state.

    ``done`` or ``failed`` (also ``done`` when another worker finished it meanwhile), ``running`` when another
    worker holds it, ``damaged`` when its spec is unreadable (nothing is written then). A bad key raises
    :class:`ConfigError`; a store that cannot be written raises :class:`StoreIOError`, and a cell folder that
    is or holds a symbolic link :class:`StoreError` (the cell stays ``pending`` either way).
    """
    store = ResultStore(store_root)
    store.cell_dir(key)  # validates the key before anything is touched
    store.check_cell_folder(key)  # a planted symbolic link is never read or written through: one line
    try:
        store.read_spec(key)
    except DamagedCellError:
        return STATUS_DAMAGED
    except FileNotFoundError:
        return STATUS_PENDING  # pruned (or never written): nothing to run, and nothing is written
    with _store_writes(store):
        locked = store.try_lock(key)
    if not locked:
        return STATUS_RUNNING
    beat = store.heartbeat(key)
    try:
        return _run_locked(store, key, progress=progress, device=device, beat=beat)
    finally:
        beat.stop()
        try:
            store.unlock(key)
        except OSError:
            pass  # a read-only store: the lock's heartbeat stops, so it is stale after the lock timeout


class _store_writes:
    """Turn an ``OSError`` of a store write into one :class:`StoreIOError` line (no chained tracebacks)."""

    def __init__(self, store: ResultStore):
        self.store = store

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, OSError):
            raise store_write_error(self.store, exc) from None
        return False


#: OS errors that say the store cannot take a write (rather than that a file of the cell is missing).
STORE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EACCES, errno.EPERM,
                          errno.EFBIG, errno.ESTALE})


def store_os_error(store: ResultStore, exc: BaseException) -> OSError | None:
    """``exc`` when it is the store's own failure (an OS error writing a file under the store), else None.

    A method's own error (its loss, its data, a file it writes elsewhere) is not: its cell fails as always.
    """
    if not isinstance(exc, OSError) or exc.errno not in STORE_ERRNOS or not exc.filename:
        return None
    try:
        inside = Path(os.fsdecode(exc.filename)).resolve().is_relative_to(store.root.resolve())
    except (OSError, ValueError):
        return None
    return exc if inside else None


def store_write_error(store: ResultStore, exc: OSError) -> StoreIOError:
    """The one-line error for a store that cannot be written."""
    where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
    return StoreIOError(f"cannot write to store {store.root}: {exc.strerror or exc}{where}; make the store writable "
                      "(or free disk space) and rerun: done cells are kept and unfinished ones resume")


def _run_locked(store: ResultStore, key: str, *, progress: bool, device: str | None, beat=None) -> str:
    cell_dir = store.cell_dir(key)
    with _store_writes(store):
        clean_temp_files(cell_dir, ours_dead=True)  # litter of writers killed in this cell
        spec = {**store.read_spec(key), "key": key}
        store.repair(key)  # a damaged status or result file is set aside; the cell is then recomputed
        if store.state(key) == STATUS_DONE:
            # Another worker finished it while this one waited: never compute a cell twice. (A worker killed
            # right after writing done may have left its training state: the policy supersedes it.)
            from ..training.train_state import STATE_FILE, remove_train_state

            remove_train_state(cell_dir / STATE_FILE)
            return STATUS_DONE
        attempts = int(store.read_status(key).get("attempts", 0)) + 1
        started = time.time()
        store.write_status(key, state=STATUS_RUNNING, attempts=attempts, host=socket.gethostname(),
                           pid=os.getpid(), started=started, error=None, damaged=None)
    try:
        frame, extra = execute_cell(spec, store, progress=progress, device=device)
        if beat is not None and beat.lost:
            # Judged dead (no heartbeat for the lock timeout: suspended, or cut off from the store) and taken
            # over: the new owner writes the results, this worker leaves the cell to it.
            import sys

            print(f"gabril-bench: cell {key}: another worker took this cell over while it ran (its lock's "
                  "heartbeat had stopped); leaving it to that worker", file=sys.stderr)
            return STATUS_RUNNING
        store.write_episodes(key, frame)
        store.write_status(key, state=STATUS_DONE, finished=time.time(), seconds=time.time() - started,
                           versions=_versions(), policy_bytes=store.policy_path(key).stat().st_size, **extra)
        # Done: the final policy.pt supersedes the resumable training state.
        from ..training.train_state import STATE_FILE, remove_train_state

        remove_train_state(cell_dir / STATE_FILE)
        clean_temp_files(cell_dir, ours_dead=True)
        return STATUS_DONE
    except Exception as exc:  # the grid goes on; the reason is kept
        store_exc = exc if isinstance(exc, StoreError) else store_os_error(store, exc)
        if store_exc is not None:  # the store's failure, not the method's: stop, and leave the cell to retry
            _leave_pending(store, key)
            raise (store_exc if isinstance(store_exc, StoreError) else store_write_error(store, store_exc)) from None
        try:
            store.write_status(key, state=STATUS_FAILED, finished=time.time(), seconds=time.time() - started,
                               error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
        except OSError as write_exc:  # the store itself is the problem (read-only, disk full): stop, one line
            raise store_write_error(store, write_exc) from None
        return STATUS_FAILED


def _leave_pending(store: ResultStore, key: str) -> None:
    """Put a cell the store failed back to ``pending`` (best effort: the store may take no write at all; a
    ``running`` status whose lock is released reads as pending anyway)."""
    try:
        store.write_status(key, state=STATUS_PENDING, finished=None)
    except (OSError, StoreError):
        pass


def execute_cell(spec: dict[str, Any], store: ResultStore, *, progress: bool = True,
                 device: str | None = None):
    """Train and evaluate the cell of ``spec`` (its spec.json document); returns (per-episode DataFrame,
    status extras)."""
    from ..training.engine import torch_threads
    from .cpu_kernels import ensure_kernels

    cell = resolve_cell(spec, artefacts_dir=store.artefacts_dir)  # resolves; computes nothing yet
    capability = ensure_kernels(cell.budget.cpu_kernels)  # before this cell computes anything
    with torch_threads(cell.budget.threads):  # a budget that fixes the threads gets them for training and evaluation
        frame, extra = _execute_cell(cell, store, progress=progress, device=device)
    return frame, {**extra, "cpu_kernels": cell.budget.cpu_kernels or "native", "cpu_capability": capability}


def _execute_cell(cell: ResolvedCell, store: ResultStore, *, progress: bool, device: str | None):
    import pandas as pd
    import torch

    from ..errors import UnavailableError
    from ..method import Artefacts
    from ..pretrain.quality import cell_predictor_fields, cell_vqvae_fields
    from ..training.engine import check_finite_weights, default_device, policy_fn, train_cell
    from ..training.precision import effective_precision
    from ..training.train_state import STATE_FILE
    from ..training.validation import finite_or_none

    budget, task = cell.budget, cell.task
    ok, reason = task.availability()
    if not ok:
        raise UnavailableError(reason)
    info = cell.info
    demo = cell.demo(progress)
    data = cell.training_data()
    needs = cell.needs
    dev = torch.device(device) if device else default_device()
    artefacts = Artefacts()
    if needs.gaze_predictor or needs.vqvae:
        from ..pretrain.artefacts import build_artefacts

        artefacts = build_artefacts(needs, task=task, demo=demo, info=info, budget=budget,
                                    request=cell.request, store=store, device=dev, progress=progress)
    torch.manual_seed(cell.seed)
    method = cell.method_cls(cell.params, info, artefacts)
    cell_dir = store.cell_dir(cell.key)
    from .intermediate import intermediate_evaluator

    # Off unless the cell's eval asks for it ("every": N epochs); its rows go beside the final ones.
    on_epoch = intermediate_evaluator(cell, method=method, device=dev, cell_dir=cell_dir,
                                      fresh=not (cell_dir / STATE_FILE).exists(), progress=progress)
    # Per-epoch training state in the cell folder: a preempted, killed or requeued attempt resumes from it.
    trained_from = time.time()
    result = train_cell(cell, method, data, folder=cell_dir, device=dev, progress=progress, on_epoch=on_epoch)
    check_finite_weights(method)
    # Human gaze is for training only: poison it before the policy plays, so a method that kept a reference to
    # its training data fails loudly here instead of reading gaze at test time.
    data.poison_gaze()
    doc = cell.spec.to_json()
    save_checkpoint(cell_dir / "policy.pt", method, doc)
    policy = policy_fn(method, dev, checkpoint_path=str(cell_dir / "policy.pt"))
    episodes = task.evaluate(policy, episodes=int(cell.spec.eval["episodes"]),
                             seed=cell.seed, max_steps=int(cell.spec.eval["max_steps"]), progress=progress)
    from ..stats.degenerate import cell_flags

    if not result.resumed_from_epoch:  # a resumed cell's time is partial; pretraining is not in its time
        _teach_estimate(cell, dev, seconds=time.time() - trained_from)
    rows = [episode_row(doc, cell.tspec, demo, ep) for ep in episodes]
    frame = pd.DataFrame(rows)
    extra = {"train_seconds": result.seconds, "updates": result.updates,
             "samples_per_second": result.samples_per_second, "final_losses": result.final_logs,
             "data_source": demo.meta.get("source", "unknown"), "device": str(dev),
             "resumed_from_epoch": result.resumed_from_epoch, "epochs": budget.epochs,
             "precision": budget.precision,
             # bf16 runs fp32 on hardware without native bf16 kernels (training/precision.py)
             "precision_used": effective_precision(dev, budget.precision),
             # the final epoch's held-out metrics, the gaze predictor's and the VQ-VAE's (pretrain/quality.py);
             # NaN -> null
             "validation": {**finite_or_none(result.validation), **cell_predictor_fields(artefacts.extra, cell_dir),
                            **cell_vqvae_fields(artefacts.extra)},
             "validation_seconds": result.validation_seconds,
             # degenerate results (constant action/score), so status.json shows them without recomputing
             "degenerate": cell_flags(frame)}
    return frame, extra


def _teach_estimate(cell: ResolvedCell, device, *, seconds: float) -> None:
    """Tell later plans how long this cell really took against what a plan estimates for it
    (:func:`~gabril_bench.runner.estimate.record_finished_cell`); never fails the cell."""
    import torch

    from .estimate import correction_budget, method_setting, predicted_cell_seconds, record_finished_cell

    try:
        predicted = predicted_cell_seconds(cell.tspec, cell.budget, dict(cell.spec.eval), data_root=cell.spec.data_root,
                                           device=str(device), threads=torch.get_num_threads())
    except Exception:  # an estimate that cannot be made teaches nothing
        return
    if predicted is not None:
        setting = method_setting(cell.spec.method, dict(cell.spec.params), cell.tspec.domain)
        record_finished_cell(cell.tspec.domain, correction_budget(cell.budget), predicted, seconds, method=setting)


def save_checkpoint(path: Path, method, spec: dict) -> None:
    """Final policy weights with the full cell spec (written atomically)."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save({"state_dict": method.state_dict(), "spec": spec}, buf)
    atomic_write_bytes(path, buf.getvalue())

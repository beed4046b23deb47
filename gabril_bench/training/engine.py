"""Training engine: uint8 dataset on the device, batches drawn by index, Adam + StepLR per epoch.

Reproducibility: on CPU, a fixed seed gives bitwise-identical weights and scores (one generator
drives the shuffles; deterministic algorithms are requested; the dataset split uses the official
Python ``random`` shuffle). On a GPU the official code also forces deterministic cuDNN; we do the same.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..method import Batch, Method
from .budgets import Budget, OptimConfig
from .data import TrainingData
from .precision import PRECISIONS, autocast_for, use_channels_last  # noqa: F401 - re-exported

if TYPE_CHECKING:
    from .context import ResolvedCell


class NonFiniteLossError(RuntimeError):
    """The loss became NaN or infinite; the cell is marked failed with this message."""


class NonFiniteWeightsError(NonFiniteLossError):
    """Training ended with NaN or infinite weights (with finite losses); the cell fails like a NaN loss."""


def check_finite_weights(method: torch.nn.Module) -> None:
    """Raise :class:`NonFiniteWeightsError` naming the first parameter or buffer that is not finite."""
    for kind, items in (("parameter", method.named_parameters()), ("buffer", method.named_buffers())):
        for name, value in items:
            if value.dtype.is_floating_point and not bool(torch.isfinite(value.detach()).all()):
                bad = int((~torch.isfinite(value.detach())).sum())
                raise NonFiniteWeightsError(f"training ended with {bad} non-finite values in {kind} {name!r}; "
                                            "lower the learning rate or check the method's update")


@dataclass
class TrainResult:
    epochs: int
    updates: int
    seconds: float
    samples_per_second: float
    final_logs: dict[str, float] = field(default_factory=dict)
    resumed_from_epoch: int = 0  # epochs restored from a saved training state (0: started from scratch)
    #: the final epoch's held-out metrics (``val_*``, see :mod:`gabril_bench.training.validation`); {} if off
    validation: dict[str, float] = field(default_factory=dict)
    validation_seconds: float = 0.0  # of this process's validations (included in ``seconds``)


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        # As the official code: deterministic cuDNN. (CPU kernels used here are deterministic already, and
        # torch.use_deterministic_algorithms costs ~3 s of imports per process, so it is GPU-only.)
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """Run the block with ``threads`` intra-op torch threads (None: leave the current setting).

    CPU results are bitwise reproducible for a fixed thread count only (reductions split by thread), so a
    budget whose numbers are compared across machines fixes it; the previous count is restored after."""
    if threads is not None and threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    # the same setting and restore (envs imports no training code)
    from ..envs.eval_layout import policy_threads

    with policy_threads(threads):
        yield


def gather_extras(extras: dict[str, torch.Tensor], idx: torch.Tensor) -> dict[str, torch.Tensor]:
    return {name: value[idx] for name, value in extras.items()}


def iterate_batches(train_idx: torch.Tensor, batch_size: int, generator: torch.Generator,
                    max_updates: int | None = None):
    """Shuffled index batches over one epoch (the last partial batch is kept, as the official loader)."""
    perm = train_idx[torch.randperm(len(train_idx), generator=generator).to(train_idx.device)]
    n_batches = math.ceil(len(perm) / batch_size)
    if max_updates is not None:
        n_batches = min(n_batches, max_updates)
    for b in range(n_batches):
        yield perm[b * batch_size:(b + 1) * batch_size]


def optimisation_step(method: Method, optimizer: torch.optim.Optimizer, batch: Batch, *,
                      precision: str = "fp32", device: torch.device | None = None):
    """One update: the method's loss on ``batch`` (checked finite), backward, optimiser step.

    Returns the method's ``LossOutput``. Shared by :func:`train_method` and the training benchmarks,
    so that what is timed is what trains.
    """
    device = device or batch.obs.device
    with autocast_for(device, precision):
        out = method.loss(batch)
    if not torch.isfinite(out.loss):
        raise NonFiniteLossError(f"loss became {out.loss.item()} (parts: {out.logs}); lower the learning rate "
                                 "or check the method's loss")
    optimizer.zero_grad(set_to_none=True)
    out.loss.backward()
    optimizer.step()
    return out


def _truncate_log(log_path: Path, epochs: int) -> list[dict[str, str]] | None:
    """Rows of an existing per-epoch log up to ``epochs`` (a resumed run rewrites the rest).

    ``None`` when the log cannot give exactly epochs 1..``epochs`` (missing, damaged or cut short): the
    caller then trains from scratch, so that the log and the weights still match an uninterrupted run.
    """
    try:
        with open(log_path, newline="") as fh:
            rows = [row for row in csv.DictReader(fh) if int(row.get("epoch") or 0) <= epochs]
    except (OSError, ValueError, UnicodeDecodeError, csv.Error):
        return None
    if [int(row["epoch"]) for row in rows] != list(range(1, epochs + 1)):
        return None
    return rows


class _EpochLog:
    """The per-epoch CSV: one header (from the first row), every row with the same columns.

    The whole file is rewritten through the atomic writer after every row (a few hundred rows at most), so a
    crash or a full disk leaves the previous file whole, and a symbolic link planted at its path is replaced,
    never written through. A resumed run rewrites the file at its first new row (or at close), the rows kept
    from the interrupted run first, so that a crash before then leaves the old file to resume from. Kept rows
    written by an older version without some of the new columns get them empty.
    """

    def __init__(self, path: Path | None, kept_rows: list[dict[str, str]]):
        self.path, self.rows = path, list(kept_rows)
        self.fieldnames: list[str] | None = None
        if path is not None and not kept_rows:
            from ..atomic import atomic_write_bytes

            atomic_write_bytes(path, b"")  # a fresh run: no stale rows of an earlier attempt, even if it fails early

    def _flush(self) -> None:
        import io

        from ..atomic import atomic_write_bytes

        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=self.fieldnames, restval="")
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_bytes(self.path, text.getvalue().encode())

    def write(self, row: dict) -> None:
        if self.path is None:
            return
        if self.fieldnames is None:
            names = list(self.rows[0]) if self.rows else []
            self.fieldnames = names + [k for k in row if k not in names]
        self.rows.append(row)
        self._flush()

    def close(self) -> None:
        if self.path is not None and self.fieldnames is None and self.rows:
            self.fieldnames = list(self.rows[0])
            self._flush()


def train_method(method: Method, data: TrainingData, *, optim: OptimConfig, budget: Budget, seed: int,
                 device: torch.device | None = None, progress: bool = True, log_path: Path | None = None,
                 on_epoch: Callable[[int, dict[str, float]], None] | None = None,
                 state_path: Path | None = None, state_tag: str = "", precision: str = "fp32",
                 validation: bool = True) -> TrainResult:
    """Train ``method`` in place on ``data.train_idx`` for ``budget.epochs`` epochs.

    With ``state_path``, the full training state is saved there after every epoch, and a state found
    there with the same ``state_tag`` is resumed from (bitwise the result of an uninterrupted run).
    ``precision`` is one of :data:`PRECISIONS` (``fp32`` default). With ``validation`` (default), the
    held-out metrics of :func:`~gabril_bench.training.validation.validate` are computed after every epoch
    (without touching the training RNGs), logged beside the losses and returned for the final epoch.
    """
    from ..progress import EpochProgress
    from .train_state import load_train_state, rng_states, save_train_state, set_rng_states
    from .validation import prepare_validation, validate

    device = device or default_device()
    autocast_for(device, precision)  # validates the name before any work
    seed_everything(seed)
    channels_last = use_channels_last(device)
    method.to(device)
    if channels_last:
        method.to(memory_format=torch.channels_last)
    data.to(device)
    extras = {k: v.to(device) for k, v in method.prepare(data).items()}
    params = [p for p in method.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=optim.lr, weight_decay=optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=optim.lr_step_epochs, gamma=optim.lr_gamma)
    generator = torch.Generator().manual_seed(seed)
    resume = None
    if state_path is not None:
        # Saved before a resume changes anything: a damaged log means the state cannot be resumed after all.
        fresh = {"method": copy.deepcopy(method.state_dict()), "optimizer": copy.deepcopy(optimizer.state_dict()),
                 "scheduler": copy.deepcopy(scheduler.state_dict()), "generator": generator.get_state(),
                 "rng": rng_states()}
        resume = load_train_state(state_path, tag=state_tag, method=method, optimizer=optimizer,
                                  scheduler=scheduler, generator=generator)
        if resume and log_path is not None and _truncate_log(log_path, resume.epoch) is None:
            import warnings

            warnings.warn(f"{log_path} does not hold the {resume.epoch} epochs of the saved training state "
                          "(damaged or missing): training from scratch", stacklevel=2)
            method.load_state_dict(fresh["method"])
            optimizer.load_state_dict(fresh["optimizer"])
            scheduler.load_state_dict(fresh["scheduler"])
            generator.set_state(fresh["generator"])
            set_rng_states(fresh["rng"])
            resume = None
    start_epoch = resume.epoch if resume else 0

    n_train = len(data.train_idx)
    per_epoch = math.ceil(n_train / optim.batch_size)
    if budget.max_updates_per_epoch is not None:
        per_epoch = min(per_epoch, budget.max_updates_per_epoch)
    # A live bar on a terminal, one line per epoch in a log (loss, held-out accuracy, elapsed, ETA)
    bar = EpochProgress(desc="train", epochs=budget.epochs, updates_per_epoch=per_epoch, start_epoch=start_epoch,
                        enabled=progress)
    kept_rows = (_truncate_log(log_path, start_epoch) or []) if (log_path and resume) else []
    log = _EpochLog(log_path, kept_rows)
    updates, samples = (resume.updates, resume.samples) if resume else (0, 0)
    spent_before = resume.seconds if resume else 0.0
    t0 = time.perf_counter()
    logs: dict[str, float] = dict(resume.logs) if resume else {}
    val: dict[str, float] = {}
    val_set = None
    val_seconds = 0.0

    def run_validation() -> dict[str, float]:
        nonlocal val_set, val_seconds
        start = time.perf_counter()
        if val_set is None:  # after the first epoch: a gaze method's full mask table exists by then
            val_set = prepare_validation(data)
        out = validate(method, data, device=device, precision=precision, channels_last=channels_last,
                       prepared=val_set, extras=extras)
        val_seconds += time.perf_counter() - start
        return out

    method.train()
    try:
        for epoch in range(start_epoch, budget.epochs):
            sums: dict[str, float] = {}
            count = 0
            for idx in iterate_batches(data.train_idx, optim.batch_size, generator, budget.max_updates_per_epoch):
                batch = Batch(data, idx, data.obs_uint8(idx), gather_extras(extras, idx), channels_last)
                try:
                    out = optimisation_step(method, optimizer, batch, precision=precision, device=device)
                except NonFiniteLossError as exc:
                    raise NonFiniteLossError(f"at epoch {epoch + 1}, update {updates + 1}: {exc}") from None
                updates += 1
                samples += batch.size
                count += 1
                for key, value in {"loss": float(out.loss.detach()), **out.logs}.items():
                    sums[key] = sums.get(key, 0.0) + value
                bar.update(1)
            scheduler.step()
            logs = {key: value / max(count, 1) for key, value in sums.items()}
            if validation:
                val = run_validation()
            bar.epoch_done(epoch + 1, {**logs, **val})
            log.write({"epoch": epoch + 1, "lr": scheduler.get_last_lr()[0], **logs, **val})
            if state_path is not None:
                save_train_state(state_path, tag=state_tag, epoch=epoch + 1, total_epochs=budget.epochs,
                                 updates=updates, samples=samples,
                                 seconds=spent_before + time.perf_counter() - t0, logs=logs, method=method,
                                 optimizer=optimizer, scheduler=scheduler, generator=generator)
            if on_epoch is not None:
                on_epoch(epoch + 1, logs)
        if validation and not val and budget.epochs > 0:
            val = run_validation()  # resumed past the last epoch: the final weights are the loaded ones
    finally:
        bar.close()
        log.close()
    seconds = spent_before + time.perf_counter() - t0
    method.eval()
    return TrainResult(budget.epochs, updates, seconds, samples / max(seconds, 1e-9), logs,
                       resumed_from_epoch=start_epoch, validation=val, validation_seconds=val_seconds)


def train_cell(cell: ResolvedCell, method: Method, data: TrainingData, *, folder: Path,
               device: torch.device | None = None, progress: bool = True,
               on_epoch: Callable[[int, dict[str, float]], None] | None = None) -> TrainResult:
    """:func:`train_method` as a cell trains: its optimiser, budget, precision and seed, the per-epoch log
    (``train_log.csv``) and the resumable training state in the cell's ``folder``, tagged with its key."""
    from .train_state import STATE_FILE

    return train_method(method, data, optim=cell.optim, budget=cell.budget, seed=cell.seed, device=device,
                        progress=progress, log_path=folder / "train_log.csv", state_path=folder / STATE_FILE,
                        state_tag=cell.key, precision=cell.budget.precision, on_epoch=on_epoch)


class MethodPolicy:
    """A trained method as a batched numpy policy: uint8 ``(B, k, H, W)`` observations -> actions.

    ``device`` is where it runs: evaluators fork a CPU policy into worker processes
    (:func:`gabril_bench.envs.eval_layout.can_fork`). ``checkpoint_path`` is the ``policy.pt`` it can be
    rebuilt from (None: unsaved), for evaluators that run a policy out of process (the CARLA agent).
    """

    def __init__(self, method: Method, device: torch.device | None = None, checkpoint_path: str | None = None):
        self.method = method
        self.device = device or next(method.parameters()).device
        self.checkpoint_path = checkpoint_path
        method.eval()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(obs)).to(self.device).float().div_(255.0)
            x = x.contiguous(memory_format=torch.channels_last)
            return self.method.act(x).cpu().numpy()


def policy_fn(method: Method, device: torch.device | None = None, checkpoint_path: str | None = None) -> MethodPolicy:
    """``method`` as a :class:`MethodPolicy` on ``device`` (default: where its parameters are)."""
    return MethodPolicy(method, device, checkpoint_path)

"""The training loop shared by the gaze predictor and the VQ-VAE.

Adam (wd 0), an optional StepLR stepped per epoch, shuffled batches drawn by index from a
:class:`~gabril_bench.training.data.TrainingData` (keeping the last partial batch, as the official
loaders do). A fixed ``seed`` gives identical weights on CPU.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch
from torch import nn

from .identity import FitConfig


def fit(model: nn.Module, loss_fn: Callable[[torch.Tensor], torch.Tensor], train_idx: torch.Tensor,
        config: FitConfig, *, progress: bool = False, desc: str = "pretrain",
        on_epoch: Callable[[int, float], None] | None = None) -> dict[str, float]:
    """Minimise ``loss_fn(batch_indices)`` over ``train_idx``; returns final-epoch logs and timings."""
    from ..progress import EpochProgress
    from ..training.engine import iterate_batches

    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=config.lr, weight_decay=0.0)
    scheduler = (torch.optim.lr_scheduler.StepLR(optimizer, step_size=config.lr_step_epochs, gamma=config.lr_gamma)
                 if config.lr_step_epochs > 0 else None)
    generator = torch.Generator().manual_seed(config.seed)
    per_epoch = math.ceil(len(train_idx) / config.batch_size)
    if config.max_updates_per_epoch is not None:
        per_epoch = min(per_epoch, config.max_updates_per_epoch)
    bar = EpochProgress(desc=desc, epochs=config.epochs, updates_per_epoch=per_epoch, enabled=progress)
    t0 = time.perf_counter()
    updates = 0
    epoch_loss = float("nan")
    model.train()
    try:
        for epoch in range(config.epochs):
            total, count = 0.0, 0
            for idx in iterate_batches(train_idx, config.batch_size, generator, config.max_updates_per_epoch):
                loss = loss_fn(idx)
                if not torch.isfinite(loss):
                    raise FloatingPointError(
                        f"{desc}: loss became {float(loss)} at epoch {epoch + 1}; lower the pretraining learning rate"
                    )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                total += float(loss.detach())
                count += 1
                updates += 1
                bar.update(1)
            if scheduler is not None:
                scheduler.step()
            epoch_loss = total / max(count, 1)
            bar.epoch_done(epoch + 1, {"loss": epoch_loss})
            if on_epoch is not None:
                on_epoch(epoch + 1, epoch_loss)
    finally:
        bar.close()
    model.eval()
    return {"train_loss": epoch_loss, "updates": updates, "train_seconds": time.perf_counter() - t0}


@torch.no_grad()
@torch.no_grad()  # an evaluation: no graph to keep
def mean_over(fn: Callable[[torch.Tensor], torch.Tensor], idx: torch.Tensor, batch_size: int = 256,
              limit: int | None = 4096) -> float:
    """Sample-weighted mean of a per-batch mean ``fn(batch_indices)`` over (at most ``limit`` of) ``idx``."""
    if limit is not None:
        idx = idx[:limit]
    if len(idx) == 0:
        return float("nan")
    total = 0.0
    for s in range(0, len(idx), batch_size):
        b = idx[s:s + batch_size]
        total += float(fn(b)) * len(b)
    return total / len(idx)

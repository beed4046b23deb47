"""Held-out validation metrics of a restored cell, computed as after its last epoch.

Apart from :mod:`.validation` (which the engine runs every epoch) because it works on a method restored from a
checkpoint: :func:`gabril_bench.runner.restore.heldout_metrics` reads the ``policy.pt``, resolves its cell and
hands the context, the method and the cell's training data here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch

if TYPE_CHECKING:
    from .context import ResolvedCell
    from .data import TrainingData


def restored_heldout_metrics(cell: ResolvedCell, method: Any, data: TrainingData, *, device: str = "cpu",
                             batch_size: int | None = None) -> dict[str, float]:
    """The validation metrics of ``method`` (restored for ``cell``) on the held-out samples of ``data``.

    ``data`` is the cell's training data (its split: the training seed; its gaze fraction), so ``val_acc``
    equals the logged final ``val_acc`` of the cell.
    """
    from .precision import use_channels_last
    from .validation import VAL_BATCH, validate

    dev = torch.device(device)
    if use_channels_last(dev):  # the memory layout training used, so the arithmetic is the same
        method.to(memory_format=torch.channels_last)
    data.to(dev)
    extras = {k: v.to(dev) for k, v in method.prepare(data).items()}  # as training: e.g. predicted masks
    return validate(method, data, device=dev, precision=cell.budget.precision, batch_size=batch_size or VAL_BATCH,
                    extras=extras)

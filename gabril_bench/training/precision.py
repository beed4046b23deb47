"""Training precision and memory layout: what the engine, validation and pretraining share (no other imports)."""

from __future__ import annotations

import contextlib

import torch

#: Training precisions. ``fp32`` is the official arithmetic (the paper budget's); ``bf16`` runs the forward
#: pass and the loss under bfloat16 autocast (weights, gradients and Adam stay fp32). bf16 changes the
#: numerics, so it is a budget field (the ``quick`` budget's default) and part of a cell's identity.
PRECISIONS = ("fp32", "bf16")


def autocast_for(device: torch.device, precision: str):
    """The autocast context of ``precision`` on ``device`` (a no-op for fp32)."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {PRECISIONS}")
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


def use_channels_last(device: torch.device) -> bool:
    """Whether training runs in ``channels_last`` memory layout on ``device``."""
    # Measured on the project CPUs: the OREO encoder runs ~1.5x faster in channels_last (machine notes).
    return True

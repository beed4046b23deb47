"""Training precision and memory layout: what the engine, validation and pretraining share (besides torch, it
imports only the torch-free bf16_fallback.py)."""

from __future__ import annotations

import contextlib
import functools
import os
import warnings

import torch

# One name for the override, shared with the torch-free plan code (runner/hardware.py), which says it first.
from .bf16_fallback import FORCE_BF16_ENV, bf16_fallback_text

#: Training precisions. ``fp32`` is the official arithmetic (the paper budget's); ``bf16`` runs the forward
#: pass and the loss under bfloat16 autocast (weights, gradients and Adam stay fp32). bf16 changes the
#: numerics, so it is a budget field (the ``quick`` budget's default) and part of a cell's identity.
PRECISIONS = ("fp32", "bf16")
__all__ = ["FORCE_BF16_ENV", "PRECISIONS", "autocast_for", "effective_precision", "native_bf16", "use_channels_last"]


@functools.cache
def native_bf16(device_type: str) -> bool:
    """Whether bfloat16 autocast runs on fast kernels on ``device_type`` ("cpu" or "cuda").

    On a CPU, oneDNN has bf16 convolutions only with AVX-512 (native with AVX512-BF16 or AMX); on an AVX2-only
    CPU autocast falls back to reference kernels, measured 9-15x *slower* than fp32 for the OREO encoder.
    """
    if device_type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if device_type != "cpu":
        return True
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except Exception:  # an older or unusual build: trust the request
        return True


def effective_precision(device: torch.device, precision: str) -> str:
    """The precision training actually runs at: ``precision``, except ``bf16`` on hardware without native
    bfloat16 kernels, which runs fp32 (with a warning; ``GABRIL_BENCH_FORCE_BF16=1`` keeps bf16 anyway).

    Cells record it as ``precision_used`` beside the budget's ``precision``.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {PRECISIONS}")
    if precision == "bf16" and not native_bf16(device.type) and os.environ.get(FORCE_BF16_ENV, "") in ("", "0"):
        _warn_fallback(device.type)
        return "fp32"
    return precision


@functools.cache
def _warn_fallback(device_type: str) -> None:
    warnings.warn(bf16_fallback_text(device_type), RuntimeWarning, stacklevel=3)


def autocast_for(device: torch.device, precision: str):
    """The autocast context of ``precision`` on ``device`` (a no-op for fp32, and for bf16 where
    :func:`effective_precision` falls back to fp32)."""
    if effective_precision(device, precision) == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


def use_channels_last(device: torch.device) -> bool:
    """Whether training runs in ``channels_last`` memory layout on ``device``."""
    # Measured on the project CPUs: the OREO encoder runs ~1.5x faster in channels_last.
    return True

"""What kind of machine a plan is estimated for, found without importing torch (a dry run must stay cheap).

The CPU kind picks a row of the shipped cost table (:mod:`.cost_table`):

* ``amx``: the CPU has AMX-BF16 (``amx_bf16`` in ``/proc/cpuinfo``; recent Intel Xeon);
* ``avx512-bf16``: it has AVX512-BF16 (``avx512_bf16``);
* ``avx2``: anything else (no native bfloat16 kernels for training).

Where ``/proc/cpuinfo`` cannot be read (not Linux), torch is asked once whether oneDNN has bfloat16 kernels.
"""

from __future__ import annotations

import functools
import os
import shutil
from pathlib import Path

# The override training reads (torch-free), so the plan and the cells agree on it.
from ..training.bf16_fallback import FORCE_BF16_ENV

CPU_KINDS = ("amx", "avx512-bf16", "avx2")
#: How a plan names each kind.
KIND_WORDS = {"amx": "a CPU with AMX-BF16 (Intel Xeon class)", "avx512-bf16": "an AVX512-BF16 CPU",
              "avx2": "an AVX2-only CPU"}
#: oneDNN's own test for its bfloat16 convolutions (what ``torch.ops.mkldnn._is_mkldnn_bf16_supported`` checks).
_ONEDNN_BF16_FLAGS = {"avx512bw", "avx512vl", "avx512dq"}


@functools.cache
def cpu_flags() -> frozenset[str] | None:
    """The CPU's feature flags from ``/proc/cpuinfo`` (None where it cannot be read)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        return None
    return None


def _torch_bf16() -> bool:
    try:
        import torch

        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except Exception:  # no torch, or an unusual build: assume the common case
        return False


@functools.cache
def cpu_kind() -> str:
    """``amx``, ``avx512-bf16`` or ``avx2`` (see the module docstring)."""
    flags = cpu_flags()
    if flags is None:
        return "avx512-bf16" if _torch_bf16() else "avx2"
    if "amx_bf16" in flags:
        return "amx"
    if "avx512_bf16" in flags:
        return "avx512-bf16"
    return "avx2"


def cpu_native_bf16() -> bool:
    """Whether training's bf16 autocast runs on fast kernels here: the light twin of
    :func:`gabril_bench.training.precision.native_bf16` for the CPU (same rule, read from the flags)."""
    flags = cpu_flags()
    if flags is None:
        return _torch_bf16()
    return "amx_bf16" in flags or "avx512_bf16" in flags or _ONEDNN_BF16_FLAGS <= flags


def precision_here(device: str, precision: str) -> str:
    """The precision a cell of ``precision`` trains at on ``device`` (bf16 falls back to fp32 on a CPU without
    native bf16 kernels, unless ``GABRIL_BENCH_FORCE_BF16`` is set; training/precision.py has the rule)."""
    if precision != "bf16" or not device.startswith("cpu"):
        return precision
    if cpu_native_bf16() or os.environ.get(FORCE_BF16_ENV, "") not in ("", "0"):
        return precision
    return "fp32"


def default_device_name() -> str:
    """``cuda`` where torch sees a GPU, else ``cpu``: torch is only imported where an NVIDIA driver exists."""
    if not (Path("/proc/driver/nvidia/version").exists() or shutil.which("nvidia-smi")):
        return "cpu"  # no driver: torch could not see a GPU either
    try:
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    except Exception:
        return "cpu"

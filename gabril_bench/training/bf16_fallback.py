"""When training's bf16 falls back to fp32, and what it says: torch-free, so the plan (runner/hardware.py,
cli/plan_summary.py) reads the same override and says the same sentence before any cell runs.

The rule itself (native bfloat16 kernels or not) is :func:`gabril_bench.training.precision.effective_precision`;
runner/hardware.py has its light twin for the plan.
"""

from __future__ import annotations

#: Set to 1 to run bf16 autocast even on a CPU without native bfloat16 kernels (about 10x slower than fp32
#: there).
FORCE_BF16_ENV = "GABRIL_BENCH_FORCE_BF16"


def bf16_fallback_text(device_type: str) -> str:
    """What a cell warns once when a bf16 budget trains fp32 on ``device_type`` (the plan says it first)."""
    return (f"this {device_type} has no native bfloat16 kernels (e.g. an AVX2-only CPU), where bf16 autocast "
            "is about 10x slower than fp32: training runs fp32 instead (recorded as the cell's "
            f"precision_used). Set {FORCE_BF16_ENV}=1 to force bf16.")

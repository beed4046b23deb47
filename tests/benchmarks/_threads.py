"""A fixed torch thread count for a benchmark, restored afterwards (timings depend on it).

The same helper the ``ci`` budget uses for its cells (:func:`gabril_bench.training.engine.torch_threads`).
"""

from __future__ import annotations

from gabril_bench.training.engine import torch_threads

__all__ = ["torch_threads"]

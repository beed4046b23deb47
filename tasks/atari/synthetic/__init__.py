"""Synthetic expert demonstrations with human-like synthetic gaze, in the official GABRIL Atari format.

This package module is light (no numpy/ale-py/torch at import). The API lives in:

* :mod:`gabril_bench_tasks.atari.synthetic.generate`: :func:`synthesize_game`, :func:`ensure_synthetic_dataset`;
* :mod:`gabril_bench_tasks.atari.synthetic.expert`: the look-ahead planner (:class:`LookaheadExpert`);
* :mod:`gabril_bench_tasks.atari.synthetic.gaze_model`: the synthetic eye tracker (:class:`GazeModel`);
* :mod:`gabril_bench_tasks.atari.synthetic.cli`: ``gabril-bench data synthesize``.

``synthesize_game`` and ``ensure_synthetic_dataset`` are also reachable here; they import lazily.
See docs/synthetic-data.md for the model, its parameters and measured quality.
"""

from __future__ import annotations

from typing import Any

__all__ = ["synthesize_game", "ensure_synthetic_dataset", "GENERATOR_VERSION"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import generate

        return getattr(generate, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

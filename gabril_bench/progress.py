"""Progress bars only where someone watches them: on a terminal.

A carriage-return bar written to a log file or a CI console becomes thousands of lines (1,800 updates in
one quickstart log), so every bar of the suite comes from :func:`progress_bar`, which draws only when
stderr is a terminal. Logs get the grid's plain per-cell lines instead (``runner.executors.GridProgress``).
"""

from __future__ import annotations

import sys
from typing import Any


def on_terminal() -> bool:
    """Whether stderr (where bars are drawn) is an interactive terminal."""
    stream = sys.stderr
    return bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())


def progress_bar(*, enabled: bool = True, **kwargs: Any):
    """A ``tqdm`` bar, disabled unless ``enabled`` and stderr is a terminal."""
    from tqdm.auto import tqdm

    return tqdm(disable=not (enabled and on_terminal()), **kwargs)

"""The task plugin API.

A task couples an environment, its demonstration data and its evaluation protocol. Task plugins
register a :class:`~gabril_bench.registry.TaskSpec` whose ``factory`` builds an object satisfying
:class:`Task`. Nothing here imports torch or gymnasium.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: A batched policy: uint8 observations ``(B, k, H, W)`` -> actions ``(B,)`` int or ``(B, A)`` float.
PolicyFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TaskInfo:
    """What a method needs to know to build its networks for a task."""

    domain: str  # "atari" or "driving"
    obs_shape: tuple[int, int, int]  # (k, H, W): k stacked grayscale frames, current frame last
    discrete: bool
    num_actions: int  # size of the minimal action set, or the continuous action dimension
    name: str = ""
    # Preprocessing the engine applies to the task's DemoSet (official Atari: drop the first sample of each
    # episode; confounded: draw the previous action's digit on every stacked frame).
    drop_first: bool = False
    confounded: bool = False
    val_ratio: float = 0.95  # fraction of shuffled frames used for training (official: 0.95 Atari, 0.9999 CARLA)
    # Confounded Atari: probability that a sample shows a uniformly random action's digit instead of the
    # previous action's (the official ``--randomness``, default 0), in training and evaluation.
    confound_randomness: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DataRequest:
    """Which slice of the task's demonstrations a cell trains on."""

    data_root: Path | None = None
    num_episodes: int | None = None  # None: the task's default
    gaze_fraction: float = 1.0  # fraction of (shuffled) training frames that keep their gaze
    budget: str = "quick"


@dataclass
class EpisodeResult:
    """One evaluation episode (or driving route run)."""

    episode: int
    eval_seed: int
    score: float  # the return (Atari) or the driving score (driving)
    length: int
    extra: dict[str, Any] = field(default_factory=dict)  # e.g. route_completion, infractions


@runtime_checkable
class Task(Protocol):
    """What the runner needs from a task object."""

    spec: Any  # the TaskSpec

    def info(self) -> TaskInfo:
        """Observation/action spaces (cheap: must not load data)."""

    def availability(self) -> tuple[bool, str]:
        """(True, "") if the task can run here, else (False, reason-with-fix)."""

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        """Identity of the data a cell would train on (path, checksum or generator settings, source)."""

    # Optional: ``for_budget(name) -> Task``, the task configured for a compute budget (e.g. the embedded
    # driving task's frame resolution). ``TaskSpec.load(budget)`` calls it; every runner path loads tasks that
    # way, so info(), data and evaluation agree.

    def load_demos(self, request: DataRequest, progress: bool = True):
        """Return the task's :class:`gabril_bench.data.demos.DemoSet` (raises DataNotFoundError).

        The training engine turns it into stacked, split training tensors using :meth:`info`."""

    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        """Run ``episodes`` evaluation episodes with per-episode seeds ``seed + 1000*e``."""

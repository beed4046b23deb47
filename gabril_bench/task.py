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


@dataclass(frozen=True)
class CostHint:
    """What a plan's cost estimate (:mod:`gabril_bench.runner.estimate`) needs from a task beyond its data
    identity and :class:`TaskInfo`. Every field has a default that leaves the estimate's own rule in place."""

    #: False: the task's cost cannot be known before it runs (an external simulator, such as a CARLA server);
    #: its cells are counted as not estimated.
    estimable: bool = True
    #: Upper bound of agent steps per demonstration episode where the data identity gives no step cap
    #: (``max_demo_steps`` None): the embedded driving routes' own step limits. None: 500.
    demo_steps: int | None = None


@runtime_checkable
class Task(Protocol):
    """What the runner needs from a task object.

    The last three hooks have defaults in :class:`TaskBase`; a task class that subclasses it overrides only
    the ones it needs. The runner calls all of them, so a task that does not subclass it defines them."""

    spec: Any  # the TaskSpec

    def info(self) -> TaskInfo:
        """Observation/action spaces (cheap: must not load data)."""

    def availability(self) -> tuple[bool, str]:
        """(True, "") if the task can run here, else (False, reason-with-fix)."""

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        """Identity of the data a cell would train on (path, checksum or generator settings, source)."""

    def load_demos(self, request: DataRequest, progress: bool = True):
        """Return the task's :class:`gabril_bench.data.demos.DemoSet` (raises DataNotFoundError).

        The training engine turns it into stacked, split training tensors using :meth:`info`."""

    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        """Run ``episodes`` evaluation episodes with per-episode seeds ``seed + 1000*e``."""

    def for_budget(self, budget: str) -> Task:
        """The task configured for compute budget ``budget`` (e.g. the embedded driving task's frames).

        ``TaskSpec.load(budget)`` calls it, and every runner path loads tasks that way, so info(), data and
        evaluation agree. Default: the task itself."""

    @classmethod
    def eval_rows(cls, spec: Any, episodes: int) -> int:
        """Result rows of a grid cell of ``spec`` whose budget asks for ``episodes`` evaluation episodes.

        Called on the factory class, before any task object is built. A task that evaluates one model on
        several splits runs ``episodes`` per split (the driving protocol tasks). Default: ``episodes``."""

    def cost_hint(self, request: DataRequest) -> CostHint | None:
        """What the plan's cost estimate needs beyond :meth:`data_identity` and :meth:`info`. Default: None
        (the estimate's own rules)."""

    def artefact_scope(self) -> tuple[str, str]:
        """``(data name, variant)`` under which a pretrained artefact (gaze predictor, VQ-VAE) trained on this
        task's demonstrations is named and shared (e.g. ``("MsPacman", "confounded")``). Default: the task's
        name and no variant."""


class TaskBase:
    """The defaults of :class:`Task`'s optional hooks; task classes subclass it."""

    def for_budget(self, budget: str) -> Any:
        """The task itself: nothing depends on the budget."""
        return self

    @classmethod
    def eval_rows(cls, spec: Any, episodes: int) -> int:
        """One result row per evaluation episode."""
        return int(episodes)

    def cost_hint(self, request: DataRequest) -> CostHint | None:
        """No hint: the estimate's own rules."""
        return None

    def artefact_scope(self) -> tuple[str, str]:
        """The task's name, no variant."""
        return self.info().name, ""


#: What :class:`Task` declares; :meth:`gabril_bench.registry.TaskSpec.load` refuses an object lacking one.
TASK_HOOKS = ("info", "availability", "data_identity", "load_demos", "evaluate", "for_budget", "eval_rows",
              "cost_hint", "artefact_scope")


def missing_hooks(task: Any) -> list[str]:
    """The :data:`TASK_HOOKS` that ``task`` does not define (empty for a complete task)."""
    return [name for name in TASK_HOOKS if not callable(getattr(task, name, None))]

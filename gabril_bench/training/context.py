"""``ResolvedCell``: everything a cell's spec resolves to, made once and handed to training and evaluation.

A cell's spec (:class:`~gabril_bench.cell_spec.CellSpec`) names a task, a method with parameters, a budget
with overrides and a seed. Training, the final and intermediate evaluations, a restored checkpoint and its
held-out metrics all need the same things from it: the task and its info, the data request and the
demonstrations, the method class and its resolved parameters, the resolved :class:`Budget` and the
pretrained artefacts the method asks for. :func:`gabril_bench.runner.cell_context.resolve_cell` builds this
object once per cell; code here and below receives it instead of reading the spec's dict again.

The cheap parts (lookups, the budget, the parameters, the data request) are resolved up front; the task
object, its info, the method class and the demonstrations are made on first use (a task may import an
emulator, a method torch) and then kept. Torch-free at import.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..cell_spec import CellSpec
from ..task import DataRequest
from .budgets import Budget, OptimConfig, optim_for

if TYPE_CHECKING:
    from ..data.demos import DemoSet
    from ..registry import MethodRequirements, MethodSpec, TaskSpec
    from ..task import TaskInfo
    from .data import TrainingData


@dataclass(frozen=True, eq=False)
class ResolvedCell:
    """A cell's spec resolved: see the module docstring. Build it with ``resolve_cell``."""

    spec: CellSpec
    tspec: TaskSpec
    mspec: MethodSpec
    #: the spec's budget with its ``train`` overrides applied (the one the cell's identity records)
    budget: Budget
    #: the method's parameters, resolved from ``spec.params`` by its parameter class
    params: Any
    #: the demonstrations the cell trains on (its task's options may override the budget's episode count)
    request: DataRequest
    #: the store folder that holds the pretrained artefacts (``<store>/artefacts``); None: no store
    artefacts_dir: Path | None = None

    @property
    def key(self) -> str:
        """The cell's key (``""`` for a spec that names none)."""
        return self.spec.key or ""

    @property
    def seed(self) -> int:
        """The training seed (also the evaluation's base seed)."""
        return self.spec.seed

    @cached_property
    def task(self) -> Any:
        """The task object, configured for the budget (made on first use)."""
        return self.tspec.load(self.budget)

    @cached_property
    def info(self) -> TaskInfo:
        """What the method needs to know to build its networks for the task."""
        return self.task.info()

    @cached_property
    def method_cls(self) -> type:
        """The method's class (imported on first use)."""
        return self.mspec.load()

    @cached_property
    def needs(self) -> MethodRequirements:
        """What the method needs under its parameters: which pretrained artefacts it asks for."""
        return self.method_cls.requirements_for(self.params)

    @property
    def optim(self) -> OptimConfig:
        """The domain's optimiser config under the budget."""
        return optim_for(self.info.domain, self.budget)

    def demo(self, progress: bool = False) -> DemoSet:
        """The cell's demonstrations, loaded on the first call and kept (``progress``: show the load)."""
        if "_demo" not in self.__dict__:
            self.__dict__["_demo"] = self.task.load_demos(self.request, progress=progress)
        return self.__dict__["_demo"]

    def share_data(self, other: ResolvedCell) -> None:
        """Use ``other``'s task object and demonstrations (loaded once for both): for a cell of the same task
        and data, such as a checkpoint compared with another or restored by the code that resolved it."""
        self.__dict__.update(task=other.task, info=other.info, _demo=other.demo())

    def training_data(self, progress: bool = False) -> TrainingData:
        """The training tensors of the cell's seed and gaze fraction (a new object each call: training
        poisons its gaze before evaluation)."""
        from .data import build_training_data

        return build_training_data(self.demo(progress), self.info, seed=self.seed,
                                   gaze_fraction=self.request.gaze_fraction)

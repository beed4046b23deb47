"""``resolve_cell``: the one place a cell's spec is turned into the context its run, checkpoint and held-out
evaluation share (:class:`~gabril_bench.training.context.ResolvedCell`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .. import registry
from ..cell_spec import CellSpec
from ..errors import ConfigError
from ..training.context import ResolvedCell
from .data_request import cell_budget, data_request_for


def resolve_cell(spec: CellSpec | Mapping[str, Any], *, artefacts_dir: str | Path | None = None) -> ResolvedCell:
    """The task, method, parameters, budget (with the ``train`` overrides) and data request of ``spec``.

    ``spec`` is a :class:`CellSpec` or its JSON document; ``artefacts_dir`` is the store's artefacts folder
    (where the method's pretrained gaze predictor or VQ-VAE are kept). Nothing heavy is loaded here: the task
    object, the method class and the demonstrations are made when first used. An unknown task, method or
    budget, or parameters the method refuses, are one :class:`ConfigError` line.
    """
    if not isinstance(spec, CellSpec):
        spec = CellSpec.from_json(spec)
    tspec = registry.tasks.get(spec.task)
    mspec = registry.methods.get(spec.method)
    if spec.budget is None:
        raise ConfigError(f"cell spec {spec.key or spec.task}: it names no budget; rerun the grid "
                          "(`gabril-bench run ... --force`) to rewrite the spec")
    budget = cell_budget(spec)
    return ResolvedCell(spec=spec, tspec=tspec, mspec=mspec, budget=budget, params=mspec.params.resolve(spec.params),
                        request=data_request_for(tspec, budget, spec.data_root),
                        artefacts_dir=Path(artefacts_dir) if artefacts_dir is not None else None)

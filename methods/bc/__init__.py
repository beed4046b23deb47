"""Behaviour cloning: cross-entropy (Atari) or MSE over the action vector (driving), nothing else."""

from dataclasses import dataclass

from gabril_bench.params import MethodParams
from gabril_bench.registry import MethodRequirements, MethodSpec


@dataclass(frozen=True)
class BCParams(MethodParams):
    """BC has no method parameters; optimisation comes from the task's domain and the budget."""


SPEC = MethodSpec(
    name="bc",
    display_name="BC",
    version="1.0",
    summary="Behaviour cloning (the reference every ABC score is relative to)",
    factory="gabril_bench_methods.bc.model:BC",
    params=BCParams,
    requirements=MethodRequirements(),
    family="bc",
    order=0,
)

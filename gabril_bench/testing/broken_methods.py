"""Deliberately broken methods, to prove that a regression gate catches what it should.

Each class is a built-in method with one bug a method author could make. Register one under your
method's name (same parameters) in place of the real one, run the gate, and it must fail; the project's
own suite does exactly this against a committed baseline (``tests/report/test_ci_gate.py``):

* :class:`ConstantActBC`: ``act`` always returns action 0 (training is untouched);
* :class:`RandomActBC`: ``act`` returns uniformly random actions;
* :class:`LabelBlindBC`: the loss pairs each frame with another sample's action (the labels are shuffled
  within the batch), so the policy can learn only how often each action occurs;
* :class:`UnregularisedGabril`: GABRIL whose gaze regulariser is switched off (lambda effectively 0);
* a learning rate 100x too high is an optimiser setting, not a method: the suite's test raises the
  domain's learning rate (``training.budgets.DOMAIN_OPTIM``) for the regressed run.

:data:`GATE_PLUGINS` are the honest counterparts the baseline is made with: BC and GABRIL (human-gaze
target) under plugin names, as a third-party package would register them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from gabril_bench_methods.bc import BCParams
from gabril_bench_methods.bc.model import BC
from gabril_bench_methods.gabril import GabrilParams
from gabril_bench_methods.gabril.model import Gabril

from ..method import Batch, LossOutput
from ..registry import MethodRequirements, MethodSpec


class ConstantActBC(BC):
    """BC whose ``act`` ignores the observation and plays action 0."""

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], dtype=torch.long, device=obs.device)


class RandomActBC(BC):
    """BC whose ``act`` plays uniformly random actions (from its own seeded generator)."""

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if not hasattr(self, "_rng"):
            self._rng = torch.Generator().manual_seed(0)
        return torch.randint(self.info.num_actions, (obs.shape[0],), generator=self._rng).to(obs.device)


class LabelBlindBC(BC):
    """BC trained on actions shuffled within each batch: the loss no longer ties a frame to its label."""

    def loss(self, batch: Batch) -> LossOutput:
        out = self.forward(batch.obs)
        g = torch.Generator().manual_seed(int(batch.idx[0]))
        shuffled = batch.actions[torch.randperm(batch.size, generator=g).to(batch.actions.device)]
        return LossOutput(self.action_loss(out, shuffled))


class UnregularisedGabril(Gabril):
    """GABRIL with the gaze term switched off: the loss is BC's (the regulariser still reads gaze)."""

    def regularizer(self, z: torch.Tensor, batch: Batch) -> torch.Tensor:
        return super().regularizer(z, batch).detach() * 0.0


@dataclass(frozen=True)
class HumanGazeGabrilParams(GabrilParams):
    """GABRIL's parameters with the human-gaze target on every domain (the paper's description)."""

    target: str = "reg"
    DOMAIN_DEFAULTS = {"atari": {"target": "reg", "norm": "max"}, "driving": {"target": "reg", "norm": "minmax"}}
    PRESETS = {}


#: The honest plugin methods a gate baseline is made with (names a third party could register).
GATE_PLUGINS = {
    "gate-bc": MethodSpec(name="gate-bc", version="1.0", summary="BC as a plugin (regression-gate proof)",
                          factory="gabril_bench_methods.bc.model:BC", params=BCParams,
                          requirements=MethodRequirements(), distribution="gate-proof"),
    "gate-gabril": MethodSpec(name="gate-gabril", version="1.0",
                              summary="GABRIL, human-gaze target, as a plugin (regression-gate proof)",
                              factory="gabril_bench_methods.gabril.model:Gabril", params=HumanGazeGabrilParams,
                              requirements=MethodRequirements(train_gaze=True), distribution="gate-proof"),
}


def register_gate_plugin(name: str, factory: str | None = None) -> None:
    """Register the gate plugin ``name`` (see :data:`GATE_PLUGINS`), optionally with a broken ``factory``
    (``"gabril_bench.testing.broken_methods:ConstantActBC"``) under the same name and parameters."""
    from dataclasses import replace

    from .. import registry

    spec = GATE_PLUGINS[name]
    if factory is not None:
        spec = replace(spec, factory=factory)
    registry.methods.all_by_key().pop(name, None)  # swapping one version for another, as a reinstall does
    registry.methods.register(spec)

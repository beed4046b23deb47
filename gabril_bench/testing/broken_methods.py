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

The classes are built from the registered ``bc`` and ``gabril`` methods on first use (a registry lookup: the
framework imports no method package); ``gabril_bench.testing.broken_methods:ConstantActBC`` is their factory path.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import torch

from .. import registry
from ..method import Batch, LossOutput
from ..registry import MethodRequirements, MethodSpec


# Each bug is a mixin, put in front of the registered method's class (the framework imports no method package).
class _ConstantAct:
    """BC whose ``act`` ignores the observation and plays action 0."""

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], dtype=torch.long, device=obs.device)


class _RandomAct:
    """BC whose ``act`` plays uniformly random actions (from its own seeded generator)."""

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if not hasattr(self, "_rng"):
            self._rng = torch.Generator().manual_seed(0)
        return torch.randint(self.info.num_actions, (obs.shape[0],), generator=self._rng).to(obs.device)


class _LabelBlind:
    """BC trained on actions shuffled within each batch: the loss no longer ties a frame to its label."""

    def loss(self, batch: Batch) -> LossOutput:
        out = self.forward(batch.obs)
        g = torch.Generator().manual_seed(int(batch.idx[0]))
        shuffled = batch.actions[torch.randperm(batch.size, generator=g).to(batch.actions.device)]
        return LossOutput(self.action_loss(out, shuffled))


class _Unregularised:
    """GABRIL with the gaze term switched off: the loss is BC's (the regulariser still reads gaze)."""

    def regularizer(self, z: torch.Tensor, batch: Batch) -> torch.Tensor:
        return super().regularizer(z, batch).detach() * 0.0


#: Broken class name -> (the registered method it breaks, its bug).
BROKEN = {"ConstantActBC": ("bc", _ConstantAct), "RandomActBC": ("bc", _RandomAct),
          "LabelBlindBC": ("bc", _LabelBlind), "UnregularisedGabril": ("gabril", _Unregularised)}


@functools.cache
def broken_method(name: str) -> type:
    """The broken class ``name`` (a key of :data:`BROKEN`): its bug in front of the registered method's class.
    Built once per process, so ``gabril_bench.testing.broken_methods:<name>`` is one class, and pickles."""
    method, bug = BROKEN[name]
    base = registry.methods.get(method).load()
    return type(name, (bug, base), {"__module__": __name__, "__qualname__": name, "__doc__": bug.__doc__})


@functools.cache
def human_gaze_gabril_params() -> type:
    """GABRIL's parameters with the human-gaze target on every domain (the paper's description)."""
    @dataclass(frozen=True)
    class HumanGazeGabrilParams(registry.methods.get("gabril").params):
        """GABRIL's parameters with the human-gaze target on every domain (the paper's description)."""

        target: str = "reg"
        DOMAIN_DEFAULTS = {"atari": {"target": "reg", "norm": "max"}, "driving": {"target": "reg", "norm": "minmax"}}
        PRESETS = {}

    HumanGazeGabrilParams.__qualname__ = "HumanGazeGabrilParams"  # importable (and picklable) by that name
    return HumanGazeGabrilParams


def __getattr__(name: str) -> Any:
    # The classes are factory paths (``gabril_bench.testing.broken_methods:ConstantActBC``), built on first use.
    if name in BROKEN:
        return broken_method(name)
    if name == "HumanGazeGabrilParams":
        return human_gaze_gabril_params()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The honest plugin methods a gate baseline is made with (names a third party could register): name -> summary.
GATE_PLUGINS = {
    "gate-bc": "BC as a plugin (regression-gate proof)",
    "gate-gabril": "GABRIL, human-gaze target, as a plugin (regression-gate proof)",
}


def gate_plugin(name: str) -> MethodSpec:
    """The spec of the gate plugin ``name`` (a key of :data:`GATE_PLUGINS`): the registered ``bc`` or ``gabril``
    class under the plugin's name (GABRIL with :func:`human_gaze_gabril_params`)."""
    if name == "gate-bc":
        bc = registry.methods.get("bc")
        return MethodSpec(name=name, version="1.0", summary=GATE_PLUGINS[name], factory=bc.factory, params=bc.params,
                          requirements=MethodRequirements(), distribution="gate-proof")
    if name == "gate-gabril":
        gabril = registry.methods.get("gabril")
        return MethodSpec(name=name, version="1.0", summary=GATE_PLUGINS[name], factory=gabril.factory,
                          params=human_gaze_gabril_params(), requirements=MethodRequirements(train_gaze=True),
                          distribution="gate-proof")
    raise KeyError(name)


def register_gate_plugin(name: str, factory: str | None = None) -> None:
    """Register the gate plugin ``name`` (see :data:`GATE_PLUGINS`), optionally with a broken ``factory``
    (``"gabril_bench.testing.broken_methods:ConstantActBC"``) under the same name and parameters."""
    from dataclasses import replace

    spec = gate_plugin(name)
    if factory is not None:
        spec = replace(spec, factory=factory)
    registry.methods.all_by_key().pop(name, None)  # swapping one version for another, as a reinstall does
    registry.methods.register(spec)

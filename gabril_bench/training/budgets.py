"""Named compute budgets and per-domain optimisation defaults (light module: no torch).

* ``smoke``: seconds per cell; a plumbing check for tests and plugin CI (its scores carry no information).
* ``quick``: the laptop budget, sized from measured learning curves (docs/budgets.md): BC on the synthetic
  data learns the game at it. About 2000 updates of batch 64 at the official learning rate (no decay:
  the first epochs of the official schedule), bfloat16 autocast (measured faster with the same learning),
  6 demonstration episodes of up to 1000 steps, 8 evaluation episodes of up to 1500 steps.
* ``starter``: the README's main job (the ``quickstart`` suite): ``quick`` with 8 epochs (about 700
  updates), so the suite fits 10 minutes on a 2-core AVX2-only CPU; on the shipped Seaquest data BC beats
  uniform-random play at it (docs/budgets.md).
* ``ci``: the regression-gate budget of ``docs/ci-recipe.md``: 200 updates of batch 64 on the shipped
  synthetic Breakout data, where BC's held-out accuracy is far above the majority-action baseline and a gaze
  regulariser's attention-gaze alignment far above BC's (measured; see docs/ci-recipe.md). One torch thread
  per cell, so results do not depend on the runner's core count. Sized so that BC and a method with a gaze
  predictor run in about 5 minutes on a 2-core AVX2-only runner (docs/results/2026-12-24-ci-grid-avx2.md).
* ``paper-cpu``: the paper's regime on a 2-core CPU: ``quick`` trained to 48 epochs in fp32 (about 4300
  updates), evaluated every 8 epochs as well as at the end. At that length confounded BC on the synthetic
  MsPacman, Seaquest and Assault data keeps the paper's share of normal BC, above uniform-random play; at 16-40 epochs
  it does not (docs/budgets.md, calibrated with BC and data statistics only). The intermediate checkpoints
  are there because the ratio moves from checkpoint to checkpoint: a report can show the neighbours of the
  final one.
* ``paper``: the official schedule (500 epochs, batch 512, StepLR halving every 100, fp32, 100 evaluation
  episodes of up to 5000 steps); a GPU job.

Optimisation follows the official defaults per domain (docs/fidelity.md#training-schedule): Atari Adam lr 1e-3, batch 512,
StepLR halving every 100 epochs; driving Adam lr 5e-4, batch 128, StepLR every 50 epochs. A budget may
change the batch size and precision; its epochs either compress the StepLR period with them
(``scale_lr_schedule``) or run the first epochs of the official schedule.

Every field of the resolved budget is part of a cell's identity (runner/grid.py), so redefining a budget
makes the cells made under the old definition ``stale`` instead of silently reusing them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from ..errors import ConfigError


@dataclass(frozen=True)
class Budget:
    name: str
    epochs: int
    max_updates_per_epoch: int | None  # None: full passes over the training frames
    eval_episodes: int
    eval_max_steps: int  # Atari: the official cap is 5000 agent steps
    batch_size: int | None = None  # None: the domain's default
    # gaze predictor pretraining in Atari epochs (official: 1000; driving trains half); `run --predictor-epochs`
    predictor_epochs: int = 1000
    vqvae_epochs: int = 1000  # VQ-VAE pretraining (official Atari: 1000)
    pretrain_max_updates_per_epoch: int | None = None
    num_episodes: int | None = None  # demonstrations used; None: the task's default
    # True: compress the StepLR period with the epochs (a short run sees the whole decay). False: keep the
    # paper's period, so a short run is the first epochs of the official schedule.
    scale_lr_schedule: bool = True
    # Training arithmetic: "fp32" (the official) or "bf16" (forward and loss under bfloat16 autocast).
    precision: str = "fp32"
    # torch threads for the cell's training and evaluation; None: the executor's choice. CPU arithmetic is
    # bitwise reproducible only at a fixed thread count, so a budget whose results are compared across
    # machines (``ci``) fixes it.
    threads: int | None = None
    # Also evaluate every that many epochs (`run --eval-every` overrides it); None: the final checkpoint only.
    eval_every: int | None = None
    # CPU kernels of the cell's arithmetic: None (native: the CPU's best) or "avx2" (AVX2 code on any x86 CPU,
    # so fp32 results equal an AVX2-only machine's; runner/cpu_kernels.py). `run --cpu-kernels` overrides it.
    cpu_kernels: str | None = None

    def as_dict(self) -> dict:
        return asdict(self)


#: Epochs of the ``starter`` budget: about 90 updates each of batch 64 on 6 demonstration episodes.
STARTER_EPOCHS = 8

BUDGETS: dict[str, Budget] = {
    "smoke": Budget("smoke", epochs=1, max_updates_per_epoch=3, eval_episodes=2, eval_max_steps=60, batch_size=32,
                    predictor_epochs=1, vqvae_epochs=1, pretrain_max_updates_per_epoch=2, num_episodes=2),
    # About 1500 updates: few enough for minutes per cell on a laptop, enough for BC to learn MsPacman
    # (docs/budgets.md, how quick was sized).
    "quick": Budget("quick", epochs=17, max_updates_per_epoch=None, eval_episodes=8, eval_max_steps=1500,
                    batch_size=64, predictor_epochs=6, vqvae_epochs=6, scale_lr_schedule=False,
                    precision="bf16"),
    # The README's main job: 10 minutes on a 2-core AVX2 CPU (docs/budgets.md, sizing the starter budget).
    "starter": Budget("starter", epochs=STARTER_EPOCHS, max_updates_per_epoch=None, eval_episodes=8,
                      eval_max_steps=1500, batch_size=64, predictor_epochs=6, vqvae_epochs=6,
                      scale_lr_schedule=False, precision="bf16"),
    # The regression gate: its signals separate broken methods in about 5 minutes (docs/ci-recipe.md).
    "ci": Budget("ci", epochs=4, max_updates_per_epoch=50, eval_episodes=4, eval_max_steps=400, batch_size=64,
                 predictor_epochs=1, vqvae_epochs=1, pretrain_max_updates_per_epoch=40, num_episodes=6,
                 scale_lr_schedule=False, precision="bf16", threads=1),
    # The paper's regime on the embedded data, sized with BC only (docs/budgets.md, the paper-cpu budget). The
    # predictor's 8 epochs: where its held-out curve flattens on the 6-episode data.
    "paper-cpu": Budget("paper-cpu", epochs=48, max_updates_per_epoch=None, eval_episodes=8, eval_max_steps=1500,
                        batch_size=64, predictor_epochs=8, vqvae_epochs=6, scale_lr_schedule=False,
                        precision="fp32", eval_every=8),
    "paper": Budget("paper", epochs=500, max_updates_per_epoch=None, eval_episodes=100, eval_max_steps=5000),
}
#: Budgets that existed once; a store's cells made under them show as stale, with this reason.
RETIRED_BUDGETS = {
    "small": "retired: the 'quick' budget now learns on a CPU (docs/budgets.md)",
    "study": "retired: the phenomenon study now runs at the 'quick' budget (docs/phenomenon.md)",
}


@dataclass(frozen=True)
class OptimConfig:
    lr: float
    batch_size: int
    lr_step_epochs: int  # StepLR period at the paper budget
    lr_gamma: float = 0.5
    weight_decay: float = 0.0


DOMAIN_OPTIM = {
    "atari": OptimConfig(lr=1e-3, batch_size=512, lr_step_epochs=100),
    "driving": OptimConfig(lr=5e-4, batch_size=128, lr_step_epochs=50),
}
PAPER_EPOCHS = 500

# Pretraining schedules (docs/fidelity.md#pretrained-artefacts): (lr, batch, StepLR period or None).
PREDICTOR_OPTIM = {"atari": OptimConfig(lr=3e-4, batch_size=1024, lr_step_epochs=0),
                   "driving": OptimConfig(lr=1e-3, batch_size=128, lr_step_epochs=50)}
VQVAE_OPTIM = {"atari": OptimConfig(lr=3e-4, batch_size=1024, lr_step_epochs=0),
               "driving": OptimConfig(lr=5e-4, batch_size=128, lr_step_epochs=50)}


def get_budget(name: str) -> Budget:
    try:
        return BUDGETS[name]
    except KeyError:
        why = f" ({RETIRED_BUDGETS[name]})" if name in RETIRED_BUDGETS else ""
        raise ConfigError(f"unknown budget {name!r}{why}; choose one of {sorted(BUDGETS)}") from None


#: What a budget's ``cpu_kernels`` may be (runner/cpu_kernels.py applies it): native, or a kernel family.
CPU_KERNEL_CHOICES = ("native", "avx2")


def normalise_cpu_kernels(value: str | None) -> str | None:
    """A ``cpu_kernels`` value as a budget stores it: None for native, else the kernel family's name."""
    if value is None or value == "native":
        return None
    if value not in CPU_KERNEL_CHOICES:
        raise ConfigError(f"unknown cpu_kernels {value!r}; choose {' or '.join(CPU_KERNEL_CHOICES)}")
    return value


def resolve_budget(name: str, overrides: Mapping[str, Any] | None = None) -> Budget:
    """The named budget with ``overrides`` (a cell's ``train``, e.g. ``{"epochs": 30}``) applied.

    An override that names a :class:`Budget` field replaces it (ints and floats are coerced to the field's
    type, since overrides may come from YAML or the command line); other keys (such as ``precision``, which
    the trainer reads) are left to their readers.
    """
    budget = get_budget(name)
    names = {f.name for f in fields(Budget)} - {"name"}
    changes: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key not in names:
            continue
        current = getattr(budget, key)
        if value is not None and isinstance(current, (int, float)) and not isinstance(current, bool):
            try:
                value = type(current)(value)
            except (TypeError, ValueError):
                raise ConfigError(f"budget override {key}={value!r} is not a number; give e.g. {key}={current}") from None
        if key == "precision" and value not in ("fp32", "bf16"):
            raise ConfigError(f"unknown precision {value!r}; choose fp32 or bf16")
        if key == "cpu_kernels":
            value = normalise_cpu_kernels(value)
        changes[key] = value
    return replace(budget, **changes) if changes else budget


def describe_budget(name: str, overrides: Mapping[str, Any] | None = None, domain: str = "atari") -> str:
    """One line for report headers: ``quick (17 epochs, batch 64, lr 0.001 constant, bf16 autocast)``."""
    try:
        budget = resolve_budget(name, overrides)
    except ConfigError:
        return f"{name} (not defined in this version)"
    optim = optim_for(domain, budget)
    schedule = (f"halved every {optim.lr_step_epochs} epochs" if optim.lr_step_epochs < budget.epochs
                else "constant")
    precision = "bf16 autocast" if budget.precision == "bf16" else "fp32"
    epochs = f"{budget.epochs} epoch" + ("s" if budget.epochs != 1 else "")
    threads = f", {budget.threads} torch thread" + ("s" if budget.threads != 1 else "") if budget.threads else ""
    every = f", evaluated every {budget.eval_every} epochs" if budget.eval_every else ""
    kernels = f", {budget.cpu_kernels.upper()} kernels" if budget.cpu_kernels else ""
    return (f"{name} ({epochs}, batch {optim.batch_size}, lr {optim.lr:g} {schedule}, {precision}{threads}{kernels}"
            f"{every})")


def optim_for(domain: str, budget: Budget) -> OptimConfig:
    """The domain's optimiser with the StepLR period scaled to the budget's epoch count (if it asks)."""
    base = DOMAIN_OPTIM[domain]
    step = base.lr_step_epochs
    if budget.scale_lr_schedule:
        step = max(1, round(base.lr_step_epochs * budget.epochs / PAPER_EPOCHS))
    return replace(base, batch_size=budget.batch_size or base.batch_size, lr_step_epochs=step)

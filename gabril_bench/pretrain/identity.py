"""What an artefact (gaze predictor, VQ-VAE) is: its identity, key and resolved pretraining schedule.

Split from :mod:`.artefacts` without torch, so a plan can tell which artefacts its cells would train (and
whether a store already holds them) before anything heavy is imported. The identity is described in
:mod:`.artefacts`.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from typing import Any

from ..training.budgets import PREDICTOR_OPTIM, VQVAE_OPTIM, Budget
from .quality import OFFICIAL_EPOCHS


@dataclass(frozen=True)
class FitConfig:
    """Resolved pretraining schedule (what enters an artefact's identity)."""

    epochs: int
    lr: float
    batch_size: int
    lr_step_epochs: int  # 0: no scheduler (official Atari)
    lr_gamma: float = 0.5
    max_updates_per_epoch: int | None = None
    seed: int = 1

    def as_dict(self) -> dict:
        return {"epochs": self.epochs, "lr": self.lr, "batch_size": self.batch_size,
                "lr_step_epochs": self.lr_step_epochs, "lr_gamma": self.lr_gamma,
                "max_updates_per_epoch": self.max_updates_per_epoch, "seed": self.seed}


#: 2: orthogonal init of the predictor and VQ-VAE (the official Encoder/Decoder constructors apply it)
ARTEFACT_VERSION = 2
PRETRAIN_SEED = 1  # always seed 1, shared by all policy seeds (docs/fidelity.md#shared-seed-1-artefacts)
GAZE_PREDICTOR = "gaze_predictor"
VQVAE = "vqvae"
# Fraction of shuffled frames used for training (docs/fidelity.md#pretrained-artefacts).
VAL_RATIO = {GAZE_PREDICTOR: {"atari": 0.95, "driving": 0.99}, VQVAE: {"atari": 0.95, "driving": 0.9}}
PAPER_EPOCHS = OFFICIAL_EPOCHS
BUDGET_EPOCH_SCALE = 1000  # Budget.predictor_epochs / vqvae_epochs are on the Atari scale


def fit_config(kind: str, domain: str, budget: Budget) -> FitConfig:
    """The resolved pretraining schedule of ``kind`` for ``domain`` under ``budget``."""
    base = (PREDICTOR_OPTIM if kind == GAZE_PREDICTOR else VQVAE_OPTIM)[domain]
    budget_epochs = budget.predictor_epochs if kind == GAZE_PREDICTOR else budget.vqvae_epochs
    epochs = max(1, round(budget_epochs * PAPER_EPOCHS[domain] / BUDGET_EPOCH_SCALE))
    step = 0 if base.lr_step_epochs <= 0 else max(1, round(base.lr_step_epochs * epochs / PAPER_EPOCHS[domain]))
    return FitConfig(epochs=epochs, lr=base.lr, batch_size=budget.batch_size or base.batch_size,
                     lr_step_epochs=step, lr_gamma=base.lr_gamma,
                     max_updates_per_epoch=budget.pretrain_max_updates_per_epoch, seed=PRETRAIN_SEED)


def training_episodes(kind: str, num_episodes: int, gaze_fraction: float) -> int:
    """Episodes an artefact trains on: ``round(n * gaze_fraction)`` for the predictor, ``n`` for the VQ-VAE."""
    if kind == GAZE_PREDICTOR:
        return max(1, min(num_episodes, int(round(num_episodes * gaze_fraction))))
    return num_episodes


def artefact_identity(kind: str, *, task: Any, demo: Any, info: Any, budget: Budget,
                      request: Any) -> dict[str, Any]:
    """The fields that decide whether two cells can share an artefact of ``kind``."""
    from ..gaze import DEFAULTS

    name, variant = task.artefact_scope()
    data_id = dict(task.data_identity(request))
    for slice_field in ("num_episodes", "gaze_fraction"):
        data_id.pop(slice_field, None)
    fields: dict[str, Any] = {
        "kind": kind,
        "version": ARTEFACT_VERSION,
        "domain": info.domain,
        "game": name,
        "variant": variant,
        "confounded": bool(info.confounded),
        "stack": int(info.obs_shape[0]),
        "obs_shape": [int(v) for v in info.obs_shape],
        "drop_first": bool(info.drop_first),
        "episodes": training_episodes(kind, demo.num_episodes, float(request.gaze_fraction)),
        "data": data_id,
        "fit": fit_config(kind, info.domain, budget).as_dict(),
        "val_ratio": VAL_RATIO[kind][info.domain],
    }
    if kind == GAZE_PREDICTOR:
        fields["mask_params"] = {k: v for k, v in DEFAULTS[info.domain].items()}
    return fields


def artefact_key(fields: dict[str, Any]) -> str:
    """``<game>-<variant>-k<stack>-ep<episodes>-<hash>``: readable, and unique per identity."""
    blob = json.dumps(fields, sort_keys=True, default=str).encode()
    digest = hashlib.sha256(blob).hexdigest()[:16]
    slug = "-".join(str(p) for p in (fields.get("game"), fields.get("variant") or None, f"k{fields.get('stack')}",
                                      f"ep{fields.get('episodes')}") if p)
    return f"{re.sub(r'[^A-Za-z0-9_.+-]', '_', slug)}-{digest}"

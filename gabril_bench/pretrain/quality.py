"""What a cell records about its gaze predictor, and when the report calls that predictor undertrained.

Light module (no torch): the report imports it.

A cell whose method uses the pretrained gaze predictor (GABRIL and OREO + GABRIL with ``target=teacher``,
GMD + GABRIL, GMD, AGIL, ViSaRL) records in its ``status.json`` ``validation``:

* ``predictor_val_kl`` / ``predictor_val_cc``: the predictor's final-epoch KL(human gaze || predicted) and
  CC with human gaze on its held-out frames (:mod:`gabril_bench.pretrain.heldout`); null for a predictor
  trained before they were measured;
* ``predictor_epochs``: the epochs it trained (on its domain's scale: the official schedule is 1000 on
  Atari, 500 on driving);
* ``predictor_cc_gain``: how much its held-out CC rose in its last epoch (from its curve; null with fewer
  than two epochs);

and a copy of the predictor's per-epoch curve as ``predictor_validation.csv`` in the cell folder.

**Undertrained** (:func:`undertrained`), the rule the validation report flags by:

* its held-out CC was still rising by more than :data:`MAX_LAST_GAIN` (0.01, about twice its epoch-to-epoch
  noise on the ~300 held-out frames of a 6-episode CPU data set) in its last epoch: it stopped before its
  curve flattened. Only a predictor without that measurement (one epoch, or trained before curves were
  kept) is judged by its epoch count instead: fewer than :data:`MIN_EPOCH_FRACTION` (a tenth) of the
  official epochs (under 100 on Atari, 50 on driving) counts as undertrained. An epoch count alone says
  little across budgets: an epoch of batch 64 on 6 episodes is a different amount of training from the
  official one of batch 1024 on 20; or
* its held-out CC is below :data:`MIN_CC` = 0.45: the lowest per-game CC of the Atari-HEAD gaze network,
  a predictor of this size trained to convergence on real human gaze (Zhang et al., "Atari-HEAD: Atari Human
  Eye-Tracking and Demonstration Dataset", AAAI 2020, supplementary table: CC 0.45 on Ms. Pac-Man to 0.70 on
  Enduro; bottom-up saliency scores about 0). Their maps and ours are made differently, so this is a floor of
  plausibility, not a target.

A cell whose method uses the pretrained VQ-VAE (OREO, OREO + GABRIL) records ``vqvae_val_loss``: the
VQ-VAE's held-out loss, MSE(reconstruction) / Var(training frames) + the quantiser loss. **Diverged**
(:func:`vqvae_diverged`): that loss is at least :data:`VQVAE_MAX_LOSS` = 1, what reconstructing every frame
as the training mean scores with a zero quantiser term. Such a VQ-VAE models the frames no better than
their mean; its codes (OREO's dropout units) and encoder (the policy's initialisation) carry nothing.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

#: The official pretraining epochs per domain (1000 Atari, 500 driving: docs/fidelity.md#gaze-predictor).
OFFICIAL_EPOCHS = {"atari": 1000, "driving": 500}
MIN_CC = 0.45
MIN_EPOCH_FRACTION = 0.1
MAX_LAST_GAIN = 0.01
#: The copy of the predictor's curve in a cell folder.
CELL_CURVE_FILE = "predictor_validation.csv"
FIELDS = ("predictor_val_kl", "predictor_val_cc", "predictor_epochs", "predictor_cc_gain")
VQVAE_MAX_LOSS = 1.0


def _finite(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def undertrained(cc: float | None, epochs: float | None, domain: str = "atari",
                 cc_gain: float | None = None) -> str | None:
    """Why a predictor with held-out ``cc`` after ``epochs``, whose CC rose by ``cc_gain`` in its last epoch,
    counts as undertrained (None: it does not).

    Unknown values (None/NaN) judge nothing: a predictor without a measured CC is judged on its curve or its
    epochs only, one without a measured gain on its epochs.
    """
    reasons = []
    official = OFFICIAL_EPOCHS.get(domain, OFFICIAL_EPOCHS["atari"])
    epochs, cc, cc_gain = _finite(epochs), _finite(cc), _finite(cc_gain)
    if cc_gain is not None:
        if cc_gain > MAX_LAST_GAIN:
            reasons.append(f"held-out CC still rising (+{cc_gain:.3f} in its last epoch)")
    elif epochs is not None and epochs < MIN_EPOCH_FRACTION * official:
        reasons.append(f"{epochs:g} of the official {official} epochs")
    if cc is not None and cc < MIN_CC:
        reasons.append(f"held-out CC {cc:.2f} < {MIN_CC}")
    return "; ".join(reasons) or None


def vqvae_diverged(val_loss: float | None) -> str | None:
    """Why a VQ-VAE with held-out loss ``val_loss`` counts as diverged (None: it does not, or it is unknown)."""
    loss = _finite(val_loss)
    if loss is None or loss < VQVAE_MAX_LOSS:
        return None
    return f"VQ-VAE held-out loss {loss:.3g} >= {VQVAE_MAX_LOSS:g} (the mean frame's)"


def cell_vqvae_fields(extra: dict[str, Any]) -> dict[str, float | None]:
    """The ``vqvae_val_loss`` validation field of a cell from ``Artefacts.extra`` ({} without a VQ-VAE)."""
    info = (extra or {}).get("vqvae")
    if not info:
        return {}
    return {"vqvae_val_loss": _finite(info.get("val_loss"))}


def cell_predictor_fields(extra: dict[str, Any], cell_dir: Path | None = None) -> dict[str, float | None]:
    """The ``predictor_*`` validation fields of a cell from ``Artefacts.extra`` ({} without a predictor).

    With ``cell_dir``, the predictor's curve (when it has one) is copied there as :data:`CELL_CURVE_FILE`,
    atomically, so a cell folder carries the curve of the predictor it used.
    """
    info = (extra or {}).get("gaze_predictor")
    if not info:
        return {}
    if cell_dir is not None and info.get("curve"):
        from ..atomic import atomic_write_bytes

        curve = Path(info["curve"])
        if curve.is_file():
            atomic_write_bytes(Path(cell_dir) / CELL_CURVE_FILE, curve.read_bytes())
    epochs = _finite(info.get("epochs"))
    return {"predictor_val_kl": _finite(info.get("val_kl")), "predictor_val_cc": _finite(info.get("val_cc")),
            "predictor_epochs": None if epochs is None else int(epochs),
            "predictor_cc_gain": last_cc_gain(Path(info["curve"])) if info.get("curve") else None}


def last_cc_gain(curve: Path) -> float | None:
    """The held-out CC of the curve's last epoch minus its previous epoch's (None: fewer than two epochs, no
    file, or no finite CC)."""
    import csv

    try:
        with open(curve, newline="", encoding="utf-8") as f:
            ccs = [_finite(row.get("val_cc")) for row in csv.DictReader(f)]
    except OSError:
        return None
    if len(ccs) < 2 or ccs[-1] is None or ccs[-2] is None:
        return None
    return ccs[-1] - ccs[-2]

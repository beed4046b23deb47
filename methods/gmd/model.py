"""GMD model: gaze-modulated dropout of the final map (or, ``placement="encoder"``, after conv1/conv2).

The mask is the pretrained predictor's current-frame channel: precomputed once over the training
samples (``prepare``), run online at evaluation. Training drops with ``[U < K]``; evaluation scales by K.
"""

from __future__ import annotations

import torch

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.nets.dropout import apply_gmd, gmd_keep_map
from gabril_bench.pretrain.predictor import PredictedMasks, predict_masks

from . import SPEC


def gmd(z: torch.Tensor, mask: torch.Tensor, params, training: bool) -> torch.Tensor:
    """GMD of ``z`` with the current-frame gaze mask ``(B, 1, H, W)`` under ``params`` (dropout_prob, normalize).

    ``normalize="batch"`` is the official rule: min-max over the whole batch **in training**; at evaluation
    the official code runs one episode at a time (batch 1), so the min-max is per sample there, and so it is
    here whatever the batch holds: an episode's actions never depend on the episodes evaluated beside it.
    """
    normalize = params.normalize if training else "per-sample"
    keep = gmd_keep_map(mask, tuple(z.shape[-2:]), dropout_prob=params.dropout_prob, normalize=normalize)
    return apply_gmd(z, keep, training)


class GMD(PredictedMasks, EncoderPolicy):
    requirements = SPEC.requirements
    extras = ("pred_masks",)

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        self.attach_gaze_predictor()

    def prepare(self, data) -> dict[str, torch.Tensor]:
        # GMD only uses the current frame's mask: keep that channel alone.
        return {"pred_masks": predict_masks(self.gaze_predictor, data, current_only=True)}

    def features(self, obs: torch.Tensor, extras: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        mask = self.masks_for(obs, extras)[:, -1:]
        if self.params.placement == "encoder":  # IGMD: after the conv1 and conv2 ReLUs
            return self.encoder(obs, hook=lambda x, _layer: gmd(x, mask, self.params, self.training))
        return gmd(self.encoder(obs), mask, self.params, self.training)

    def loss(self, batch: Batch) -> LossOutput:
        loss = self.action_loss(self.head(self.features(batch.obs, batch.extras)), batch.actions)
        return LossOutput(loss, {"bc": float(loss.detach())})

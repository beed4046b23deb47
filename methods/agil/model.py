"""AGIL model: z = (E(x) + E_agil(x * g_pred)) / 2 with predicted masks (precomputed; online at test time)."""

from __future__ import annotations

import torch

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.nets.encoder import Encoder
from gabril_bench.pretrain.predictor import PredictedMasks

from . import SPEC


class AGIL(PredictedMasks, EncoderPolicy):
    requirements = SPEC.requirements
    extras = ("pred_masks",)

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        self.encoder_agil = Encoder(info.obs_shape[0], domain=info.domain)  # orthogonal init in its constructor
        self.attach_gaze_predictor()

    def prepare(self, data) -> dict[str, torch.Tensor]:
        return self.precompute_masks(data)

    def features(self, obs: torch.Tensor, extras: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        masks = self.masks_for(obs, extras).to(obs.dtype)  # one mask per stacked frame
        return (self.encoder(obs) + self.encoder_agil(obs * masks)) / 2

    def loss(self, batch: Batch) -> LossOutput:
        loss = self.action_loss(self.head(self.features(batch.obs, batch.extras)), batch.actions)
        return LossOutput(loss, {"bc": float(loss.detach())})

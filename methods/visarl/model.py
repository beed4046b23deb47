"""ViSaRL model: encoder on ``cat(obs, predicted masks)`` (2k channels); predictor online at test time."""

from __future__ import annotations

import torch

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.pretrain.predictor import PredictedMasks

from . import SPEC


class ViSaRL(PredictedMasks, EncoderPolicy):
    requirements = SPEC.requirements
    extras = ("pred_masks",)

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts, in_channels=2 * info.obs_shape[0])
        self.attach_gaze_predictor()

    def prepare(self, data) -> dict[str, torch.Tensor]:
        return self.precompute_masks(data)

    def features(self, obs: torch.Tensor, extras: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        x = torch.cat([obs, self.masks_for(obs, extras).to(obs.dtype)], dim=1)
        if obs.is_contiguous(memory_format=torch.channels_last):  # keep the engine's fast conv layout
            x = x.contiguous(memory_format=torch.channels_last)
        return self.encoder(x)

    def loss(self, batch: Batch) -> LossOutput:
        loss = self.action_loss(self.head(self.features(batch.obs, batch.extras)), batch.actions)
        return LossOutput(loss, {"bc": float(loss.detach())})

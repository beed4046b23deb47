"""GRIL model: BC + lam * MSE(gaze head(pre_actor(z)), human gaze xy) on valid-gaze samples."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.nets.encoder import weight_init

from . import SPEC


class GRIL(EncoderPolicy):
    requirements = SPEC.requirements

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        z_dim = self.head.actor[0].in_features
        # The official script applies the orthogonal init to the coordinate head too.
        self.gaze_head = nn.Sequential(nn.Linear(z_dim, 256), nn.ReLU(), nn.Linear(256, 2))
        self.gaze_head.apply(weight_init)

    def loss(self, batch: Batch) -> LossOutput:
        h = self.head.pre_actor(self.features(batch.obs))
        bc = self.action_loss(self.head.actor(h), batch.actions)
        valid = batch.gaze_valid
        if bool(valid.any()):
            gaze = F.mse_loss(self.gaze_head(h[valid]), batch.gaze_xy[valid])
        else:
            gaze = h.sum() * 0.0
        return LossOutput(bc + self.params.lam * gaze, {"bc": float(bc.detach()), "gaze": float(gaze.detach())})

    def predict_gaze(self, obs: torch.Tensor) -> torch.Tensor:
        """Predicted normalised gaze coordinates ``(B, 2)`` (for inspection)."""
        return self.gaze_head(self.head.pre_actor(self.features(obs)))

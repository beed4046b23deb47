"""Heavy part of the plugin: the model (imported only when a cell trains)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.training.view import TrainingView

from . import SPEC


class SmoothBC(EncoderPolicy):
    """The shared encoder + policy head (official init), trained with a label-smoothed action loss."""

    requirements = SPEC.requirements  # must equal the spec's (the conformance kit checks it)

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        # A buffer is saved in the state_dict with the weights; prepare() fills it.
        self.register_buffer("class_weight", torch.ones(max(int(info.num_actions), 1)))

    def prepare(self, data: TrainingView) -> dict[str, torch.Tensor]:
        """Read the training data once: inverse-frequency class weights from the action counts."""
        if self.info.discrete and self.params.balance:
            counts = data.action_counts().float().clamp(min=1.0)
            weight = counts.sum() / (len(counts) * counts)
            self.class_weight.copy_(weight.to(self.class_weight.device))
        return {}  # no per-sample tensors (``extras`` stays empty)

    def loss(self, batch: Batch) -> LossOutput:
        out = self(batch.obs)  # forward(): head(encoder(obs)); logits (B, A) or an action vector
        if self.info.discrete:
            weight = self.class_weight if self.params.balance else None
            loss = F.cross_entropy(out, batch.actions, weight=weight, label_smoothing=self.params.label_smoothing)
        else:
            loss = F.mse_loss(out, batch.actions)
        return LossOutput(loss, {"bc": float(loss.detach())})

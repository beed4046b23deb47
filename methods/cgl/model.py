"""CGL model (see the package docstring for the two modes and why ``saran`` is the default).

``saran``: attention head = Conv1x1(64 -> 1) on the final encoder map, spatial softmax; target = the
current-frame human mask area-resized to (h, w) (cv2 INTER_AREA semantics, as Saran et al. resize their
heatmaps) and normalised to sum 1; ``KL(target || attention)`` with Keras' clipping to [eps, 1].
``gabril-kl``: GABRIL's regulariser with the KL distance.
"""

from __future__ import annotations

import functools

import torch
from torch import nn

from gabril_bench.method import Batch, EncoderPolicy, LossOutput
from gabril_bench.nets.attention import gaze_regularizer

from . import SPEC

KL_EPS = 2.2204e-16  # Saran et al.'s clipping constant (numpy's float64 eps)


@functools.lru_cache(maxsize=16)
def area_matrix(n_in: int, n_out: int) -> torch.Tensor:
    """``(n_out, n_in)`` weights of a 1-D area (box-coverage) downscale, as cv2.INTER_AREA computes it.

    Output cell ``i`` averages the input over ``[i * s, (i + 1) * s)`` with ``s = n_in / n_out``, each
    input pixel weighted by the length of its overlap (fractional at the cell borders).
    """
    if n_out > n_in:
        raise ValueError(f"area_matrix downsamples only: {n_in} -> {n_out}")
    s = n_in / n_out
    lo = torch.arange(n_out, dtype=torch.float64)[:, None] * s
    hi = lo + s
    j = torch.arange(n_in, dtype=torch.float64)[None, :]
    overlap = (torch.minimum(hi, j + 1) - torch.maximum(lo, j)).clamp(min=0.0)
    return overlap / s


def area_resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Area (INTER_AREA) downscale of ``(B, C, H, W)`` to ``size``: two small matrix products."""
    mh = area_matrix(x.shape[-2], size[0]).to(x.device, x.dtype)
    mw = area_matrix(x.shape[-1], size[1]).to(x.device, x.dtype)
    return mh @ x @ mw.t()


def coverage_kl(target: torch.Tensor, pred: torch.Tensor, eps: float = KL_EPS) -> torch.Tensor:
    """Keras-style ``KL(target || pred)`` per sample (sum over positions) averaged over the batch."""
    t = target.flatten(1).clamp(eps, 1.0)
    p = pred.flatten(1).clamp(eps, 1.0)
    return (t * torch.log(t / p)).sum(1).mean()


class CGL(EncoderPolicy):
    requirements = SPEC.requirements

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        if params.mode == "saran":
            # PyTorch default init (Saran et al.'s head is a plain 1x1 conv; no init is prescribed).
            self.attention_head = nn.Conv2d(self.encoder.embedding_dim, 1, kernel_size=1)

    def attention_map(self, z: torch.Tensor) -> torch.Tensor:
        """Spatial softmax of the 1x1-conv attention head: ``(B, h, w)`` summing to 1 per sample."""
        logits = self.attention_head(z).flatten(1)
        return torch.softmax(logits, dim=1).view(z.shape[0], *z.shape[2:])

    def loss(self, batch: Batch) -> LossOutput:
        p = self.params
        z = self.features(batch.obs)
        bc = self.action_loss(self.head(z), batch.actions)
        valid = batch.gaze_valid
        if p.mode == "gabril-kl":
            kl = gaze_regularizer(z, batch.gaze_masks(current_only=True), valid, beta=p.beta, norm=p.norm,
                                  distance="kl")
            return LossOutput(bc + p.lam * kl, {"bc": float(bc.detach()), "gaze": float(kl.detach())})
        if bool(valid.any()):
            target = area_resize(batch.gaze_masks(current_only=True)[valid], tuple(z.shape[-2:])).flatten(1)
            target = target / target.sum(1, keepdim=True).clamp_min(KL_EPS)
            kl = coverage_kl(target, self.attention_map(z[valid]))
        else:
            kl = z.sum() * 0.0
        loss = (1.0 - p.alpha) * bc + p.alpha * kl
        return LossOutput(loss, {"bc": float(bc.detach()), "gaze": float(kl.detach())})

    def attention(self, obs: torch.Tensor) -> torch.Tensor:
        if self.params.mode == "saran":
            return self.attention_map(self.features(obs))
        return super().attention(obs)

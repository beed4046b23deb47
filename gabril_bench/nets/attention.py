"""GABRIL's gaze map from the encoder's activations, and the regulariser (notes 4).

The predicted gaze map is: s = sum_c |z_c| (the official code sums; the paper says mean, which is the
same with temperature 50/64), p = softmax(s / beta) over positions, bicubic upsampling to the input
size, then per-sample normalisation (Atari: divide by max; driving: min-max).

Because upsampling is linear and normalisation divides out any positive constant, the softmax's
partition function is irrelevant: we upsample ``exp((s - max s) / beta)`` directly (one fewer
reduction and numerically stable), which equals the official result up to float rounding.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

EPS = 1e-7


def predicted_gaze_map(z: torch.Tensor, size: tuple[int, int], *, beta: float = 50.0,
                       norm: str = "max") -> torch.Tensor:
    """``(B, 1, H, W)`` normalised attention map from encoder output ``z`` ``(B, C, h, w)``."""
    s = z.abs().sum(dim=1, keepdim=True)
    flat = s.flatten(1)
    e = torch.exp((flat - flat.max(dim=1, keepdim=True).values) / beta).view_as(s)
    up = F.interpolate(e, size=size, mode="bicubic", align_corners=False)
    flat_up = up.flatten(1)
    if norm == "max":
        out = flat_up / flat_up.max(dim=1, keepdim=True).values
    elif norm == "minmax":
        lo = flat_up.min(dim=1, keepdim=True).values
        hi = flat_up.max(dim=1, keepdim=True).values
        out = (flat_up - lo) / (hi - lo)
    else:
        raise ValueError(f"norm must be 'max' or 'minmax', got {norm!r}")
    return out.view_as(up)


def _sum_normalise(x: torch.Tensor) -> torch.Tensor:
    """Normalise each sample to sum 1 with a *detached* denominator (as the official code, notes 8.8)."""
    return x / x.flatten(1).sum(dim=1).detach().view(-1, *([1] * (x.dim() - 1)))


def distribution_distance(target: torch.Tensor, pred: torch.Tensor, kind: str = "mse") -> torch.Tensor:
    """Distance between target and predicted gaze maps ``(B, 1, H, W)``: mse, kl, tv or js."""
    if kind == "mse":
        return F.mse_loss(pred, target)
    g, p = _sum_normalise(target), _sum_normalise(pred)
    if kind == "kl":
        return (g * torch.log((g + EPS) / (p + EPS))).flatten(1).sum(1).mean()
    if kind == "tv":
        return (g - p).abs().flatten(1).sum(1).mean()
    if kind == "js":
        m = (g + p) / 2
        kl_gm = (g * torch.log((g + EPS) / (m + EPS))).flatten(1).sum(1)
        kl_pm = (p * torch.log((p + EPS) / (m + EPS))).flatten(1).sum(1)
        return (0.5 * (kl_gm + kl_pm)).mean()
    raise ValueError(f"distance must be one of mse, kl, tv, js; got {kind!r}")


def gaze_regularizer(z: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None, *,
                     beta: float = 50.0, norm: str = "max", distance: str = "mse") -> torch.Tensor:
    """L_GP on samples with valid gaze; 0 (with a graph) when no sample in the batch has gaze."""
    if valid is not None:
        if not bool(valid.any()):
            return z.sum() * 0.0
        z, target = z[valid], target[valid]
    pred = predicted_gaze_map(z, tuple(target.shape[-2:]), beta=beta, norm=norm)
    return distribution_distance(target, pred, distance)

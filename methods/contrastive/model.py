"""Contrastive model: BC + lam * triplet(z, z_pos, z_neg) on valid-gaze samples (see the package docstring).

The blurred images are built per batch, on the device (only for valid-gaze samples).
``scipy.ndimage.gaussian_filter`` on a uint8 array runs one 1-D correlation per axis, in axis order
(mode 'reflect', radius ``int(4 * sigma + 0.5)``, weights normalised to sum 1), and stores each pass
in a uint8 array, truncating. We do the same: the stack-axis pass exactly (a lookup table of scipy's
own summation for k <= 2), the H and W passes as float64 products with a small matrix that folds in
the reflect boundary, each floored. Measured against scipy: bitwise equal for single 84x84 frames
(Atari, k=1); otherwise off by one grey level on < 0.01 % of pixels (tests/methods/test_contrastive.py).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from gabril_bench.method import Batch, EncoderPolicy, LossOutput

from . import SPEC

TRUNCATE = 4.0  # scipy's default
EPS = 1e-6  # values this close below an integer count as that integer (summation order differs from scipy's)


def gaussian_weights(sigma: float, truncate: float = TRUNCATE) -> np.ndarray:
    """scipy's 1-D Gaussian weights (float64): radius ``int(truncate * sigma + 0.5)``, normalised to sum 1."""
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (float(sigma) * float(sigma)) * x ** 2)
    return phi / phi.sum()


def _reflect(i: torch.Tensor, n: int) -> torch.Tensor:
    """scipy 'reflect' (half-sample symmetric: d c b a | a b c d | d c b a) index folding, any offset."""
    period = 2 * n
    i = torch.remainder(i, period)
    return torch.where(i >= n, period - 1 - i, i)


def exact_pass(y: torch.Tensor, dim: int, sigma: float, truncate: float = TRUNCATE) -> torch.Tensor:
    """One scipy ``gaussian_filter1d`` pass on float64 ``y`` along ``dim``, in scipy's exact summation order
    (centre tap first, then the symmetric pairs from the outermost in), truncated as a uint8 output is."""
    w = [float(v) for v in gaussian_weights(sigma, truncate)]
    r = (len(w) - 1) // 2
    n = y.shape[dim]
    padded = y.index_select(dim, _reflect(torch.arange(-r, n + r), n).to(y.device))
    out = padded.narrow(dim, r, n) * w[r]
    for j in range(r, 0, -1):
        out = out + (padded.narrow(dim, r - j, n) + padded.narrow(dim, r + j, n)) * w[r + j]
    return torch.floor(out)


@functools.lru_cache(maxsize=16)
def _stack_lut(k: int, sigma: float, truncate: float) -> torch.Tensor:
    """Exact stack-axis pass for every uint8 combination of a k-stack (k <= 2): uint8 ``(256**k, k)``."""
    combos = torch.cartesian_prod(*[torch.arange(256, dtype=torch.float64)] * k).reshape(-1, k)
    return exact_pass(combos, 1, sigma, truncate).to(torch.uint8)


@functools.lru_cache(maxsize=32)
def blur_matrix(n: int, sigma: float, truncate: float = TRUNCATE) -> torch.Tensor:
    """``(n, n)`` float64 matrix M with ``M @ v`` = ``gaussian_filter1d(v, sigma, mode='reflect')`` (any order)."""
    w = torch.from_numpy(gaussian_weights(sigma, truncate))
    r = (len(w) - 1) // 2
    out_idx = torch.arange(n).repeat_interleave(len(w))
    src = _reflect(torch.arange(n)[:, None] + torch.arange(-r, r + 1)[None, :], n).reshape(-1)
    m = torch.zeros(n, n, dtype=torch.float64)
    m.index_put_((out_idx, src), w.repeat(n), accumulate=True)
    return m


def _stack_pass(x: torch.Tensor, sigma: float, truncate: float) -> torch.Tensor:
    """The stack-axis pass on uint8 ``(B, k, H, W)``; exact (a lookup table for k <= 2, scipy's loop above)."""
    k = x.shape[1]
    if k <= 2:
        lut = _stack_lut(k, float(sigma), float(truncate)).to(x.device)
        code = x[:, 0].long() if k == 1 else x[:, 0].long() * 256 + x[:, 1].long()  # (B, H, W)
        return lut[code].permute(0, 3, 1, 2)  # (B, k, H, W)
    return exact_pass(x.double(), 1, sigma, truncate).to(torch.uint8)


def gaussian_blur_uint8(x: torch.Tensor, sigma: float, *, stack_axis: bool = True,
                        truncate: float = TRUNCATE) -> torch.Tensor:
    """``scipy.ndimage.gaussian_filter`` of each sample's uint8 ``(k, H, W)`` stack, batched: uint8 ``(B, k, H, W)``.

    ``stack_axis=True`` filters the stack axis too (scipy's "all axes", exact), then H, then W, each
    pass truncated to uint8 as scipy does for a uint8 input; ``False`` filters H and W only. The H and W
    passes are float64 matrix products: they match scipy except, rarely, by 1 where a value lies within
    rounding of an integer (measured: all of 56k pixels at k=1 84x84, > 99.999 % at k=2 180x320).
    """
    if x.dtype != torch.uint8 or x.dim() != 4:
        raise ValueError(f"expects a uint8 (B, k, H, W) tensor, got {x.dtype} {tuple(x.shape)}")
    _, _, h, w = x.shape
    if stack_axis:
        x = _stack_pass(x, sigma, truncate)
    y = x.to(torch.float64)
    mh = blur_matrix(h, float(sigma), truncate).to(x.device)
    y = torch.floor(torch.matmul(mh, y).add_(EPS))  # along H
    mw = blur_matrix(w, float(sigma), truncate).to(x.device)
    y = torch.floor(torch.matmul(y, mw.t()).add_(EPS))  # along W
    return y.clamp_(0, 255).to(torch.uint8)


def triplet_images(obs: torch.Tensor, blurred: torch.Tensor, masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(positive, negative)`` in [0, 1]: positive blurs outside gaze, negative blurs the gaze regions."""
    b = blurred.float().div_(255.0)
    pos = b * (1.0 - masks) + obs * masks
    neg = b * masks + obs * (1.0 - masks)
    return pos, neg


def triplet_loss(z: torch.Tensor, z_pos: torch.Tensor, z_neg: torch.Tensor, margin: float) -> torch.Tensor:
    """``mean(max(0, ||z - z+||^2 - ||z - z-||^2 + margin))`` with squared distances over (C, h, w)."""
    d_pos = (z - z_pos).pow(2).flatten(1).sum(1)
    d_neg = (z - z_neg).pow(2).flatten(1).sum(1)
    return torch.relu(d_pos - d_neg + margin).mean()


class Contrastive(EncoderPolicy):
    requirements = SPEC.requirements

    def loss(self, batch: Batch) -> LossOutput:
        p = self.params
        valid = batch.gaze_valid
        obs = batch.obs
        n_valid = int(valid.sum())
        if n_valid == 0:
            z = self.features(obs)
            bc = self.action_loss(self.head(z), batch.actions)
            return LossOutput(bc, {"bc": float(bc.detach()), "contrastive": 0.0})
        vidx = torch.nonzero(valid).squeeze(1)
        masks = batch.gaze_masks()[vidx]  # real human masks, all k channels
        x_valid = obs[vidx]
        blurred = gaussian_blur_uint8(batch.obs_uint8[vidx], p.sigma, stack_axis=p.blur_stack_axis)
        pos, neg = triplet_images(x_valid, blurred, masks)
        # The anchor pass is the policy's own forward; all three passes run as one batched call.
        inputs = torch.cat([obs, pos.to(obs.dtype), neg.to(obs.dtype)])
        if obs.is_contiguous(memory_format=torch.channels_last):
            inputs = inputs.contiguous(memory_format=torch.channels_last)
        zs = self.features(inputs)
        b = obs.shape[0]
        z = zs[:b]
        bc = self.action_loss(self.head(z), batch.actions)
        trip = triplet_loss(z[vidx], zs[b:b + n_valid], zs[b + n_valid:], p.margin)
        return LossOutput(bc + p.lam * trip, {"bc": float(bc.detach()), "contrastive": float(trip.detach())})


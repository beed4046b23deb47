"""Attention maps against human gaze: the one definition that ``gabril-bench explain`` and the per-epoch
validation metrics share (``val_gaze_alignment`` / ``val_gaze_kl``).

A low-level module (numpy, scipy and torch only, imported inside the functions that need them), so that the
training engine's validation never imports the report package.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

EPS = 1e-8
#: Gaussian smoothing of the attention maps, in pixels (``gabril-bench explain --sigma``; the validation metric)
DEFAULT_SIGMA = 2.0


def smooth_attention(att: torch.Tensor, size: tuple[int, int], sigma: float = DEFAULT_SIGMA) -> np.ndarray:
    """``Method.attention`` output ``(N, h, w)`` -> maps ``(N, H, W)`` in [0, 1]: bicubic to ``size``,
    negative overshoot clipped, Gaussian-smoothed (``sigma`` px), min-max normalised per map.

    The one definition of the attention map that explanations and the validation metrics compare with gaze."""
    import torch.nn.functional as F
    from scipy.ndimage import gaussian_filter

    att = att.float().reshape(att.shape[0], 1, att.shape[-2], att.shape[-1])
    h, w = size
    up = F.interpolate(att, size=(h, w), mode="bicubic", align_corners=False)[:, 0].clamp_(min=0).cpu().numpy()
    out = np.empty_like(up)
    for i, m in enumerate(up):
        m = gaussian_filter(m, sigma=sigma) if sigma > 0 else m
        m = m - m.min()
        out[i] = m / m.max() if m.max() > 0 else m
    return out


def alignment(att: np.ndarray, gaze: np.ndarray) -> dict[str, float]:
    """Pearson correlation and KL(gaze || attention) of one map pair."""
    a, g = att.ravel().astype(np.float64), gaze.ravel().astype(np.float64)
    pearson = float(np.corrcoef(a, g)[0, 1]) if a.std() > 0 and g.std() > 0 else float("nan")
    p = g / (g.sum() + EPS) + EPS
    q = a / (a.sum() + EPS) + EPS
    p, q = p / p.sum(), q / q.sum()
    return {"pearson": pearson, "kl_gaze_attention": float(np.sum(p * np.log(p / q)))}

"""Driving frames at a lower resolution: what a CPU budget trains and evaluates on.

The official CARLA frames are 180 x 320; a policy of the official encoder at that size trains at 7-45
samples/s on a 2-core CPU (docs/driving.md), too slow to learn anything at a laptop budget. A budget may
therefore ask the driving task for frames averaged over ``factor x factor`` blocks (90 x 160 at 2, 45 x 80 at
4). The same function shrinks the demonstrations and, through :class:`DownscaledPolicy`, every evaluation
observation, so training and evaluation see identical pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import FRAME_H, FRAME_W

#: Factors that divide the 180 x 320 frame exactly.
FACTORS = (1, 2, 4)


def check_factor(factor: Any, where: str) -> int:
    """``factor`` as an int from :data:`FACTORS`, else a ConfigError that names ``where``."""
    from gabril_bench.errors import ConfigError

    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or int(factor) not in FACTORS:
        raise ConfigError(f"{where}: frame_downscale must be one of {', '.join(map(str, FACTORS))} "
                          f"(1 = the official {FRAME_H} x {FRAME_W}), got {factor!r}")
    return int(factor)


def downscaled_size(factor: int) -> tuple[int, int]:
    """``(H, W)`` of a frame downscaled by ``factor``."""
    return FRAME_H // factor, FRAME_W // factor


def downscale(frames: np.ndarray, factor: int) -> np.ndarray:
    """Mean over ``factor x factor`` blocks of uint8 frames ``(..., H, W)``, rounded half up; ``factor`` 1
    returns ``frames`` itself."""
    if factor == 1:
        return frames
    *lead, h, w = frames.shape
    if h % factor or w % factor:
        raise ValueError(f"frames of {h} x {w} do not divide by {factor}")
    blocks = frames.reshape(*lead, h // factor, factor, w // factor, factor)
    total = blocks.sum(axis=(-3, -1), dtype=np.uint32)
    area = factor * factor
    return ((total + area // 2) // area).astype(np.uint8)


class DownscaledPolicy:
    """A batched policy that sees ``(B, k, H / f, W / f)`` frames, wrapped to take the environment's full ones.

    Other attributes (``device``, ``checkpoint_path``, ...) are the wrapped policy's, so evaluators that inspect
    them (to fork, or to run the policy out of process) see the policy itself.
    """

    def __init__(self, policy: Any, factor: int) -> None:
        self.policy = policy
        self.factor = int(factor)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.policy(downscale(np.asarray(obs), self.factor))

    def __getattr__(self, name: str) -> Any:
        if name in ("policy", "factor"):  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)

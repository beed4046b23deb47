"""The one in-memory representation of a demonstration set, whatever format it came from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DataFormatError


@dataclass
class DemoSet:
    """Demonstrations with gaze, aligned per step.

    Arrays are indexed by *step* (``N = sum(lengths)``): ``frames[i]`` is what was on screen when
    ``actions[i]`` was chosen and ``gaze_xy[i]`` was sampled. The terminal frame of each episode is
    not stored here (readers drop it, as the official loader does).

    Attributes:
        frames: uint8 ``(N, H, W)`` grayscale, or ``(N, H, W, 3)`` RGB.
        actions: int64 ``(N,)`` indices into the minimal action set, or float32 ``(N, A)`` continuous.
        gaze_xy: float32 ``(N, 2)`` normalised gaze, x horizontal, y vertical, origin top-left, in [0, 1].
        gaze_valid: bool ``(N,)``; False where the tracker had no sample (blink, lost track).
        lengths: int64 ``(E,)`` episode lengths; episodes are contiguous in order.
        returns: float64 ``(E,)`` per-episode return (NaN when unknown).
        terminated / truncated: bool ``(N,)`` per-step end flags (last step of each episode has one set).
        meta: free-form metadata: ``game``, ``domain``, ``frame_skip``, ``source`` (``"human"`` or
            ``"synthetic"``), ``format``, ``path`` ...
    """

    frames: np.ndarray
    actions: np.ndarray
    gaze_xy: np.ndarray
    gaze_valid: np.ndarray
    lengths: np.ndarray
    returns: np.ndarray
    terminated: np.ndarray | None = None
    truncated: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.lengths = np.asarray(self.lengths, dtype=np.int64)
        self.returns = np.asarray(self.returns, dtype=np.float64)
        self.gaze_xy = np.asarray(self.gaze_xy, dtype=np.float32)
        self.gaze_valid = np.asarray(self.gaze_valid, dtype=bool)
        self.validate()

    # ----------------------------------------------------------------- checks
    def validate(self) -> None:
        """Raise :class:`DataFormatError` if the arrays disagree with each other."""
        where = self.meta.get("path", "<in-memory demo set>")
        n = int(self.lengths.sum())
        if (self.lengths <= 0).any():
            raise DataFormatError(f"{where}: episode lengths must be positive, got {self.lengths.tolist()}")
        if self.frames.dtype != np.uint8:
            raise DataFormatError(f"{where}: frames must be uint8, got {self.frames.dtype}")
        for name, arr in (("frames", self.frames), ("actions", self.actions), ("gaze_xy", self.gaze_xy),
                          ("gaze_valid", self.gaze_valid)):
            if len(arr) != n:
                raise DataFormatError(
                    f"{where}: {name} has {len(arr)} entries but the episode lengths add up to {n}"
                )
        if self.gaze_xy.ndim != 2 or self.gaze_xy.shape[1] != 2:
            raise DataFormatError(f"{where}: gaze_xy must be (N, 2), got {self.gaze_xy.shape}")
        valid = self.gaze_xy[self.gaze_valid]
        if valid.size and (not np.isfinite(valid).all() or valid.min() < 0.0 or valid.max() > 1.0):
            raise DataFormatError(f"{where}: valid gaze coordinates must be finite and in [0, 1]")
        if len(self.returns) != len(self.lengths):
            raise DataFormatError(f"{where}: {len(self.returns)} returns for {len(self.lengths)} episodes")
        for name, flags in (("terminated", self.terminated), ("truncated", self.truncated)):
            if flags is not None and len(flags) != n:
                raise DataFormatError(f"{where}: {name} has {len(flags)} entries but the episode lengths add up to {n}")

    # ------------------------------------------------------------- accessors
    @property
    def num_episodes(self) -> int:
        return len(self.lengths)

    @property
    def num_steps(self) -> int:
        return int(self.lengths.sum())

    @property
    def starts(self) -> np.ndarray:
        """Index of each episode's first step."""
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @property
    def discrete(self) -> bool:
        return self.actions.ndim == 1

    def episode_slice(self, e: int) -> slice:
        s = int(self.starts[e])
        return slice(s, s + int(self.lengths[e]))

    def episode_ids(self) -> np.ndarray:
        """Episode index of every step, ``(N,)``."""
        return np.repeat(np.arange(self.num_episodes), self.lengths)

    def first_episodes(self, n: int) -> DemoSet:
        """The first ``n`` episodes in file order (as the official loader's ``num_episodes``)."""
        if n > self.num_episodes:
            raise DataFormatError(
                f"{self.meta.get('path', 'dataset')}: asked for {n} episodes but it holds {self.num_episodes}"
            )
        end = int(self.lengths[:n].sum())
        cut = slice(0, end)
        return DemoSet(
            frames=self.frames[cut], actions=self.actions[cut], gaze_xy=self.gaze_xy[cut],
            gaze_valid=self.gaze_valid[cut], lengths=self.lengths[:n], returns=self.returns[:n],
            terminated=None if self.terminated is None else self.terminated[cut],
            truncated=None if self.truncated is None else self.truncated[cut],
            meta=self._meta_for_first(n),
        )

    def _meta_for_first(self, n: int) -> dict[str, Any]:
        """``meta`` for the first ``n`` episodes: a per-episode ``meta["episodes"]`` list is cut too."""
        meta = dict(self.meta, num_episodes=n)
        episodes = meta.get("episodes")
        if isinstance(episodes, list) and len(episodes) == self.num_episodes:
            meta["episodes"] = episodes[:n]
        return meta

    def summary(self) -> dict[str, Any]:
        """Plain-dict overview used by ``gabril-bench data inspect``."""
        out: dict[str, Any] = {
            "format": self.meta.get("format"),
            "source": self.meta.get("source"),
            "game": self.meta.get("game"),
            "episodes": self.num_episodes,
            "frames": self.num_steps,
            "frame_shape": list(self.frames.shape[1:]),
            "gaze_coverage": float(self.gaze_valid.mean()) if self.num_steps else 0.0,
            "returns": {
                "mean": float(np.nanmean(self.returns)) if np.isfinite(self.returns).any() else None,
                "min": float(np.nanmin(self.returns)) if np.isfinite(self.returns).any() else None,
                "max": float(np.nanmax(self.returns)) if np.isfinite(self.returns).any() else None,
            },
            "episode_lengths": ({"min": int(self.lengths.min()), "max": int(self.lengths.max()),
                                 "mean": float(self.lengths.mean())} if self.num_episodes else
                                {"min": 0, "max": 0, "mean": 0.0}),
        }
        if self.discrete:
            values, counts = np.unique(self.actions, return_counts=True)
            out["action_counts"] = {int(v): int(c) for v, c in zip(values, counts)}
        else:
            out["action_dims"] = int(self.actions.shape[1])
            out["action_mean"] = [float(v) for v in self.actions.mean(axis=0)] if self.num_steps else []
        return out

"""Training tensors built from a :class:`DemoSet`, faithful to the official preprocessing (docs/fidelity.md#data-layout).

Instead of materialising stacked observations and float32 masks per stacked channel (the official
layout, about 39 GB for CARLA), frames are kept once as uint8 and every sample stores the indices of
its ``k`` stacked frames; batches are gathered by index. Human gaze masks are built once per frame
(float16) from the coordinates and gathered the same way. The confounder digit is drawn per batch.

Official steps reproduced here:
1. per episode, frame stack ``k`` with ``k-1`` copies of frame 0 prepended, current frame last;
2. confounded: sample ``j >= 1`` shows the digit of ``action[j-1]`` on all stacked frames;
3. Atari: the first sample of every episode is dropped (normal and confounded alike);
4. split: Python ``random`` seeded with the training seed shuffles sample indices; the first
   ``val_ratio`` fraction trains, the rest is validation (never trained on);
5. gaze fraction: only the first ``gaze_fraction`` of the *shuffled* training samples keep gaze.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..data.demos import DemoSet
from ..task import TaskInfo


class GazeAtTestTimeError(RuntimeError):
    """Human gaze of the training data was read after training (at evaluation): a test-time gaze leak."""


#: The per-sample and per-frame gaze fields :meth:`TrainingData.poison_gaze` releases.
GAZE_FIELDS = ("gaze_xy", "gaze_valid", "frame_gaze_xy", "frame_gaze_valid", "_mask_frames")


class PoisonedGaze:
    """Stands in for a released gaze array: indexing it, reading it or passing it to torch raises.

    Left in :class:`TrainingData` by :meth:`~TrainingData.poison_gaze`, so that a method that kept a reference
    to its training data and reads human gaze at test time fails loudly with :class:`GazeAtTestTimeError`.
    """

    def __init__(self, name: str):
        object.__setattr__(self, "_name", name)

    def _fail(self, *_args, **_kwargs):
        raise GazeAtTestTimeError(
            f"human gaze ({object.__getattribute__(self, '_name')}) of the training data was read after training: "
            "a policy may not see human gaze at test time; predict gaze from the observation instead (declare "
            "test_gaze_predictor, see docs/methods.md)")

    __getitem__ = __len__ = __iter__ = __array__ = __bool__ = __float__ = __int__ = __index__ = _fail
    __mul__ = __add__ = __sub__ = __truediv__ = __rmul__ = __radd__ = _fail
    __hash__ = object.__hash__

    def __getattr__(self, attr: str):
        if attr.startswith("__") and attr.endswith("__"):  # protocol probes (copy, pickle) see a plain object
            raise AttributeError(attr)
        self._fail()

    @classmethod
    def __torch_function__(cls, func, types, args=(), kwargs=None):
        for arg in (*args, *(kwargs or {}).values()):
            if isinstance(arg, PoisonedGaze):
                arg._fail()
        raise GazeAtTestTimeError("human gaze of the training data was read after training")

    def __repr__(self) -> str:
        return f"<human gaze {object.__getattribute__(self, '_name')}: released after training>"


def _grayscale(frames: np.ndarray) -> np.ndarray:
    if frames.ndim == 4:  # RGB -> plain channel mean, truncated (the official CARLA loader)
        return (frames.astype(np.uint16).sum(axis=-1) // 3).astype(np.uint8)
    return frames


def stack_indices(lengths: np.ndarray, k: int) -> np.ndarray:
    """Global frame indices ``(N, k)`` of each step's stack, oldest first, padded with frame 0."""
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    t = np.concatenate([np.arange(n) for n in lengths])  # step index within its episode
    ep_start = np.repeat(starts, lengths)
    offsets = np.arange(-(k - 1), 1)  # oldest ... current
    local = np.maximum(t[:, None] + offsets[None, :], 0)
    return (ep_start[:, None] + local).astype(np.int64)


@dataclass
class TrainingData:
    """Index-addressable training set for one cell (one task, one data slice, one seed).

    Per-sample arrays have length ``N`` (samples); ``frames`` and ``mask_frames`` are per *frame*.
    What :meth:`gabril_bench.method.Method.prepare` may rely on is the stable public view
    :class:`gabril_bench.training.view.TrainingView`; the other attributes are internal and may change.
    """

    frames: torch.Tensor  # uint8 (F, H, W)
    stack_index: torch.Tensor  # int64 (N, k)
    actions: torch.Tensor  # int64 (N,) or float32 (N, A)
    prev_actions: torch.Tensor  # int64 (N,); -1 where no digit is drawn
    gaze_xy: torch.Tensor  # float32 (N, 2) current frame
    gaze_valid: torch.Tensor  # bool (N,) current frame has gaze and is inside the gaze fraction
    frame_gaze_xy: np.ndarray  # float32 (F, 2), for building masks
    frame_gaze_valid: np.ndarray  # bool (F,)
    frame_lengths: np.ndarray  # episode lengths in frames
    train_idx: torch.Tensor  # int64
    val_idx: torch.Tensor  # int64
    info: TaskInfo
    confounded: bool = False
    glyphs: torch.Tensor | None = None  # uint8 (A, H, W) digit images
    meta: dict[str, Any] = field(default_factory=dict)
    _mask_frames: torch.Tensor | None = None
    # int64 (N,) the expert's action one step earlier in the episode, on every variant (-1 at an episode's
    # first step): the copy baseline of validation, whether or not a digit shows it
    expert_prev_actions: torch.Tensor | None = None

    # ----------------------------------------------------------------- sizes
    @property
    def num_samples(self) -> int:
        return int(self.stack_index.shape[0])

    @property
    def stack(self) -> int:
        return int(self.stack_index.shape[1])

    # ------------------------------------------------------------- gathering
    def obs_uint8(self, idx: torch.Tensor) -> torch.Tensor:
        """Stacked uint8 observations ``(B, k, H, W)`` for sample indices ``idx``, digit drawn if confounded."""
        obs = self.frames[self.stack_index[idx]]
        if self.confounded and self.glyphs is not None:
            prev = self.prev_actions[idx]
            has = prev >= 0
            if bool(has.any()):
                glyph = self.glyphs[prev.clamp(min=0)].unsqueeze(1).to(torch.int16)  # (B,1,H,W)
                drawn = (obs.to(torch.int16) + glyph * has.view(-1, 1, 1, 1)).clamp_(max=255)
                obs = drawn.to(torch.uint8)
        return obs

    def _episode_masks(self, start: int, n: int) -> torch.Tensor:
        """Human gaze masks of the ``n`` frames of the episode starting at frame ``start``, float16 on the CPU."""
        from ..gaze import multimodal_gaze_masks

        _, h, w = self.frames.shape
        sl = slice(start, start + n)
        masks = multimodal_gaze_masks(self.frame_gaze_xy[sl], h, w, valid=self.frame_gaze_valid[sl],
                                      **self.meta["mask_params"])
        return torch.from_numpy(np.asarray(masks)).to(torch.float16)

    def mask_frames(self) -> torch.Tensor:
        """Per-frame human gaze masks, float16 ``(F, H, W)``, built on first use."""
        if self._mask_frames is None:
            _, h, w = self.frames.shape
            out = torch.empty((self.frames.shape[0], h, w), dtype=torch.float16)
            start = 0
            for n in self.frame_lengths:
                out[start:start + int(n)] = self._episode_masks(start, int(n))
                start += int(n)
            self._mask_frames = out.to(self.frames.device)
        return self._mask_frames

    def frame_masks(self, frame_ids: np.ndarray) -> torch.Tensor:
        """Human gaze masks of the frames ``frame_ids``, float32 ``(B, H, W)`` on the data's device.

        Equal to ``mask_frames()[frame_ids]``, but without keeping every frame's mask: when the full table
        is not built (a method that never reads gaze), only the episodes holding these frames are built,
        one at a time (validation needs the masks of a few held-out frames only).
        """
        frame_ids = np.asarray(frame_ids, dtype=np.int64)
        if self._mask_frames is not None:
            return self._mask_frames[torch.as_tensor(frame_ids, device=self._mask_frames.device)].float()
        _, h, w = self.frames.shape
        out = torch.empty((len(frame_ids), h, w), dtype=torch.float32)
        starts = np.concatenate([[0], np.cumsum(self.frame_lengths)[:-1]]).astype(np.int64)
        episode = np.searchsorted(starts, frame_ids, side="right") - 1
        for e in np.unique(episode):
            rows = np.nonzero(episode == e)[0]
            masks = self._episode_masks(int(starts[e]), int(self.frame_lengths[e]))
            out[torch.from_numpy(rows)] = masks[torch.from_numpy(frame_ids[rows] - starts[e])].float()
        return out.to(self.frames.device)

    # ------------------------------------------------------- episodes, counts
    @property
    def episode_starts(self) -> np.ndarray:
        """Index in ``frames`` of each episode's first frame, int64 ``(E,)``; episode e holds frames
        ``episode_starts[e] : episode_starts[e] + frame_lengths[e]``."""
        return np.concatenate([[0], np.cumsum(self.frame_lengths)[:-1]]).astype(np.int64)

    @property
    def sample_episode(self) -> torch.Tensor:
        """Episode index of every sample, int64 ``(N,)`` (from its current frame), on the data's device."""
        current = self.stack_index[:, -1].cpu().numpy()
        ep = np.searchsorted(self.episode_starts, current, side="right") - 1
        return torch.from_numpy(ep.astype(np.int64)).to(self.stack_index.device)

    def action_counts(self) -> torch.Tensor:
        """How often each action occurs among the *training* samples, int64 ``(A,)`` (discrete tasks only)."""
        if not self.info.discrete:
            raise TypeError("action_counts() is for discrete actions; this task's actions are continuous vectors")
        return torch.bincount(self.actions[self.train_idx].cpu(), minlength=int(self.info.num_actions))

    def gaze_masks(self, idx: torch.Tensor, current_only: bool = False) -> torch.Tensor:
        """Human gaze masks float32 ``(B, k, H, W)`` (or ``(B, 1, H, W)`` for the current frame)."""
        frames = self.stack_index[idx][:, -1:] if current_only else self.stack_index[idx]
        return self.mask_frames()[frames].float()

    @property
    def gaze_poisoned(self) -> bool:
        """Whether :meth:`poison_gaze` has run (the gaze fields are released)."""
        return isinstance(self.gaze_xy, PoisonedGaze)

    def poison_gaze(self) -> None:
        """Release the human gaze before the policy is evaluated (the engine calls it after training).

        The gaze tensors are emptied in place (so a reference kept to one of them holds nothing) and the
        fields are replaced by :class:`PoisonedGaze`: any later read, through these fields, ``gaze_masks``,
        ``frame_masks`` or a :class:`~gabril_bench.method.Batch`, raises :class:`GazeAtTestTimeError`.
        """
        for name in GAZE_FIELDS:
            value = getattr(self, name)
            if isinstance(value, torch.Tensor) and not value.requires_grad:
                value.set_()  # empty the tensor object itself: a stashed reference to it holds no gaze either
            setattr(self, name, PoisonedGaze(name.lstrip("_")))

    def to(self, device: torch.device | str) -> TrainingData:
        """Move tensors to ``device`` (the whole uint8 dataset fits on a GPU)."""
        for name in ("frames", "stack_index", "actions", "prev_actions", "gaze_xy", "gaze_valid",
                     "train_idx", "val_idx", "glyphs", "_mask_frames", "expert_prev_actions"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, value.to(device))
        return self


def random_digits(prev: np.ndarray, has_prev: np.ndarray, randomness: float, seed: int,
                  num_actions: int) -> np.ndarray:
    """The official ``--randomness`` of the confounded data: each sample that shows a digit, in episode
    order, draws ``u ~ U[0, 1)`` from ``np.random.default_rng(seed)`` (the training seed); when
    ``u < randomness`` it shows ``rng.integers(num_actions)`` instead of the previous action. The official
    loader takes ``num_actions`` = the largest action id in the file + 1; here, in the loaded episodes."""
    rng = np.random.default_rng(seed)
    out = prev.copy()
    for i in np.flatnonzero(has_prev):  # one draw per sample, a second only on a hit: a sequential stream
        if rng.random() < randomness:
            out[i] = rng.integers(num_actions)
    return out


def build_training_data(demo: DemoSet, info: TaskInfo, *, seed: int, gaze_fraction: float = 1.0,
                        mask_params: dict[str, Any] | None = None) -> TrainingData:
    """Turn a demo set into training tensors for one training seed (see module docstring)."""
    from ..gaze import DEFAULTS

    k = info.obs_shape[0]
    frames = _grayscale(demo.frames)
    lengths = demo.lengths
    idx = stack_indices(lengths, k)
    t_in_ep = np.concatenate([np.arange(n) for n in lengths])
    actions = demo.actions
    has_prev = t_in_ep >= 1
    expert_prev = np.full(len(t_in_ep), -1, dtype=np.int64)
    if demo.discrete:
        expert_prev[has_prev] = np.asarray(actions)[np.nonzero(has_prev)[0] - 1]
    prev = np.full(len(t_in_ep), -1, dtype=np.int64)
    if info.confounded:
        prev[has_prev] = expert_prev[has_prev]
        if info.confound_randomness > 0:
            prev = random_digits(prev, has_prev, info.confound_randomness, seed, int(np.max(actions)) + 1)
    keep = t_in_ep >= 1 if info.drop_first else np.ones(len(t_in_ep), dtype=bool)
    keep_idx = np.nonzero(keep)[0]
    n = len(keep_idx)

    # Official split: random.seed(seed); random.shuffle(list(range(n))); train = first val_ratio.
    order = list(range(n))
    random.Random(seed).shuffle(order)
    n_train = int(n * info.val_ratio)
    train = np.asarray(order[:n_train], dtype=np.int64)
    val = np.asarray(order[n_train:], dtype=np.int64)
    gaze_valid = demo.gaze_valid[keep_idx].copy()
    n_gaze = int(round(n_train * gaze_fraction))
    in_fraction = np.zeros(n, dtype=bool)
    in_fraction[train[:n_gaze]] = True
    gaze_valid &= in_fraction

    glyphs = None
    if info.confounded:
        from ..envs.confound import load_glyphs

        glyphs = torch.from_numpy(load_glyphs().copy())

    params = dict(DEFAULTS[info.domain]) if mask_params is None else dict(mask_params)
    native_w = params.pop("width", None)
    params.pop("height", None)
    if mask_params is None and native_w and frames.shape[-1] != native_w:
        # The default sigma is in pixels of the domain's native frame: a downscaled frame (a CPU budget's driving
        # frames) gets the same mask relative to the scene.
        params["sigma"] = params["sigma"] * frames.shape[-1] / native_w
    act = torch.from_numpy(np.asarray(actions)[keep_idx])
    act = act.long() if demo.discrete else act.float()
    return TrainingData(
        frames=torch.from_numpy(np.ascontiguousarray(frames)),
        stack_index=torch.from_numpy(idx[keep_idx]),
        actions=act,
        prev_actions=torch.from_numpy(prev[keep_idx]),
        expert_prev_actions=torch.from_numpy(expert_prev[keep_idx]),
        gaze_xy=torch.from_numpy(demo.gaze_xy[keep_idx]).float(),
        gaze_valid=torch.from_numpy(gaze_valid),
        frame_gaze_xy=demo.gaze_xy,
        frame_gaze_valid=demo.gaze_valid,
        frame_lengths=np.asarray(lengths),
        train_idx=torch.from_numpy(train),
        val_idx=torch.from_numpy(val),
        info=info,
        confounded=info.confounded,
        glyphs=glyphs,
        meta={"mask_params": params, "source": demo.meta.get("source"), "seed": seed,
              "gaze_fraction": gaze_fraction},
    )

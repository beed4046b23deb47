"""The stable, read-only view of the training data that :meth:`Method.prepare` receives.

Plugins import it from its public path, ``gabril_bench.training.view``; it is defined here, beside
:mod:`gabril_bench.method` and below the training code, because the Method API names it and training
imports the Method API.

``prepare(data)`` is called once per cell before training, with the cell's training set. The
attributes and methods of :class:`TrainingView` are the public contract: they keep their names,
shapes, dtypes and meaning across gabril-bench releases (a change is a major version). Everything
else on the object passed in (today a :class:`gabril_bench.training.data.TrainingData`) is internal.

Treat the view as read-only: do not modify its tensors in place (return new tensors instead).

Indices: a *sample* is one training example (one stacked observation and its action); a *frame* is
one stored image. ``N`` samples, ``F`` frames, ``E`` episodes, ``k`` stacked frames, ``A`` actions
(discrete) or action dimensions (continuous). Tensors live on the training device, except the numpy
arrays noted. Gaze members (``gaze_xy``, ``gaze_valid``, ``gaze_masks``) hold *human* gaze: read them
only if the method's spec declares ``MethodRequirements(train_gaze=True)``.

``prepare`` returns a dict of per-sample tensors (first dimension ``N``), named in the method's
``extras`` class attribute; the engine gathers them per batch into ``batch.extras[name]`` (and passes
them to ``validation_outputs`` for held-out samples).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import torch

from .task import TaskInfo

__all__ = ["TrainingView"]


@runtime_checkable
class TrainingView(Protocol):
    """What a method may read in ``prepare(data)`` (see the module doc for the conventions)."""

    #: the task: ``domain`` ("atari"/"driving"), ``obs_shape`` (k, H, W), ``discrete``, ``num_actions``
    info: TaskInfo
    #: uint8 ``(F, H, W)``: every stored frame once (grayscale), episodes one after another
    frames: torch.Tensor
    #: int64 ``(N, k)``: the frames of each sample's stack, oldest first, current frame last
    stack_index: torch.Tensor
    #: int64 ``(N,)`` action indices (discrete) or float32 ``(N, A)`` action vectors (continuous)
    actions: torch.Tensor
    #: int64: the samples trained on, and the held-out samples (never trained on)
    train_idx: torch.Tensor
    val_idx: torch.Tensor
    #: numpy int ``(E,)``: frames per episode (episode boundaries; see ``episode_starts``)
    frame_lengths: np.ndarray
    #: whether the confounder digit (previous action) is drawn on the observations ``obs_uint8`` returns
    confounded: bool
    #: float32 ``(N, 2)`` human gaze (x, y) in [0, 1] of each sample's current frame (train_gaze only)
    gaze_xy: torch.Tensor
    #: bool ``(N,)``: the sample has human gaze and lies inside the cell's gaze fraction (train_gaze only)
    gaze_valid: torch.Tensor

    @property
    def num_samples(self) -> int:
        """``N``."""
        ...

    @property
    def stack(self) -> int:
        """``k``, the number of stacked frames."""
        ...

    @property
    def episode_starts(self) -> np.ndarray:
        """int64 ``(E,)``: index in ``frames`` of each episode's first frame."""
        ...

    @property
    def sample_episode(self) -> torch.Tensor:
        """int64 ``(N,)``: the episode of every sample."""
        ...

    def action_counts(self) -> torch.Tensor:
        """int64 ``(A,)``: how often each action occurs among the training samples (discrete tasks)."""
        ...

    def obs_uint8(self, idx: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, k, H, W)``: the observations of samples ``idx`` exactly as training sees them (digit
        drawn when confounded); divide by 255 for the float input of ``act``."""
        ...

    def gaze_masks(self, idx: torch.Tensor, current_only: bool = False) -> torch.Tensor:
        """float32 ``(B, k, H, W)`` (``(B, 1, H, W)`` with ``current_only``) human gaze masks in [0, 1] of
        samples ``idx`` (train_gaze only)."""
        ...


"""The method plugin API.

A method is a :class:`torch.nn.Module` subclass of :class:`Method`, registered with a light
:class:`~gabril_bench.registry.MethodSpec` whose ``factory`` points at the class. The framework:

1. resolves the method's parameters (a frozen :class:`~gabril_bench.params.MethodParams`),
2. builds shared artefacts it declares (``requirements``: gaze predictor, VQ-VAE) and passes them in,
3. calls ``Method(params, info, artefacts)``, then :meth:`Method.prepare` once with the training data
   (the stable view :class:`~gabril_bench.training.view.TrainingView`),
4. for every batch calls :meth:`Method.loss` (inside ``train()``), and
5. at evaluation calls :meth:`Method.act` on float observations in [0, 1] (inside ``eval()``), and after
   every epoch :meth:`Method.validation_outputs` (policy output and attention) on the held-out samples.

Batches expose human gaze only through :class:`Batch` accessors; reading them is recorded, so the
conformance kit (:func:`gabril_bench.testing.check_method`) can verify that a method reads gaze only
if it declares ``train_gaze``. ``act`` receives observations only: human gaze cannot reach a policy at
test time; a method that needs gaze at test time runs its declared gaze predictor itself.

Minimal example (behaviour cloning)::

    class MyBC(EncoderPolicy):
        def loss(self, batch):
            out = self.head(self.features(batch.obs))
            return LossOutput(self.action_loss(out, batch.actions))
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from .nets.encoder import Encoder, PolicyHead, latent_shape, weight_init
from .params import MethodParams
from .registry import MethodRequirements
from .task import TaskInfo
from .training_view import TrainingView


@dataclass
class Artefacts:
    """Shared pretrained components handed to a method (built once per data slice, cached)."""

    gaze_predictor: nn.Module | None = None  # obs in [0,1] (B,k,H,W) -> masks (B,k,H,W) in [0,1]
    vqvae: nn.Module | None = None  # has .encoder and .quantizer
    extra: dict[str, Any] = field(default_factory=dict)


class Batch:
    """One training batch. Gaze accessors record that they were read."""

    def __init__(self, data: Any, idx: torch.Tensor, obs_uint8: torch.Tensor, extras: dict[str, torch.Tensor],
                 channels_last: bool = False):
        self._data = data
        self.idx = idx
        self.obs_uint8 = obs_uint8
        obs = obs_uint8.float().div_(255.0)
        self.obs = obs.contiguous(memory_format=torch.channels_last) if channels_last else obs
        self.actions = data.actions[idx]
        self.extras = extras
        self.gaze_reads: set[str] = set()

    @property
    def size(self) -> int:
        return int(self.idx.shape[0])

    def gaze_masks(self, current_only: bool = False) -> torch.Tensor:
        """Human multimodal gaze masks ``(B, k, H, W)`` (or ``(B, 1, H, W)``), float32 in [0, 1]."""
        self.gaze_reads.add("masks")
        return self._data.gaze_masks(self.idx, current_only=current_only)

    @property
    def gaze_xy(self) -> torch.Tensor:
        """Human gaze coordinates of the current frame ``(B, 2)``, normalised."""
        self.gaze_reads.add("xy")
        return self._data.gaze_xy[self.idx]

    @property
    def gaze_valid(self) -> torch.Tensor:
        """Which samples have gaze (tracker valid and inside the cell's gaze fraction), bool ``(B,)``."""
        self.gaze_reads.add("valid")
        return self._data.gaze_valid[self.idx]


@dataclass
class LossOutput:
    loss: torch.Tensor
    logs: dict[str, float] = field(default_factory=dict)


class Method(nn.Module):
    """Base class of all methods. Subclasses set ``requirements`` and implement :meth:`loss`/:meth:`act`."""

    requirements: ClassVar[MethodRequirements] = MethodRequirements()
    #: names of per-sample tensors :meth:`prepare` returns; the engine gathers them into ``batch.extras``
    extras: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: MethodParams, info: TaskInfo, artefacts: Artefacts | None = None):
        super().__init__()
        self.params = params
        self.info = info
        self.artefacts = artefacts or Artefacts()

    @classmethod
    def requirements_for(cls, params: MethodParams) -> MethodRequirements:
        """Requirements under these parameters (e.g. GABRIL's teacher target needs a gaze predictor).

        Defined by the params class (:meth:`gabril_bench.params.MethodParams.requirements`), so that the
        light spec gives the same answer without this module (``MethodSpec.requirements_for``). Override
        it here only together with the params class: the conformance kit checks that the two agree."""
        hook = getattr(params, "requirements", None)
        return hook(cls.requirements) if callable(hook) else cls.requirements

    def prepare(self, data: TrainingView) -> dict[str, torch.Tensor]:
        """Called once before training with the cell's training set; may precompute per-sample tensors.

        ``data`` is the stable read-only view :class:`~gabril_bench.training.view.TrainingView`: frames,
        stack indices, actions, train/validation indices, episode boundaries, action counts, and human
        gaze for methods that declare ``train_gaze``. Return ``{name: tensor}`` with first dimension
        ``data.num_samples`` for every name in :attr:`extras`; batches carry them as ``batch.extras``."""
        return {}

    def loss(self, batch: Batch) -> LossOutput:
        raise NotImplementedError

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Greedy action: int64 ``(B,)`` (discrete) or the raw action vector ``(B, A)`` (continuous)."""
        raise NotImplementedError

    def attention(self, obs: torch.Tensor) -> torch.Tensor | None:
        """The policy's spatial attention ``(B, h, w)`` for explanations, if it has one."""
        return None

    def policy_output(self, obs: torch.Tensor) -> torch.Tensor:
        """The policy's raw output on float observations in [0, 1]: action logits ``(B, A)`` (discrete) or
        the action vector ``(B, A)`` (continuous), as at test time (no human gaze, no precomputed extras).

        Used for the held-out validation metrics. Default: ``forward(obs)``. A method without a
        ``forward`` gets only the metrics :meth:`act` allows (accuracy, not cross-entropy)."""
        return self(obs)

    def validation_outputs(self, obs: torch.Tensor, extras: dict[str, torch.Tensor] | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(policy_output(obs), attention(obs))`` for one held-out batch; override to share one pass.

        ``extras`` are the per-sample tensors :meth:`prepare` returned, for these samples (what
        ``batch.extras`` holds in training; None when there are none); this default ignores them. Called
        between epochs in ``eval()`` mode under ``torch.inference_mode``: tensors created here (e.g. lazily
        cached buffers) cannot be used by autograd later, so do not cache them for training."""
        return self.policy_output(obs), self.attention(obs)


class EncoderPolicy(Method):
    """Encoder + policy head with the official init; the base of every built-in method."""

    def __init__(self, params: MethodParams, info: TaskInfo, artefacts: Artefacts | None = None,
                 in_channels: int | None = None):
        super().__init__(params, info, artefacts)
        k = info.obs_shape[0]
        # init=False, then weight_init after the head exists: the policy's draw order is unchanged by the
        # encoder's own constructor init (a fixed seed gives the same policy as before).
        self.encoder = Encoder(in_channels or k, domain=info.domain, init=False)
        c, h, w = latent_shape(info.domain, tuple(info.obs_shape[1:]))
        self.head = PolicyHead(c * h * w, info.num_actions)
        self.encoder.apply(weight_init)
        self.head.apply(weight_init)

    # Overridable pieces --------------------------------------------------
    def encoder_input(self, obs: torch.Tensor) -> torch.Tensor:
        return obs

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.encoder_input(obs))

    def action_loss(self, out: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Cross-entropy (Atari) or MSE over all action dimensions (driving)."""
        if self.info.discrete:
            return F.cross_entropy(out, actions)
        return F.mse_loss(out, actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(obs))

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.forward(obs)
        return out.argmax(dim=1) if self.info.discrete else out

    def attention(self, obs: torch.Tensor) -> torch.Tensor:
        return self.features(obs).abs().sum(dim=1)

    def validation_outputs(self, obs: torch.Tensor, extras: dict[str, torch.Tensor] | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """One ``features`` pass for both outputs, unless a subclass redefines the output or the attention.

        A subclass whose ``features(obs, extras)`` takes the precomputed extras (AGIL, GMD, ViSaRL: the
        frozen predictor's masks) gets them, as in training, instead of running its predictor again."""
        cls = type(self)
        # Sharing ``features`` is only the same computation while forward/attention are these ones (CGL's
        # saran head, for one, has its own attention): otherwise the two separate calls of the base class.
        if (cls.attention is EncoderPolicy.attention and cls.forward is EncoderPolicy.forward
                and cls.policy_output is Method.policy_output):
            z = self.features(obs, extras) if extras and _takes_extras(cls) else self.features(obs)
            return self.head(z), z.abs().sum(dim=1)
        return super().validation_outputs(obs, extras)


@functools.cache
def _takes_extras(cls: type) -> bool:
    """Whether ``cls.features`` accepts the precomputed per-sample ``extras``."""
    return "extras" in inspect.signature(cls.features).parameters

"""Held-out validation metrics, computed after every epoch on ``TrainingData.val_idx`` for every method.

The official split holds out the last ``1 - val_ratio`` of the shuffled samples (5 % on Atari) and never
trains on them. After each epoch the engine evaluates the policy on them (eval mode, inference mode, the
training precision, batches of :data:`VAL_BATCH`, the global RNGs untouched) and logs:

* Atari (discrete): ``val_ce`` (mean action cross-entropy of the policy's logits), ``val_acc`` (accuracy of
  the argmax action), ``val_majority_acc`` (accuracy of always predicting the training split's most
  frequent action: a constant baseline, repeated in every row so that a row reads alone) and
  ``val_copy_acc`` (accuracy of predicting each held-out action by the expert's previous one, over the
  held-out samples that have one: the copy ceiling, what the confounded variant's digit gives away when it
  always shows the previous action, the official default; a constant baseline too);
* driving (continuous): ``val_action_mse`` (mean squared error of the predicted action vector, over samples
  and action dimensions, as the training loss) and ``val_mean_action_mse`` (the same for the constant
  prediction of the training split's mean action);
* the test-time policy: ``val_act_acc`` (discrete: accuracy of :meth:`~gabril_bench.method.Method.act`, the
  greedy action evaluation runs, in fp32 as at test time) or ``val_act_mse`` (continuous: the MSE of its
  action vector). Unlike ``val_acc``, which comes from the policy output, this measures what is played, so
  an ``act`` that ignores its observation (a constant or random action) shows here;
* both: ``val_gaze_alignment``, the mean Pearson correlation of the policy's attention map with the human
  gaze mask over held-out samples whose current frame has gaze, and ``val_gaze_kl``, KL(gaze || attention):
  exactly the measures of ``gabril-bench explain`` (:func:`~gabril_bench.gaze.alignment.smooth_attention`,
  :func:`~gabril_bench.gaze.alignment.alignment`), on every such frame instead of a few.

A metric that cannot be computed is NaN (no held-out sample, no held-out frame with gaze, a method without
an attention map, or without a ``forward`` for the cross-entropy).
:func:`~gabril_bench.runner.restore.heldout_metrics` recomputes the same numbers from a saved ``policy.pt``.

The policy runs as in training, in eval mode: methods whose features take the per-sample tensors their
``prepare`` computed (AGIL, GMD, ViSaRL, GMD + GABRIL: the frozen gaze predictor's masks, stored float16)
get them instead of running the predictor again, so validation costs one policy pass per held-out sample.
At test time the predictor runs online in float32; the two differ only by that rounding.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..method import Method
from .data import TrainingData

#: Held-out samples per forward pass.
VAL_BATCH = 512
DISCRETE_KEYS = ("val_ce", "val_acc", "val_majority_acc", "val_copy_acc", "val_act_acc")
CONTINUOUS_KEYS = ("val_action_mse", "val_mean_action_mse", "val_act_mse")
GAZE_KEYS = ("val_gaze_alignment", "val_gaze_kl")


def validation_keys(discrete: bool) -> tuple[str, ...]:
    """The validation columns of a domain, in ``train_log.csv`` order."""
    return (DISCRETE_KEYS if discrete else CONTINUOUS_KEYS) + GAZE_KEYS


def majority_action(actions: torch.Tensor, num_actions: int | None = None) -> int:
    """The most frequent action of an int64 ``(N,)`` tensor (ties: the lowest action index)."""
    if actions.dim() != 1 or actions.numel() == 0:
        raise ValueError(f"majority_action needs a non-empty (N,) action tensor, got shape {tuple(actions.shape)}")
    counts = torch.bincount(actions.detach().cpu().long(), minlength=num_actions or 0)
    return int(counts.argmax())  # argmax returns the first maximum: the lowest index wins a tie


def copy_accuracy(data: TrainingData, idx: torch.Tensor) -> float:
    """Accuracy of predicting the action of each sample in ``idx`` by the expert's action one step earlier in
    the same episode, over the samples that have one (NaN when none has, or the data does not record it)."""
    prev = data.expert_prev_actions
    if prev is None or not data.info.discrete or len(idx) == 0:
        return math.nan
    shown, target = prev[idx], data.actions[idx]
    has = shown >= 0
    if not bool(has.any()):
        return math.nan
    return int((target[has] == shown[has]).sum()) / int(has.sum())


@dataclass
class ValidationSet:
    """What every epoch's validation reuses: held-out indices, constant baselines, gaze masks (built once)."""

    idx: torch.Tensor  # held-out sample indices, on the data's device
    baselines: dict[str, float]
    gaze_pos: np.ndarray  # positions in ``idx`` whose current frame has human gaze
    gaze_masks: np.ndarray | None  # float32 (G, H, W) human masks of those frames


def prepare_validation(data: TrainingData) -> ValidationSet:
    """Held-out indices, the constant baseline and the human gaze masks of the held-out frames with gaze."""
    idx = data.val_idx
    info = data.info
    baselines: dict[str, float] = {}
    val_actions = data.actions[idx]
    train_actions = data.actions[data.train_idx]
    if info.discrete:
        acc = math.nan
        if len(idx) and len(train_actions):
            acc = int((val_actions == majority_action(train_actions, info.num_actions)).sum()) / len(idx)
        baselines["val_majority_acc"] = acc
        baselines["val_copy_acc"] = copy_accuracy(data, idx)
    else:
        mse = math.nan
        if len(idx) and len(train_actions):
            mse = float(F.mse_loss(train_actions.float().mean(0, keepdim=True).expand_as(val_actions),
                                   val_actions.float()))
        baselines["val_mean_action_mse"] = mse
    # As `gabril-bench explain`: a frame has gaze when the tracker had it (the training gaze fraction does
    # not apply to held-out samples, which are never trained on).
    current = data.stack_index[idx][:, -1].cpu().numpy()
    has_gaze = np.asarray(data.frame_gaze_valid)[current] if len(current) else np.zeros(0, bool)
    gaze_pos = np.nonzero(has_gaze)[0]
    masks = data.frame_masks(current[gaze_pos]).cpu().numpy() if gaze_pos.size else None
    return ValidationSet(idx, baselines, gaze_pos, masks)


@contextlib.contextmanager
def _frozen_state(method: Method, device: torch.device):
    """Eval mode and the global RNGs for the block; every module's own mode and the RNG states restored after."""
    modes = [(m, m.training) for m in method.modules()]
    devices = [device] if device.type == "cuda" else []
    try:
        with torch.random.fork_rng(devices=devices):
            method.eval()
            yield
    finally:
        for module, mode in modes:
            module.training = mode


def validate(method: Method, data: TrainingData, *, device: torch.device | None = None, precision: str = "fp32",
             batch_size: int = VAL_BATCH, channels_last: bool = True, prepared: ValidationSet | None = None,
             extras: dict[str, torch.Tensor] | None = None, sigma: float | None = None) -> dict[str, float]:
    """The validation metrics (module docstring) of ``method`` on ``data``'s held-out samples.

    ``prepared`` (from :func:`prepare_validation`) saves rebuilding the baselines and gaze masks every
    epoch; ``extras`` are the per-sample tensors ``method.prepare(data)`` returned (gathered per batch and
    handed to :meth:`~gabril_bench.method.Method.validation_outputs`, as ``batch.extras`` in training);
    ``precision`` is the training precision (the same autocast); ``sigma`` the attention smoothing
    (default: explain's).
    """
    from ..gaze.alignment import DEFAULT_SIGMA, alignment, smooth_attention
    from .precision import autocast_for

    if batch_size < 1:
        raise ValueError(f"validation batch_size must be >= 1, got {batch_size}")
    vs = prepared or prepare_validation(data)
    device = device or data.frames.device
    sigma = DEFAULT_SIGMA if sigma is None else sigma
    discrete = data.info.discrete
    out: dict[str, float] = {k: math.nan for k in validation_keys(discrete)}
    out.update(vs.baselines)
    n = len(vs.idx)
    if n == 0:
        return out
    gaze_slot = np.full(n, -1, dtype=np.int64)
    gaze_slot[vs.gaze_pos] = np.arange(len(vs.gaze_pos))
    loss_sum, correct, has_loss = 0.0, 0, True
    act_correct, act_sq = 0, 0.0
    pearson: list[float] = []
    kl: list[float] = []
    with _frozen_state(method, device), torch.inference_mode():
        for s in range(0, n, batch_size):
            idx = vs.idx[s:s + batch_size]
            x = data.obs_uint8(idx).to(device).float().div_(255.0)
            if channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            target = data.actions[idx].to(device)
            batch_extras = {k: v[idx.to(v.device)].to(device) for k, v in extras.items()} if extras else None
            with autocast_for(device, precision):
                try:
                    pred, att = method.validation_outputs(x, batch_extras)
                except NotImplementedError:  # no forward: the greedy action only
                    pred, att, has_loss = None, method.attention(x), False
                acted = method.act(x) if pred is None else None
            if discrete:
                if pred is not None:
                    logits = pred.float()
                    loss_sum += float(F.cross_entropy(logits, target, reduction="sum"))
                    acted = logits.argmax(dim=1)
                correct += int((acted.view(-1) == target).sum())
            else:
                action = (pred if pred is not None else acted).float()
                loss_sum += float(F.mse_loss(action, target.float(), reduction="sum"))
            # What evaluation plays: act() on the observation alone, fp32 (no autocast, no extras).
            played = method.act(x)
            if discrete:
                act_correct += int((played.view(-1) == target).sum())
            else:
                act_sq += float(F.mse_loss(played.float(), target.float(), reduction="sum"))
            rows = gaze_slot[s:s + len(idx)]
            keep = np.nonzero(rows >= 0)[0]
            if att is not None and keep.size and vs.gaze_masks is not None:
                maps = smooth_attention(att[torch.as_tensor(keep, device=att.device)], vs.gaze_masks.shape[-2:],
                                        sigma)
                for m, g in zip(maps, vs.gaze_masks[rows[keep]]):
                    a = alignment(m, g)
                    pearson.append(a["pearson"])
                    kl.append(a["kl_gaze_attention"])
    if discrete:
        out["val_acc"] = correct / n
        out["val_ce"] = loss_sum / n if has_loss else math.nan
        out["val_act_acc"] = act_correct / n
    else:
        out["val_action_mse"] = loss_sum / (n * data.actions.shape[1])
        out["val_act_mse"] = act_sq / (n * data.actions.shape[1])
    out["val_gaze_alignment"] = _nanmean(pearson)
    out["val_gaze_kl"] = _nanmean(kl)
    return out


def _nanmean(values: list[float]) -> float:
    arr = np.asarray(values, dtype=np.float64)
    return float(np.nanmean(arr)) if np.isfinite(arr).any() else math.nan


def finite_or_none(values: dict[str, float]) -> dict[str, float | None]:
    """``values`` with NaN/inf as None (for JSON: status.json stays standard JSON)."""
    return {k: (float(v) if v is not None and math.isfinite(v) else None) for k, v in values.items()}

"""Load a cell's ``policy.pt`` as a batched policy (used by the CARLA agent adapter and tools)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Checkpoint:
    """A ``policy.pt`` read back: its weights, its cell spec, and the method class and parameters it names."""

    state_dict: dict
    spec: dict
    method_cls: type
    params: Any


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Read ``path`` (``{"state_dict", "spec"}``, weights-only) and resolve its method; nothing is built yet."""
    import torch

    from .. import registry
    from ..errors import ConfigError

    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or "state_dict" not in blob or "spec" not in blob:
        raise ConfigError(f"{path} is not a gabril-bench checkpoint (expected a dict with 'state_dict' and 'spec')")
    spec = blob["spec"]
    mspec = registry.methods.get(spec["method"])
    return Checkpoint(blob["state_dict"], spec, mspec.load(), mspec.params.resolve(spec["params"]))


def load_method(path: str | Path, *, store_root: str | Path | None = None, device: str = "cpu"):
    """Rebuild the method saved in ``path`` (``{"state_dict", "spec"}``) and load its weights."""
    from .. import registry

    path = Path(path)
    ckpt = read_checkpoint(path)
    cls, params, spec = ckpt.method_cls, ckpt.params, ckpt.spec
    needs = cls.requirements_for(params)
    if needs.gaze_predictor or needs.vqvae:
        # Artefact-dependent methods need the task's data to find their artefacts: the explain loader does that.
        from ..report.explain import load_policy as load_with_artefacts

        return load_with_artefacts(path, store_root=store_root, device=device).method
    info = registry.tasks.get(spec["task"]).load().info()
    method = cls(params, info)
    method.load_state_dict(ckpt.state_dict)
    return method.to(device).eval()


def load_policy(path: str | Path, *, store_root: str | Path | None = None, device: str = "cpu"):
    """A numpy policy ``uint8 (B, k, H, W) -> actions`` for the checkpoint at ``path``."""
    from .engine import policy_fn

    method = load_method(path, store_root=store_root, device=device)
    act = policy_fn(method)

    def policy(obs: np.ndarray) -> np.ndarray:
        return act(obs)

    policy.checkpoint_path = str(path)
    return policy

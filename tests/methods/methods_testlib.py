"""Helpers for the method tests (imported by name: tests/methods is on sys.path under pytest)."""

from __future__ import annotations

import torch
from torch import nn

from gabril_bench.method import Artefacts, Batch


class StubPredictor(nn.Module):
    """A 'gaze predictor' with a known output: a bright blob whose height depends on the image, per channel."""

    def __init__(self):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()), requires_grad=False)
        self.calls = 0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        h, w = x.shape[-2:]
        yy = torch.linspace(-1, 1, h, device=x.device).view(h, 1)
        xx = torch.linspace(-1, 1, w, device=x.device).view(1, w)
        blob = torch.exp(-(yy ** 2 + xx ** 2) / 0.1)
        amp = x.mean(dim=(-1, -2), keepdim=True).clamp(0, 1) * 4 + 0.2  # depends on the observation
        return (self.scale * amp * blob).clamp(0, 1)


def make_batch(data, idx, extras: dict[str, torch.Tensor] | None = None) -> Batch:
    idx = torch.as_tensor(idx)
    return Batch(data, idx, data.obs_uint8(idx), {k: v[idx] for k, v in (extras or {}).items()})


def build(name: str, info, artefacts: Artefacts | None = None, seed: int = 0, **params):
    from gabril_bench import registry

    spec = registry.methods.get(name)
    torch.manual_seed(seed)
    return spec.load()(spec.params.resolve(params, domain=info.domain), info, artefacts)

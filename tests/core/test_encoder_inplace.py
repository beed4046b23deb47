"""The encoder's in-place ReLUs give exactly the values and gradients of out-of-place ones."""

from __future__ import annotations

import pytest
import torch

from gabril_bench.nets.encoder import Encoder


def _reference_forward(enc: Encoder, x: torch.Tensor, hook=None) -> torch.Tensor:
    """The encoder's forward with out-of-place ReLUs everywhere (its arithmetic before the change)."""
    x = torch.relu(enc.conv1(x))
    if hook is not None:
        x = hook(x, 1)
    x = torch.relu(enc.conv2(x))
    if hook is not None:
        x = hook(x, 2)
    x = torch.relu(enc.conv3(x))
    x = enc.conv4(x)
    for block in enc.residual.blocks:
        x = x + block(x)
    return enc.tail(torch.relu(x))


@pytest.mark.parametrize("domain,shape", [("atari", (3, 2, 84, 84)), ("driving", (2, 2, 180, 320))])
def test_inplace_relus_are_exact(domain, shape):
    torch.manual_seed(0)
    enc = Encoder(shape[1], domain)
    x = torch.rand(shape)
    hook = lambda a, i: a * (0.5 + 0.1 * i)  # noqa: E731  (GMD-style feature hook)
    grads = []
    outs = []
    for forward in (enc.forward, lambda t, hook=None: _reference_forward(enc, t, hook)):
        enc.zero_grad(set_to_none=True)
        out = forward(x, hook=hook)
        (out.square().mean()).backward()
        outs.append(out.detach())
        grads.append([p.grad.clone() for p in enc.parameters()])
    assert torch.equal(outs[0], outs[1])
    assert all(torch.equal(a, b) for a, b in zip(*grads))

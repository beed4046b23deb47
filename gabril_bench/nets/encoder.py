"""The OREO-style convolutional encoder and decoder used by every method (notes 3.1-3.4).

Atari: (k, 84, 84) -> z (64, 8, 8). Driving: (k, 180, 320) -> z (64, 20, 38). ``z`` has no final
activation. Inputs are uint8/255 in [0, 1]; no normalisation or augmentation (as the official code).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


def weight_init(module: nn.Module) -> None:
    """Official init: orthogonal Linear (gain 1) and Conv/ConvT (gain sqrt 2), zero biases."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight, gain=1.0)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
        nn.init.orthogonal_(module.weight, gain=nn.init.calculate_gain("relu"))
        if module.bias is not None:
            nn.init.zeros_(module.bias)


class ResidualStack(nn.Module):
    """``n`` blocks of x + Conv1x1(ReLU(Conv3x3(ReLU(x)))), bias-free, then ReLU."""

    def __init__(self, channels: int, hidden: int, n: int):
        super().__init__()
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.ReLU(), nn.Conv2d(channels, hidden, 3, padding=1, bias=False), nn.ReLU(),
                          nn.Conv2d(hidden, channels, 1, bias=False))
            for _ in range(n)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for block in self.blocks:
            x = x + block(x)
        # after a block x is the sum's fresh tensor, safe to rectify in place (see Encoder.forward)
        return torch.relu_(x) if self.blocks else torch.relu(x)


#: Called after conv1 and conv2 activations (index 1, 2) — the in-encoder GMD variant hooks in here.
FeatureHook = Callable[[torch.Tensor, int], torch.Tensor]


class Encoder(nn.Module):
    """OREO/VQ-VAE encoder. ``domain`` selects the Atari (8x8 map) or driving (20x38 map) tail.

    As the official constructor, it applies :func:`weight_init` to itself, so every network built from
    it (policy, gaze predictor, VQ-VAE, AGIL's second encoder) is orthogonally initialised. ``init=False``
    leaves PyTorch's layer defaults for a caller that applies the init itself, later (the policy does, to
    keep its random-draw order: encoder and head defaults first, then both inits).
    """

    def __init__(self, in_channels: int, domain: str = "atari", num_hiddens: int = 128,
                 num_residual_hiddens: int = 32, num_residual_layers: int = 2, embedding_dim: int = 64,
                 *, init: bool = True):
        super().__init__()
        self.domain = domain
        self.conv1 = nn.Conv2d(in_channels, num_hiddens // 4, 4, stride=2, padding=1)
        self.conv2 = nn.Conv2d(num_hiddens // 4, num_hiddens // 2, 4, stride=2, padding=1)
        self.conv3 = nn.Conv2d(num_hiddens // 2, num_hiddens, 4, stride=2, padding=1)
        self.conv4 = nn.Conv2d(num_hiddens, num_hiddens, 3, stride=1, padding=0)
        self.residual = ResidualStack(num_hiddens, num_residual_hiddens, num_residual_layers)
        if domain == "atari":
            self.tail = nn.Conv2d(num_hiddens, embedding_dim, 1)
        elif domain == "driving":
            self.tail = nn.Sequential(nn.Conv2d(num_hiddens, num_hiddens, 5, padding=2), nn.ReLU(),
                                      nn.Conv2d(num_hiddens, embedding_dim, 5, padding=2))
        else:
            raise ValueError(f"unknown domain {domain!r}")
        self.embedding_dim = embedding_dim
        if init:
            self.apply(weight_init)

    def forward(self, x: torch.Tensor, hook: FeatureHook | None = None) -> torch.Tensor:
        # In-place ReLUs on the fresh conv outputs: the same values and gradients (ReLU's backward reads its
        # output), one allocation and memory pass less each; fp32 training measured about 4 % faster.
        x = torch.relu_(self.conv1(x))
        if hook is not None:
            x = hook(x, 1)
        x = torch.relu_(self.conv2(x))
        if hook is not None:
            x = hook(x, 2)
        x = torch.relu_(self.conv3(x))
        x = self.conv4(x)
        return self.tail(self.residual(x))


def latent_shape(domain: str) -> tuple[int, int, int]:
    return (64, 8, 8) if domain == "atari" else (64, 20, 38)


class Decoder(nn.Module):
    """Mirror of the encoder (gaze predictor and VQ-VAE): z -> (out_channels, H, W), linear output.

    Orthogonally initialised by its constructor (:func:`weight_init`), as the official Decoder is."""

    def __init__(self, out_channels: int, domain: str = "atari", embedding_dim: int = 64,
                 num_hiddens: int = 128, num_residual_hiddens: int = 32, num_residual_layers: int = 2):
        super().__init__()
        self.conv = nn.Conv2d(embedding_dim, num_hiddens, 3, padding=1)
        self.residual = ResidualStack(num_hiddens, num_residual_hiddens, num_residual_layers)
        pad2 = 1 if domain == "atari" else (1, 0)
        self.up = nn.Sequential(
            nn.ConvTranspose2d(num_hiddens, num_hiddens, 3, stride=1), nn.ReLU(),
            nn.ConvTranspose2d(num_hiddens, num_hiddens // 2, 4, stride=2, padding=1, output_padding=pad2),
            nn.ReLU(),
            nn.ConvTranspose2d(num_hiddens // 2, num_hiddens // 4, 4, stride=2, padding=1), nn.ReLU(),
            nn.ConvTranspose2d(num_hiddens // 4, out_channels, 4, stride=2, padding=1),
        )
        self.apply(weight_init)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.up(self.residual(self.conv(z)))


class PolicyHead(nn.Module):
    """``pre_actor`` Linear(flat z -> 256, no activation) and ``actor`` Linear-ReLU-Linear (notes 3.3)."""

    def __init__(self, in_features: int, num_outputs: int, z_dim: int = 256):
        super().__init__()
        self.pre_actor = nn.Sequential(nn.Flatten(), nn.Linear(in_features, z_dim))
        self.actor = nn.Sequential(nn.Linear(z_dim, z_dim), nn.ReLU(), nn.Linear(z_dim, num_outputs))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.actor(self.pre_actor(z))

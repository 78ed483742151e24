"""A plain MLP: the action decoder p(a | z) and the heads of the IDMs (paper Table 2)."""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn


class MLP(nn.Sequential):
    """Linear layers of ``hidden_sizes`` with GELU between them, then a linear output."""

    def __init__(self, in_features: int, hidden_sizes: Sequence[int], out_features: int) -> None:
        layers: list[nn.Module] = []
        width = in_features
        for hidden in hidden_sizes:
            layers += [nn.Linear(width, hidden), nn.GELU()]
            width = hidden
        layers.append(nn.Linear(width, out_features))
        super().__init__(*layers)


class ActionDecoder(nn.Module):
    """p(a | z): the latent standardised per dimension (mean and std of the labelled training
    latents, fixed buffers), then an :class:`MLP`.

    The LAM's codes can sit close together, far from the origin (the codebook starts at, and
    follows, the IDM's outputs); standardising makes their differences visible to an MLP
    trained at the paper's small learning rate (README, deviations).
    """

    def __init__(self, latent_dim: int, hidden_sizes: Sequence[int], n_actions: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(latent_dim))
        self.register_buffer("std", torch.ones(latent_dim))
        self.mlp = MLP(latent_dim, hidden_sizes, n_actions)

    @torch.no_grad()
    def fit_standardisation(self, latents: torch.Tensor) -> None:
        """Set the buffers from (N, D) training latents; a constant dimension keeps std 1."""
        self.mean.copy_(latents.mean(dim=0))
        std = latents.std(dim=0, unbiased=False) if len(latents) > 1 else torch.zeros_like(self.std)
        self.std.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        return self.mlp((latents - self.mean) / self.std)  # (B, n_actions) logits

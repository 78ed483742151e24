"""The observation MLP of BC, VPT-BC and the Latent Action Policy (paper section 4, Table 5).

MLP [128, 128] on the one-hot observation (its first layer a :class:`GridEmbedding`, the
sparse form of ``nn.Linear``), GELU and dropout between layers. Outputs action logits (BC,
VPT-BC) or a latent action (LA policy, regressed with MSE as in LAPO).
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from dtla.models.mlp import Dropout, LatentStandardiser
from dtla.models.observation import GridEmbedding, SparseObservations


class ObservationMLP(nn.Module):
    """``latent=True``: the output is a latent action, predicted standardised
    (:class:`LatentStandardiser`, fit on the training latents) and returned in the LAM's space."""

    def __init__(self, hidden_sizes: Sequence[int], out_features: int, dropout: float = 0.0,
                 latent: bool = False) -> None:
        super().__init__()
        self.latents = LatentStandardiser(out_features) if latent else None
        self.embed = GridEmbedding(hidden_sizes[0])
        layers: list[nn.Module] = [nn.GELU(), Dropout(dropout)]
        for width, hidden in zip(hidden_sizes[:-1], hidden_sizes[1:]):
            layers += [nn.Linear(width, hidden), nn.GELU(), Dropout(dropout)]
        layers.append(nn.Linear(hidden_sizes[-1], out_features))
        self.head = nn.Sequential(*layers)

    def forward(self, observations: SparseObservations) -> torch.Tensor:
        return self.standardised(observations) if self.latents is None else \
            self.latents.restore(self.standardised(observations))  # (N, out_features)

    def standardised(self, observations: SparseObservations) -> torch.Tensor:
        """Logits, or the standardised latent."""
        return self.head(self.embed(observations))

"""The inverse dynamics network f(o_t, o_t+1) shared by the LAM's IDM and the VPT IDM.

Paper section 3 and A.1: the Table 2 encoder on a transition, then an embedding layer
(``embedding_dim``, 256) and an MLP (``hidden_sizes``, [128, 128]) to the output: the
latent action (LAM, ``code_dim`` 64) or the action logits (VPT IDM, 6). Sharing one class
keeps the Table 1 baseline's network identical to the LAM's.

Two choices beyond the paper's text (README, deviations):
- ``idm_input="difference"``: the encoder sees o_t+1 - o_t of the one-hot planes, as the
  authors' code does; ``"pair"`` stacks [o_t, o_t+1] as LAPO does.
- ``invariant=True``: the difference is shifted so that the changed cells sit at the
  middle of the grid (:func:`centre_change`), the encoder's 3x3 bottleneck is averaged over
  the grid, and over the four 90-degree turns of the room (cells and heading turned
  together), so the output
  depends on how the agent moved *relative to itself*, not on where it is or which way it
  faces. Without it, the LAM's codes name the new position or heading (reference notes),
  and codes missing from a few labelled trajectories become decoding errors.
"""

from __future__ import annotations

from typing import Literal, Sequence

import torch
from torch import nn

from dtla.models.encoder import Encoder, output_size
from dtla.models.mlp import MLP
from dtla.models.observation import N_PLANES, centre_change, one_hot_planes, rotate_clockwise

GRID = 9


class TransitionEncoder(nn.Module):
    def __init__(
        self,
        channels: Sequence[int],
        kernel_sizes: Sequence[int],
        embedding_dim: int,
        hidden_sizes: Sequence[int],
        out_features: int,
        idm_input: Literal["difference", "pair"] = "difference",
        invariant: bool = True,
    ) -> None:
        super().__init__()
        self.idm_input, self.invariant = idm_input, invariant
        in_planes = N_PLANES if idm_input == "difference" else 2 * N_PLANES
        self.encoder = Encoder(in_planes, channels, kernel_sizes)
        side = output_size(GRID, kernel_sizes)
        features = channels[-1] if invariant else channels[-1] * side * side
        self.embed = nn.Sequential(nn.Linear(features, embedding_dim), nn.GELU())
        self.head = MLP(embedding_dim, hidden_sizes, out_features)

    def _planes(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        before, after = one_hot_planes(obs), one_hot_planes(next_obs)  # (B, 23, 9, 9) each
        if self.idm_input == "difference":
            change = after - before  # (B, 23, 9, 9), entries in {-1, 0, 1}
            return centre_change(change) if self.invariant else change
        return torch.cat([before, after], dim=1)  # (B, 46, 9, 9)

    def forward(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """(B, 9, 9, 3) integer observations o_t and o_t+1 -> (B, out_features)."""
        if self.invariant:
            turns = [self._planes(rotate_clockwise(obs, k), rotate_clockwise(next_obs, k)) for k in range(4)]
            bottleneck = self.encoder(torch.cat(turns))[-1]  # (4B, C, 3, 3)
            pooled = bottleneck.mean(dim=(2, 3)).view(4, obs.shape[0], -1).mean(dim=0)  # (B, C)
        else:
            pooled = self.encoder(self._planes(obs, next_obs))[-1].flatten(1)  # (B, C * 3 * 3)
        return self.head(self.embed(pooled))

"""The inverse dynamics network f(o_t, o_t+1) shared by the LAM's IDM and the VPT IDM.

Paper section 3 and A.1: the Table 2 encoder on a transition, then an embedding layer
(``embedding_dim``, 256) and an MLP (``hidden_sizes``, [128, 128]) to the output: the
latent action (LAM, ``code_dim`` 64) or the action logits (VPT IDM, 6). Sharing one class
keeps the Table 1 baseline's network identical to the LAM's.

Two choices beyond the paper's text (docs/deviations.md):
- ``idm_input="difference"``: the encoder sees o_t+1 - o_t of the one-hot planes, as the
  authors' code does; ``"pair"`` stacks [o_t, o_t+1] as LAPO does.
- ``invariant=True``: the transition is turned into the agent's frame (the room rotated so
  that the agent faces east in o_t, :func:`to_agent_frame`), the difference is shifted so
  that the changed cells sit at the middle of the grid (:func:`centre_change`), and the
  encoder's 3x3 bottleneck is averaged over the grid instead of flattened, so the output
  depends on how the agent moved *relative to itself*, not on where it is or which way it
  faces. Without it, the LAM's codes name the new position or heading (the no-prior LAMs: docs/deviations.md),
  and codes missing from a few labelled trajectories become decoding errors.
"""

from __future__ import annotations

from typing import Literal, Sequence

import torch
from torch import nn

from dtla.models.encoder import Encoder, output_size
from dtla.models.mlp import MLP
from dtla.models.observation import N_PLANES, centre_change, one_hot_planes, to_agent_frame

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
        if self.invariant and self.idm_input == "difference" and not self.training:
            return self._forward_distinct(obs, next_obs)
        return self._forward(obs, next_obs)

    def _forward_distinct(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """The same outputs, computed once per distinct centred change (exact in eval mode:
        two transitions whose changes are translates of each other get the same output)."""
        keys = self._planes(*to_agent_frame(obs, next_obs)).flatten(1).to(torch.int8)  # (B, 23 * 81)
        _, inverse = torch.unique(keys, dim=0, return_inverse=True)  # (B,)
        n_distinct = int(inverse.max()) + 1 if len(inverse) else 0
        first = torch.full((n_distinct,), len(inverse), dtype=torch.long, device=obs.device)
        first = first.scatter_reduce(0, inverse, torch.arange(len(inverse), device=obs.device), "amin")
        return self._forward(obs[first], next_obs[first])[inverse]

    def _forward(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        if self.invariant:
            planes = self._planes(*to_agent_frame(obs, next_obs))  # (B, 23 or 46, 9, 9)
            pooled = self.encoder(planes)[-1].mean(dim=(2, 3))  # (B, C)
        else:
            pooled = self.encoder(self._planes(obs, next_obs))[-1].flatten(1)  # (B, C * 3 * 3)
        return self.head(self.embed(pooled))

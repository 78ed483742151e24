"""Prompt-DTLA's causal transformer over K stitched trajectories (paper section 3, Algorithm 1-2).

One token per step: the embedded observation o_t plus the embedded *previous* latent action
z_{t-1} (a learned start vector at t = 0), plus a timestep embedding that restarts with each
trajectory (Prompt-DT) and an embedding of the trajectory's index in the sequence. The output
at each observation token predicts z_t. A GPT-2 style pre-LayerNorm block (nanoGPT), causal
self-attention through ``scaled_dot_product_attention``.

References: Xu et al. 2022 (Prompt-DT), Chen et al. 2021 (Decision Transformer), Karpathy's
nanoGPT (block layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from dtla.models.mlp import Dropout, LatentStandardiser
from dtla.models.observation import GridEmbedding, SparseObservations


@dataclass(frozen=True)
class TransformerConfig:
    latent_dim: int = 64
    embedding_dim: int = 128
    n_layers: int = 1
    n_heads: int = 4
    feedforward_dim: int = 128
    dropout: float = 0.1
    max_timestep: int = 31  # episode length + 1 observations
    max_trajectories: int = 2  # K


class CausalSelfAttention(nn.Module):
    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        self.n_heads = config.n_heads
        self.qkv = nn.Linear(config.embedding_dim, 3 * config.embedding_dim)
        self.out = nn.Linear(config.embedding_dim, config.embedding_dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        b, t, c = x.shape
        q, k, v = self.qkv(x).split(c, dim=2)  # (B, T, C) each
        q, k, v = (z.view(b, t, self.n_heads, c // self.n_heads).transpose(1, 2) for z in (q, k, v))  # (B, H, T, C/H)
        # No dropout on the attention weights: on a CPU it costs more than the rest of the
        # attention; dropout 0.1 (Table 2) acts on the embeddings and both residual branches.
        if mask is None:
            y = F.scaled_dot_product_attention(q, k, v, is_causal=True)
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.out(y.transpose(1, 2).reshape(b, t, c))  # (B, T, C)


class Block(nn.Module):
    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(config.embedding_dim)
        self.attention = CausalSelfAttention(config)
        self.ln_2 = nn.LayerNorm(config.embedding_dim)
        self.feedforward = nn.Sequential(
            nn.Linear(config.embedding_dim, config.feedforward_dim), nn.GELU(),
            nn.Linear(config.feedforward_dim, config.embedding_dim), Dropout(config.dropout),
        )
        self.dropout = Dropout(config.dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        x = x + self.dropout(self.attention(self.ln_1(x), mask))
        return x + self.feedforward(self.ln_2(x))


class PromptTransformer(nn.Module):
    """(observation, previous latent) tokens of stitched trajectories -> a latent per token
    (in the LAM's latent space; :attr:`latents` standardises it inside)."""

    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        self.config = config
        d = config.embedding_dim
        self.observation = GridEmbedding(d)
        self.previous_latent = nn.Linear(config.latent_dim, d)
        self.start = nn.Parameter(torch.zeros(d))
        self.timestep = nn.Embedding(config.max_timestep, d)
        self.trajectory = nn.Embedding(config.max_trajectories, d)
        self.dropout = Dropout(config.dropout)
        self.blocks = nn.ModuleList(Block(config) for _ in range(config.n_layers))
        self.ln_f = nn.LayerNorm(d)
        self.head = nn.Linear(d, config.latent_dim)
        # Latents enter and leave standardised (fit on the training latents before training).
        self.latents = LatentStandardiser(config.latent_dim)

    def forward(
        self,
        observations: SparseObservations,  # B * T observations, row-major over (B, T)
        previous_latents: torch.Tensor,  # (B, T, latent_dim); ignored where is_start
        is_start: torch.Tensor,  # (B, T) bool: the first token of a trajectory
        timesteps: torch.Tensor,  # (B, T) int64, restarting per trajectory
        trajectory: torch.Tensor,  # (B, T) int64, index of the token's trajectory
        sequence_ids: torch.Tensor | None = None,  # (B, T): packed rows; tokens attend within their sequence
    ) -> torch.Tensor:
        b, t = is_start.shape
        obs = self.observation(observations).view(b, t, -1)  # (B, T, C)
        start = is_start.unsqueeze(-1)
        latent = torch.where(start, self.start, self.previous_latent(self.latents.standardise(previous_latents)))
        x = self.dropout(obs + latent + self.timestep(timesteps) + self.trajectory(trajectory))
        mask = None
        if sequence_ids is not None:  # causal within each packed sequence
            causal = torch.ones(t, t, dtype=torch.bool, device=x.device).tril()
            mask = ((sequence_ids[:, :, None] == sequence_ids[:, None, :]) & causal)[:, None]  # (B, 1, T, T)
        for block in self.blocks:
            x = block(x, mask)
        return self.latents.restore(self.head(self.ln_f(x)))  # (B, T, latent_dim)

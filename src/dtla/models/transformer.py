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
from torch.profiler import record_function

from dtla.models.mlp import Dropout, LatentStandardiser
from dtla.models.observation import GridEmbedding, SparseObservations


N_COLOUR_IDS = 8  # minigrid's six colours, grey and pink (dtla.envs.colours)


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
    # A 4-way head on each token: which door of its room is the target (an auxiliary training
    # target of the turned recipe, read from the observation's ball; unused when acting).
    door_head: bool = False
    # An 8-way head (the colour ids, pink included: dtla.envs.colours) on each token: the prompt's
    # target colour, read at the prompt's last token (an auxiliary target of the reading recipe).
    colour_head: bool = False


class CausalSelfAttention(nn.Module):
    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        self.n_heads = config.n_heads
        self.qkv = nn.Linear(config.embedding_dim, 3 * config.embedding_dim)
        self.out = nn.Linear(config.embedding_dim, config.embedding_dim)

    def heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Queries, keys and values of ``x`` (B, T, C), each (B, H, T, C/H)."""
        b, t, c = x.shape
        # fp32 (one cast under a bf16 autocast): the CPU's attention kernel is 5x slower in bf16.
        q, k, v = self.qkv(x).float().split(c, dim=2)  # (B, T, C) each
        return tuple(z.view(b, t, self.n_heads, c // self.n_heads).transpose(1, 2) for z in (q, k, v))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None,
                keep: list[tuple[torch.Tensor, torch.Tensor]] | None = None) -> torch.Tensor:
        """``keep``: a list the keys and values are appended to (to prefill a :class:`KVCache`)."""
        b, t, c = x.shape
        q, k, v = self.heads(x)
        if keep is not None:
            keep.append((k, v))
        # No dropout on the attention weights: on a CPU it costs more than the rest of the
        # attention; dropout 0.1 (Table 2) acts on the embeddings and both residual branches.
        with torch.autocast(x.device.type, enabled=False):  # q, k, v are fp32 (heads)
            if mask is None:
                y = F.scaled_dot_product_attention(q, k, v, is_causal=True)
            else:
                y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.out(y.transpose(1, 2).reshape(b, t, c))  # (B, T, C)

    def extend(self, x: torch.Tensor, keys: torch.Tensor, values: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """One new token per row (x: (B, 1, C)) at position ``lengths`` of the cached ``keys`` and
        ``values`` (B, H, capacity, C/H), which it writes there; it attends to positions <= lengths."""
        b, _, c = x.shape
        q, k, v = self.heads(x)
        rows = torch.arange(b, device=x.device)
        keys[rows, :, lengths] = k[:, :, 0]
        values[rows, :, lengths] = v[:, :, 0]
        visible = torch.arange(keys.shape[2], device=x.device)[None] <= lengths[:, None]  # (B, capacity)
        y = F.scaled_dot_product_attention(q, keys, values, attn_mask=visible[:, None, None])
        return self.out(y.transpose(1, 2).reshape(b, 1, c))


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

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None,
                keep: list[tuple[torch.Tensor, torch.Tensor]] | None = None) -> torch.Tensor:
        # The labels name the parts in a profile (scripts/benchmark.py); they cost nothing otherwise.
        with record_function("attention"):
            x = x + self.dropout(self.attention(self.ln_1(x), mask, keep))
        with record_function("feedforward"):
            return x + self.feedforward(self.ln_2(x))

    def extend(self, x: torch.Tensor, keys: torch.Tensor, values: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        x = x + self.dropout(self.attention.extend(self.ln_1(x), keys, values, lengths))
        return x + self.feedforward(self.ln_2(x))


@dataclass
class KVCache:
    """Each block's keys and values of the tokens seen so far, for token-by-token inference:
    a rollout step then costs one token per episode instead of its whole sequence again."""

    keys: list[torch.Tensor]  # per block, (B, H, capacity, C/H)
    values: list[torch.Tensor]
    lengths: torch.Tensor  # (B,) int64: tokens cached per row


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
        self.door = nn.Linear(d, 4) if config.door_head else None
        self.colour = nn.Linear(d, N_COLOUR_IDS) if config.colour_head else None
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
        standardised: bool = False,  # predict the latents standardised (the training loss's space)
        doors: bool = False,  # also the door head's (B, T, 4) logits (``config.door_head``)
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        x = self._run(observations, previous_latents, is_start, timesteps, trajectory, sequence_ids)
        with record_function("head and loss"):
            h = self.ln_f(x)
            latents = self.head(h) if standardised else self.latents.restore(self.head(h))
            if not doors:
                return latents
            if self.door is None:
                raise ValueError("doors=True needs a model built with door_head")
            return latents, self.door(h)

    def features(self, observations: SparseObservations, previous_latents: torch.Tensor, is_start: torch.Tensor,
                 timesteps: torch.Tensor, trajectory: torch.Tensor, sequence_ids: torch.Tensor | None = None
                 ) -> torch.Tensor:
        """(B, T, C) the final normalised features the heads read (inputs as :meth:`forward`'s):
        ``head`` maps them to standardised latents, ``door`` and ``colour`` to their logits."""
        x = self._run(observations, previous_latents, is_start, timesteps, trajectory, sequence_ids)
        return self.ln_f(x)

    @record_function("embedding")
    def _embed(self, observations, previous_latents, is_start, timesteps, trajectory) -> torch.Tensor:
        b, t = is_start.shape
        obs = self.observation(observations).view(b, t, -1)  # (B, T, C)
        start = is_start.unsqueeze(-1)
        latent = torch.where(start, self.start, self.previous_latent(self.latents.standardise(previous_latents)))
        # Timestep and trajectory embeddings added once, as a (K x max_timestep) table: one lookup.
        positions = (self.trajectory.weight[:, None] + self.timestep.weight[None]).flatten(0, 1)  # (K * T_max, C)
        position = F.embedding(trajectory * self.config.max_timestep + timesteps, positions)
        return self.dropout(obs + latent + position)

    def _run(self, observations, previous_latents, is_start, timesteps, trajectory, sequence_ids=None,
             keep: list | None = None) -> torch.Tensor:
        x = self._embed(observations, previous_latents, is_start, timesteps, trajectory)
        t = x.shape[1]
        mask = None
        if sequence_ids is not None:  # causal within each packed sequence
            causal = torch.ones(t, t, dtype=torch.bool, device=x.device).tril()
            mask = ((sequence_ids[:, :, None] == sequence_ids[:, None, :]) & causal)[:, None]  # (B, 1, T, T)
        for block in self.blocks:
            x = block(x, mask, keep)
        return x

    def _predict(self, x: torch.Tensor) -> torch.Tensor:
        return self.latents.restore(self.head(self.ln_f(x)))  # (B, T, latent_dim)

    def empty_cache(self, batch_size: int, capacity: int) -> KVCache:
        c, h = self.config.embedding_dim, self.config.n_heads
        device = self.start.device

        def zeros() -> torch.Tensor:
            return torch.zeros(batch_size, h, capacity, c // h, device=device)

        return KVCache([zeros() for _ in self.blocks], [zeros() for _ in self.blocks],
                       torch.zeros(batch_size, dtype=torch.long, device=device))

    def prefill(self, cache: KVCache, rows: torch.Tensor, lengths: torch.Tensor, observations: SparseObservations,
                previous_latents: torch.Tensor, is_start: torch.Tensor, timesteps: torch.Tensor,
                trajectory: torch.Tensor) -> None:
        """Cache the tokens of right-padded sequences (one per row of the inputs, of ``lengths``
        tokens) as rows ``rows`` of ``cache`` (positions past a row's length are overwritten later)."""
        keep: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._run(observations, previous_latents, is_start, timesteps, trajectory, keep=keep)
        t = is_start.shape[1]
        for (k, v), keys, values in zip(keep, cache.keys, cache.values):
            keys[rows, :, :t] = k
            values[rows, :, :t] = v
        cache.lengths[rows] = lengths

    def step(self, cache: KVCache, observations: SparseObservations, previous_latents: torch.Tensor,
             is_start: torch.Tensor, timesteps: torch.Tensor, trajectory: torch.Tensor) -> torch.Tensor:
        """One new token per row (inputs as :meth:`forward`'s with T = 1) appended to ``cache``;
        its predicted latent (B, latent_dim), equal to what :meth:`forward` predicts for the last
        token of the whole sequence."""
        x = self._embed(observations, previous_latents, is_start, timesteps, trajectory)  # (B, 1, C)
        for block, keys, values in zip(self.blocks, cache.keys, cache.values):
            x = block.extend(x, keys, values, cache.lengths)
        cache.lengths += 1
        return self._predict(x)[:, 0]

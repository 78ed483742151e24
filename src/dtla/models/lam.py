"""The latent action model (paper section 3, Algorithm 1 lines 2-8; LAPO).

- IDM f(z_t | o_t, o_t+1), context length 1: a :class:`TransitionEncoder` to a latent h_t
  of ``code_dim``, quantised by an EMA vector quantiser to z_t.
- FDM g(o_t+1 | o_t, z_t): a U-net (the Table 2 encoder and its ConvTranspose mirror, with
  skips) on o_t; z_t enters at the bottleneck, where it is concatenated with the flattened
  bottleneck map and mixed by an ``embedding_dim`` layer (LAPO injects it there too).
  It predicts each cell's tile, colour and state as logits: the observation is categorical,
  so the reconstruction loss is the cross-entropy of each channel (docs/deviations.md: the
  paper writes a squared error, for images).
The FDM is the training signal only; later stages use the IDM and the quantiser.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from dtla.config import LAMConfig
from dtla.models.encoder import Encoder, UNetDecoder, output_size
from dtla.models.inverse_dynamics import GRID, TransitionEncoder
from dtla.models.observation import CHANNEL_CLASSES, N_PLANES, one_hot_planes
from dtla.models.quantiser import EMAVectorQuantiser, Quantised


@dataclass
class LAMOutput:
    logits: torch.Tensor  # (B, 23, 9, 9) predicted o_t+1, one logit group per channel
    latents: torch.Tensor  # (B, D) h_t before quantisation
    quantised: Quantised


class ForwardDynamics(nn.Module):
    """g(o_t+1 | o_t, z_t): U-net with the latent injected at the bottleneck."""

    def __init__(self, config: LAMConfig) -> None:
        super().__init__()
        enc = config.encoder
        self.encoder = Encoder(N_PLANES, enc.channels, enc.kernel_sizes)
        side = output_size(GRID, enc.kernel_sizes)
        self.bottleneck_shape = (enc.channels[-1], side, side)
        flat = enc.channels[-1] * side * side
        self.inject = nn.Sequential(
            nn.Linear(flat + config.code_dim, config.embedding_dim),
            nn.GELU(),
            nn.Linear(config.embedding_dim, flat),
        )
        self.decoder = UNetDecoder(enc.channels, enc.kernel_sizes, N_PLANES)

    def forward(self, obs: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """(B, 9, 9, 3) o_t and (B, D) z_t -> (B, 23, 9, 9) logits of o_t+1."""
        skips = self.encoder(one_hot_planes(obs))
        deepest = skips[-1]  # (B, C, 3, 3)
        mixed = self.inject(torch.cat([deepest.flatten(1), latent], dim=1))  # (B, C * 9)
        bottleneck = deepest + mixed.view(-1, *self.bottleneck_shape)
        return self.decoder(bottleneck, skips)


class LatentActionModel(nn.Module):
    def __init__(self, config: LAMConfig) -> None:
        super().__init__()
        self.config = config
        enc = config.encoder
        self.idm = TransitionEncoder(
            enc.channels, enc.kernel_sizes, config.embedding_dim, config.hidden_sizes,
            config.code_dim, config.idm_input, config.invariant_idm,
        )
        self.quantiser = EMAVectorQuantiser(config.num_codes, config.code_dim, config.ema_decay, config.beta)
        self.fdm = ForwardDynamics(config)

    def forward(self, obs: torch.Tensor, next_obs: torch.Tensor) -> LAMOutput:
        latents = self.idm(obs, next_obs)  # (B, D)
        quantised = self.quantiser(latents)
        return LAMOutput(self.fdm(obs, quantised.codes), latents, quantised)

    @torch.no_grad()
    def encode(self, obs: torch.Tensor, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Label transitions: (continuous latent h, quantised z, code index), no training side effects."""
        was_training = self.training
        self.eval()
        latents = self.idm(obs, next_obs)
        indices = self.quantiser.nearest(latents)
        self.train(was_training)
        return latents, self.quantiser.codebook[indices], indices


def reconstruction_loss(logits: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
    """Summed per-channel cross-entropy of o_t+1, averaged over cells and the batch."""
    loss = logits.new_zeros(())
    start = 0
    for c, n in enumerate(CHANNEL_CLASSES):
        loss = loss + F.cross_entropy(logits[:, start : start + n], next_obs[..., c].long())
        start += n
    return loss

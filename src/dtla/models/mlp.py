"""A plain MLP: the action decoder p(a | z) and the heads of the IDMs (paper Table 2)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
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
    trained at the paper's small learning rate (docs/deviations.md).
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


class Dropout(nn.Module):
    """``nn.Dropout`` with a cheaper mask: one 16-bit draw per element from NumPy's PCG64 on a
    CPU (a quarter of the time of torch's generator, whose draws made a tenth of a transformer
    update), torch's generator elsewhere. The drop probability is ``p`` rounded to a multiple
    of 1/65536. The NumPy generator is seeded from torch's at the first training call, so
    ``torch.manual_seed`` still fixes every mask."""

    def __init__(self, p: float = 0.0) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout p = {p}; allowed: 0 <= p < 1")
        self.threshold = round(p * 65536) - 32768  # keep where the int16 draw >= this
        self.scale = 1.0 / (1.0 - (self.threshold + 32768) / 65536)
        self._generator: np.random.Generator | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.threshold == -32768:
            return x
        if x.device.type == "cpu":
            if self._generator is None:
                self._generator = np.random.default_rng(int(torch.randint(2**62, (1,))))
            bits = torch.from_numpy(self._generator.integers(-32768, 32768, size=x.shape, dtype=np.int16))
        else:
            bits = torch.randint(-32768, 32768, x.shape, dtype=torch.int16, device=x.device)
        return x * ((bits >= self.threshold) * self.scale)


class LatentStandardiser(nn.Module):
    """Per-dimension mean and std of the training latents, as fixed buffers.

    The LAM's codes sit close together far from the origin (its codebook follows the IDM's
    outputs): here the three codes the expert data uses differ by ~0.01 per dimension, so an
    MSE on raw latents is ~1e-5 whatever the model predicts and teaches it nothing. Models
    that regress latents (the LA policy, Prompt-DTLA) see and predict them standardised.
    """

    # At most this many distinct training latents are kept as codes to snap to (quantised
    # latents: the LAM's codes in use; continuous latents have one per transition: none kept).
    MAX_CODES = 256

    def __init__(self, latent_dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(latent_dim))
        self.register_buffer("std", torch.ones(latent_dim))
        self.register_buffer("codes", torch.zeros(0, latent_dim))

    @torch.no_grad()
    def fit(self, latents: torch.Tensor) -> None:
        """Set the buffers from (N, D) latents; a constant dimension keeps std 1."""
        self.mean.copy_(latents.mean(dim=0))
        std = latents.std(dim=0, unbiased=False) if len(latents) > 1 else torch.zeros_like(self.std)
        self.std.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))
        codes = torch.unique(latents, dim=0)
        self.codes = codes if len(codes) <= self.MAX_CODES else torch.zeros(0, latents.shape[1])

    def snap(self, latents: torch.Tensor) -> torch.Tensor:
        """Each (..., D) predicted latent replaced by the nearest training code (standardised
        distance), as the LAM's quantiser would: a prediction between codes is not a latent
        action, and the decoder (and the transformer's own input) only ever saw codes. A
        dimension with a tiny spread blows a tiny error up once standardised. Without codes
        (continuous latents), the latents are returned as they are."""
        if len(self.codes) == 0:
            return latents
        distances = torch.cdist(self.standardise(latents).reshape(-1, latents.shape[-1]), self.standardise(self.codes))
        return self.codes[distances.argmin(dim=1)].reshape(latents.shape)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        # The number of codes is the checkpoint's: size the buffer to it before loading.
        codes = state_dict.get(prefix + "codes")
        if codes is not None:
            self.codes = torch.empty_like(codes)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def standardise(self, latents: torch.Tensor) -> torch.Tensor:
        return (latents - self.mean) / self.std

    def restore(self, standardised: torch.Tensor) -> torch.Tensor:
        return standardised * self.std + self.mean

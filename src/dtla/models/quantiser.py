"""Vector quantiser with an EMA codebook and straight-through gradients.

van den Oord et al. 2017 (appendix: EMA updates), as in LAPO and paper Table 2
(60 codes of dim 64, EMA decay 0.999, beta 0.05). The codebook is not trained by gradient:
each training step moves running sums towards the latents assigned to each code,

    count_k <- d count_k + (1 - d) n_k          n_k: latents of the batch nearest code k
    sum_k   <- d sum_k   + (1 - d) s_k          s_k: their sum
    code_k   = sum_k / count_k

starting from count_k = 1 and sum_k = the initial code, so a code that is never chosen
stays where it is. The encoder is pulled to its code by the commitment loss
beta * ||h - sg(q)||^2, and q is passed on as h + sg(q - h) (straight-through).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class Quantised:
    codes: torch.Tensor  # (B, D) quantised latents, straight-through gradient to the input
    indices: torch.Tensor  # (B,) chosen code ids
    commitment_loss: torch.Tensor  # () beta * mean squared distance to the chosen code
    perplexity: torch.Tensor  # () exp(entropy) of this batch's code usage


class EMAVectorQuantiser(nn.Module):
    def __init__(self, num_codes: int, code_dim: int, decay: float, beta: float) -> None:
        super().__init__()
        self.decay, self.beta = decay, beta
        self.register_buffer("codebook", torch.randn(num_codes, code_dim))  # (K, D)
        self.register_buffer("ema_count", torch.ones(num_codes))  # (K,)
        self.register_buffer("ema_sum", self.codebook.clone())  # (K, D)

    @torch.no_grad()
    def initialise_from(self, latents: torch.Tensor, generator: torch.Generator | None = None) -> None:
        """Data-dependent start (as SoundStream / EnCodec start from k-means of the first batch):
        farthest-point sampling of the given latents. The first code is a random latent, each
        next one the latent farthest from the codes so far, so every distinct kind of latent
        gets its own code before any kind gets two; once all are covered, the rest repeat
        latents (ties go to the lower index, so the repeats stay unused)."""
        k = self.codebook.shape[0]
        chosen = [int(torch.randint(len(latents), (1,), generator=generator))]
        distance = (latents - latents[chosen[0]]).pow(2).sum(dim=1)  # (N,) to the nearest chosen
        for _ in range(k - 1):
            chosen.append(int(distance.argmax()))
            distance = torch.minimum(distance, (latents - latents[chosen[-1]]).pow(2).sum(dim=1))
        self.codebook.copy_(latents[chosen])
        self.ema_sum.copy_(self.codebook)
        self.ema_count.fill_(1.0)

    def nearest(self, latents: torch.Tensor) -> torch.Tensor:
        """(B, D) -> (B,) index of the nearest code (squared Euclidean distance)."""
        distances = torch.cdist(latents, self.codebook)  # (B, K)
        return distances.argmin(dim=1)

    def forward(self, latents: torch.Tensor) -> Quantised:
        indices = self.nearest(latents.detach())  # (B,)
        if self.training:
            self._ema_update(latents.detach(), indices)
        chosen = self.codebook[indices]  # (B, D)
        commitment = self.beta * (latents - chosen).pow(2).sum(dim=1).mean()
        usage = torch.bincount(indices, minlength=self.codebook.shape[0]).float() / len(indices)
        perplexity = torch.exp(-(usage * torch.log(usage.clamp_min(1e-10))).sum())
        return Quantised(
            codes=latents + (chosen - latents).detach(),
            indices=indices,
            commitment_loss=commitment,
            perplexity=perplexity,
        )

    @torch.no_grad()
    def _ema_update(self, latents: torch.Tensor, indices: torch.Tensor) -> None:
        assignment = torch.nn.functional.one_hot(indices, self.codebook.shape[0]).type_as(latents)  # (B, K)
        d = self.decay
        self.ema_count.mul_(d).add_(assignment.sum(dim=0), alpha=1 - d)
        self.ema_sum.mul_(d).add_(assignment.T @ latents, alpha=1 - d)
        self.codebook.copy_(self.ema_sum / self.ema_count.clamp_min(1e-12).unsqueeze(1))

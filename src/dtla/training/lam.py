"""Training the latent action model (paper Algorithm 1, lines 2-8).

Every step samples ``batch_size`` transitions (o_t, o_t+1) uniformly from the unlabelled
dataset (an :class:`ObservationTrajectories`, which holds no actions), and minimises the
FDM's reconstruction loss plus ``commitment_weight`` times the quantiser's commitment loss
(beta is inside it). Adam with a linear warm-up to ``learning_rate``, then constant
(Table 2); gradients clipped at ``max_grad_norm`` (LAPO). The codebook starts from the
latents of the first batch (data-dependent start, so no code begins far from the data).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import torch

from dtla.config import LAMConfig
from dtla.data.trajectories import ObservationTrajectories
from dtla.models.lam import LatentActionModel, reconstruction_loss
from dtla.training.optimisers import adam, step as optimiser_step


@dataclass
class TransitionTensors:
    """All transitions of a dataset as index pairs into one observation tensor."""

    observations: torch.Tensor  # (N_obs, 9, 9, 3) uint8
    starts: torch.Tensor  # (N,) row of o_t; o_t+1 is the next row

    @staticmethod
    def from_observations(data: ObservationTrajectories) -> TransitionTensors:
        starts, _ = data.transition_indices()
        return TransitionTensors(torch.from_numpy(data.observations), torch.from_numpy(starts))

    def __len__(self) -> int:
        return len(self.starts)

    def pair(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        starts = self.starts[rows]
        return self.observations[starts], self.observations[starts + 1]  # (B, 9, 9, 3) each


@dataclass
class LAMHistory:
    """Training curves, one row per ``log_every`` steps (means over those steps)."""

    rows: list[dict[str, float]] = field(default_factory=list)


def learning_rate_at(step: int, config: LAMConfig) -> float:
    """Linear warm-up over ``warmup_steps`` to ``learning_rate``, then constant (Table 2)."""
    if config.warmup_steps == 0:
        return config.learning_rate
    return config.learning_rate * min(1.0, (step + 1) / config.warmup_steps)


def train_lam(
    data: ObservationTrajectories,
    config: LAMConfig,
    seed: int,
    on_log: Callable[[dict[str, float]], None] | None = None,
    device: str = "cpu",
) -> tuple[LatentActionModel, LAMHistory]:
    """Train a LAM from observations only; ``on_log`` receives each logged row."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    transitions = TransitionTensors.from_observations(data)
    model = LatentActionModel(config).to(device)
    optimiser = adam(model.parameters(), config.learning_rate)
    history = LAMHistory()
    sums: dict[str, float] = {}
    used = torch.zeros(config.num_codes, dtype=torch.bool)
    start_time = time.perf_counter()
    model.train()
    for step in range(config.train_steps):
        rows = torch.randint(len(transitions), (config.batch_size,), generator=generator)
        obs, next_obs = (x.to(device) for x in transitions.pair(rows))
        if step == 0:
            with torch.no_grad():
                model.quantiser.initialise_from(model.idm(obs, next_obs), generator)
        for group in optimiser.param_groups:
            group["lr"] = learning_rate_at(step, config)
        out = model(obs, next_obs)
        recon = reconstruction_loss(out.logits, next_obs)
        loss = recon + config.commitment_weight * out.quantised.commitment_loss
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
        optimiser_step(optimiser)

        used[out.quantised.indices.cpu()] = True
        for name, value in (
            ("reconstruction_loss", recon.item()),
            ("commitment_loss", out.quantised.commitment_loss.item()),
            ("perplexity", out.quantised.perplexity.item()),
        ):
            sums[name] = sums.get(name, 0.0) + value
        if (step + 1) % config.log_every == 0 or step + 1 == config.train_steps:
            count = (step % config.log_every) + 1
            row = {name: value / count for name, value in sums.items()}
            row.update(step=step + 1, codes_in_use=int(used.sum()), seconds=time.perf_counter() - start_time)
            history.rows.append(row)
            if on_log is not None:
                on_log(row)
            sums, used = {}, torch.zeros_like(used)
    model.eval()
    return model, history


@torch.no_grad()
def encode_transitions(
    model: LatentActionModel, obs: torch.Tensor, next_obs: torch.Tensor, batch_size: int = 4096
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Label transitions in batches: continuous latents (N, D), quantised latents (N, D), codes (N,)."""
    device = next(model.parameters()).device
    parts = [
        [t.cpu() for t in model.encode(obs[i : i + batch_size].to(device), next_obs[i : i + batch_size].to(device))]
        for i in range(0, len(obs), batch_size)
    ]
    if not parts:
        d = model.config.code_dim
        return torch.zeros(0, d), torch.zeros(0, d), torch.zeros(0, dtype=torch.long)
    latents, codes, indices = (torch.cat(p) for p in zip(*parts))
    return latents, codes, indices

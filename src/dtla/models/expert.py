"""The expert's actor-critic network: an MLP on (agent cell, heading, target door).

The expert is a goal-conditioned oracle (paper section 4): it is told which wall the target
door is on (not its colour), so the same network demonstrates GoToDoorRandom and
GoToDoorNew. Since the room's layout never changes, the agent's cell and heading, read from
the symbolic observation, plus the target door are a complete state.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.distributions import Categorical

GRID_CELLS = 81  # 9 x 9
N_HEADINGS = 4
N_DOORS = 4
AGENT_TILE = 10
# Interior cell next to each door (top, right, bottom, left): where an episode succeeds.
APPROACH_CELLS = ((4, 1), (7, 4), (4, 7), (1, 4))
EMPTY_TILE = 1
# Unit moves of headings east, south, west, north, as flat [x, y] cell-index steps (x * 9 + y).
HEADING_CELL_STEP = (9, 1, -9, -1)
EXPERT_FEATURES = GRID_CELLS + N_HEADINGS + N_DOORS + 3


def expert_features(observations: torch.Tensor, target_doors: torch.Tensor) -> torch.Tensor:
    """(B, 9, 9, 3) uint8 observations and (B,) target doors -> (B, 92) features.

    One-hot agent cell, heading and target door, plus the agent's (dx, dy) offset to the
    target door's approach cell (scaled to [-1, 1]) and whether the cell ahead is blocked:
    goal-conditioning that lets the MLP generalise across cells instead of learning each of
    the 48 x 4 x 4 states apart, and see at once that walking into the ball does nothing.
    """
    batch = observations.shape[0]
    is_agent = observations[..., 0].reshape(batch, GRID_CELLS) == AGENT_TILE  # (B, 81)
    cell = is_agent.float().argmax(dim=1)  # (B,)
    heading = observations[..., 2].reshape(batch, GRID_CELLS).gather(1, cell[:, None]).squeeze(1).long()
    step = torch.tensor(HEADING_CELL_STEP, device=observations.device)[heading]  # (B,)
    tiles = observations[..., 0].reshape(batch, GRID_CELLS)
    blocked = (tiles.gather(1, (cell + step)[:, None]).squeeze(1) != EMPTY_TILE).float()  # (B,)
    goal = torch.tensor(APPROACH_CELLS, device=observations.device)[target_doors.long()]  # (B, 2)
    # Observations are indexed [x, y], so the flat cell index is x * 9 + y.
    offset = (torch.stack([cell // 9, cell % 9], dim=1) - goal).float() / 6.0  # (B, 2)
    return torch.cat(
        [
            offset,
            blocked[:, None],
            nn.functional.one_hot(cell, GRID_CELLS),
            nn.functional.one_hot(heading, N_HEADINGS),
            nn.functional.one_hot(target_doors.long(), N_DOORS),
        ],
        dim=1,
    ).float()


@dataclass(frozen=True)
class ExpertNetConfig:
    hidden_sizes: tuple[int, ...] = (64, 64)
    n_actions: int = 6


def _mlp(sizes: list[int], out: int, out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers += [_orthogonal(nn.Linear(fan_in, fan_out), 2**0.5), nn.Tanh()]
    layers.append(_orthogonal(nn.Linear(sizes[-1], out), out_gain))
    return nn.Sequential(*layers)


def _orthogonal(layer: nn.Linear, gain: float) -> nn.Linear:
    # CleanRL's PPO initialisation: orthogonal weights, zero bias, small policy-head gain.
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class ExpertActorCritic(nn.Module):
    """Separate policy and value MLPs on :func:`expert_features`."""

    def __init__(self, config: ExpertNetConfig) -> None:
        super().__init__()
        self.config = config
        sizes = [EXPERT_FEATURES, *config.hidden_sizes]
        self.actor = _mlp(sizes, config.n_actions, out_gain=0.01)
        self.critic = _mlp(sizes, 1, out_gain=1.0)

    def forward(self, observations: torch.Tensor, target_doors: torch.Tensor) -> tuple[Categorical, torch.Tensor]:
        features = expert_features(observations, target_doors)  # (B, 89)
        return Categorical(logits=self.actor(features)), self.critic(features).squeeze(-1)

    @torch.no_grad()
    def greedy_actions(self, observations: torch.Tensor, target_doors: torch.Tensor) -> torch.Tensor:
        return self.actor(expert_features(observations, target_doors)).argmax(dim=-1)

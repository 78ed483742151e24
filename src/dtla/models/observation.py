"""The symbolic observation as network input: one-hot planes, and the 90-degree rotation.

The (9, 9, 3) uint8 observation is categorical (tile, colour, state: see
``dtla.envs.gotodoor``), so it is embedded as one-hot planes, one group per channel
(README, deviations: the paper does not say how it embeds symbolic observations).

Rotation: turning the room 90 degrees clockwise (as drawn, y pointing down) maps cell
(x, y) to (8 - y, x) and heading h to h + 1 (east -> south): the doors sit at the middle of
the walls, so the room maps onto itself. The invariant IDM uses it to see each transition in
the agent's own frame.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from dtla.envs.gotodoor import AGENT_TILE

# Classes per channel: tiles 0..10 (minigrid ids, agent = 10), colours 0..7 (pink = 7),
# states 0..3 (door state 2 = locked, the agent's heading 0..3).
CHANNEL_CLASSES = (11, 8, 4)
N_PLANES = sum(CHANNEL_CLASSES)  # 23


def one_hot_planes(observations: torch.Tensor) -> torch.Tensor:
    """(B, 9, 9, 3) integer observations [x, y, channel] -> (B, 23, 9, 9) float planes [c, x, y]."""
    planes = [
        F.one_hot(observations[..., c].long(), n).float()  # (B, 9, 9, n)
        for c, n in enumerate(CHANNEL_CLASSES)
    ]
    return torch.cat(planes, dim=-1).permute(0, 3, 1, 2).contiguous()  # (B, 23, 9, 9)


def centre_change(planes: torch.Tensor) -> torch.Tensor:
    """Shift each (C, 9, 9) difference map cyclically so that the centre of its changed cells
    (weighted by |change|) lands on the middle cell (4, 4); an all-zero map stays as it is.

    A transition changes at most the agent's old and new cells, so the shift moves the change
    without wrapping it, and the result no longer depends on where in the room it happened.
    """
    b, _, h, w = planes.shape
    weight = planes.abs().sum(dim=1)  # (B, 9, 9)
    total = weight.sum(dim=(1, 2)).clamp_min(1e-12)  # (B,)
    xs = torch.arange(h, dtype=planes.dtype, device=planes.device)
    ys = torch.arange(w, dtype=planes.dtype, device=planes.device)
    cx = torch.floor((weight.sum(dim=2) * xs).sum(dim=1) / total + 0.5).long()  # (B,)
    cy = torch.floor((weight.sum(dim=1) * ys).sum(dim=1) / total + 0.5).long()
    cx = torch.where(weight.sum(dim=(1, 2)) > 0, cx, torch.full_like(cx, h // 2))
    cy = torch.where(weight.sum(dim=(1, 2)) > 0, cy, torch.full_like(cy, w // 2))
    rows = (torch.arange(h, device=planes.device)[None, :] + cx[:, None] - h // 2) % h  # (B, 9)
    cols = (torch.arange(w, device=planes.device)[None, :] + cy[:, None] - w // 2) % w  # (B, 9)
    batch = torch.arange(b, device=planes.device)[:, None, None]
    shifted = planes.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]  # (B, 9, 9, C)
    return shifted.permute(0, 3, 1, 2).contiguous()


def agent_heading(observations: torch.Tensor) -> torch.Tensor:
    """(B, 9, 9, 3) -> (B,) the agent's heading (0 if no agent is on the grid)."""
    tile, _, state = observations.long().unbind(-1)
    return ((tile == AGENT_TILE) * state).flatten(1).sum(dim=1) % 4


def to_agent_frame(obs: torch.Tensor, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Turn each transition's room so that the agent faces east (heading 0) in o_t.

    The same turn is applied to o_t and o_t+1, so the transition is seen as the agent sees it
    (MiniGrid's usual observation is egocentric too): a step forward always goes east, a
    clockwise turn always ends facing south.
    """
    turns = (-agent_heading(obs)) % 4  # (B,) quarter turns clockwise
    out_obs, out_next = obs.clone(), next_obs.clone()
    for k in range(1, 4):
        rows = turns == k
        if rows.any():
            out_obs[rows] = rotate_clockwise(obs[rows], k)
            out_next[rows] = rotate_clockwise(next_obs[rows], k)
    return out_obs, out_next


def rotate_clockwise(observations: torch.Tensor, k: int) -> torch.Tensor:
    """Turn (B, 9, 9, 3) observations k quarter turns clockwise: cells and the agent's heading."""
    k %= 4
    if k == 0:
        return observations
    # new[x', y'] = old[y', 8 - x'] for one turn: torch.rot90 over (x, y) by +1.
    rotated = torch.rot90(observations, k=k, dims=(1, 2))
    tile, colour, state = rotated.unbind(-1)
    heading = torch.where(tile == AGENT_TILE, (state.long() + k) % 4, state.long()).to(state.dtype)
    return torch.stack([tile, colour, heading], dim=-1)

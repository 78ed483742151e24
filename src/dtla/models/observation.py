"""The symbolic observation as network input: one-hot planes, and the 90-degree rotation.

The (9, 9, 3) uint8 observation is categorical (tile, colour, state: see
``dtla.envs.gotodoor``), so it is embedded as one-hot planes, one group per channel
(README, deviations: the paper does not say how it embeds symbolic observations).

Rotation: turning the room 90 degrees clockwise (as drawn, y pointing down) maps cell
(x, y) to (8 - y, x) and heading h to h + 1 (east -> south): the doors sit at the middle of
the walls, so the room maps onto itself. It is used by the rotation-invariant IDM.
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


def rotate_clockwise(observations: torch.Tensor, k: int) -> torch.Tensor:
    """Turn (B, 9, 9, 3) observations k quarter turns clockwise: cells and the agent's heading."""
    k %= 4
    if k == 0:
        return observations
    # new[x', y'] = old[y', 8 - x'] for one turn, i.e. torch.rot90 over (x, y) by -1.
    rotated = torch.rot90(observations, k=-k, dims=(1, 2))
    tile, colour, state = rotated.unbind(-1)
    heading = torch.where(tile == AGENT_TILE, (state.long() + k) % 4, state.long()).to(state.dtype)
    return torch.stack([tile, colour, heading], dim=-1)

"""A plain MLP: the action decoder p(a | z) and the heads of the IDMs (paper Table 2)."""

from __future__ import annotations

from typing import Sequence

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

"""The image encoder and decoder of paper A.1 (Table 2), after LAPO's U-net.

Encoder: 4 blocks, each a VALID convolution (stride 1), batch norm, an IMPALA residual
block (Espeholt et al. 2018: two 3x3 same-padding convolutions) and GELU. With the
Table 2 channels [16, 32, 32, 64] and kernels [3, 3, 2, 2], a 9x9 input goes
9 -> 7 -> 5 -> 4 -> 3. The decoder mirrors it with ConvTranspose blocks; the U-net's
skip connections concatenate each encoder map to the decoder input of the same size.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn


class ResidualBlock(nn.Module):
    """IMPALA residual block: x + conv(relu(conv(relu(x)))), 3x3 same padding."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv1(torch.relu(self.conv0(torch.relu(x))))


class ConvBlock(nn.Sequential):
    """Down block: VALID conv, batch norm, residual block, GELU."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, transpose: bool = False) -> None:
        conv = nn.ConvTranspose2d if transpose else nn.Conv2d
        super().__init__(
            conv(in_channels, out_channels, kernel_size),
            nn.BatchNorm2d(out_channels),
            ResidualBlock(out_channels),
            nn.GELU(),
        )


def output_size(input_size: int, kernel_sizes: Sequence[int]) -> int:
    """Spatial size after the VALID, stride-1 convolutions: 9 -> 3 for kernels [3, 3, 2, 2]."""
    return input_size - sum(k - 1 for k in kernel_sizes)


class Encoder(nn.Module):
    """Paper encoder; returns every block's output (the U-net skips), last = bottleneck."""

    def __init__(self, in_channels: int, channels: Sequence[int], kernel_sizes: Sequence[int]) -> None:
        super().__init__()
        widths = [in_channels, *channels]
        self.blocks = nn.ModuleList(
            ConvBlock(widths[i], widths[i + 1], k) for i, k in enumerate(kernel_sizes)
        )

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        maps = []
        for block in self.blocks:
            x = block(x)
            maps.append(x)
        return maps  # [(B, 16, 7, 7), (B, 32, 5, 5), (B, 32, 4, 4), (B, 64, 3, 3)] for 9x9


class UNetDecoder(nn.Module):
    """Mirror of :class:`Encoder`: ConvTranspose blocks, each fed [previous, skip] concatenated."""

    def __init__(self, channels: Sequence[int], kernel_sizes: Sequence[int], out_channels: int) -> None:
        super().__init__()
        channels, kernel_sizes = list(channels)[::-1], list(kernel_sizes)[::-1]  # [64, 32, 32, 16]
        outs = [*channels[1:], channels[-1]]  # [32, 32, 16, 16]
        blocks = []
        for i, k in enumerate(kernel_sizes):
            in_channels = channels[0] if i == 0 else outs[i - 1] + channels[i]
            blocks.append(ConvBlock(in_channels, outs[i], k, transpose=True))
        self.blocks = nn.ModuleList(blocks)
        self.head = nn.Conv2d(outs[-1], out_channels, 1)

    def forward(self, bottleneck: torch.Tensor, skips: Sequence[torch.Tensor]) -> torch.Tensor:
        """``skips``: the encoder maps, shallow first; the deepest is replaced by ``bottleneck``."""
        x = self.blocks[0](bottleneck)  # (B, 32, 4, 4)
        for block, skip in zip(self.blocks[1:], reversed(skips[:-1])):
            x = block(torch.cat([x, skip], dim=1))  # (B, 32, 5, 5), (B, 16, 7, 7), (B, 16, 9, 9)
        return self.head(x)  # (B, out_channels, 9, 9)

"""The BEV decoder (paper §III-C, Fig. 3d).

Residual and vertical residual blocks with CoordConv on the extended grid, upsampling with the warped
stride-4 skip, crop to the target grid, bilinear upsampling, heads.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid, resample_bev
from bevlab.models.base import BEVDecoder
from bevlab.models.layers import CoordConv2d, ResidualBlock, bev_coordinates, resize_to

VERTICAL = (7, 1)
"""Kernel of the vertical residual blocks: 7 cells along depth (rows), 1 across."""


class ResidualBEVDecoder(BEVDecoder):
    """Residual BEV decoder.

    Stride 8 (extended grid): a 1x1 CoordConv stem to ``channels``, then ``blocks`` residual 3x3 blocks with a
    vertical 7x1 residual block between each two. Stride 4: bilinear upsampling, a 1x1 reduction to
    ``up_channels`` (the paper: 128) added to the CoordConv-projected warped skip, one residual and one
    vertical block. Heads: one 1x1 convolution per output (per-class sigmoid logits, multi-label). The logits
    are then cropped to the target grid and bilinearly upsampled to its full resolution in one exact step
    (:func:`bevlab.geometry.resample_bev`); a 1x1 head commutes with bilinear resampling, so this equals
    upsampling the features first, at a fraction of the cost.

    CoordConv channels are the cells' metric ``x`` and ``z`` divided by ``coord_scale`` (metres), appended to
    the input of every block (the original code scaled them by 0.001, which made them nearly useless).

    Args:
        in_channels: channels of the aggregated stride-8 map (given by the network).
        skip_channels: channels of the warped stride-4 skip (given by the network).
        num_outputs: logits per cell, one per class (given by the network).
        extended_grid: the full-resolution extended grid the inputs lie on (given by the network).
        target_grid: the grid of the output logits, inside ``extended_grid`` (given by the network).
        channels: width at stride 8 (the paper: 256).
        blocks: number of 3x3 residual blocks at stride 8 (``blocks - 1`` vertical blocks sit between them).
        up_channels: width at stride 4 (the paper: 128).
        coord_conv: append the coordinate channels (False: plain convolutions, for ablations).
        coord_scale: metres per unit of the coordinate channels.
    """

    def __init__(
        self,
        in_channels: int,
        skip_channels: int,
        num_outputs: int,
        extended_grid: BEVGrid,
        target_grid: BEVGrid,
        channels: int = 256,
        blocks: int = 3,
        up_channels: int = 128,
        coord_conv: bool = True,
        coord_scale: float = 25.0,
    ) -> None:
        """Build the layers and the coordinate channels of the stride-8 and stride-4 grids.

        Raises:
            ValueError: ``blocks < 1``, or ``target_grid`` does not lie inside ``extended_grid``, aligned.
        """
        super().__init__()
        if blocks < 1:
            raise ValueError(f"ResidualBEVDecoder: blocks must be >= 1, got {blocks}")
        self.extended_grid = extended_grid
        self.target_grid = target_grid
        self.grid8 = extended_grid.at_stride(8)
        self.grid4 = extended_grid.at_stride(4)
        # the target grid must lie inside, aligned (clear error otherwise)
        extended_grid.window_of(target_grid)
        self.coord_conv = coord_conv
        self.register_buffer("coords8", bev_coordinates(self.grid8, coord_scale), persistent=False)
        self.register_buffer("coords4", bev_coordinates(self.grid4, coord_scale), persistent=False)

        self.stem = CoordConv2d(in_channels, channels, 1, bias=False)
        self.stem_bn = nn.BatchNorm2d(channels)
        body: list[nn.Module] = []
        for i in range(blocks):
            if i:
                body.append(ResidualBlock(channels, VERTICAL, coord_conv))
            body.append(ResidualBlock(channels, (3, 3), coord_conv))
        self.body = nn.ModuleList(body)
        self.reduce = nn.Conv2d(channels, up_channels, 1, bias=False)
        self.skip = CoordConv2d(skip_channels, up_channels, 1, bias=False)
        self.up_bn = nn.BatchNorm2d(up_channels)
        self.up_body = nn.ModuleList(
            [ResidualBlock(up_channels, (3, 3), coord_conv), ResidualBlock(up_channels, VERTICAL, coord_conv)]
        )
        self.head = nn.Conv2d(up_channels, num_outputs, 1)
        nn.init.constant_(self.head.bias, -3.0)  # rare classes: start at a prior of about 0.05

    def _coords(self, coords: torch.Tensor) -> torch.Tensor:
        return coords if self.coord_conv else torch.zeros_like(coords)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """``x`` ``b c gh/8 gw/8`` and ``skip`` ``b cs gh/4 gw/4`` (extended grid) -> ``b k th tw`` logits.

        Raises:
            ValueError: the inputs are not on the extended grid at strides 8 and 4.
        """
        if tuple(x.shape[-2:]) != self.grid8.shape or tuple(skip.shape[-2:]) != self.grid4.shape:
            raise ValueError(
                f"ResidualBEVDecoder: expected inputs on the extended grid at strides 8 {self.grid8.shape} "
                f"and 4 {self.grid4.shape}, got {tuple(x.shape[-2:])} and {tuple(skip.shape[-2:])}"
            )
        c8, c4 = self._coords(self.coords8), self._coords(self.coords4)
        x = F.relu(self.stem_bn(self.stem(x, c8)), inplace=True)  # b ch gh/8 gw/8
        for block in self.body:
            x = block(x, c8)
        x = self.reduce(resize_to(x, self.grid4.shape)) + self.skip(skip, c4)  # b up gh/4 gw/4
        x = F.relu(self.up_bn(x), inplace=True)
        for block in self.up_body:
            x = block(x, c4)
        logits = self.head(x)  # b k gh/4 gw/4 on the extended grid
        return resample_bev(logits, self.grid4, self.target_grid)  # b k th tw

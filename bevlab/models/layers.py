"""Small building blocks shared by the decoders (plain ``nn.Module``s)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid


def conv_bn_relu(
    in_channels: int, out_channels: int, kernel_size: int = 3, dilation: int = 1
) -> nn.Sequential:
    """``Conv2d`` (same padding, no bias) + ``BatchNorm2d`` + ``ReLU``."""
    padding = dilation * (kernel_size // 2)
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size, padding=padding, dilation=dilation, bias=False),
        nn.BatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


def resize_to(x: torch.Tensor, size: tuple[int, int] | torch.Size) -> torch.Tensor:
    """Bilinear resize of ``n c h w`` to ``size`` (``align_corners=False``: maps cover the same extent)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False)


def bev_coordinates(grid: BEVGrid, scale: float) -> torch.Tensor:
    """``1 2 h w`` CoordConv channels of ``grid``: cell ``x`` and ``z`` in metres divided by ``scale``."""
    z, x = torch.meshgrid(grid.z_coords(), grid.x_coords(), indexing="ij")
    return (torch.stack([x, z])[None] / scale).to(torch.float32)


class CoordConv2d(nn.Conv2d):
    """A convolution over ``[x, coords]``: CoordConv (Liu et al. 2018), the coordinate maps given per call.

    ``in_channels`` counts the channels of ``x`` only; the layer adds the two coordinate channels.
    """

    def __init__(
        self, in_channels: int, out_channels: int, kernel_size: int | tuple[int, int], **kwargs
    ) -> None:
        """A ``Conv2d`` with two more input channels; ``kwargs`` go to ``nn.Conv2d``."""
        super().__init__(in_channels + 2, out_channels, kernel_size, **kwargs)

    def forward(self, x: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:  # x: b c h w, coords: 1 2 h w
        """Convolve ``x`` ``b c h w`` with the coordinates ``1 2 h w`` appended to every sample."""
        return super().forward(torch.cat([x, coords.expand(x.shape[0], -1, -1, -1)], dim=1))


class ResidualBlock(nn.Module):
    """``relu(x + bn(conv(relu(bn(coordconv(x))))))`` with a ``kernel`` of (3, 3) or (7, 1).

    A (7, 1) kernel is "vertical": along the BEV depth axis, rows. With ``coord=False`` the first convolution
    ignores the coordinates.

    Args:
        channels: input and output channels.
        kernel: the kernel of both convolutions (odd sizes: the output keeps the input's size).
        coord: append the coordinate channels to the first convolution's input.
    """

    def __init__(self, channels: int, kernel: tuple[int, int] = (3, 3), coord: bool = True) -> None:
        """Build the two convolutions and their BatchNorms."""
        super().__init__()
        padding = (kernel[0] // 2, kernel[1] // 2)
        self.coord = coord
        conv = CoordConv2d if coord else nn.Conv2d
        self.conv1 = conv(channels, channels, kernel, padding=padding, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, kernel, padding=padding, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:  # b c h w
        """``x`` ``b c h w`` -> ``b c h w``; ``coords`` ``1 2 h w`` (ignored when ``coord`` is False)."""
        y = self.conv1(x, coords) if self.coord else self.conv1(x)
        y = F.relu(self.bn1(y), inplace=True)
        y = self.bn2(self.conv2(y))
        return F.relu(x + y, inplace=True)

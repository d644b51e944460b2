"""The image-level branch (paper §III-A, Fig. 3e).

A static decoder runs on every frame, an object decoder on the reference frame.
"""

from __future__ import annotations

import torch
from torch import nn

from bevlab.models.base import ImageBranch
from bevlab.models.layers import conv_bn_relu, resize_to


class ImageDecoder(nn.Module):
    """Backbone features -> stride-4 logits, with skip connections.

    The stride-8 features are resized to stride 16 (the paper: a larger receptive field for less memory),
    processed, brought back to stride 8 where the original features join as a skip, then to stride 4 where the
    backbone's stride-4 skip joins; a 1x1 convolution gives the logits.

    Args:
        in_channels: channels of the stride-8 features.
        skip_channels: channels of the stride-4 skip.
        out_channels: logits per pixel.
        channels: width of the decoder.
    """

    def __init__(self, in_channels: int, skip_channels: int, out_channels: int, channels: int = 128) -> None:
        """Build the stride-16 body, the stride-8 and stride-4 fusions and the head."""
        super().__init__()
        self.coarse = nn.Sequential(
            conv_bn_relu(in_channels, channels), conv_bn_relu(channels, channels, dilation=2)
        )
        self.lateral8 = conv_bn_relu(in_channels, channels, 1)
        self.fuse8 = conv_bn_relu(channels, channels)
        self.fuse4 = nn.Sequential(
            conv_bn_relu(channels + skip_channels, channels), conv_bn_relu(channels, channels)
        )
        self.head = nn.Conv2d(channels, out_channels, 1)

    def forward(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """``features`` ``n c h/8 w/8`` and ``skip`` ``n cs h/4 w/4`` -> ``n out_channels h/4 w/4`` logits."""
        h8, w8 = features.shape[-2:]
        x = resize_to(features, ((h8 + 1) // 2, (w8 + 1) // 2))  # n c h/16 w/16
        x = self.coarse(x)
        x = self.fuse8(resize_to(x, (h8, w8)) + self.lateral8(features))  # n ch h/8 w/8
        x = self.fuse4(torch.cat([resize_to(x, skip.shape[-2:]), skip], dim=1))  # n ch h/4 w/4
        return self.head(x)


class StaticObjectImageBranch(ImageBranch):
    """Two :class:`ImageDecoder` s of the same structure: static classes (+ occlusion) and objects.

    Args:
        in_channels: channels of the backbone's stride-8 features (given by the network).
        skip_channels: channels of the backbone's stride-4 skip (given by the network).
        num_static: static logits, occlusion included when it is predicted (given by the network).
        num_objects: object logits, 0 for none (given by the network).
        channels: width of the static decoder.
        object_channels: width of the object decoder (default: ``channels``).
    """

    def __init__(
        self,
        in_channels: int,
        skip_channels: int,
        num_static: int,
        num_objects: int,
        channels: int = 128,
        object_channels: int | None = None,
    ) -> None:
        """Build the decoders, their heads starting at a prior of about 0.05.

        Raises:
            ValueError: ``num_static < 1``.
        """
        super().__init__()
        if num_static < 1:
            raise ValueError(f"StaticObjectImageBranch: num_static must be >= 1, got {num_static}")
        self.num_static = num_static
        self.num_objects = num_objects
        self.static_decoder = ImageDecoder(in_channels, skip_channels, num_static, channels)
        self.object_decoder = (
            ImageDecoder(in_channels, skip_channels, num_objects, object_channels or channels)
            if num_objects
            else None
        )
        # start with low probabilities (the classes are rare): a prior of about 0.05, as in RetinaNet
        for head in [self.static_decoder.head] + ([self.object_decoder.head] if self.object_decoder else []):
            nn.init.constant_(head.bias, -3.0)

    def decode_static(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """``features`` ``n c h/8 w/8``, ``skip`` ``n cs h/4 w/4`` -> ``n num_static h/4 w/4`` logits."""
        return self.static_decoder(features, skip)  # n s h/4 w/4

    def decode_objects(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor | None:
        """The reference frames' maps -> ``b num_objects h/4 w/4`` logits; None without object classes."""
        if self.object_decoder is None:
            return None
        return self.object_decoder(features, skip)  # b o h/4 w/4


__all__ = ["ImageDecoder", "StaticObjectImageBranch"]

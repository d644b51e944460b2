"""Extension points: one abstract base class per swappable component (docs/protocol.md, "Network").

Each is a plain ``nn.Module``. The task receives them by dependency injection, so a YAML names
``class_path`` + ``init_args``; components whose sizes depend on another component are injected as
factories (``Callable[[...], X]``, jsonargparse "instance factories") and built by the network.

Shape letters: ``b`` batch, ``t`` frames of a clip, ``n`` images (``b * t`` or a subset), ``c`` channels,
``h w`` image-plane size, ``gh gw`` BEV grid size. Image tensors are RGB in [0, 1]; BEV tensors live on a
:class:`~bevlab.geometry.BEVGrid` (row 0 nearest, x to the right).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, NamedTuple

import torch
from torch import nn


class BackboneOutput(NamedTuple):
    """What a :class:`Backbone` returns: the stride-8 features and the stride-4 skip."""

    features: torch.Tensor
    """``n c h/8 w/8``: the stride-8 features (``Backbone.out_channels``)."""
    skip: torch.Tensor
    """``n cs h/4 w/4``: stride-4 features for skip connections (``Backbone.skip_channels``)."""


class Backbone(nn.Module, ABC):
    """Shared image encoder: ``images`` ``n 3 h w`` (RGB in [0, 1], any size) -> :class:`BackboneOutput`.

    Subclasses set ``out_channels`` and ``skip_channels`` in ``__init__`` and normalise the images themselves
    (e.g. ImageNet mean/std), so every backbone accepts the same input. Feature maps are taken to cover the
    whole image (the ``align_corners=False`` convention of the warps); :class:`~bevlab.models.BEVNet` resizes
    images to a multiple of 8 first, so stride-8 and stride-4 maps are exactly ``h/8`` and ``h/4``.
    """

    out_channels: int
    skip_channels: int

    @abstractmethod
    def forward(self, images: torch.Tensor) -> BackboneOutput:
        """``n 3 h w`` RGB in [0, 1] -> features ``n c h/8 w/8`` and skip ``n cs h/4 w/4``."""


class ImageBranch(nn.Module, ABC):
    """Image-level decoders (paper §III-A): static decoder for every frame, object decoder for the reference.

    Built by a factory called as ``factory(in_channels, skip_channels, num_static, num_objects)`` where
    ``num_static`` counts occlusion (last channel) when it is predicted and ``num_objects`` may be 0. Outputs
    are logits at stride 4 of the image (any size: the network resamples and warps them with the exact
    homographies). The two decoders are separate methods so that streaming can cache ``decode_static`` per
    frame and run ``decode_objects`` only for a new reference frame.
    """

    num_static: int
    num_objects: int

    @abstractmethod
    def decode_static(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """``features`` ``n c h/8 w/8``, ``skip`` ``n cs h/4 w/4`` -> ``n num_static h/4 w/4`` logits."""

    @abstractmethod
    def decode_objects(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor | None:
        """Reference frames only: -> ``b num_objects h/4 w/4`` logits of the objects' ground footprints.

        ``features`` and ``skip`` are those of the reference frames (``b c h/8 w/8``, ``b cs h/4 w/4``);
        returns None when ``num_objects == 0``.
        """


class TemporalAggregator(nn.Module, ABC):
    """Symmetric aggregation of warped BEV maps over the frames of a clip (paper Eq. 1).

    ``x`` ``b t c gh gw`` warped features, ``mask`` ``b t 1 gh gw`` bool FOV masks -> ``b c gh gw``. Must not
    depend on the order or the number of frames, and must treat masked-out cells as absent (not as zeros:
    features are signed); a cell seen by no frame gets 0. Built by a factory called as ``factory(channels)``.

    ``reference_only = True`` (class attribute) tells the network to encode and pass only the reference frame
    (``t == 1``): the paper's "no Temp" rows, which need no ego poses.
    """

    reference_only: ClassVar[bool] = False

    @abstractmethod
    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` ``b t c gh gw`` and bool ``mask`` ``b t 1 gh gw`` -> ``b c gh gw`` (class docstring)."""


class BEVDecoder(nn.Module, ABC):
    """BEV decoder (paper §III-C): the aggregated map on the extended grid -> logits on the target grid.

    Built by a factory called as ``factory(in_channels, skip_channels, num_outputs, extended_grid,
    target_grid)`` where ``extended_grid`` is the full-resolution extended :class:`~bevlab.geometry.BEVGrid`.
    ``forward(x, skip)``: ``x`` ``b c gh/8 gw/8`` and ``skip`` ``b cs gh/4 gw/4`` on the extended grid at
    strides 8 and 4 -> ``b k th tw`` logits on the target grid at full resolution.
    """

    @abstractmethod
    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """``x`` ``b c gh/8 gw/8``, ``skip`` ``b cs gh/4 gw/4`` -> ``b k th tw`` logits (class docstring)."""


EXTENSION_POINTS: dict[str, type[nn.Module]] = {
    "backbones": Backbone,
    "image branches": ImageBranch,
    "aggregators": TemporalAggregator,
    "BEV decoders": BEVDecoder,
}
"""Extension points listed by ``bevlab plugins`` (the data modules are added by :mod:`bevlab.plugins`)."""

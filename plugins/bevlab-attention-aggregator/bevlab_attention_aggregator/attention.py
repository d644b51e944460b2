"""A learned attention over frames that is symmetric in them (a :class:`bevlab.models.TemporalAggregator`)."""

from __future__ import annotations

import torch
from torch import nn

from bevlab.models.base import TemporalAggregator


class AttentionAggregator(TemporalAggregator):
    """Per-cell softmax attention over the frames that see the cell.

    A small convolutional network scores every frame at every cell from the frame's own features and, with
    ``context``, their difference to the masked mean over the frames (a set-level summary, so the scores stay
    symmetric): ``s_f = score([x_f, x_f - mean])``. The output is ``sum_f softmax_f(s_f) x_f`` with the
    softmax over exactly the frames whose FOV mask holds the cell. So:

    - permuting the frames permutes the scores: the output is unchanged;
    - masked-out cells are zeroed before the convolution and left out of the softmax: they are absent (their
      values never matter), a cell seen by one frame gets that frame's features, a cell seen by none gets 0;
    - the last convolution starts at zero: training starts from the masked mean (uniform weights).

    ``x`` ``b t c h w`` warped features, ``mask`` ``b t 1 h w`` bool -> ``b c h w``.

    Args:
        channels: feature channels (given by the network: ``factory(channels)``).
        hidden: width of the scoring network.
        kernel_size: size of its first convolution (odd; 1 scores each cell on its own).
        context: score ``[x_f, x_f - mean]`` (True) or ``x_f`` alone (False).
    """

    def __init__(self, channels: int, hidden: int = 16, kernel_size: int = 3, context: bool = True) -> None:
        """Build the scoring network, its last convolution at zero (uniform weights at the start).

        Raises:
            ValueError: ``kernel_size`` is not odd and positive, or ``channels`` or ``hidden`` < 1.
        """
        super().__init__()
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"AttentionAggregator: kernel_size must be odd and positive, got {kernel_size}")
        if channels < 1 or hidden < 1:
            raise ValueError(
                f"AttentionAggregator: channels and hidden must be >= 1, got {channels}, {hidden}"
            )
        self.channels = channels
        self.context = context
        inputs = 2 * channels if context else channels
        self.score = nn.Sequential(
            nn.Conv2d(inputs, hidden, kernel_size, padding=kernel_size // 2),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, 1, 1),
        )
        nn.init.zeros_(self.score[-1].weight)
        nn.init.zeros_(self.score[-1].bias)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` ``b t c h w`` and bool ``mask`` ``b t 1 h w`` -> the attention-weighted ``b c h w``.

        Raises:
            ValueError: the shapes do not match.
        """
        if x.ndim != 5 or mask.shape != (x.shape[0], x.shape[1], 1, *x.shape[3:]):
            raise ValueError(
                f"AttentionAggregator: expected x b t c h w and mask b t 1 h w, got {tuple(x.shape)} and "
                f"{tuple(mask.shape)}"
            )
        mask = mask.bool()
        b, t = x.shape[:2]
        zero = torch.zeros((), dtype=x.dtype, device=x.device)
        x = torch.where(mask, x, zero)  # b t c h w: masked cells absent from here on
        inputs = x
        if self.context:
            mean = x.sum(1, keepdim=True) / mask.sum(1, keepdim=True).clamp_min(1)  # b 1 c h w
            inputs = torch.cat([x, torch.where(mask, x - mean, zero)], dim=2)  # b t 2c h w
        scores = self.score(inputs.flatten(0, 1)).unflatten(0, (b, t))  # b t 1 h w
        scores = scores.masked_fill(~mask, torch.finfo(scores.dtype).min)
        weights = torch.softmax(scores, dim=1) * mask  # exactly 0 for masked frames and unseen cells
        return (weights * x).sum(1)  # b c h w

"""Parameter-free symmetric aggregators over the frames of a clip (paper Eq. 1).

All take ``x`` ``b t c gh gw`` (warped features, any sign) and ``mask`` ``b t 1 gh gw`` (bool FOV masks) and
return ``b c gh gw``; a cell that no frame sees gets 0. ``channels`` (the factory argument) is accepted for
the interface and unused.
"""

from __future__ import annotations

import torch

from bevlab.models.base import TemporalAggregator


def _check(x: torch.Tensor, mask: torch.Tensor, who: str) -> torch.Tensor:
    if x.ndim != 5 or mask.shape != (x.shape[0], x.shape[1], 1, *x.shape[3:]):
        raise ValueError(
            f"{who}: expected x b t c h w and mask b t 1 h w, got {tuple(x.shape)} and {tuple(mask.shape)}"
        )
    return mask.bool()


class ReferenceOnly(TemporalAggregator):
    """No temporal aggregation (the paper's rows without "Temp").

    The network encodes the reference frame only, so no ego poses are needed. ``forward`` receives that
    single frame and masks it by its FOV.
    """

    reference_only = True

    def __init__(self, channels: int = 0) -> None:
        """Keep ``channels`` (unused: the aggregator has no parameters)."""
        super().__init__()
        self.channels = channels

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The reference frame's features where it sees the cell, else 0: ``b 1 c gh gw`` -> ``b c gh gw``.

        Raises:
            ValueError: the shapes do not match, or ``x`` holds more than one frame.
        """
        mask = _check(x, mask, "ReferenceOnly")
        if x.shape[1] != 1:
            raise ValueError(
                f"ReferenceOnly aggregates the reference frame only (t = 1), got t = {x.shape[1]}; "
                "use MaskedMax or MaskedMean for temporal aggregation"
            )
        return torch.where(mask[:, 0], x[:, 0], torch.zeros((), dtype=x.dtype, device=x.device))


class MaskedMax(TemporalAggregator):
    """Per-cell, per-channel maximum over the frames that see the cell (masked cells are -inf, not 0).

    The mask enters as an additive bias (0 or -inf per frame and cell, broadcast over the channels): one pass
    over the features instead of a masked copy (2.5 x faster on a CPU). For finite features the result is
    the same bit for bit; a non-finite value under the mask is not hidden (nan or inf + -inf is nan).
    """

    def __init__(self, channels: int = 0) -> None:
        """Keep ``channels`` (unused: the aggregator has no parameters)."""
        super().__init__()
        self.channels = channels

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` ``b t c gh gw`` and ``mask`` ``b t 1 gh gw`` -> ``b c gh gw`` maxima (0 where no frame sees).

        Raises:
            ValueError: the shapes do not match.
        """
        mask = _check(x, mask, "MaskedMax")
        bias = torch.zeros(mask.shape, dtype=x.dtype, device=x.device).masked_fill_(~mask, float("-inf"))
        if torch.is_grad_enabled() and x.requires_grad:
            biased = x + bias  # b t c h w: b t 1 h w broadcast over the channels
            if x.stride(2) == 1 < x.shape[2]:  # channels-last frames: reduce with the channels innermost
                out = biased.permute(0, 1, 3, 4, 2).amax(dim=1).permute(0, 3, 1, 2)
            else:
                out = biased.amax(dim=1)  # b c h w
            return out.masked_fill(~mask.any(dim=1), 0.0)  # cells no frame sees (not in place: autograd)
        # inference: the same maxima frame by frame, in place, in x's memory format (no b t c h w temporary;
        # amax over t is 8 x slower on channels-last frames)
        out = x[:, 0] + bias[:, 0]
        frame = torch.empty_like(out)
        for i in range(1, x.shape[1]):
            torch.maximum(out, torch.add(x[:, i], bias[:, i], out=frame), out=out)
        return out.masked_fill_(~mask.any(dim=1), 0.0)


class MaskedMean(TemporalAggregator):
    """Per-cell mean over exactly the frames that see the cell (sum over them / their count)."""

    def __init__(self, channels: int = 0) -> None:
        """Keep ``channels`` (unused: the aggregator has no parameters)."""
        super().__init__()
        self.channels = channels

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` ``b t c gh gw`` and ``mask`` ``b t 1 gh gw`` -> ``b c gh gw`` means (0 where no frame sees).

        Raises:
            ValueError: the shapes do not match.
        """
        mask = _check(x, mask, "MaskedMean")
        total = torch.where(mask, x, torch.zeros((), dtype=x.dtype, device=x.device)).sum(dim=1)  # b c h w
        count = mask.sum(dim=1).clamp_min(1).to(x.dtype)  # b 1 h w
        return total / count

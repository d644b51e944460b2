"""Which keyframes form a clip: N frames around a reference keyframe (docs/protocol.md, "Clips").

The same for every dataset: a clip of ``num_frames`` frames has its reference at ``ref_index`` (0 = oldest;
negative values count from the newest, as in Python: -1 = the newest frame, the online setting); consecutive
frames are ``gap`` keyframes apart. Training draws every gap independently from ``gap = (min, max)`` (the
paper: 1-3); evaluation uses a fixed gap (``min == max``; the paper: 3). Frames before the first or after the
last keyframe of a scene are clamped to it, so a clip near a scene end repeats its end frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from bevlab.errors import ConfigError


def clip_positions(reference: int, length: int, ref_index: int, gaps: Sequence[int]) -> list[int]:
    """Keyframe positions of a clip in a scene of ``length`` keyframes.

    Args:
        reference: position of the reference keyframe (``0 <= reference < length``).
        length: keyframes of the scene; positions outside ``[0, length)`` are clamped to its ends.
        ref_index: index of the reference within the clip.
        gaps: ``num_frames - 1`` gaps; ``gaps[i]`` separates clip frames ``i`` and ``i + 1``.

    Returns:
        ``num_frames`` positions in ``[0, length)``, oldest first.

    Raises:
        ValueError: ``ref_index`` is outside the clip.
    """
    if not 0 <= reference < length:
        raise ValueError(f"clip_positions: reference {reference} outside a scene of {length} keyframes")
    num_frames = len(gaps) + 1
    if not 0 <= ref_index < num_frames:
        raise ValueError(f"clip_positions: ref_index {ref_index} outside a clip of {num_frames} frames")
    offsets = [0] * num_frames
    for i in range(ref_index + 1, num_frames):
        offsets[i] = offsets[i - 1] + gaps[i - 1]
    for i in range(ref_index - 1, -1, -1):
        offsets[i] = offsets[i + 1] - gaps[i]
    return [min(max(reference + o, 0), length - 1) for o in offsets]


@dataclass(frozen=True)
class ClipSampler:
    """Frame selection of one stage (training or evaluation); validated on construction."""

    num_frames: int = 5
    ref_index: int = 1
    """0 = the oldest frame; negative values count from the newest (-1: online, past frames only). Stored
    normalised to ``[0, num_frames)``."""
    gap: tuple[int, int] = (3, 3)
    name: str = "clip"
    """Prefix of the option names in error messages (e.g. ``train`` -> ``train_num_frames``)."""

    def __post_init__(self) -> None:
        """Check the options and normalise ``ref_index`` to ``[0, num_frames)`` and ``gap`` to a tuple.

        Raises:
            ConfigError: an option is invalid (named with ``name``'s prefix, e.g. ``train_gap``).
        """
        if not isinstance(self.num_frames, int) or self.num_frames < 1:
            raise ConfigError(
                f"must be an integer >= 1, got {self.num_frames!r}", field=f"{self.name}_num_frames"
            )
        n = self.num_frames
        if not isinstance(self.ref_index, int) or not -n <= self.ref_index < n:
            raise ConfigError(
                f"must be in [0, {n - 1}] (or -{n}..-1 from the newest) for {n} frames (the reference is a "
                f"frame of the clip), got {self.ref_index!r}",
                field=f"{self.name}_ref_index",
            )
        object.__setattr__(self, "ref_index", self.ref_index % self.num_frames)
        gap = tuple(self.gap)
        if len(gap) != 2 or not all(isinstance(g, int) for g in gap) or not 0 <= gap[0] <= gap[1]:
            raise ConfigError(
                f"must be (min, max) integers with 0 <= min <= max, got {self.gap!r}",
                field=f"{self.name}_gap",
            )
        object.__setattr__(self, "gap", gap)

    @property
    def deterministic(self) -> bool:
        """Whether every clip uses the same gap (``min == max``: no random draws, as for evaluation)."""
        return self.gap[0] == self.gap[1]

    def gaps(self, generator: torch.Generator | None = None) -> list[int]:
        """``num_frames - 1`` gaps: fixed, or each drawn uniformly from ``gap`` (torch's RNG by default)."""
        lo, hi = self.gap
        if lo == hi:
            return [lo] * (self.num_frames - 1)
        return torch.randint(lo, hi + 1, (self.num_frames - 1,), generator=generator).tolist()

    def positions(self, reference: int, length: int, generator: torch.Generator | None = None) -> list[int]:
        """Keyframe positions of the clip whose reference is ``reference`` in a scene of ``length``."""
        return clip_positions(reference, length, self.ref_index, self.gaps(generator))

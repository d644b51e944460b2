"""Depth bands of the BEV grid: IoU restricted to the cells at ``z_min <= z < z_max`` (metres ahead).

A band is a region mask for :meth:`bevlab.metrics.BEVIoU.update` (``region=band.mask(grid)``); a cell belongs
to the band that holds its position ``z`` (the grid's convention: cell ``i`` sits at ``z_min + i *
resolution``, :class:`~bevlab.geometry.BEVGrid`). The defaults split the paper's 1-50 m grid into near,
middle and far: 1-15, 15-30 and 30-50 m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from bevlab.errors import ConfigError
from bevlab.geometry import BEVGrid


@dataclass(frozen=True)
class DepthBand:
    """The BEV cells at ``z_min <= z < z_max`` (metres along the reference camera's ground axis)."""

    z_min: float
    z_max: float

    def __post_init__(self) -> None:
        """Store the limits as floats.

        Raises:
            ConfigError: a limit is not finite, or ``z_max <= z_min``.
        """
        object.__setattr__(self, "z_min", float(self.z_min))
        object.__setattr__(self, "z_max", float(self.z_max))
        if not (math.isfinite(self.z_min) and math.isfinite(self.z_max)) or self.z_max <= self.z_min:
            raise ConfigError(f"a depth band needs z_min < z_max (metres), got {self.z_min}-{self.z_max}")

    @property
    def name(self) -> str:
        """``"1-15 m"``."""
        return f"{self.z_min:g}-{self.z_max:g} m"

    def mask(self, grid: BEVGrid, device: torch.device | str | None = None) -> torch.Tensor:
        """``gh gw`` bool: the cells of ``grid`` in the band."""
        z = grid.z_coords(device=device)  # gh
        rows = (z >= self.z_min) & (z < self.z_max)
        return rows[:, None].expand(grid.height, grid.width).clone()


DEFAULT_BANDS: tuple[DepthBand, ...] = (DepthBand(1.0, 15.0), DepthBand(15.0, 30.0), DepthBand(30.0, 50.0))


def parse_bands(spec: str | Sequence[str], option: str = "--bands") -> tuple[DepthBand, ...]:
    """Bands from ``"1-15,15-30,30-50"`` (or a list of ``"lo-hi"`` strings); errors name ``option``."""
    items = spec.split(",") if isinstance(spec, str) else [p for s in spec for p in str(s).split(",")]
    bands = []
    for item in (i.strip() for i in items):
        if not item:
            continue
        lo, sep, hi = item.removesuffix("m").strip().partition("-")
        try:
            if not sep:
                raise ValueError
            band = DepthBand(float(lo), float(hi))
        except ValueError as err:
            detail = f": {err}" if isinstance(err, ConfigError) else ""
            raise ConfigError(
                f"{item!r} is not a depth band 'z_min-z_max' in metres (e.g. 1-15,15-30,30-50){detail}",
                field=option,
            ) from None
        bands.append(band)
    if not bands:
        raise ConfigError("give at least one depth band, e.g. 1-15,15-30,30-50", field=option)
    if len(set(bands)) != len(bands):
        raise ConfigError(f"a depth band is given twice in {spec!r}", field=option)
    return tuple(bands)


__all__ = ["DEFAULT_BANDS", "DepthBand", "parse_bands"]

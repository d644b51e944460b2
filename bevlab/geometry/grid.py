"""The bird's-eye-view grid (docs/protocol.md, "Frames and grid").

The BEV frame is the reference camera's frame laid onto the ground plane (PON convention): ``x`` to the
right, ``z`` forward, metres, origin below the camera centre. A grid is described like PON's ``extents``:
the first cell sits *at* ``(x_min, z_min)`` and there are ``(x_max - x_min) / resolution`` columns and
``(z_max - z_min) / resolution`` rows; cell ``(i, j)`` is at ``x = x_min + j * resolution``,
``z = z_min + i * resolution``. Row 0 is the nearest row; arrays are never flipped (only plots are).

A grid at stride ``s`` groups ``s x s`` cells; its cells sit at the centre of the group, so strided
convolutions, average pooling and ``align_corners=False`` resampling all agree with the geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from bevlab.errors import ConfigError

if TYPE_CHECKING:  # torch is imported where a method needs it: label generation runs without it
    import torch

_TOLERANCE = 1e-6


def _cell_count(lo: float, hi: float, resolution: float, axis: str) -> int:
    n = (hi - lo) / resolution
    if abs(n - round(n)) > _TOLERANCE * max(1.0, abs(n)):
        raise ConfigError(
            f"BEVGrid: the {axis} extent [{lo}, {hi}] m is not a multiple of the resolution {resolution} m "
            f"({n:.4f} cells); choose an extent or resolution that divides evenly"
        )
    return int(round(n))


@dataclass(frozen=True)
class BEVGrid:
    """A regular BEV lattice in the reference camera's ground frame (metres).

    Defaults are the PON/paper target grid: x in [-25, 25), z in [1, 50), 0.25 m -> 196 rows x 200 columns.
    """

    x_min: float = -25.0
    x_max: float = 25.0
    z_min: float = 1.0
    z_max: float = 50.0
    resolution: float = 0.25

    def __post_init__(self) -> None:
        """Check the extents and resolution.

        Raises:
            ConfigError: a value is not finite, the resolution is not > 0, an extent is empty or not a
                multiple of the resolution.
        """
        for name in ("x_min", "x_max", "z_min", "z_max", "resolution"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"BEVGrid.{name} must be a finite number, got {value!r}")
        if self.resolution <= 0:
            raise ConfigError(f"BEVGrid.resolution must be > 0, got {self.resolution}")
        if self.x_max <= self.x_min:
            raise ConfigError(f"BEVGrid: x_max ({self.x_max}) must be greater than x_min ({self.x_min})")
        if self.z_max <= self.z_min:
            raise ConfigError(f"BEVGrid: z_max ({self.z_max}) must be greater than z_min ({self.z_min})")
        _cell_count(self.x_min, self.x_max, self.resolution, "x")
        _cell_count(self.z_min, self.z_max, self.resolution, "z")

    # size
    @property
    def width(self) -> int:
        """Number of columns (along x)."""
        return _cell_count(self.x_min, self.x_max, self.resolution, "x")

    @property
    def height(self) -> int:
        """Number of rows (along z)."""
        return _cell_count(self.z_min, self.z_max, self.resolution, "z")

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` = ``(height, width)``."""
        return self.height, self.width

    @property
    def extents(self) -> tuple[float, float, float, float]:
        """PON-style ``(x_min, z_min, x_max, z_max)``."""
        return self.x_min, self.z_min, self.x_max, self.z_max

    # coordinates
    def x_coords(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """The x coordinate of every column, ``(w,)`` metres (float64 unless ``dtype``)."""
        import torch

        dtype = torch.float64 if dtype is None else dtype
        return self.x_min + self.resolution * torch.arange(self.width, dtype=dtype, device=device)

    def z_coords(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """The z coordinate (depth) of every row, ``(h,)`` metres (float64 unless ``dtype``)."""
        import torch

        dtype = torch.float64 if dtype is None else dtype
        return self.z_min + self.resolution * torch.arange(self.height, dtype=dtype, device=device)

    def cell_points(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """Homogeneous BEV points ``(x, z, 1)`` of every cell, ``(h, w, 3)`` (float64 unless ``dtype``)."""
        import torch

        z, x = torch.meshgrid(self.z_coords(dtype, device), self.x_coords(dtype, device), indexing="ij")
        return torch.stack([x, z, torch.ones_like(x)], dim=-1)

    def bev_from_cell(self) -> torch.Tensor:
        """3x3 affine map from cell indices ``(col, row, 1)`` to BEV metres ``(x, z, 1)`` (float64)."""
        import torch

        r = self.resolution
        return torch.tensor(
            [[r, 0.0, self.x_min], [0.0, r, self.z_min], [0.0, 0.0, 1.0]], dtype=torch.float64
        )

    # derived
    def at_stride(self, stride: int) -> BEVGrid:
        """The grid whose cells group ``stride x stride`` cells of this one (e.g. for stride-8 features)."""
        if not isinstance(stride, int) or stride < 1:
            raise ValueError(f"BEVGrid.at_stride: stride must be a positive integer, got {stride!r}")
        if stride == 1:
            return self
        h, w = self.shape
        if h % stride or w % stride:
            raise ValueError(
                f"BEVGrid.at_stride({stride}): the grid has {h} x {w} cells, not divisible by {stride}; "
                f"use an extended grid (BEVGrid.extended(multiple={stride})) for strided BEV processing"
            )
        shift = self.resolution * (stride - 1) / 2
        return BEVGrid(
            x_min=self.x_min + shift,
            x_max=self.x_min + shift + self.resolution * w,
            z_min=self.z_min + shift,
            z_max=self.z_min + shift + self.resolution * h,
            resolution=self.resolution * stride,
        )

    def extended(
        self,
        margin_x: float = 12.0,
        margin_near: float = 12.0,
        margin_far: float = 12.0,
        multiple: int = 8,
    ) -> BEVGrid:
        """The paper's extended grid (H'', W''): this grid plus margins in metres.

        Margins must be whole numbers of cells. The far and right margins grow by up to ``multiple - 1`` cells
        so that both dimensions are divisible by ``multiple`` (the coarsest stride the BEV decoder uses).
        """
        r = self.resolution
        cells = {}
        for name, m in (("margin_x", margin_x), ("margin_near", margin_near), ("margin_far", margin_far)):
            if m < 0:
                raise ConfigError(f"BEVGrid.extended: {name} must be >= 0, got {m}")
            cells[name] = _cell_count(0.0, m, r, name) if m > 0 else 0
        w = self.width + 2 * cells["margin_x"]
        h = self.height + cells["margin_near"] + cells["margin_far"]
        pad_w = (-w) % multiple
        pad_h = (-h) % multiple
        return BEVGrid(
            x_min=self.x_min - r * cells["margin_x"],
            x_max=self.x_max + r * (cells["margin_x"] + pad_w),
            z_min=self.z_min - r * cells["margin_near"],
            z_max=self.z_max + r * (cells["margin_far"] + pad_h),
            resolution=r,
        )

    def window_of(self, inner: BEVGrid) -> tuple[slice, slice]:
        """Row and column slices of this grid that hold exactly the cells of ``inner``.

        Both grids must share the resolution and be aligned (``inner`` a sub-grid of this one).
        """
        if abs(inner.resolution - self.resolution) > _TOLERANCE:
            raise ValueError(
                f"BEVGrid.window_of: resolutions differ ({inner.resolution} vs {self.resolution} m)"
            )
        c0 = (inner.x_min - self.x_min) / self.resolution
        r0 = (inner.z_min - self.z_min) / self.resolution
        if abs(c0 - round(c0)) > 1e-4 or abs(r0 - round(r0)) > 1e-4:
            raise ValueError("BEVGrid.window_of: the inner grid is not aligned with this grid's cells")
        c0, r0 = int(round(c0)), int(round(r0))
        if c0 < 0 or r0 < 0 or c0 + inner.width > self.width or r0 + inner.height > self.height:
            raise ValueError(f"BEVGrid.window_of: {inner} does not lie inside {self}")
        return slice(r0, r0 + inner.height), slice(c0, c0 + inner.width)

    def to_dict(self) -> dict[str, float]:
        """The five fields as floats, for JSON (results, manifests); ``BEVGrid(**d)`` rebuilds the grid."""
        return {
            "x_min": float(self.x_min),
            "x_max": float(self.x_max),
            "z_min": float(self.z_min),
            "z_max": float(self.z_max),
            "resolution": float(self.resolution),
        }

"""Warping between the image plane and the BEV grid with ``grid_sample``.

See docs/protocol.md, "Frames and grid".

Sampling grids are computed in float64 from the exact homographies and cast to float32 (or the tensor's
dtype when wider) only for ``grid_sample``: half-precision inputs (autocast) are sampled in float32, because
bf16/fp16 sampling coordinates would misplace samples by up to half a pixel; the result has the input's dtype.
A feature map at any stride is assumed to cover its image (``align_corners=False``), so the same homography
serves every feature resolution; nothing is warped at one size and then resized.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bevlab.geometry.grid import BEVGrid
from bevlab.geometry.homography import MIN_DEPTH, _cell_points


def _normalise(coord: torch.Tensor, size: int) -> torch.Tensor:
    """Pixel coordinate (centres at integers) -> ``grid_sample`` coordinate with ``align_corners=False``."""
    return (2.0 * coord + 1.0) / size - 1.0


def _grid_sample(x: torch.Tensor, coords: torch.Tensor, mode: str, padding_mode: str) -> torch.Tensor:
    """``grid_sample`` in at least float32 (see the module docstring); returns ``x``'s dtype."""
    dtype = torch.promote_types(x.dtype, torch.float32)
    out = F.grid_sample(
        x.to(dtype), coords.to(dtype), mode=mode, padding_mode=padding_mode, align_corners=False
    )
    return out.to(x.dtype)


def bev_sampling_grid(
    img_from_bev: torch.Tensor, grid: BEVGrid, image_hw: tuple[int, int], min_depth: float = MIN_DEPTH
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where every BEV cell looks in the image.

    Args:
        img_from_bev: ``n 3 3`` homographies from reference-BEV metres to pixels of images of size
            ``image_hw``.
        grid: the BEV grid whose cells are projected (any stride).
        image_hw: ``(H, W)`` of the full-size image, pixels.
        min_depth: cells whose ground point is closer than this (metres, along the optical axis) are
            outside the FOV.

    Returns:
        ``coords`` ``n h w 2`` (float64, ``grid_sample`` convention) and ``mask`` ``n h w`` (bool, the FOV:
        in front of the camera and inside the image).
    """
    # project_bev without its guard against a zero depth: such a cell is rejected below whatever its uv
    cells = _cell_points(grid, img_from_bev.device)  # h w 3
    q = torch.einsum("...ij,hwj->...hwi", img_from_bev.to(torch.float64), cells)
    depth = q[..., 2]
    height, width = image_hw
    # _normalise on both coordinates at once, in place (the same operations, so the same values)
    coords = q[..., :2].div(q[..., 2:]).mul_(2.0).add_(1.0).div_(q.new_tensor([width, height])).sub_(1.0)
    mask = ((coords >= -1) & (coords < 1)).all(dim=-1).logical_and_(depth > min_depth)
    # keep rejected cells far outside so that nothing leaks in through bilinear footprints
    return coords.masked_fill_(~mask[..., None], -2.0), mask


def warp_image_to_bev(
    x: torch.Tensor,
    img_from_bev: torch.Tensor,
    grid: BEVGrid,
    image_hw: tuple[int, int],
    mode: str = "bilinear",
    min_depth: float = MIN_DEPTH,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Warp image-plane tensors to the BEV grid.

    Args:
        x: ``n c h w`` features or heatmaps at any stride of images of size ``image_hw``.
        img_from_bev: ``n 3 3`` reference-BEV -> image homographies (for the full-size image).
        grid: the BEV grid to sample (any stride).
        image_hw: ``(H, W)`` of the full-size image, pixels.
        mode: ``grid_sample``'s interpolation (``bilinear``, ``nearest``).
        min_depth: cells whose ground point is closer than this (metres) are outside the FOV.

    Returns:
        ``n c gh gw`` warped tensor (0 outside the FOV) and ``n 1 gh gw`` bool FOV mask.
    """
    coords, mask = bev_sampling_grid(img_from_bev, grid, image_hw, min_depth)
    return sample_at(x, coords, mode), mask[:, None]


def sample_at(x: torch.Tensor, coords: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
    """Sample ``x`` (``n c h w``) at the sampling grid ``coords`` (``n oh ow 2``): ``n c oh ow``.

    The grids come from :func:`bev_sampling_grid` or :func:`image_sampling_grid`; the result is 0 where the
    grid rejected a cell (its coordinates lie far outside, so not even a bilinear footprint reaches in).
    Reuse one grid for several maps of the same frames at any resolution.
    """
    return _grid_sample(x, coords, mode, "zeros")


def sample_bilinear(x: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """Bilinear :func:`sample_at` by a gather of feature vectors, with a channels-last result.

    One fused ``embedding_bag`` over the frames' pixels in channels-last order: every output cell is the
    weighted sum of the ``c``-vectors of its four neighbouring pixels, each map padded with two rows and
    columns of zeros, the taps' positions computed in float64 from the float64 grid. That reads whole pixel
    vectors where ``grid_sample`` gathers every channel apart (about 2 x faster for 64 channels on a CPU,
    the taps included).
    The values are those of :func:`sample_at` (``zeros`` padding, ``align_corners=False``) up to float32
    round-off; a tap outside the map reads a zero, so non-finite values outside a cell's footprint stay
    hidden as in ``grid_sample``. The result is channels-last whatever ``x``'s layout (a transposition to
    contiguous costs about what the gather saves; convert the smaller tensors downstream instead).

    Args:
        x: ``n c h w`` features, any memory format (half precision is sampled in float32).
        coords: ``n oh ow 2`` sampling grid of :func:`bev_sampling_grid` (float64, ``grid_sample``
            convention).

    Returns:
        ``n c oh ow`` in ``x``'s dtype, channels-last in memory.
    """
    n, c, h, w = x.shape
    oh, ow = coords.shape[1:3]
    index, weight = _bilinear_taps(coords, h, w)
    dtype = torch.promote_types(x.dtype, torch.float32)
    # n (h + 4) (w + 4) c: zeros around every map
    table = F.pad(x.to(dtype).permute(0, 2, 3, 1), (0, 0, _PAD, _PAD, _PAD, _PAD))
    out = F.embedding_bag(index, table.reshape(-1, c), per_sample_weights=weight.to(dtype), mode="sum")
    return out.to(x.dtype).view(n, oh, ow, c).permute(0, 3, 1, 2)


_PAD = 2
"""Zeros around each map in :func:`sample_bilinear`'s table: positions clamped to [-2, size] keep taps in."""


def _bilinear_taps(coords: torch.Tensor, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Rows of the padded ``n (h + 4) (w + 4)`` table and weights of the 4 bilinear taps of every cell.

    Returns ``(n oh ow) 4`` int32 rows and float32 weights, taps (y0, x0), (y0, x1), (y1, x0), (y1, x1).
    A position beyond the map's zero padding is clamped to it: its four taps all read zeros.
    """
    n, oh, ow = coords.shape[:3]
    dev = coords.device
    # x and y planes (2 n oh ow), grid_sample's unnormalisation (align_corners=False): ((g + 1) size - 1) / 2
    p = coords.to(torch.float64).permute(3, 0, 1, 2).contiguous()
    for plane, size in zip(p, (w, h), strict=True):
        plane.mul_(size / 2).add_(size / 2 - 0.5).clamp_(-_PAD, size)
    p0 = p.floor()
    fx, fy = (p - p0).to(torch.float32).view(2, -1)
    x0, y0 = p0.to(torch.int32).add_(_PAD)
    padded_w = w + 2 * _PAD
    rows = (h + 2 * _PAD) * padded_w  # of a frame
    base = torch.arange(0, n * rows, rows, dtype=torch.int32, device=dev).view(n, 1, 1)
    r00 = y0.mul_(padded_w).add_(x0).add_(base).view(-1, 1)  # (n oh ow) 1
    index = r00 + torch.tensor([0, 1, padded_w, padded_w + 1], dtype=torch.int32, device=dev)
    gy, gx = 1.0 - fy, 1.0 - fx
    weight = torch.empty((n * oh * ow, 4), dtype=torch.float32, device=dev)
    for k, (a, b) in enumerate(((gy, gx), (gy, fx), (fy, gx), (fy, fx))):
        torch.mul(a, b, out=weight[:, k])
    return index, weight


def image_sampling_grid(
    img_from_bev: torch.Tensor,
    grid: BEVGrid,
    image_hw: tuple[int, int],
    out_hw: tuple[int, int],
    min_depth: float = MIN_DEPTH,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where every pixel of an ``out_hw`` image-plane map (covering the image) looks on the BEV grid.

    Inverts the homography: for pixel ``q``, ``p = H^-1 q`` and the ground point is ``p / p_3`` at depth
    ``1 / p_3``, so pixels whose ray misses the ground in front of the camera (sky, above the horizon) are
    rejected exactly.

    Returns:
        ``coords`` ``n oh ow 2`` (``grid_sample`` convention on the BEV grid) and ``mask`` ``n oh ow`` bool
        (the ray hits the ground in front of the camera inside the grid).
    """
    height, width = image_hw
    oh, ow = out_hw
    dev = img_from_bev.device
    v = (torch.arange(oh, dtype=torch.float64, device=dev) + 0.5) * (height / oh) - 0.5
    u = (torch.arange(ow, dtype=torch.float64, device=dev) + 0.5) * (width / ow) - 0.5
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    q = torch.stack([uu, vv, torch.ones_like(uu)], dim=-1)  # oh ow 3
    bev_from_img = torch.linalg.inv(img_from_bev.to(torch.float64))
    p = torch.einsum("nij,hwj->nhwi", bev_from_img, q)
    w3 = p[..., 2]
    front = (w3 > 0) & (w3 < 1.0 / min_depth)
    safe = torch.where(front, w3, torch.ones_like(w3))
    x, z = p[..., 0] / safe, p[..., 1] / safe
    gx = _normalise((x - grid.x_min) / grid.resolution, grid.width)
    gy = _normalise((z - grid.z_min) / grid.resolution, grid.height)
    mask = front & (gx >= -1) & (gx < 1) & (gy >= -1) & (gy < 1)
    coords = torch.stack([gx, gy], dim=-1)
    coords = torch.where(mask[..., None], coords, torch.full_like(coords, -2.0))
    return coords, mask


def warp_bev_to_image(
    bev: torch.Tensor,
    img_from_bev: torch.Tensor,
    grid: BEVGrid,
    image_hw: tuple[int, int],
    out_hw: tuple[int, int],
    mode: str = "nearest",
    min_depth: float = MIN_DEPTH,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Warp BEV tensors into the image plane (image-level labels, back-projected predictions).

    Args:
        bev: ``n c gh gw`` on ``grid`` (an integer or bool tensor comes back rounded to its dtype).
        img_from_bev: ``n 3 3`` reference-BEV -> image homographies for images of size ``image_hw``.
        grid: the BEV grid of ``bev``.
        image_hw: ``(H, W)`` of the full-size image, pixels.
        out_hw: size of the output map (any stride of the image).
        mode: ``grid_sample``'s interpolation (``nearest`` keeps labels crisp).
        min_depth: pixels whose ground point is closer than this (metres) are invalid.

    Returns:
        ``n c oh ow`` (0 where the ray misses the grid) and ``n 1 oh ow`` bool validity mask.
    """
    coords, mask = image_sampling_grid(img_from_bev, grid, image_hw, out_hw, min_depth)
    src = bev if bev.is_floating_point() else bev.float()
    out = _grid_sample(src, coords, mode, "zeros")
    out = out * mask[:, None].to(out.dtype)
    if not bev.is_floating_point():
        out = out.round().to(bev.dtype)
    return out, mask[:, None]


def warp_bev_to_bev(
    bev: torch.Tensor,
    dst_from_src: torch.Tensor,
    src_grid: BEVGrid,
    dst_grid: BEVGrid,
    mode: str = "bilinear",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Resample BEV maps between two ground frames (e.g. frame n's BEV -> the reference BEV, post-mean).

    Args:
        bev: ``n c sh sw`` on ``src_grid``.
        dst_from_src: ``n 3 3`` affine from BEV metres of the source frame to those of the destination
            (``bev_from_bev``).
        src_grid: the grid of ``bev``.
        dst_grid: the grid to sample, in the destination frame.
        mode: ``grid_sample``'s interpolation (``bilinear``, ``nearest``).

    Returns:
        ``n c dh dw`` on ``dst_grid`` (0 outside ``src_grid``) and ``n 1 dh dw`` bool coverage mask.
    """
    p = dst_grid.cell_points(device=bev.device)  # dh dw 3
    src_from_dst = torch.linalg.inv(dst_from_src.to(torch.float64))
    q = torch.einsum("nij,hwj->nhwi", src_from_dst, p)
    gx = _normalise((q[..., 0] - src_grid.x_min) / src_grid.resolution, src_grid.width)
    gy = _normalise((q[..., 1] - src_grid.z_min) / src_grid.resolution, src_grid.height)
    mask = (gx >= -1) & (gx < 1) & (gy >= -1) & (gy < 1)
    coords = torch.stack([gx, gy], dim=-1)
    out = _grid_sample(bev, coords, mode, "border")
    out = out * mask[:, None].to(out.dtype)
    return out, mask[:, None]


def resample_bev(
    x: torch.Tensor, src_grid: BEVGrid, dst_grid: BEVGrid, mode: str = "bilinear"
) -> torch.Tensor:
    """Sample ``x`` (``n c sh sw`` on ``src_grid``) at the cells of ``dst_grid`` (same frame, any stride).

    Crops and upsamples in one exact step, e.g. the BEV decoder's stride-4 extended grid -> the target grid
    at full resolution. Cells outside ``src_grid`` take the border value.
    """
    dev = x.device
    gx = _normalise((dst_grid.x_coords(device=dev) - src_grid.x_min) / src_grid.resolution, src_grid.width)
    gy = _normalise((dst_grid.z_coords(device=dev) - src_grid.z_min) / src_grid.resolution, src_grid.height)
    yy, xx = torch.meshgrid(gy, gx, indexing="ij")
    coords = torch.stack([xx, yy], dim=-1).expand(x.shape[0], -1, -1, -1)
    return _grid_sample(x, coords, mode, "border")

"""Visibility masks on the BEV grid: PON's horizontal FOV, the true FOV, LiDAR occlusion (docs/protocol.md).

All masks are ``(h, w)`` bool arrays on a :class:`~bevlab.geometry.BEVGrid` in the camera's own BEV frame
(x right, z forward), row 0 nearest. numpy only (label generation does not import torch).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from bevlab.data.labels.frames import fov_mask, grid_coords, img_from_bev
from bevlab.geometry.grid import BEVGrid


def horizontal_fov_mask(intrinsics: np.ndarray, image_width: int, grid: BEVGrid) -> np.ndarray:
    """PON's FOV rule: cells whose column ``u = x / z * fu + cu`` lies in ``[0, image_width)``.

    Only the horizontal extent counts (rows below the image's bottom edge stay visible). Used for PON's ignore
    bit, so that bevlab's PON files are bit-compatible with PON's own.
    """
    return _horizontal_fov(float(intrinsics[0, 0]), float(intrinsics[0, 2]), int(image_width), grid).copy()


@lru_cache(maxsize=64)
def _horizontal_fov(fu: float, cu: float, image_width: int, grid: BEVGrid) -> np.ndarray:
    x, z = grid_coords(grid)
    u = x / z[:, None] * fu + cu
    return (u >= 0) & (u < image_width)


def true_fov_mask(
    intrinsics: np.ndarray, world_from_cam: np.ndarray, image_hw: tuple[int, int], grid: BEVGrid
) -> np.ndarray:
    """``(h, w)`` bool FOV of docs/protocol.md ("Frames and grid") on the camera's own BEV grid.

    A cell is in it when its ground point is in front of the camera (depth > 0.1 m) and projects into the
    image of size ``image_hw`` = (H, W).
    """
    h = img_from_bev(np.asarray(intrinsics, dtype=np.float64), np.asarray(world_from_cam, dtype=np.float64))
    return fov_mask(h, grid, image_hw)


def occlusion_mask(points_cam: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """PON's LiDAR occlusion: ``(h, w)`` bool, True where no LiDAR ray reaches the cell.

    ``points_cam`` ``(n, 3)``: one keyframe sweep in the camera frame (x right, y down, z forward). Points are
    binned by ``x / z`` in bins ``grid.resolution / grid.z_max`` wide (nearest bin); each bin keeps its
    maximum depth ``z`` (0 without returns); a cell is occluded when the maximum depth of its bin is smaller
    than its own ``z``, so a bin with no return occludes its whole ray. The arithmetic is PON's, in float64,
    including its bin range (points of bin 0 are dropped), so masks are bit-identical to PON's generator.
    """
    pts = np.asarray(points_cam, dtype=np.float64)
    x1, x2, z2 = grid.x_min, grid.x_max, grid.z_max
    ray_width = grid.resolution / z2
    ray_offset = x1 / ray_width
    num_rays = int((x2 - x1) / ray_width)
    depth = pts[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ray = np.round(pts[:, 0] / depth / ray_width - ray_offset)
    keep = (ray > 0) & (ray < num_rays) & (depth > 0)
    max_depth = np.zeros(num_rays)
    np.maximum.at(max_depth, ray[keep].astype(np.int64), depth[keep])
    cell_ray, z = _cell_rays(grid)
    return max_depth[cell_ray] < z


@lru_cache(maxsize=8)
def _cell_rays(grid: BEVGrid) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's ray bin ``(h, w)`` (PON's, clipped to the bins) and the rows' ``z`` ``(h, 1)``."""
    ray_width = grid.resolution / grid.z_max
    ray_offset = grid.x_min / ray_width
    num_rays = int((grid.x_max - grid.x_min) / ray_width)
    x, z = grid_coords(grid)
    z = z[:, None]
    cell_ray = np.round(x / z / ray_width - ray_offset).astype(np.int64)
    cell_ray = np.clip(cell_ray, 0, num_rays - 1)
    cell_ray.flags.writeable = False
    z.flags.writeable = False
    return cell_ray, z

"""The label generator's geometry in numpy: poses, the camera's own BEV frame, the exact FOV.

Label generation runs without torch (importing it costs seconds, more than labelling a thousand keyframes), so
the few functions of :mod:`bevlab.geometry` it needs are here in numpy float64, computing operation for
operation what the torch functions compute: the same products summed in the same order, elementwise IEEE
arithmetic otherwise, hence bit-identical results (tested against :mod:`bevlab.geometry`). Shapes are single
matrices, no batch dimensions.
"""

from __future__ import annotations

import numpy as np

from bevlab.geometry.grid import BEVGrid

MIN_DEPTH = 0.1
"""Ground points closer than this (metres, along the optical axis) are outside the FOV
(:data:`bevlab.geometry.MIN_DEPTH`)."""


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` of small matrices with every sum taken in index order, as torch's CPU kernel does for them.

    numpy's BLAS may fuse or reorder the products: results then differ in the last bit.
    """
    out = a[:, 0, None] * b[None, 0, :]
    for k in range(1, a.shape[1]):
        out = out + a[:, k, None] * b[None, k, :]
    return out


def quaternion_to_matrix(q_wxyz) -> np.ndarray:
    """``(3, 3)`` rotation of a quaternion ``w, x, y, z`` of any norm > 0 (as bevlab.geometry's).

    Raises:
        ValueError: not 4 numbers, zero or not finite.
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f"quaternion_to_matrix: expected 4 numbers w x y z, got shape {q.shape}")
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not np.isfinite(q).all() or norm < 1e-12:
        raise ValueError("quaternion_to_matrix: quaternion is zero or not finite")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rigid_from_nuscenes(translation, rotation_wxyz) -> np.ndarray:
    """``(4, 4)`` of a nuScenes ``ego_pose`` / ``calibrated_sensor`` record (as bevlab.geometry's)."""
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(rotation_wxyz)
    out[:3, 3] = np.asarray(translation, dtype=np.float64)
    return out


def invert_rigid(a_from_b: np.ndarray) -> np.ndarray:
    """``b_from_a`` of a ``(4, 4)`` rigid transform ``a_from_b``: ``R^T, -R^T t`` (as bevlab.geometry's)."""
    r_t = a_from_b[:3, :3].T
    out = np.zeros((4, 4))
    out[:3, :3] = r_t
    out[:3, 3:] = matmul(-r_t, a_from_b[:3, 3:])
    out[3, 3] = 1.0
    return out


def ground_from_bev(world_from_cam: np.ndarray) -> np.ndarray:
    """``(4, 3)``: the camera's BEV ``(x, z, 1)`` -> homogeneous world ground ``(X, Y, 0, 1)``.

    PON's affine lift (:func:`bevlab.geometry.ground_from_bev`).
    """
    out = np.zeros((4, 3))
    out[:2, 0] = world_from_cam[:2, 0]
    out[:2, 1] = world_from_cam[:2, 2]
    out[:2, 2] = world_from_cam[:2, 3]
    out[3, 2] = 1.0
    return out


def ground2d_from_bev(world_from_cam: np.ndarray) -> np.ndarray:
    """``(3, 3)`` affine: the camera's BEV ``(x, z, 1)`` -> world ground ``(X, Y, 1)``."""
    return ground_from_bev(world_from_cam)[[0, 1, 3]]


_LAST_ROW = np.array([0.0, 0.0, 1.0])
_LAST_ROW_TOLERANCE = 1e-08 + 1e-05 * np.abs(_LAST_ROW)


def img_from_bev(intrinsics: np.ndarray, world_from_cam: np.ndarray) -> np.ndarray:
    """``(3, 3)`` homography: the camera's own BEV ``(x, z, 1)`` -> its pixels.

    :func:`bevlab.geometry.img_from_bev` with the camera as its own reference.

    Raises:
        ValueError: the last row of ``intrinsics`` is not ``(0, 0, 1)``.
    """
    k = np.asarray(intrinsics, dtype=np.float64)
    # np.allclose(k[2], [0, 0, 1]) (its default tolerances), without its overhead
    if not bool(np.all(np.abs(k[2] - _LAST_ROW) <= _LAST_ROW_TOLERANCE)):
        raise ValueError("img_from_bev: the last row of the intrinsics must be (0, 0, 1)")
    cam_from_bev = matmul(invert_rigid(world_from_cam), ground_from_bev(world_from_cam))[:3]
    return matmul(k, cam_from_bev)


def grid_coords(grid: BEVGrid) -> tuple[np.ndarray, np.ndarray]:
    """``x`` of every column ``(w,)`` and ``z`` of every row ``(h,)``, metres (as ``BEVGrid.x_coords``)."""
    x = grid.x_min + grid.resolution * np.arange(grid.width, dtype=np.float64)
    z = grid.z_min + grid.resolution * np.arange(grid.height, dtype=np.float64)
    return x, z


def fov_mask(
    img_from_bev_: np.ndarray, grid: BEVGrid, image_hw: tuple[int, int], min_depth: float = MIN_DEPTH
) -> np.ndarray:
    """``(h, w)`` bool: cells whose ground point is in front of the camera and projects into the image.

    In front: more than ``min_depth`` metres along the optical axis; the image has size ``image_hw``
    (:func:`bevlab.geometry.fov_mask`).
    """
    x, z = grid_coords(grid)
    x, z = x[None, :], z[:, None]
    h = img_from_bev_
    height, width = image_hw
    if min_depth < 1e-12:
        u, v, depth = (h[i, 0] * x + h[i, 1] * z + h[i, 2] for i in range(3))  # h w each
        safe = np.where(np.abs(depth) < 1e-12, 1e-12, depth)
        u, v = u / safe, v / safe
        return (depth > min_depth) & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    # the same arithmetic in place; where the depth exceeds min_depth >= 1e-12 it is its own safe divisor,
    # elsewhere the cell is outside whatever u and v are
    depth = h[2, 0] * x + h[2, 1] * z
    depth += h[2, 2]
    mask = depth > min_depth
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for i, size in ((0, width), (1, height)):
            coord = h[i, 0] * x + h[i, 1] * z
            coord += h[i, 2]
            coord /= depth
            mask &= coord >= -0.5
            mask &= coord < size - 0.5
    return mask


__all__ = [
    "MIN_DEPTH",
    "fov_mask",
    "grid_coords",
    "ground2d_from_bev",
    "ground_from_bev",
    "img_from_bev",
    "invert_rigid",
    "matmul",
    "quaternion_to_matrix",
    "rigid_from_nuscenes",
]

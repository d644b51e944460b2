"""Rigid transforms between world, ego and sensor frames.

Naming: ``a_from_b`` maps coordinates in frame ``b`` to frame ``a`` (4x4 homogeneous, float64), so
``world_from_cam = world_from_ego @ ego_from_cam``. All functions are batched over leading dimensions.

Frames used by bevlab:
- *world*: a ground frame whose plane ``z = 0`` is the road (nuScenes: the global map frame, where every
  ego pose has z = 0; Argoverse 2: the reference frame's ego frame, so hills are handled per reference);
- *ego*: the vehicle frame of a frame's timestamp (x forward, y left, z up);
- *cam*: the camera frame (OpenCV: x right, y down, z forward).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

ArrayLike = torch.Tensor | np.ndarray | Sequence[float]


def _as_f64(x: ArrayLike) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).to(torch.float64)


def quaternion_to_matrix(q_wxyz: ArrayLike) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)`` ordered w, x, y, z (any norm > 0)."""
    q = _as_f64(q_wxyz)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternion_to_matrix: expected (..., 4) w x y z, got shape {tuple(q.shape)}")
    norm = q.norm(dim=-1, keepdim=True)
    if not torch.isfinite(q).all() or (norm < 1e-12).any():
        raise ValueError("quaternion_to_matrix: quaternion is zero or not finite")
    w, x, y, z = (q / norm).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def rigid(rotation: ArrayLike, translation: ArrayLike) -> torch.Tensor:
    """4x4 transforms ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    r, t = _as_f64(rotation), _as_f64(translation)
    if r.shape[-2:] != (3, 3) or t.shape[-1] != 3:
        raise ValueError(
            f"rigid: expected (..., 3, 3) and (..., 3), got {tuple(r.shape)} and {tuple(t.shape)}"
        )
    # numpy's broadcast_shapes: torch's imports sympy on first use (about a second per process)
    batch = np.broadcast_shapes(tuple(r.shape[:-2]), tuple(t.shape[:-1]))
    out = torch.zeros(*batch, 4, 4, dtype=torch.float64)
    out[..., :3, :3] = r
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def rigid_from_nuscenes(translation: ArrayLike, rotation_wxyz: ArrayLike) -> torch.Tensor:
    """A nuScenes ``ego_pose`` / ``calibrated_sensor`` record (translation, rotation w x y z) as 4x4.

    ``ego_pose`` gives ``world_from_ego``; ``calibrated_sensor`` gives ``ego_from_sensor``.
    """
    return rigid(quaternion_to_matrix(rotation_wxyz), translation)


def rigid_from_av2(qw: ArrayLike, qx: ArrayLike, qy: ArrayLike, qz: ArrayLike,
                   tx_m: ArrayLike, ty_m: ArrayLike, tz_m: ArrayLike) -> torch.Tensor:
    """An Argoverse 2 SE3 row (``qw..qz``, ``tx_m..tz_m``) as 4x4.

    ``city_SE3_egovehicle.feather`` gives ``city_from_ego``; ``egovehicle_SE3_sensor.feather`` gives
    ``ego_from_sensor``.
    """
    q = torch.stack([_as_f64(v) for v in (qw, qx, qy, qz)], dim=-1)
    t = torch.stack([_as_f64(v) for v in (tx_m, ty_m, tz_m)], dim=-1)
    return rigid(quaternion_to_matrix(q), t)


def invert_rigid(a_from_b: torch.Tensor) -> torch.Tensor:
    """``b_from_a`` from ``a_from_b`` (exact for rigid transforms: R^T, -R^T t)."""
    r = a_from_b[..., :3, :3]
    t = a_from_b[..., :3, 3:]
    out = torch.zeros_like(a_from_b)
    out[..., :3, :3] = r.transpose(-1, -2)
    out[..., :3, 3:] = -r.transpose(-1, -2) @ t
    out[..., 3, 3] = 1.0
    return out


def transform_points(a_from_b: torch.Tensor, points_b: torch.Tensor) -> torch.Tensor:
    """Apply ``(..., 4, 4)`` to points ``(..., n, 3)`` -> ``(..., n, 3)``."""
    return points_b @ a_from_b[..., :3, :3].transpose(-1, -2) + a_from_b[..., None, :3, 3]

"""Sensor rigs: the front camera (nuScenes CAM_FRONT or Argoverse 2 ring_front_center) and the roof LiDAR.

Intrinsics are the real cameras' at their real size, scaled to the image size with
``bevlab.geometry.scale_intrinsics``. Extrinsics (``ego_from_sensor``, ego frame x forward, y left, z up with
the origin on the ground) are the real ones with a small per-scene perturbation: the camera pitch varies by a
degree or two around level, like a real mount after recalibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bevlab.geometry import scale_intrinsics

NUSCENES_CAMERA = {
    "size": (900, 1600),
    "K": [[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]],
    "translation": (1.70, 0.016, 1.51),
}
AV2_CAMERA = {
    "size": (2048, 1550),
    "K": [[1776.04, 0.0, 777.99], [0.0, 1776.04, 1013.52], [0.0, 0.0, 1.0]],
    "translation": (1.635, 0.003, 1.40),
}
NUSCENES_LIDAR = {
    "translation": (0.943713, 0.0, 1.84023),
    "yaw": -np.pi / 2,
    "elevations_deg": np.linspace(-30.67, 10.67, 32),
    "max_range": 80.0,
}
AV2_LIDAR = {
    "translation": (1.35, 0.0, 1.95),
    "yaw": 0.0,
    "elevations_deg": np.linspace(-25.0, 15.0, 32),
    "max_range": 100.0,
}

# camera axes (x right, y down, z forward) in the ego frame (x forward, y left, z up)
_EGO_FROM_CAM_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rotation_z(angle: float) -> np.ndarray:
    """``(3, 3)`` right-handed rotation by ``angle`` radians about z (counter-clockwise seen from above)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_y(angle: float) -> np.ndarray:
    """``(3, 3)`` right-handed rotation by ``angle`` radians about y."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_x(angle: float) -> np.ndarray:
    """``(3, 3)`` right-handed rotation by ``angle`` radians about x."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rigid(rotation: np.ndarray, translation) -> np.ndarray:
    """The ``(4, 4)`` rigid transform of a ``(3, 3)`` rotation and a ``(3,)`` translation (metres)."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    """``(w, x, y, z)`` unit quaternion of a rotation matrix (w >= 0)."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def yaw_quaternion(yaw: float | np.ndarray) -> np.ndarray:
    """``(..., 4)`` w, x, y, z of rotations about z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], -1)


@dataclass
class Rig:
    """A front camera and a roof LiDAR on the ego vehicle."""

    intrinsics: np.ndarray
    """``(3, 3)`` K of the written images."""
    image_size: tuple[int, int]
    """(H, W) of the written images."""
    ego_from_cam: np.ndarray
    ego_from_lidar: np.ndarray
    elevations: np.ndarray
    """``(32,)`` beam elevations, radians."""
    azimuths: int
    max_range: float
    ring_phase: np.ndarray
    """``(32,)`` azimuth offset of every beam, as a fraction of the firing step."""


def make_rig(fmt: str, image_size: tuple[int, int], azimuths: int, rng: np.random.Generator) -> Rig:
    """The rig of one scene for ``fmt`` ``"nuscenes"`` or ``"av2"`` (perturbation drawn from ``rng``)."""
    cam, lidar = (NUSCENES_CAMERA, NUSCENES_LIDAR) if fmt == "nuscenes" else (AV2_CAMERA, AV2_LIDAR)
    k = scale_intrinsics(torch.tensor(cam["K"], dtype=torch.float64), cam["size"], tuple(image_size)).numpy()
    pitch = np.deg2rad(rng.uniform(-0.5, 2.0))  # positive: looking down
    roll = np.deg2rad(rng.normal(0.0, 0.3))
    yaw = np.deg2rad(rng.normal(0.0, 0.4))
    rotation = rotation_z(yaw) @ rotation_y(pitch) @ rotation_x(roll) @ _EGO_FROM_CAM_LEVEL
    translation = np.array(cam["translation"]) + rng.normal(0.0, [0.03, 0.01, 0.03])
    return Rig(
        intrinsics=k,
        image_size=(int(image_size[0]), int(image_size[1])),
        ego_from_cam=rigid(rotation, translation),
        ego_from_lidar=rigid(rotation_z(lidar["yaw"]), lidar["translation"]),
        elevations=np.deg2rad(lidar["elevations_deg"]),
        azimuths=int(azimuths),
        max_range=float(lidar["max_range"]),
        ring_phase=rng.uniform(0.0, 1.0, 32),
    )


def world_from_ego(xy: np.ndarray, yaw: float) -> np.ndarray:
    """4x4 pose of an ego vehicle standing on the ground at ``xy`` with heading ``yaw``."""
    return rigid(rotation_z(float(yaw)), [float(xy[0]), float(xy[1]), 0.0])

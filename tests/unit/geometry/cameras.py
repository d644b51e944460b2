"""Random but plausible cameras for geometry tests, built with plain numpy (independent of bevlab)."""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# camera axes (x right, y down, z forward) expressed in the ego frame (x forward, y left, z up)
EGO_FROM_CAM_AXES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def make_camera(
    height: float = 1.5,
    pitch: float = 0.0,
    roll: float = 0.0,
    yaw: float = 0.0,
    ego_xy: tuple[float, float] = (0.0, 0.0),
    ego_yaw: float = 0.0,
) -> np.ndarray:
    """world_from_cam (4x4) of a forward camera on an ego car standing on the ground plane z = 0.

    pitch > 0 tilts the camera down; yaw rotates it left around the ego's z axis.
    """
    world_from_ego = np.eye(4)
    world_from_ego[:3, :3] = rot_z(ego_yaw)
    world_from_ego[:2, 3] = ego_xy
    ego_from_cam = np.eye(4)
    # rotate the camera in the ego frame: yaw about z, pitch about the lateral axis (y), roll about x
    ego_from_cam[:3, :3] = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll) @ EGO_FROM_CAM_AXES
    ego_from_cam[:3, 3] = [1.5, 0.0, height]
    return world_from_ego @ ego_from_cam


def make_intrinsics(
    fx: float = 1266.4, fy: float | None = None, cx: float = 816.3, cy: float = 491.5
) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fx if fy is None else fy, cy], [0.0, 0.0, 1.0]])


def bev_to_world_ground(world_from_cam_ref: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """PON's map written out by hand: BEV (x, z) -> world (X, Y, 0), (..., 3)."""
    r, t = world_from_cam_ref[:3, :3], world_from_cam_ref[:3, 3]
    X = r[0, 0] * x + r[0, 2] * z + t[0]
    Y = r[1, 0] * x + r[1, 2] * z + t[1]
    return np.stack([X, Y, np.zeros_like(X)], axis=-1)


def project(
    k: np.ndarray, world_from_cam: np.ndarray, points_world: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection by hand: returns (uv (..., 2), depth (...))."""
    cam_from_world = np.linalg.inv(world_from_cam)
    pc = points_world @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    uvw = pc @ k.T
    return uvw[..., :2] / uvw[..., 2:3], pc[..., 2]

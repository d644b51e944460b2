"""Test helpers for Argoverse 2 data: a mirror of a real log with placeholder images, and geometry by hand.

The public Argoverse 2 sample log has no camera images. :func:`mirror_with_placeholder_images` links the log's
files into a temporary folder and writes a uniform grey JPEG of the camera's size next to each LiDAR sweep, at
the first pose timestamp after the sweep (a real sensor timestamp a few ms later, so av2's synchronisation has
something to do). The placeholders only stand in for the image's timestamp and size: no test reads their
pixels as if they were real.

The geometry here is written out with pandas, pyquaternion and numpy only (no bevlab, no av2), so that tests
can compare bevlab's labels with numbers computed independently from the feather tables.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

CAMERA = "ring_front_center"
X = np.broadcast_to(-25.0 + 0.25 * np.arange(200), (196, 200))
"""BEV x of every cell (PON's cell convention: the cell IS the point)."""
Z = np.broadcast_to(1.0 + 0.25 * np.arange(196)[:, None], (196, 200))


def mirror_with_placeholder_images(src_split: Path, dst_split: Path, log_id: str) -> dict[int, int]:
    """Mirror ``src_split/log_id`` into ``dst_split`` with placeholder images; ``{lidar_ts: image_ts}``."""
    src, dst = Path(src_split) / log_id, Path(dst_split) / log_id
    (dst / "sensors").mkdir(parents=True)
    for name in ("annotations.feather", "calibration", "city_SE3_egovehicle.feather", "map"):
        os.symlink(src / name, dst / name)
    os.symlink(src / "sensors" / "lidar", dst / "sensors" / "lidar")
    h, w = image_hw(src)
    poses = np.sort(pd.read_feather(src / "city_SE3_egovehicle.feather")["timestamp_ns"].to_numpy())
    cams = dst / "sensors" / "cameras" / CAMERA
    cams.mkdir(parents=True)
    out = {}
    for sweep in sorted((src / "sensors" / "lidar").glob("*.feather")):
        lidar_ts = int(sweep.stem)
        image_ts = int(poses[np.searchsorted(poses, lidar_ts, side="right")])
        assert 0 < image_ts - lidar_ts < 16_000_000  # within av2's half camera period
        cv2.imwrite(str(cams / f"{image_ts}.jpg"), np.full((h, w, 3), 128, np.uint8))
        out[lidar_ts] = image_ts
    return out


def se3(row) -> np.ndarray:
    """4x4 from a feather row with qw..qz, tx_m..tz_m."""
    from pyquaternion import Quaternion

    m = np.eye(4)
    m[:3, :3] = Quaternion(row["qw"], row["qx"], row["qy"], row["qz"]).rotation_matrix
    m[:3, 3] = [row["tx_m"], row["ty_m"], row["tz_m"]]
    return m


def image_hw(log_dir: Path) -> tuple[int, int]:
    k = pd.read_feather(Path(log_dir) / "calibration" / "intrinsics.feather").set_index("sensor_name")
    return int(k.loc[CAMERA, "height_px"]), int(k.loc[CAMERA, "width_px"])


def intrinsics(log_dir: Path) -> np.ndarray:
    k = pd.read_feather(Path(log_dir) / "calibration" / "intrinsics.feather").set_index("sensor_name")
    r = k.loc[CAMERA]
    return np.array([[r["fx_px"], 0, r["cx_px"]], [0, r["fy_px"], r["cy_px"]], [0, 0, 1.0]])


def city_from_ego(log_dir: Path, ts: int) -> np.ndarray:
    poses = pd.read_feather(Path(log_dir) / "city_SE3_egovehicle.feather")
    return se3(poses[poses["timestamp_ns"] == ts].iloc[0])


def ego_from_cam(log_dir: Path) -> np.ndarray:
    ext = pd.read_feather(Path(log_dir) / "calibration" / "egovehicle_SE3_sensor.feather")
    return se3(ext[ext["sensor_name"] == CAMERA].iloc[0])


def ground_height(log_dir: Path, xy: np.ndarray) -> float:
    """The map's ground height at city ``xy``: raster pixel = trunc(s (R xy + t)), value array[row, col]."""
    map_dir = Path(log_dir) / "map"
    sim2 = json.loads(next(map_dir.glob("*___img_Sim2_city.json")).read_text())
    array = np.load(next(map_dir.glob("*_ground_height_surface____*.npy")))
    col, row = (sim2["s"] * (np.reshape(sim2["R"], (2, 2)) @ np.asarray(xy[:2]) + sim2["t"])).astype(int)
    return float(array[row, col])


def city_from_ground(log_dir: Path, ts: int) -> np.ndarray:
    """The ego frame at ``ts`` lowered along its z onto the map's ground (bevlab's ground frame)."""
    pose = city_from_ego(log_dir, ts)
    lower = np.eye(4)
    lower[2, 3] = -(pose[2, 3] - ground_height(log_dir, pose[:2, 3]))
    return pose @ lower


def cells_in(frame_from_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(X, Y)`` of every BEV cell in the camera's ground frame (PON's affine R[:2, [0, 2]] (x, z) + t)."""
    r, t = frame_from_cam[:3, :3], frame_from_cam[:3, 3]
    return r[0, 0] * X + r[0, 2] * Z + t[0], r[1, 0] * X + r[1, 2] * Z + t[1]


def bev_of(ground_from_cam: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Ground ``(X, Y)`` points ``(n, 2)`` -> BEV ``(x, z)`` (the affine inverted)."""
    r, t = ground_from_cam[:3, :3], ground_from_cam[:3, 3]
    a = np.array([[r[0, 0], r[0, 2]], [r[1, 0], r[1, 2]]])
    return np.linalg.solve(a, (np.asarray(xy) - t[:2]).T).T


def cell_of(xz: np.ndarray) -> tuple[int, int] | None:
    """The (row, col) of the cell nearest BEV ``(x, z)``, ``None`` outside the grid."""
    i, j = int(round((xz[1] - 1.0) / 0.25)), int(round((xz[0] + 25.0) / 0.25))
    return (i, j) if 0 <= i < 196 and 0 <= j < 200 else None


def footprint(row) -> np.ndarray:
    """``(4, 3)`` bottom corners of a cuboid row in its frame (length along x, width along y)."""
    m = se3(row)
    a, b, h = row["length_m"] / 2, row["width_m"] / 2, row["height_m"] / 2
    local = np.array([[a, b, -h], [a, -b, -h], [-a, -b, -h], [-a, b, -h]])
    return local @ m[:3, :3].T + m[:3, 3]

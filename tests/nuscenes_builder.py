"""Write tiny datasets in the real nuScenes v1.0 layout for tests (all 13 tables, map expansion v1.3, LiDAR
``.pcd.bin``, JPEG images), so that nuscenes-devkit loads them unchanged.

Everything is described in world metres: map polygons per expansion layer, ego poses, boxes. The LiDAR sweep
of a frame is given in the frame's CAM_FRONT camera frame (easy to reason about occlusion) and stored in the
LIDAR_TOP sensor frame like real data. Camera: nuScenes-like intrinsics scaled to ``image_hw``, mounted 1.5 m
high looking along the ego's x axis.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import shapely
from pyquaternion import Quaternion

LAYERS = (
    "drivable_area",
    "road_segment",
    "road_block",
    "lane",
    "ped_crossing",
    "walkway",
    "stop_line",
    "carpark_area",
)
CAM_HEIGHT = 1.5
EGO_FROM_CAM_AXES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAM_TRANSLATION = (1.7, 0.0, CAM_HEIGHT)
LIDAR_TRANSLATION = (0.9, 0.0, 1.8)


def tok(*parts: object) -> str:
    return hashlib.md5("/".join(map(str, parts)).encode()).hexdigest()


@dataclass
class Box:
    center: tuple[float, float, float]
    """World x, y, z of the box centre."""
    wlh: tuple[float, float, float]
    yaw: float
    category: str = "vehicle.car"


@dataclass
class Frame:
    ego_xy: tuple[float, float] = (0.0, 0.0)
    ego_yaw: float = 0.0
    boxes: list[Box] = field(default_factory=list)
    lidar_cam: np.ndarray | None = None
    """``(n, 3)`` points in the CAM_FRONT frame; ``None``: returns at 60 m on every ray (nothing occluded)."""


@dataclass
class Scene:
    name: str
    frames: list[Frame]
    location: str = "singapore-onenorth"


def intrinsics(image_hw: tuple[int, int]) -> np.ndarray:
    s = image_hw[1] / 1600.0
    return np.array(
        [
            [1266.4 * s, 0.0, 816.3 * s],
            [0.0, 1266.4 * s, 491.5 * s * image_hw[0] / (900 * s)],
            [0.0, 0.0, 1.0],
        ]
    )


def ego_from_cam(pitch: float = 0.0) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    rot_y = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    t = np.eye(4)
    t[:3, :3] = rot_y @ EGO_FROM_CAM_AXES
    t[:3, 3] = CAM_TRANSLATION
    return t


def ego_from_lidar() -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = LIDAR_TRANSLATION
    return t


def world_from_ego(frame: Frame) -> np.ndarray:
    t = np.eye(4)
    c, s = np.cos(frame.ego_yaw), np.sin(frame.ego_yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:2, 3] = frame.ego_xy
    return t


def far_wall(depth: float = 60.0) -> np.ndarray:
    """Returns on every x/z ray of PON's grid at ``depth`` metres (camera frame): nothing is occluded.

    Two points per 0.005-wide bin, a quarter bin either side of its centre (no rounding ties)."""
    ratio = np.arange(-25.0 + 0.00125, 25.0, 0.0025)
    return np.stack([ratio * depth, np.zeros_like(ratio), np.full_like(ratio, depth)], axis=1)


def _record(rot: np.ndarray, trans: Sequence[float]) -> dict:
    q = Quaternion(matrix=rot)
    return {"rotation": [q.w, q.x, q.y, q.z], "translation": [float(v) for v in trans]}


def _map_json(layers: dict[str, list[shapely.Polygon]]) -> dict:
    out: dict = {
        "version": "1.3",
        "canvas_edge": [3000.0, 3000.0],
        "polygon": [],
        "line": [],
        "node": [],
        "road_divider": [],
        "lane_divider": [],
        "traffic_light": [],
        "arcline_path_3": {},
        "connectivity": {},
        "lane_connector": [],
    }
    for layer in LAYERS:
        out[layer] = []

    def ring(coords, key) -> list[str]:
        tokens = []
        for i, (x, y) in enumerate(np.asarray(coords)[:-1, :2]):
            t = tok("node", key, i)
            out["node"].append({"token": t, "x": float(x), "y": float(y)})
            tokens.append(t)
        return tokens

    for layer, polys in layers.items():
        for k, poly in enumerate(polys):
            key = (layer, k)
            ptoken = tok("polygon", *key)
            out["polygon"].append(
                {
                    "token": ptoken,
                    "exterior_node_tokens": ring(poly.exterior.coords, (*key, "ext")),
                    "holes": [
                        {"node_tokens": ring(h.coords, (*key, "hole", j))}
                        for j, h in enumerate(poly.interiors)
                    ],
                }
            )
            rec = {"token": tok(layer, k)}
            if layer == "drivable_area":
                rec["polygon_tokens"] = [ptoken]
            else:
                rec["polygon_token"] = ptoken
            if layer == "lane":
                rec.update(
                    lane_type="CAR",
                    from_edge_line_token=None,
                    to_edge_line_token=None,
                    left_lane_divider_segments=[],
                    right_lane_divider_segments=[],
                )
            if layer == "stop_line":
                rec.update(stop_line_type="STOP_SIGN", ped_crossing_tokens=[], traffic_light_tokens=[])
            out[layer].append(rec)
    return out


def write_dataset(
    root: str | Path,
    scenes: Sequence[Scene],
    maps: dict[str, dict[str, list[shapely.Polygon]]],
    version: str = "v1.0-mini",
    image_hw: tuple[int, int] = (90, 160),
    cameras: Sequence[str] = ("CAM_FRONT",),
    pitch: float = 0.0,
    photo_like: bool = False,
) -> Path:
    """Write the dataset; ``maps`` = {location: {expansion layer: [world polygons]}}. Returns ``root``.

    Images are random noise, or with ``photo_like`` smooth textures that compress and decode like photos."""
    root = Path(root)
    tables: dict[str, list] = {
        name: []
        for name in (
            "category",
            "attribute",
            "visibility",
            "instance",
            "sensor",
            "calibrated_sensor",
            "ego_pose",
            "log",
            "scene",
            "sample",
            "sample_data",
            "sample_annotation",
            "map",
        )
    }
    tables["visibility"] = [
        {"token": str(i), "level": lvl, "description": lvl}
        for i, lvl in enumerate(["v0-40", "v40-60", "v60-80", "v80-100"], start=1)
    ]
    categories: dict[str, str] = {}
    channels = [*cameras, "LIDAR_TOP"]
    for ch in channels:
        tables["sensor"].append(
            {
                "token": tok("sensor", ch),
                "channel": ch,
                "modality": "lidar" if ch == "LIDAR_TOP" else "camera",
            }
        )
    k = intrinsics(image_hw)
    cam_calib = ego_from_cam(pitch)
    for ch in cameras:
        tables["calibrated_sensor"].append(
            {
                "token": tok("calib", ch),
                "sensor_token": tok("sensor", ch),
                **_record(cam_calib[:3, :3], cam_calib[:3, 3]),
                "camera_intrinsic": k.tolist(),
            }
        )
    tables["calibrated_sensor"].append(
        {
            "token": tok("calib", "LIDAR_TOP"),
            "sensor_token": tok("sensor", "LIDAR_TOP"),
            **_record(np.eye(3), LIDAR_TRANSLATION),
            "camera_intrinsic": [],
        }
    )
    locations = sorted({s.location for s in scenes})
    for loc in locations:
        tables["log"].append(
            {
                "token": tok("log", loc),
                "logfile": f"log-{loc}",
                "vehicle": "test",
                "date_captured": "2020-01-01",
                "location": loc,
            }
        )
        tables["map"].append(
            {
                "category": "semantic_prior",
                "token": tok("map", loc),
                "filename": f"maps/{tok('map', loc)}.png",
                "log_tokens": [tok("log", loc)],
            }
        )
        (root / "maps" / "expansion").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "maps" / f"{tok('map', loc)}.png"), np.zeros((4, 4), np.uint8))
        (root / "maps" / "expansion" / f"{loc}.json").write_text(json.dumps(_map_json(maps.get(loc, {}))))

    rng = np.random.default_rng(0)
    t_us = 1_500_000_000_000_000
    for scene in scenes:
        sample_tokens = [tok("sample", scene.name, i) for i in range(len(scene.frames))]
        tables["scene"].append(
            {
                "token": tok("scene", scene.name),
                "log_token": tok("log", scene.location),
                "nbr_samples": len(scene.frames),
                "first_sample_token": sample_tokens[0],
                "last_sample_token": sample_tokens[-1],
                "name": scene.name,
                "description": "",
            }
        )
        for i, frame in enumerate(scene.frames):
            t_us += 500_000
            st = sample_tokens[i]
            tables["sample"].append(
                {
                    "token": st,
                    "timestamp": t_us,
                    "scene_token": tok("scene", scene.name),
                    "prev": sample_tokens[i - 1] if i else "",
                    "next": sample_tokens[i + 1] if i + 1 < len(scene.frames) else "",
                }
            )
            w_e = world_from_ego(frame)
            for ch in channels:
                sd = tok("sd", scene.name, i, ch)
                tables["ego_pose"].append(
                    {"token": sd, "timestamp": t_us, **_record(w_e[:3, :3], w_e[:3, 3])}
                )
                prev = tok("sd", scene.name, i - 1, ch) if i else ""
                nxt = tok("sd", scene.name, i + 1, ch) if i + 1 < len(scene.frames) else ""
                if ch == "LIDAR_TOP":
                    fname = f"samples/LIDAR_TOP/{scene.name}__LIDAR_TOP__{t_us}.pcd.bin"
                    pts_cam = far_wall() if frame.lidar_cam is None else np.asarray(frame.lidar_cam, float)
                    lidar_from_cam = np.linalg.inv(ego_from_lidar()) @ cam_calib
                    pts = pts_cam @ lidar_from_cam[:3, :3].T + lidar_from_cam[:3, 3]
                    data = np.zeros((len(pts), 5), np.float32)
                    data[:, :3] = pts
                    (root / fname).parent.mkdir(parents=True, exist_ok=True)
                    data.tofile(root / fname)
                    h = w = 0
                    fmt = "pcd"
                else:
                    fname = f"samples/{ch}/{scene.name}__{ch}__{t_us}.jpg"
                    (root / fname).parent.mkdir(parents=True, exist_ok=True)
                    if photo_like:
                        yy, xx = np.mgrid[: image_hw[0], : image_hw[1]] / 40.0
                        phase = rng.uniform(0, 6, 3)
                        img = np.stack([np.sin(xx + p) * np.cos(yy * 0.7 + p) for p in phase], axis=-1)
                        img = (127 + 90 * img + rng.normal(0, 6, img.shape)).clip(0, 255).astype(np.uint8)
                    else:
                        img = rng.integers(0, 255, (*image_hw, 3), dtype=np.uint8)
                    cv2.imwrite(str(root / fname), img)
                    h, w = image_hw
                    fmt = "jpg"
                tables["sample_data"].append(
                    {
                        "token": sd,
                        "sample_token": st,
                        "ego_pose_token": sd,
                        "calibrated_sensor_token": tok("calib", ch),
                        "timestamp": t_us,
                        "fileformat": fmt,
                        "is_key_frame": True,
                        "height": h,
                        "width": w,
                        "filename": fname,
                        "prev": prev,
                        "next": nxt,
                    }
                )
            for j, box in enumerate(frame.boxes):
                if box.category not in categories:
                    categories[box.category] = tok("category", box.category)
                    tables["category"].append(
                        {"token": categories[box.category], "name": box.category, "description": ""}
                    )
                at, it = tok("ann", scene.name, i, j), tok("inst", scene.name, i, j)
                tables["instance"].append(
                    {
                        "token": it,
                        "category_token": categories[box.category],
                        "nbr_annotations": 1,
                        "first_annotation_token": at,
                        "last_annotation_token": at,
                    }
                )
                q = Quaternion(axis=[0, 0, 1], angle=box.yaw)
                tables["sample_annotation"].append(
                    {
                        "token": at,
                        "sample_token": st,
                        "instance_token": it,
                        "visibility_token": "4",
                        "attribute_tokens": [],
                        "translation": list(box.center),
                        "size": list(box.wlh),
                        "rotation": [q.w, q.x, q.y, q.z],
                        "prev": "",
                        "next": "",
                        "num_lidar_pts": 10,
                        "num_radar_pts": 0,
                    }
                )
    if not tables["category"]:
        tables["category"].append(
            {"token": tok("category", "vehicle.car"), "name": "vehicle.car", "description": ""}
        )
    (root / version).mkdir(parents=True, exist_ok=True)
    for name, rows in tables.items():
        (root / version / f"{name}.json").write_text(json.dumps(rows))
    return root


def world_from_camera(frame: Frame, pitch: float = 0.0) -> np.ndarray:
    return world_from_ego(frame) @ ego_from_cam(pitch)

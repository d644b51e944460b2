"""Write the world in the Argoverse 2 sensor-dataset layout that ``AV2SensorDataLoader`` reads.

``ArgoverseStaticMap`` reads the maps of each log.

``<root>/<train|val>/<log_id>/``: ``annotations.feather`` (cuboids per LiDAR sweep, ego frame),
``city_SE3_egovehicle.feather`` (a pose per sweep, z = 0: no hills), ``calibration/intrinsics.feather`` and
``calibration/egovehicle_SE3_sensor.feather`` (ring_front_center, up_lidar, down_lidar), ``map/`` (vector map
with drivable areas, pedestrian crossings and lane segments around the log; a flat ground-height raster and
its Sim(2)), ``sensors/cameras/ring_front_center/<ts>.jpg`` (portrait) and ``sensors/lidar/<ts>.feather`` (ego
frame, float16 like the real sweeps). LiDAR at 10 Hz; the camera fires with the LiDAR (same timestamp).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from shapely.geometry import Polygon, box

from bevlab.data.synth.io import encode_image, write_feather, write_json
from bevlab.data.synth.layout import AV2_CITIES, Location
from bevlab.data.synth.objects import CATEGORIES
from bevlab.data.synth.seeding import uuid_for
from bevlab.data.synth.sensors import matrix_to_quaternion, yaw_quaternion
from bevlab.data.synth.world import World
from bevlab.io import atomic_write_bytes

CAMERA, LIDAR = "ring_front_center", "up_lidar"
FIRST_TIMESTAMP_NS = 315_970_000_000_000_000
"""Log ``i`` starts ``i`` hours after this (nanoseconds)."""
_STEP_NS = 100_000_000
MAP_MARGIN = 100.0
"""The vector map of a log covers its ego path plus this margin (metres)."""


def log_id(world: World, index: int) -> str:
    """The Argoverse 2 log id (a UUID string) of scene ``index``; its folder is ``<split>/<log_id>/``."""
    return uuid_for(world.seed, "av2-log", index)


def _xyz(points: np.ndarray, max_points: int = 24) -> list[dict]:
    pts = np.asarray(points)
    if len(pts) > max_points:
        pts = pts[np.unique(np.linspace(0, len(pts) - 1, max_points).round().astype(int))]
    return [{"x": round(float(x), 3), "y": round(float(y), 3), "z": 0.0} for x, y in pts]


def vector_map(location: Location, area) -> dict:
    """The Argoverse 2 vector map of the parts of ``location`` that meet ``area`` (a shapely geometry)."""
    drivable = {}
    pieces = (
        [p for p, _, _ in location.segments] + [c.polygon for c in location.carparks] + location.driveways
    )
    for i, poly in enumerate(pieces):  # hole-free pieces whose union is the drivable area
        if poly.intersects(area):
            drivable[str(3_000_000 + i)] = {
                "id": 3_000_000 + i,
                "area_boundary": _xyz(np.asarray(poly.exterior.coords)[:-1], max_points=10_000),
            }
    crossings = {}
    for i, q in enumerate(location.crossings):
        if Polygon(q).intersects(area):
            cid = 2_000_000 + i
            crossings[str(cid)] = {"id": cid, "edge1": _xyz(q[[0, 3]]), "edge2": _xyz(q[[1, 2]])}
    lanes = {}
    for i, lane in enumerate(location.lanes):
        if not lane.polygon.intersects(area):
            continue
        road = location.roads[lane.road]
        centre = "DOUBLE_SOLID_YELLOW" if location.style["us_paint"] else "SOLID_WHITE"
        inner = centre if lane.k == 0 else "DASHED_WHITE"
        parking_side = road.parking[1 if (lane.direction > 0) != location.left_hand else 0]
        outer = ("SOLID_WHITE" if parking_side else "NONE") if lane.k == road.lanes - 1 else "DASHED_WHITE"
        # the inner edge (towards the centre line) is on the left in right-hand traffic
        left_mark, right_mark = (outer, inner) if location.left_hand else (inner, outer)
        same = {
            location.lanes[j].k: 1_000_000 + j
            for j in range(len(location.lanes))
            if location.lanes[j].road == lane.road and location.lanes[j].direction == lane.direction
        }
        towards_centre = same.get(lane.k - 1)
        away = same.get(lane.k + 1)
        left_n, right_n = (away, towards_centre) if location.left_hand else (towards_centre, away)
        lid = 1_000_000 + i
        lanes[str(lid)] = {
            "id": lid,
            "is_intersection": False,
            "lane_type": "VEHICLE",
            "left_lane_boundary": _xyz(lane.left_boundary),
            "right_lane_boundary": _xyz(lane.right_boundary),
            "left_lane_mark_type": left_mark,
            "right_lane_mark_type": right_mark,
            "successors": [],
            "predecessors": [],
            "right_neighbor_id": right_n,
            "left_neighbor_id": left_n,
        }
    return {"pedestrian_crossings": crossings, "lane_segments": lanes, "drivable_areas": drivable}


def _pose_frame(timestamps: list[int], poses: list[np.ndarray], name: str = "timestamp_ns") -> pd.DataFrame:
    q = np.array([matrix_to_quaternion(p[:3, :3]) for p in poses])
    t = np.array([p[:3, 3] for p in poses])
    return pd.DataFrame(
        {
            name: timestamps,
            "qw": q[:, 0],
            "qx": q[:, 1],
            "qy": q[:, 2],
            "qz": q[:, 3],
            "tx_m": t[:, 0],
            "ty_m": t[:, 1],
            "tz_m": t[:, 2],
        }
    )


def write_scene(world: World, index: int, root: Path) -> dict:
    """Render and write one log; returns a summary ``{"log_id", "split", "sweeps", "annotations"}``."""
    plan = world.scenes[index]
    scene = world.scene(index)
    rig = world.rig("av2", index)
    loc = world.location(plan.location)
    lid = log_id(world, index)
    log_dir = root / plan.split / lid
    city = AV2_CITIES[plan.location]
    t0 = FIRST_TIMESTAMP_NS + index * 3_600_000_000_000
    stamps = [t0 + step * _STEP_NS for step in range(len(scene.times))]

    # calibration and map first; annotations and poses last (their presence marks a finished log)
    k = rig.intrinsics
    h, w = rig.image_size
    write_feather(
        log_dir / "calibration" / "intrinsics.feather",
        pd.DataFrame(
            {
                "sensor_name": [CAMERA],
                "fx_px": [k[0, 0]],
                "fy_px": [k[1, 1]],
                "cx_px": [k[0, 2]],
                "cy_px": [k[1, 2]],
                "k1": [0.0],
                "k2": [0.0],
                "k3": [0.0],
                "height_px": np.array([h], np.uint16),
                "width_px": np.array([w], np.uint16),
            }
        ),
    )
    # av2 reads two stacked LiDARs; every return here comes from up_lidar (laser_number 0..31)
    down = rig.ego_from_lidar.copy()
    down[2, 3] -= 0.1
    sensors = _pose_frame(
        [CAMERA, LIDAR, "down_lidar"], [rig.ego_from_cam, rig.ego_from_lidar, down], name="sensor_name"
    )
    write_feather(log_dir / "calibration" / "egovehicle_SE3_sensor.feather", sensors)
    x0, y0 = scene.ego_xy.min(0) - MAP_MARGIN
    x1, y1 = scene.ego_xy.max(0) + MAP_MARGIN
    write_json(
        log_dir / "map" / f"log_map_archive_{lid}____{city}_city_{70000 + loc.index}.json",
        vector_map(loc, box(x0, y0, x1, y1)),
        indent=None,
    )
    x0, y0 = np.floor([x0, y0])
    shape = (int(np.ceil(y1 - y0)) + 1, int(np.ceil(x1 - x0)) + 1)
    write_json(
        log_dir / "map" / f"{lid}___img_Sim2_city.json",
        {"R": [1.0, 0.0, 0.0, 1.0], "t": [-float(x0), -float(y0)], "s": 1.0},
        indent=None,
    )
    buf = _npy_bytes(np.zeros(shape, np.float16))
    atomic_write_bytes(log_dir / "map" / f"{lid}_ground_height_surface____{city}.npy", buf)

    ann = []
    for step, ts in enumerate(stamps):
        obs = world.observe(scene, step, rig, "av2")
        atomic_write_bytes(
            log_dir / "sensors" / "cameras" / CAMERA / f"{ts}.jpg", encode_image(obs.image, ".jpg")
        )
        ego_from_world = np.linalg.inv(scene.world_from_ego(step))
        pts = obs.sweep.points_world @ ego_from_world[:3, :3].T + ego_from_world[:3, 3]
        az = np.arctan2(obs.sweep.points_sensor[:, 1], obs.sweep.points_sensor[:, 0])
        write_feather(
            log_dir / "sensors" / "lidar" / f"{ts}.feather",
            pd.DataFrame(
                {
                    "x": pts[:, 0].astype(np.float16),
                    "y": pts[:, 1].astype(np.float16),
                    "z": pts[:, 2].astype(np.float16),
                    "intensity": np.round(obs.sweep.intensity).astype(np.uint8),
                    "laser_number": obs.sweep.ring.astype(np.uint8),
                    "offset_ns": ((az + np.pi) / (2 * np.pi) * _STEP_NS).astype(np.int32),
                }
            ),
        )
        for i in scene.annotated(step):
            tr = scene.tracks[i]
            z = obs.objects.center[int(i), 2]  # h / 2, or lifted onto a raised walkway
            centre = ego_from_world[:3, :3] @ np.array([*tr.xy[step], z]) + ego_from_world[:3, 3]
            q = yaw_quaternion(tr.yaw[step] - scene.ego_yaw[step])
            ann.append(
                {
                    "timestamp_ns": ts,
                    "track_uuid": uuid_for(world.seed, "track", index, int(i)),
                    "category": CATEGORIES[tr.category].av2,
                    "length_m": tr.size[1],
                    "width_m": tr.size[0],
                    "height_m": tr.size[2],
                    "qw": q[0],
                    "qx": q[1],
                    "qy": q[2],
                    "qz": q[3],
                    "tx_m": centre[0],
                    "ty_m": centre[1],
                    "tz_m": centre[2],
                    "num_interior_pts": int(obs.lidar_points_per_track.get(int(i), 0)),
                }
            )
    columns = [
        "timestamp_ns",
        "track_uuid",
        "category",
        "length_m",
        "width_m",
        "height_m",
        "qw",
        "qx",
        "qy",
        "qz",
        "tx_m",
        "ty_m",
        "tz_m",
        "num_interior_pts",
    ]
    write_feather(
        log_dir / "city_SE3_egovehicle.feather",
        _pose_frame(stamps, [scene.world_from_ego(s) for s in range(len(stamps))]),
    )
    frame = pd.DataFrame(ann, columns=columns).astype(
        {"timestamp_ns": np.int64, "num_interior_pts": np.int64}
    )
    write_feather(log_dir / "annotations.feather", frame)
    return {"log_id": lid, "split": plan.split, "sweeps": len(stamps), "annotations": len(ann)}


def _npy_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()

"""Write the world in the nuScenes v1.0 format (``NuScenes(version, root)`` and ``NuScenesMap`` load it).

Layout: ``<root>/<version>/`` the 13 tables, ``<root>/maps/expansion/<location>.json`` (map expansion 1.3),
``<root>/maps/<token>.png`` (the legacy drivable-area raster of the ``map`` table, 10 px/m),
``<root>/samples/CAM_FRONT/*.jpg`` and ``<root>/samples/LIDAR_TOP/*.pcd.bin`` (float32 x, y, z, intensity,
ring in the sensor frame). Keyframes only (2 Hz), one log per scene. Only CAM_FRONT and LIDAR_TOP exist.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import Point, Polygon

from bevlab.data.labels.nuscenes_tables import TABLE_NAMES
from bevlab.data.synth.io import encode_image, write_json
from bevlab.data.synth.layout import Location
from bevlab.data.synth.objects import ATTRIBUTES, CATEGORIES
from bevlab.data.synth.seeding import token
from bevlab.data.synth.sensors import matrix_to_quaternion, yaw_quaternion
from bevlab.data.synth.world import VISIBILITY_BINS, World
from bevlab.io import atomic_write_bytes

CAMERA, LIDAR = "CAM_FRONT", "LIDAR_TOP"
TABLES = TABLE_NAMES
"""The 13 tables of a v1.0 release, written in the devkit's order."""
FIRST_TIMESTAMP_US = 1_600_000_000_000_000
"""Scene ``i`` starts ``i`` hours after this (microseconds)."""
_STEP_US = 100_000

NUSCENES_CATEGORIES = (
    "human.pedestrian.adult",
    "human.pedestrian.child",
    "human.pedestrian.wheelchair",
    "human.pedestrian.stroller",
    "human.pedestrian.personal_mobility",
    "human.pedestrian.police_officer",
    "human.pedestrian.construction_worker",
    "animal",
    "vehicle.car",
    "vehicle.motorcycle",
    "vehicle.bicycle",
    "vehicle.bus.bendy",
    "vehicle.bus.rigid",
    "vehicle.truck",
    "vehicle.construction",
    "vehicle.emergency.ambulance",
    "vehicle.emergency.police",
    "vehicle.trailer",
    "movable_object.barrier",
    "movable_object.trafficcone",
    "movable_object.pushable_pullable",
    "movable_object.debris",
    "static_object.bicycle_rack",
)
"""The 23 nuScenes categories (the synthetic world uses a subset)."""
VISIBILITY_LEVELS = ("v0-40", "v40-60", "v60-80", "v80-100")
_SEED_FREE = 0  # category, attribute and sensor tokens do not depend on the seed


def _fixed_token(*keys: object) -> str:
    return token(_SEED_FREE, "nuscenes", *keys)


def static_tables() -> dict[str, list[dict]]:
    """The seed-independent tables: category, attribute, visibility, sensor."""
    return {
        "category": [
            {
                "token": _fixed_token("category", n),
                "name": n,
                "description": f"Synthetic {n.split('.')[-1].replace('_', ' ')} (bevlab synthetic world).",
            }
            for n in NUSCENES_CATEGORIES
        ],
        "attribute": [
            {
                "token": _fixed_token("attribute", n),
                "name": n,
                "description": f"{n.replace('.', ': ').replace('_', ' ')}.",
            }
            for n in ATTRIBUTES
        ],
        "visibility": [
            {
                "token": str(i + 1),
                "level": lvl,
                "description": f"visible fraction of the object in the camera in {lvl[1:]} %",
            }
            for i, lvl in enumerate(VISIBILITY_LEVELS)
        ],
        "sensor": [
            {"token": _fixed_token("sensor", CAMERA), "channel": CAMERA, "modality": "camera"},
            {"token": _fixed_token("sensor", LIDAR), "channel": LIDAR, "modality": "lidar"},
        ],
    }


def log_token(world: World, index: int) -> str:
    """The token of scene ``index``'s ``log`` record (one log per scene)."""
    return token(world.seed, "log", index)


def map_token(world: World, location: str) -> str:
    """The token of ``location``'s ``map`` record, also the name of its raster ``maps/<token>.png``."""
    return token(world.seed, "map", location)


def map_table(world: World) -> list[dict]:
    """The ``map`` table: a ``semantic_prior`` record per location with scenes, listing their logs."""
    return [
        {
            "category": "semantic_prior",
            "token": map_token(world, loc),
            "filename": f"maps/{map_token(world, loc)}.png",
            "log_tokens": [log_token(world, s.index) for s in world.scenes if s.location == loc],
        }
        for loc in world.locations_used
    ]


# maps
class _MapBuilder:
    def __init__(self, seed: int, location: str):
        self.seed, self.location = seed, location
        self.layers: dict[str, list] = {
            k: []
            for k in (
                "polygon",
                "line",
                "node",
                "drivable_area",
                "road_segment",
                "road_block",
                "lane",
                "ped_crossing",
                "walkway",
                "stop_line",
                "carpark_area",
                "road_divider",
                "lane_divider",
                "traffic_light",
                "lane_connector",
            )
        }

    def tok(self, *keys: object) -> str:
        return token(self.seed, "map", self.location, *keys)

    def nodes(self, coords: np.ndarray, key: tuple) -> list[str]:
        out = []
        for i, (x, y) in enumerate(np.asarray(coords)):
            t = self.tok(*key, "node", i)
            self.layers["node"].append({"token": t, "x": round(float(x), 3), "y": round(float(y), 3)})
            out.append(t)
        return out

    def polygon(self, poly: Polygon, key: tuple) -> str:
        t = self.tok(*key, "polygon")
        holes = [
            {
                "token": self.tok(*key, "hole", h),
                "node_tokens": self.nodes(np.asarray(r.coords)[:-1], (*key, "hole", h)),
            }
            for h, r in enumerate(poly.interiors)
        ]
        self.layers["polygon"].append(
            {
                "token": t,
                "exterior_node_tokens": self.nodes(np.asarray(poly.exterior.coords)[:-1], (*key, "exterior")),
                "holes": holes,
            }
        )
        return t

    def line(self, coords: np.ndarray, key: tuple) -> tuple[str, list[str]]:
        t = self.tok(*key, "line")
        nodes = self.nodes(coords, key)
        self.layers["line"].append({"token": t, "node_tokens": nodes})
        return t, nodes


def _owner(point, polys: list[tuple[Polygon, str]]) -> str:
    for poly, t in polys:
        if poly.covers(point):
            return t
    return min(polys, key=lambda pt: pt[0].distance(point))[1] if polys else ""


def map_expansion(location: Location, seed: int) -> dict:
    """The map expansion JSON (version 1.3) of a location, every layer nuscenes-devkit 1.2.0 loads."""
    mb = _MapBuilder(seed, location.name)
    drivable = []
    for i, part in enumerate(location.drivable.geoms):
        t = mb.tok("drivable_area", i)
        mb.layers["drivable_area"].append(
            {"token": t, "polygon_tokens": [mb.polygon(part, ("drivable_area", i))]}
        )
        drivable.append((part, t))
    segments = []
    for i, (poly, is_junction, _) in enumerate(location.segments):
        t = mb.tok("road_segment", i)
        mb.layers["road_segment"].append(
            {
                "token": t,
                "polygon_token": mb.polygon(poly, ("road_segment", i)),
                "is_intersection": bool(is_junction),
                "drivable_area_token": _owner(poly.representative_point(), drivable),
            }
        )
        segments.append((poly, t))
    for i, lane in enumerate(location.lanes):
        t = mb.tok("lane", i)
        from_edge, _ = mb.line(np.stack([lane.left_boundary[0], lane.right_boundary[0]]), ("lane", i, "from"))
        to_edge, _ = mb.line(np.stack([lane.left_boundary[-1], lane.right_boundary[-1]]), ("lane", i, "to"))
        mb.layers["lane"].append(
            {
                "token": t,
                "polygon_token": mb.polygon(lane.polygon, ("lane", i)),
                "lane_type": "CAR",
                "from_edge_line_token": from_edge,
                "to_edge_line_token": to_edge,
                "left_lane_divider_segments": [],
                "right_lane_divider_segments": [],
            }
        )
    for i, quad in enumerate(location.crossings):
        poly = Polygon(quad)
        mb.layers["ped_crossing"].append(
            {
                "token": mb.tok("ped_crossing", i),
                "polygon_token": mb.polygon(poly, ("ped_crossing", i)),
                "road_segment_token": _owner(Point(quad.mean(0)), segments),
            }
        )
    for i, poly in enumerate(location.walkways):
        mb.layers["walkway"].append(
            {"token": mb.tok("walkway", i), "polygon_token": mb.polygon(poly, ("walkway", i))}
        )
    for i, cp in enumerate(location.carparks):
        mb.layers["carpark_area"].append(
            {
                "token": mb.tok("carpark_area", i),
                "polygon_token": mb.polygon(cp.polygon, ("carpark_area", i)),
                "orientation": float(np.arctan2(cp.along[1], cp.along[0])),
                "road_block_token": "",
            }
        )
    for i, m in enumerate(location.markings):
        line_t, nodes = mb.line(
            m.line[:: max(1, len(m.line) // 40)] if len(m.line) > 80 else m.line, ("marking", i)
        )
        if m.kind == "road_divider":
            mb.layers["road_divider"].append(
                {
                    "token": mb.tok("road_divider", i),
                    "line_token": line_t,
                    "road_segment_token": _owner(Point(m.line[len(m.line) // 2]), segments),
                }
            )
        else:
            kind = "DASHED_WHITE" if m.paint == "dashed_white" else "SOLID_WHITE"
            mb.layers["lane_divider"].append(
                {
                    "token": mb.tok("lane_divider", i),
                    "line_token": line_t,
                    "lane_divider_segments": [{"node_token": n, "segment_type": kind} for n in nodes],
                }
            )
    out = {
        "version": "1.3",
        **mb.layers,
        "canvas_edge": list(location.canvas_edge),
        "arcline_path_3": {},
        "connectivity": {},
    }
    return out


def write_maps(world: World, root: Path) -> None:
    """Map expansion JSON and legacy raster of every location with scenes (skipped when present)."""
    for name in world.locations_used:
        loc = world.location(name)
        json_path = root / "maps" / "expansion" / f"{name}.json"
        if not json_path.exists():
            write_json(json_path, map_expansion(loc, world.seed), indent=None)
        png_path = root / "maps" / f"{map_token(world, name)}.png"
        if not png_path.exists():
            atomic_write_bytes(png_path, encode_image(semantic_prior(loc), ".png"))


def semantic_prior(location: Location, px_per_m: int = 10) -> np.ndarray:
    """The legacy ``map`` raster: drivable area 255, canvas size, 10 px/m, origin at the bottom left."""
    w, h = (int(round(v * px_per_m)) for v in location.canvas_edge)
    img = np.zeros((h, w), np.uint8)
    for part in location.drivable.geoms:
        rings = [np.asarray(part.exterior.coords)] + [np.asarray(r.coords) for r in part.interiors]
        pix = [
            np.round(np.stack([c[:, 0] * px_per_m, h - c[:, 1] * px_per_m], 1) * 8).astype(np.int32)
            for c in rings
        ]
        cv2.fillPoly(img, pix, 255, lineType=cv2.LINE_8, shift=3)
    return img


# scenes
def _visibility_token(fraction: float) -> str:
    return str(1 + int(np.searchsorted(VISIBILITY_BINS, fraction, side="right")))


def write_scene(world: World, index: int, root: Path) -> dict[str, list[dict]]:
    """Render and write one scene's files; returns its table rows."""
    seed = world.seed
    plan = world.scenes[index]
    scene = world.scene(index)
    rig = world.rig("nuscenes", index)
    logfile = f"bevsynth-{seed}-{plan.name}"
    t0 = FIRST_TIMESTAMP_US + index * 3_600_000_000
    rows: dict[str, list[dict]] = {
        k: []
        for k in (
            "log",
            "scene",
            "sample",
            "sample_data",
            "ego_pose",
            "calibrated_sensor",
            "instance",
            "sample_annotation",
        )
    }
    log_t = log_token(world, index)
    rows["log"].append(
        {
            "token": log_t,
            "logfile": logfile,
            "vehicle": "bevsynth",
            "location": plan.location,
            "date_captured": datetime.fromtimestamp(t0 / 1e6, timezone.utc).strftime("%Y-%m-%d"),
        }
    )
    cs = {}
    for channel, ego_from in ((CAMERA, rig.ego_from_cam), (LIDAR, rig.ego_from_lidar)):
        cs[channel] = token(seed, "calibrated_sensor", index, channel)
        rows["calibrated_sensor"].append(
            {
                "token": cs[channel],
                "sensor_token": _fixed_token("sensor", channel),
                "translation": ego_from[:3, 3].tolist(),
                "rotation": matrix_to_quaternion(ego_from[:3, :3]).tolist(),
                "camera_intrinsic": rig.intrinsics.tolist() if channel == CAMERA else [],
            }
        )
    steps = scene.keyframe_steps
    sample_t = [token(seed, "sample", index, k) for k in range(len(steps))]
    sd_t = {
        ch: [token(seed, "sample_data", index, ch, k) for k in range(len(steps))] for ch in (CAMERA, LIDAR)
    }
    ann_by_track: dict[int, list[dict]] = {}
    for k, step in enumerate(steps):
        ts = t0 + step * _STEP_US
        rows["sample"].append(
            {
                "token": sample_t[k],
                "timestamp": ts,
                "prev": sample_t[k - 1] if k else "",
                "next": sample_t[k + 1] if k + 1 < len(steps) else "",
                "scene_token": token(seed, "scene", index),
            }
        )
        obs = world.observe(scene, step, rig, "nuscenes")
        files = {
            CAMERA: f"samples/{CAMERA}/{logfile}__{CAMERA}__{ts}.jpg",
            LIDAR: f"samples/{LIDAR}/{logfile}__{LIDAR}__{ts}.pcd.bin",
        }
        atomic_write_bytes(root / files[CAMERA], encode_image(obs.image, ".jpg"))
        cloud = np.concatenate(
            [obs.sweep.points_sensor, obs.sweep.intensity[:, None], obs.sweep.ring[:, None]], 1
        )
        atomic_write_bytes(root / files[LIDAR], cloud.astype(np.float32).tobytes())
        pose = scene.world_from_ego(step)
        for ch in (CAMERA, LIDAR):
            rows["ego_pose"].append(
                {
                    "token": sd_t[ch][k],
                    "timestamp": ts,
                    "translation": pose[:3, 3].tolist(),
                    "rotation": yaw_quaternion(scene.ego_yaw[step]).tolist(),
                }
            )
            h, w = rig.image_size if ch == CAMERA else (0, 0)
            rows["sample_data"].append(
                {
                    "token": sd_t[ch][k],
                    "sample_token": sample_t[k],
                    "ego_pose_token": sd_t[ch][k],
                    "calibrated_sensor_token": cs[ch],
                    "timestamp": ts,
                    "fileformat": "jpg" if ch == CAMERA else "pcd",
                    "is_key_frame": True,
                    "height": h,
                    "width": w,
                    "filename": files[ch],
                    "prev": sd_t[ch][k - 1] if k else "",
                    "next": sd_t[ch][k + 1] if k + 1 < len(steps) else "",
                }
            )
        for i in scene.annotated(step):
            track = scene.tracks[i]
            rows_i = ann_by_track.setdefault(int(i), [])
            cat = CATEGORIES[track.category]
            rows_i.append(
                {
                    "token": token(seed, "sample_annotation", index, int(i), k),
                    "sample_token": sample_t[k],
                    "instance_token": token(seed, "instance", index, int(i)),
                    "visibility_token": _visibility_token(obs.visibility.get(int(i), 0.0)),
                    "attribute_tokens": [_fixed_token("attribute", track.attribute)]
                    if track.attribute
                    else [],
                    "translation": [
                        float(track.xy[step, 0]),
                        float(track.xy[step, 1]),
                        float(obs.objects.center[int(i), 2]),  # h / 2, or lifted onto a raised walkway
                    ],
                    "size": [float(v) for v in track.size],
                    "rotation": yaw_quaternion(track.yaw[step]).tolist(),
                    "prev": "",
                    "next": "",
                    "num_lidar_pts": int(obs.lidar_points_per_track.get(int(i), 0)),
                    "num_radar_pts": 0,
                }
            )
            assert cat.name == track.category
    for i, anns in sorted(ann_by_track.items()):
        for a, b in zip(anns[:-1], anns[1:], strict=True):
            a["next"], b["prev"] = b["token"], a["token"]
        rows["sample_annotation"] += anns
        rows["instance"].append(
            {
                "token": token(seed, "instance", index, i),
                "category_token": _fixed_token("category", scene.tracks[i].category),
                "nbr_annotations": len(anns),
                "first_annotation_token": anns[0]["token"],
                "last_annotation_token": anns[-1]["token"],
            }
        )
    rows["sample_annotation"].sort(key=lambda r: (sample_t.index(r["sample_token"]), r["token"]))
    rows["scene"].append(
        {
            "token": token(seed, "scene", index),
            "log_token": log_t,
            "nbr_samples": len(steps),
            "first_sample_token": sample_t[0],
            "last_sample_token": sample_t[-1],
            "name": plan.name,
            "description": f"bevlab synthetic world, seed {seed}, {plan.location}, "
            f"{len(scene.tracks)} objects",
        }
    )
    return rows


def write_tables(root: Path, version: str, world: World, scene_rows: list[dict[str, list[dict]]]) -> None:
    """The 13 tables from every scene's rows (in scene order) and the static tables."""
    tables = static_tables()
    tables["map"] = map_table(world)
    for name in TABLES:
        if name not in tables:
            tables[name] = [r for rows in scene_rows for r in rows[name]]
    for name in TABLES:
        write_json(root / version / f"{name}.json", tables[name])

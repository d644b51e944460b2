"""Figures of the synthetic world: generation time and size per preset, class frequencies in BEV, occlusion.

    python benchmarks/synth_report.py --presets tiny small --workers 2 --out /tmp/synth-report
    python benchmarks/synth_report.py --stats-only /tmp/synth-report/small-nuscenes \
        --picture docs/images/synthetic_examples.png

BEV statistics are computed from the WRITTEN dataset (nuscenes-devkit reads tables, map and LiDAR) with a
simple rule of this script's own, not bevlab's label pipeline: on the PON grid (x in [-25, 25), z in [1, 50),
0.25 m) of CAM_FRONT, static classes by cell centre in the map polygons, objects by cell centre in the box
footprints, FOV by ``bevlab.geometry.fov_mask``, occlusion by PON's LiDAR rule (the keyframe sweep in the
camera frame, max depth per x/z ray bin of width 0.25 / 50; a cell is occluded when its bin's max depth < its
z).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import shapely
import torch

from bevlab.data.protocol import NUSCENES_MAP_LAYERS, OBJECT_CLASSES, STATIC_CLASSES
from bevlab.geometry import (
    BEVGrid,
    fov_mask,
    ground2d_from_bev,
    img_from_bev,
    invert_rigid,
    rigid_from_nuscenes,
)

GRID = BEVGrid()


def du(path: Path) -> str:
    return subprocess.run(["du", "-sh", str(path)], capture_output=True, text=True).stdout.split()[0]


def time_generation(preset: str, fmt: str, out: Path, workers: int, scenes: int | None) -> dict:
    from bevlab.data.synth import generate

    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    generate(out, fmt, preset, scenes=scenes, workers=workers, progress=False)
    return {
        "preset": preset,
        "format": fmt,
        "scenes": scenes,
        "workers": workers,
        "seconds": round(time.perf_counter() - start, 1),
        "size": du(out),
    }


def occluded_cells(points_cam: np.ndarray, grid: BEVGrid = GRID) -> np.ndarray:
    """PON's LiDAR occlusion rule on ``grid``: ``(rows, cols)`` bool."""
    ray_width = grid.resolution / grid.z_max
    x, z = points_cam[:, 0], points_cam[:, 2]
    front = z > 0
    ray = np.round(x[front] / z[front] / ray_width).astype(np.int64)
    offset = int(np.ceil(grid.x_max / grid.z_min / ray_width)) + 1
    max_depth = np.zeros(2 * offset + 1)
    ok = np.abs(ray) <= offset
    np.maximum.at(max_depth, ray[ok] + offset, z[front][ok])
    cx = grid.x_coords().numpy()[None, :]
    cz = grid.z_coords().numpy()[:, None]
    cell_ray = np.round(cx / cz / ray_width).astype(np.int64) + offset
    return max_depth[cell_ray] < cz


def bev_stats(root: Path, version: str = "v1.0-synth", max_samples: int = 200) -> tuple[dict, list]:
    from nuscenes.eval.detection.utils import category_to_detection_name
    from nuscenes.map_expansion.map_api import NuScenesMap
    from nuscenes.nuscenes import NuScenes
    from nuscenes.utils.data_classes import LidarPointCloud

    nusc = NuScenes(version, str(root), verbose=False)
    maps: dict[str, dict[str, object]] = {}
    counts = defaultdict(float)
    fov_total = occ_total = vis_total = 0
    examples = []
    samples = nusc.sample[:: max(1, len(nusc.sample) // max_samples)]
    for sample in samples:
        location = nusc.get("log", nusc.get("scene", sample["scene_token"])["log_token"])["location"]
        if location not in maps:
            m = NuScenesMap(str(root), location)
            maps[location] = {}
            for cls in STATIC_CLASSES:
                layer = NUSCENES_MAP_LAYERS[cls]
                recs = getattr(m, layer)
                tokens = [
                    t
                    for r in recs
                    for t in (r["polygon_tokens"] if layer == "drivable_area" else [r["polygon_token"]])
                ]
                maps[location][cls] = shapely.union_all([m.extract_polygon(t) for t in tokens])
                shapely.prepare(maps[location][cls])
        cam = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
        cs = nusc.get("calibrated_sensor", cam["calibrated_sensor_token"])
        pose = nusc.get("ego_pose", cam["ego_pose_token"])
        world_from_cam = rigid_from_nuscenes(pose["translation"], pose["rotation"]) @ rigid_from_nuscenes(
            cs["translation"], cs["rotation"]
        )
        k = torch.tensor(cs["camera_intrinsic"], dtype=torch.float64)
        h = img_from_bev(k, invert_rigid(world_from_cam), world_from_cam)
        fov = fov_mask(h, GRID, (cam["height"], cam["width"])).numpy()
        cells = GRID.cell_points().reshape(-1, 3)
        ground = (ground2d_from_bev(world_from_cam) @ cells.T).T.numpy()
        masks = {
            cls: shapely.contains_xy(maps[location][cls], ground[:, 0], ground[:, 1]).reshape(GRID.shape)
            for cls in STATIC_CLASSES
        }
        for cls in OBJECT_CLASSES:
            masks[cls] = np.zeros(GRID.shape, bool)
        for ann in (nusc.get("sample_annotation", t) for t in sample["anns"]):
            det = category_to_detection_name(ann["category_name"])
            if det is None:
                continue
            foot = nusc.get_box(ann["token"]).bottom_corners()[:2].T
            masks[det] |= shapely.contains_xy(shapely.Polygon(foot), ground[:, 0], ground[:, 1]).reshape(
                GRID.shape
            )
        lidar = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
        lcs = nusc.get("calibrated_sensor", lidar["calibrated_sensor_token"])
        lpose = nusc.get("ego_pose", lidar["ego_pose_token"])
        pc = LidarPointCloud.from_file(str(root / lidar["filename"])).points[:3].T.astype(np.float64)
        world_from_lidar = rigid_from_nuscenes(lpose["translation"], lpose["rotation"]) @ rigid_from_nuscenes(
            lcs["translation"], lcs["rotation"]
        )
        cam_from_lidar = (invert_rigid(world_from_cam) @ world_from_lidar).numpy()
        pts_cam = pc @ cam_from_lidar[:3, :3].T + cam_from_lidar[:3, 3]
        occluded = occluded_cells(pts_cam) & fov
        visible = fov & ~occluded
        fov_total += fov.sum()
        occ_total += occluded.sum()
        vis_total += visible.sum()
        for cls, m in masks.items():
            counts[cls] += (m & visible).sum()
        if len(examples) < 64:
            examples.append((str(root / cam["filename"]), masks, fov, occluded))
    stats = {
        "samples": len(samples),
        "occluded_share_of_fov": round(float(occ_total / fov_total), 4),
        "class_frequency_on_visible_cells": {c: round(float(counts[c] / vis_total), 5) for c in counts},
    }
    return stats, examples


COLOURS = {
    "drivable_area": (90, 90, 90),
    "carpark": (150, 110, 70),
    "lane": (120, 120, 170),
    "walkway": (200, 170, 120),
    "ped_crossing": (250, 250, 250),
    "car": (30, 90, 220),
    "truck": (200, 60, 200),
    "bus": (230, 120, 30),
    "trailer": (120, 60, 20),
    "construction_vehicle": (230, 200, 0),
    "pedestrian": (230, 30, 30),
    "motorcycle": (0, 200, 200),
    "bicycle": (0, 160, 80),
    "traffic_cone": (255, 120, 0),
    "barrier": (160, 160, 160),
}


def picture(examples: list, out: Path, n: int = 4, height: int = 180) -> None:
    """``n`` frames (image | BEV ground truth: far at the top, occluded cells darkened, outside the FOV
    black), as a 256-colour PNG."""
    import cv2
    from PIL import Image

    picks = examples[:: max(1, len(examples) // n)][:n]
    rows = []
    for path, masks, fov, occluded in picks:
        img = cv2.imread(path)
        img = cv2.resize(
            img, (round(img.shape[1] * height / img.shape[0]), height), interpolation=cv2.INTER_AREA
        )
        bev = np.full((*GRID.shape, 3), 40, np.uint8)
        for cls, col in COLOURS.items():
            bev[masks[cls]] = col[::-1]
        bev[occluded] = (bev[occluded] * 0.45).astype(np.uint8)
        bev[~fov] = 0
        bev = cv2.resize(
            bev[::-1], (height * GRID.width // GRID.height, height), interpolation=cv2.INTER_NEAREST
        )
        rows.append(np.concatenate([img, np.full((height, 4, 3), 255, np.uint8), bev], 1))
    grid = np.concatenate(
        [np.concatenate([r, np.full((4, r.shape[1], 3), 255, np.uint8)], 0) for r in rows], 0
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(grid[:, :, ::-1]).quantize(256).save(out, optimize=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="*", default=["tiny", "small"])
    p.add_argument("--formats", nargs="*", default=["nuscenes", "av2"])
    p.add_argument(
        "--benchmark-scenes",
        type=int,
        default=8,
        help="scenes generated for the benchmark preset (time extrapolated to the full preset)",
    )
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("/tmp/synth-report"))
    p.add_argument(
        "--stats-only", type=Path, default=None, help="only BEV statistics of this nuScenes dataroot"
    )
    p.add_argument("--picture", type=Path, default=None, help="write example frames + BEV to this PNG")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    from bevlab.data.synth import PRESETS

    report: dict = {}
    if args.stats_only is None:
        report["generation"] = []
        for preset in args.presets:
            for fmt in args.formats:
                scenes = args.benchmark_scenes if preset == "benchmark" else None
                row = time_generation(preset, fmt, args.out / f"{preset}-{fmt}", args.workers, scenes)
                if scenes:
                    row["extrapolated_full_seconds"] = round(row["seconds"] * PRESETS[preset].scenes / scenes)
                report["generation"].append(row)
                print(json.dumps(row), flush=True)
        target = args.out / (("small" if "small" in args.presets else args.presets[0]) + "-nuscenes")
    else:
        target = args.stats_only
    stats, examples = bev_stats(target)
    report["bev"] = {"dataroot": str(target), **stats}
    print(json.dumps(report["bev"], indent=2))
    if args.picture:
        picture(examples, args.picture)
        print(f"picture: {args.picture}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The nuScenes output: nuscenes-devkit loads it, and its pictures, LiDAR and poses agree with the world.

Every check reads the WRITTEN files through the devkit (tables, calibration, poses, map, point clouds) and
compares them with the world's ground truth (``build_world``); the negative controls show each check fails
when the calibration or a pose is wrong.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import shapely
from nuscenes.map_expansion.map_api import NuScenesMap
from nuscenes.utils.data_classes import LidarPointCloud
from nuscenes.utils.geometry_utils import points_in_box

from bevlab.data.protocol import NUSCENES_MAP_LAYERS, STATIC_CLASSES
from bevlab.geometry import BEVGrid, rigid_from_nuscenes

from .checks import (
    box_rects,
    ground_colour_agreement,
    hue,
    hue_distance,
    share_on_surfaces,
    warped_consistency,
)


def _pose(nusc, sd_token: str) -> np.ndarray:
    sd = nusc.get("sample_data", sd_token)
    cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    ep = nusc.get("ego_pose", sd["ego_pose_token"])
    world_from_ego = rigid_from_nuscenes(ep["translation"], ep["rotation"])
    return (world_from_ego @ rigid_from_nuscenes(cs["translation"], cs["rotation"])).numpy()


def _camera(nusc, sample):
    sd = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
    cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    image = cv2.imread(nusc.get_sample_data_path(sd["token"]))[:, :, ::-1]
    return image, np.array(cs["camera_intrinsic"]), _pose(nusc, sd["token"])


def _location(nusc, sample) -> str:
    return nusc.get("log", nusc.get("scene", sample["scene_token"])["log_token"])["location"]


def _annotation_boxes(nusc, sample):
    boxes = [nusc.get_box(t) for t in sample["anns"]]
    return (
        [b.center for b in boxes],
        [b.wlh for b in boxes],
        [b.orientation.yaw_pitch_roll[0] for b in boxes],
    )


def test_tables_are_linked_like_nuscenes(nusc, synth_nuscenes, nuscenes_world):
    assert [s["name"] for s in nusc.scene] == [p.name for p in nuscenes_world.scenes]
    assert len(nusc.sample) == 4 * 3
    for scene in nusc.scene:
        tokens, t = [], scene["first_sample_token"]
        while t:
            tokens.append(t)
            t = nusc.get("sample", t)["next"]
        assert len(tokens) == scene["nbr_samples"] == 3 and tokens[-1] == scene["last_sample_token"]
        stamps = [nusc.get("sample", t)["timestamp"] for t in tokens]
        assert np.all(np.diff(stamps) == 500_000)  # keyframes at 2 Hz, microseconds
        for channel in ("CAM_FRONT", "LIDAR_TOP"):
            sds = [nusc.get("sample_data", nusc.get("sample", t)["data"][channel]) for t in tokens]
            assert [sd["next"] for sd in sds[:-1]] == [sd["token"] for sd in sds[1:]]
            assert [sd["prev"] for sd in sds[1:]] == [sd["token"] for sd in sds[:-1]]
            assert all(sd["is_key_frame"] and (synth_nuscenes / sd["filename"]).is_file() for sd in sds)
    for inst in nusc.instance:
        chain, t = [], inst["first_annotation_token"]
        while t:
            chain.append(t)
            t = nusc.get("sample_annotation", t)["next"]
        assert len(chain) == inst["nbr_annotations"] and chain[-1] == inst["last_annotation_token"]
    sd = nusc.get("sample_data", nusc.sample[0]["data"]["CAM_FRONT"])
    assert (
        cv2.imread(str(synth_nuscenes / sd["filename"])).shape[:2] == (sd["height"], sd["width"]) == (96, 176)
    )
    split = json.loads((synth_nuscenes / "v1.0-synth" / "bevlab_split.json").read_text())
    # scene-disjoint train / val / test covering every scene
    assert sorted(split["train"] + split["val"] + split["test"]) == sorted(s["name"] for s in nusc.scene)
    assert split["val"] and split["test"] and not set(split["val"]) & set(split["test"])
    assert not set(split["train"]) & set(split["val"])


def test_written_map_is_the_world(synth_nuscenes, nuscenes_world):
    for name in nuscenes_world.locations_used:
        m = NuScenesMap(str(synth_nuscenes), name)
        gt = nuscenes_world.location(name).static
        for cls in STATIC_CLASSES:
            layer = NUSCENES_MAP_LAYERS[cls]
            tokens = [
                t
                for r in getattr(m, layer)
                for t in (r["polygon_tokens"] if layer == "drivable_area" else [r["polygon_token"]])
            ]
            written = shapely.union_all([m.extract_polygon(t) for t in tokens])
            assert written.symmetric_difference(gt[cls]).area < 1e-4 * gt[cls].area, (name, cls)
        # the devkit's own rasterisation of a 100 m patch agrees with the world
        x0, y0, x1, y1 = nuscenes_world.location(name).extent
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        mask = m.get_map_mask((cx, cy, 100, 100), 0, ["drivable_area", "walkway"], canvas_size=(400, 400))
        patch = shapely.box(cx - 50, cy - 50, cx + 50, cy + 50)
        for layer_mask, cls in zip(mask, ("drivable_area", "walkway"), strict=True):
            assert abs(layer_mask.mean() - gt[cls].intersection(patch).area / 1e4) < 0.01


def test_annotations_are_the_world_boxes(nusc, nuscenes_world):
    for scene_rec, plan in zip(nusc.scene, nuscenes_world.scenes, strict=True):
        scene = nuscenes_world.scene(plan.index)
        token = scene_rec["first_sample_token"]
        for step in scene.keyframe_steps:
            sample = nusc.get("sample", token)
            anns = [nusc.get("sample_annotation", t) for t in sample["anns"]]
            gt = scene.boxes(step).subset(scene.annotated(step))
            assert len(anns) == len(gt) > 0
            got = {tuple(np.round(a["translation"], 6)): a for a in anns}
            for c, size, yaw, name in zip(gt.center, gt.size, gt.yaw, gt.name, strict=True):
                a = got[tuple(np.round(c, 6))]
                assert a["category_name"] == name
                np.testing.assert_allclose(a["size"], size)
                box = nusc.get_box(a["token"])
                assert abs(np.angle(np.exp(1j * (box.orientation.yaw_pitch_roll[0] - yaw)))) < 1e-9
            token = sample["next"]


def test_lidar_points_lie_on_the_ground_or_a_box(nusc, nuscenes_world):
    ego_moved = []
    for sample in nusc.sample[::2]:
        sd = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
        pc = LidarPointCloud.from_file(nusc.get_sample_data_path(sd["token"])).points[:3].T.astype(np.float64)
        pose = _pose(nusc, sd["token"])
        world = pc @ pose[:3, :3].T + pose[:3, 3]
        centers, sizes, yaws = _annotation_boxes(nusc, sample)
        ego = nusc.get("ego_pose", sd["ego_pose_token"])["translation"]
        occ = nuscenes_world.occluders_near(_location(nusc, sample), np.array(ego[:2]))
        centers = list(centers) + list(occ.center)
        sizes = list(sizes) + list(occ.size)
        yaws = list(yaws) + list(occ.yaw)
        assert share_on_surfaces(world, centers, sizes, yaws) > 0.995
        # negative control: the same points with the ego 1 m off do not fit the world
        ego_moved.append(share_on_surfaces(world + np.array([1.0, 0.5, 0.3]), centers, sizes, yaws))
    assert max(ego_moved) < 0.9
    # num_lidar_pts counts the returns on each box (devkit's points_in_box on a box grown by 5 %)
    sample = nusc.sample[0]
    sd = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
    pc = LidarPointCloud.from_file(nusc.get_sample_data_path(sd["token"])).points[:3].T.astype(np.float64)
    pose = _pose(nusc, sd["token"])
    world = (pc @ pose[:3, :3].T + pose[:3, 3]).T
    for t in sample["anns"]:
        ann = nusc.get("sample_annotation", t)
        inside = points_in_box(nusc.get_box(t), world, wlh_factor=1.05).sum()
        assert abs(int(inside) - ann["num_lidar_pts"]) <= max(2, 0.05 * ann["num_lidar_pts"])


def test_map_polygons_project_onto_their_colours(nusc, nuscenes_world):
    """Ground points deep inside walkways, lanes and grass, projected with the written calibration and pose,
    land on pixels whose colour is nearest to their own class's median colour."""
    rng = np.random.default_rng(0)
    scores, shifted = [], []
    regions = {}
    for name in nuscenes_world.locations_used:
        loc = nuscenes_world.location(name)
        s = loc.static
        regions[name] = {
            "walkway": s["walkway"].buffer(-0.5),
            "lane": s["lane"].buffer(-0.6).difference(s["ped_crossing"].buffer(1.0)),
            "terrain": shapely.box(*loc.extent).difference(
                s["drivable_area"].union(s["walkway"]).buffer(2.0)
            ),
        }
        for g in regions[name].values():
            shapely.prepare(g)
    for sample in nusc.sample:
        image, k, world_from_cam = _camera(nusc, sample)
        loc = nuscenes_world.location(_location(nusc, sample))
        classes = regions[loc.name]
        cam_from_world = np.linalg.inv(world_from_cam)
        centers, sizes, yaws = _annotation_boxes(nusc, sample)
        occ = nuscenes_world.occluders_near(loc.name, world_from_cam[:2, 3])
        rects = box_rects(
            k,
            cam_from_world,
            list(centers) + list(occ.center),
            list(sizes) + list(occ.size),
            list(yaws) + list(occ.yaw),
            image.shape[:2],
        )
        score, n = ground_colour_agreement(image, k, cam_from_world, classes, rects, rng)
        if n >= 60:
            scores.append(score)
            moved = world_from_cam.copy()
            moved[:3, 3] += moved[:3, :3] @ np.array([1.5, 0.0, 0.0])  # 1.5 m to the camera's right
            shifted.append(ground_colour_agreement(image, k, np.linalg.inv(moved), classes, rects, rng)[0])
    assert len(scores) >= 4
    assert np.median(scores) > 0.9, scores
    assert np.median(shifted) < np.median(scores) - 0.08, (scores, shifted)


def test_boxes_project_onto_their_instance_colour(nusc, nuscenes_world):
    """The projection of a well visible box (written annotation and calibration) has its instance's hue."""
    checked, wrong = 0, 0
    for scene_rec, plan in zip(nusc.scene, nuscenes_world.scenes, strict=True):
        scene = nuscenes_world.scene(plan.index)
        token = scene_rec["first_sample_token"]
        for step in scene.keyframe_steps:
            sample = nusc.get("sample", token)
            token = sample["next"]
            image, k, world_from_cam = _camera(nusc, sample)
            cam_from_world = np.linalg.inv(world_from_cam)
            tracks = {tuple(np.round(t.xy[step], 6)): t for t in scene.tracks}
            for t in sample["anns"]:
                ann = nusc.get("sample_annotation", t)
                track = tracks[tuple(np.round(ann["translation"][:2], 6))]
                rgb = track.color
                if ann["visibility_token"] != "4" or np.ptp(rgb) < 0.35:  # hue needs a coloured, visible box
                    continue
                x, y, z = ann["translation"]
                point = np.array([[x, y, ann["size"][2] * 0.4]])
                cam = point @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
                if cam[0, 2] > 30:
                    continue
                uv = cam @ k.T
                u, v = (uv[0, :2] / uv[0, 2]).round().astype(int)
                if not (1 <= u < image.shape[1] - 1 and 1 <= v < image.shape[0] - 1):
                    continue
                pixel = np.median(image[v - 1 : v + 2, u - 1 : u + 2].reshape(-1, 3), axis=0) / 255
                checked += 1
                wrong += hue_distance(hue(pixel), hue(rgb)) > 0.08
    assert checked >= 5
    assert wrong <= 0.1 * checked


def test_ego_poses_agree_with_the_images(nusc):
    """Consecutive keyframes warped onto the ground of the first (written poses and calibration) agree; with
    the second pose moved by 1 m they do not."""
    grid = BEVGrid(-8.0, 8.0, 2.0, 18.0, 0.1)
    good, bad = [], []
    for scene in nusc.scene:
        a = nusc.get("sample", scene["first_sample_token"])
        b = nusc.get("sample", a["next"])
        (ia, ka, pa), (ib, kb, pb) = _camera(nusc, a), _camera(nusc, b)
        good.append(warped_consistency([ia, ib], [ka, kb], [pa, pb], 0, grid))
        moved = pb.copy()
        moved[:3, 3] += pb[:3, :3] @ np.array([1.0, 0.0, 0.0])  # 1 m to the right
        bad.append(warped_consistency([ia, ib], [ka, kb], [pa, moved], 0, grid))
    assert np.median(good) > 0.6, good
    assert np.median(good) > np.median(bad) + 0.15, (good, bad)


@pytest.mark.parametrize("field", ["category", "attribute", "visibility", "sensor"])
def test_fixed_tables_match_the_devkit_vocabulary(nusc, field):
    from nuscenes.eval.detection.utils import category_to_detection_name as det

    rows = getattr(nusc, field)
    assert rows and len({r["token"] for r in rows}) == len(rows)
    if field == "category":
        names = {r["name"] for r in rows}
        assert {"vehicle.car", "human.pedestrian.stroller", "vehicle.emergency.police"} <= names
        assert {det(n) for n in names} >= {"car", "pedestrian", "barrier", "traffic_cone", None}

"""Labels of the real Argoverse 2 sample log against numbers computed by hand from its feather tables and map
files (tests/av2_fixture.py: pandas, pyquaternion, numpy, shapely; no bevlab geometry, no av2).

The log has no images: the labels are made for grey placeholder images written next to each LiDAR sweep (see
tests/av2_fixture.py); skipped when the fixture is absent.
"""

import json

import numpy as np
import pandas as pd
import pytest
import shapely

from bevlab.data.labels.argoverse2 import Av2Log, prepare_argoverse2
from bevlab.data.labels.folder import read_camera_labels
from bevlab.data.labels.manifest import read_manifest, read_stats
from bevlab.data.protocol import ARGOVERSE2_LAYOUT, BIT_FOV, BIT_OCCLUDED, BIT_UNMAPPED, decode_bits
from tests.av2_fixture import (
    CAMERA,
    X,
    Z,
    bev_of,
    cell_of,
    cells_in,
    city_from_ego,
    city_from_ground,
    ego_from_cam,
    footprint,
    image_hw,
    intrinsics,
    mirror_with_placeholder_images,
)

pytestmark = pytest.mark.fixtures
LOG = "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
SWEEPS = (315966265259836000, 315966265360032000)
VEHICLE = ARGOVERSE2_LAYOUT.pon_classes.index("vehicle")
IGNORE = ARGOVERSE2_LAYOUT.pon_ignore_bit


@pytest.fixture(scope="module")
def real(av2_real_root, tmp_path_factory):
    base = tmp_path_factory.mktemp("av2")
    image_ts = mirror_with_placeholder_images(av2_real_root / "val", base / "sensor" / "val", LOG)
    report = prepare_argoverse2(base / "sensor", "val", base / "labels", every=1, check=1, progress=False)
    return av2_real_root / "val" / LOG, base, image_ts, report


def frame(real, lidar_ts):
    """Everything the checks of one sweep need, computed by hand."""
    log_dir, base, image_ts, _ = real
    ts = image_ts[lidar_ts]
    pon, bevlab = read_camera_labels(base / "labels", f"{LOG}/{CAMERA}/{ts}")
    city_from_g = city_from_ground(log_dir, ts)
    ground_from_cam = np.linalg.inv(city_from_g) @ city_from_ego(log_dir, ts) @ ego_from_cam(log_dir)
    gx, gy = cells_in(ground_from_cam)
    ground = np.stack([gx, gy, np.zeros_like(gx), np.ones_like(gx)], -1)  # 196 200 4
    city = ground @ city_from_g.T
    cam = ground @ np.linalg.inv(ground_from_cam).T
    uv = cam[..., :3] @ intrinsics(log_dir).T
    h, w = image_hw(log_dir)
    u, v = uv[..., 0] / uv[..., 2], uv[..., 1] / uv[..., 2]
    fov = (cam[..., 2] > 0.1) & (u > 2) & (u < w - 3) & (v > 2) & (v < h - 3)  # well inside the image
    # PON's LiDAR occlusion written out: bins of x / z, 0.25 / 50 wide; a cell is occluded when its bin's
    # farthest return is nearer than the cell
    sweep = pd.read_feather(log_dir / "sensors" / "lidar" / f"{lidar_ts}.feather")[["x", "y", "z"]]
    cam_from_lidar = np.linalg.inv(city_from_ego(log_dir, ts) @ ego_from_cam(log_dir)) @ city_from_ego(
        log_dir, lidar_ts
    )
    pts = sweep.to_numpy(np.float64) @ cam_from_lidar[:3, :3].T + cam_from_lidar[:3, 3]
    ray = np.round(pts[:, 0] / pts[:, 2] / 0.005 + 5000)
    keep = (ray > 0) & (ray < 10000) & (pts[:, 2] > 0)
    farthest = np.zeros(10000)
    np.maximum.at(farthest, ray[keep].astype(int), pts[keep, 2])
    occluded = farthest[np.clip(np.round(X / Z / 0.005 + 5000).astype(int), 0, 9999)] < Z
    return {
        "pon": decode_bits(pon, IGNORE + 1),
        "bevlab": decode_bits(bevlab, BIT_UNMAPPED + 1),
        "city_xy": city[..., :2],
        "fov": fov,
        "occluded": occluded,
        "ground_from_city_lidar": np.linalg.inv(city_from_g) @ city_from_ego(log_dir, lidar_ts),
        "ground_from_cam": ground_from_cam,
    }


def cuboids(real, lidar_ts, category):
    table = pd.read_feather(real[0] / "annotations.feather")
    return table[(table["timestamp_ns"] == lidar_ts) & (table["category"] == category)]


def test_labels_for_both_lidar_sweeps(real):
    _, base, image_ts, report = real
    assert sorted(image_ts) == list(SWEEPS)
    keys = [f"{LOG}/{CAMERA}/{image_ts[ts]}" for ts in SWEEPS]
    assert report.tokens == keys and report.written == 2 and report.skipped == 0
    manifest = read_manifest(base / "labels")
    assert manifest.complete and manifest.scenes == [LOG] and manifest.options == {"every": 1}
    assert manifest.counts["pon_files"] == manifest.counts["bevlab_files"] == 2
    assert read_stats(base / "labels")[LOG][CAMERA].samples == 2
    assert len(report.check_files) == 1 and report.check_files[0].stat().st_size > 10_000


@pytest.mark.parametrize("lidar_ts", SWEEPS)
def test_drivable_area_is_the_maps_and_covers_the_egos_lane_ahead(real, lidar_ts):
    f = frame(real, lidar_ts)
    vector_map = json.loads(next((real[0] / "map").glob("log_map_archive_*.json")).read_text())
    ring = lambda pts: [(p["x"], p["y"]) for p in pts]  # noqa: E731
    area = shapely.union_all(
        [shapely.Polygon(ring(d["area_boundary"])) for d in vector_map["drivable_areas"].values()]
    )
    expected = shapely.contains_xy(area, f["city_xy"][..., 0], f["city_xy"][..., 1])
    drivable = f["bevlab"][0]
    assert (expected & drivable).sum() / (expected | drivable).sum() > 0.99
    np.testing.assert_array_equal(drivable, f["pon"][0])  # same bit in both files

    # the lane the ego is in and its successors, in the field of view
    lanes = vector_map["lane_segments"]
    polygon = {
        int(k): shapely.Polygon(ring(s["right_lane_boundary"]) + ring(s["left_lane_boundary"])[::-1])
        for k, s in lanes.items()
    }
    ego = shapely.Point(city_from_ego(real[0], real[2][lidar_ts])[:2, 3])
    ahead = [k for k, p in polygon.items() if p.contains(ego)]
    assert ahead, "the ego is in a lane segment"
    for _ in range(3):
        ahead += [s for k in ahead for s in lanes[str(k)]["successors"] if s in polygon and s not in ahead]
    lane = shapely.contains_xy(
        shapely.union_all([polygon[k] for k in ahead]), *np.moveaxis(f["city_xy"], -1, 0)
    )
    cells = lane & f["fov"]
    assert cells.sum() > 250  # the ego's lane turns left into the crossing street: ~20 m2 of it in view
    assert drivable[cells].mean() > 0.99
    straight = f["fov"] & (np.abs(X) < 1.0) & (Z < 15.0)  # and the road right in front of the car
    assert straight.sum() > 50 and drivable[straight].all()
    assert f["bevlab"][ARGOVERSE2_LAYOUT.static_classes.index("lane")][cells].mean() > 0.99


@pytest.mark.parametrize("lidar_ts", SWEEPS)
def test_every_visible_regular_vehicle_is_in_the_vehicle_channel(real, lidar_ts):
    f = frame(real, lidar_ts)
    vehicle = f["pon"][VEHICLE]
    t = f["ground_from_city_lidar"]
    rows = cuboids(real, lidar_ts, "REGULAR_VEHICLE")
    seen, footprints = 0, []
    for _, row in rows.iterrows():
        centre = t[:2, :3] @ [row["tx_m"], row["ty_m"], row["tz_m"]] + t[:2, 3]
        xz = bev_of(f["ground_from_cam"], centre[None])[0]
        corners = footprint(row) @ t[:3, :3].T + t[:3, 3]
        footprints.append(shapely.Polygon(bev_of(f["ground_from_cam"], corners[:, :2])))
        ij = cell_of(xz)
        if ij is None or not f["fov"][ij] or f["occluded"][ij]:
            continue
        seen += 1
        assert vehicle[ij], f"REGULAR_VEHICLE {row['track_uuid']} at BEV {xz} is not in the vehicle channel"
        assert not f["pon"][IGNORE][ij]
    assert seen >= 3  # the sweep has three visible cars in front of the camera
    # and the vehicle channel holds nothing but REGULAR_VEHICLE footprints (half a cell of slack)
    union = shapely.union_all(footprints).buffer(0.2)
    assert shapely.contains_xy(union, X[vehicle], Z[vehicle]).all()


@pytest.mark.parametrize("lidar_ts", SWEEPS)
def test_unmapped_categories_set_the_ignore_and_unmapped_bits(real, lidar_ts):
    f = frame(real, lidar_ts)
    t = f["ground_from_city_lidar"]
    checked = 0
    for category in ("BOLLARD", "STROLLER", "CONSTRUCTION_CONE"):
        for _, row in cuboids(real, lidar_ts, category).iterrows():
            corners = footprint(row) @ t[:3, :3].T + t[:3, 3]
            inside = shapely.contains_xy(shapely.Polygon(bev_of(f["ground_from_cam"], corners[:, :2])), X, Z)
            if not inside.any():  # smaller than a cell, or off the grid
                continue
            checked += 1
            assert f["bevlab"][BIT_UNMAPPED][inside].all() and f["pon"][IGNORE][inside].all(), category
    assert checked >= 3


@pytest.mark.parametrize("lidar_ts", SWEEPS)
def test_fov_and_occlusion_bits_agree_with_the_hand_computation(real, lidar_ts):
    f = frame(real, lidar_ts)
    fov = f["bevlab"][BIT_FOV]
    assert fov[f["fov"]].all()  # every cell well inside the image is in the FOV bit
    assert fov.sum() < f["fov"].sum() * 1.02
    inside = f["fov"]
    np.testing.assert_array_equal(f["bevlab"][BIT_OCCLUDED][inside], f["occluded"][inside])


def test_ground_frame_puts_the_road_at_z0(real):
    """av2's ego origin is the rear axle, ~0.32 m above the road: bevlab lowers it onto the map's ground, so
    LiDAR returns off the road ahead are at z ~ 0 in the ground frame (and at ~ -0.33 in the ego frame)."""
    log_dir = real[0]
    data = Av2Log(log_dir.parent, LOG, CAMERA)
    ts = SWEEPS[0]
    ego = pd.read_feather(log_dir / "sensors" / "lidar" / f"{ts}.feather")[["x", "y", "z"]].to_numpy(float)
    road = (ego[:, 0] > 4) & (ego[:, 0] < 12) & (np.abs(ego[:, 1]) < 1.5)
    ground_from_ego = np.linalg.inv(data.city_from_ground(ts)) @ data.city_from_ego(ts)
    ground = ego @ ground_from_ego[:3, :3].T + ground_from_ego[:3, 3]
    assert abs(np.median(ego[road, 2]) + 0.33) < 0.1
    assert abs(np.median(ground[road, 2])) < 0.1
    assert 0.25 < data.ego_height(data.city_from_ego(ts)) < 0.4


def test_data_module_clips_of_the_real_log(real, tmp_path):
    """Clips of the two sweeps (the log serves as train and val): poses in the reference's ground frame, by
    hand from the feather tables, and the labels of the files."""
    import os

    from bevlab.data import Argoverse2DataModule

    log_dir, base, image_ts, _ = real
    root = tmp_path / "sensor"
    for split in ("train", "val"):
        (root / split).mkdir(parents=True)
        os.symlink(base / "sensor" / "val" / LOG, root / split / LOG)
        prepare_argoverse2(root, split, tmp_path / "labels" / split, every=1, progress=False)
    dm = Argoverse2DataModule(
        root=str(root), labels=str(tmp_path / "labels"), image_size=(64, 48), eval_num_frames=2,
        eval_ref_index=0, eval_gap=(1, 1), batch_size=1,
    )  # fmt: skip
    item = dm.dataset("val")[0]
    ref, nxt = (image_ts[t] for t in SWEEPS)
    assert item["token"] == f"{LOG}/{CAMERA}/{ref}"
    ground_from_city = np.linalg.inv(city_from_ground(log_dir, ref))
    for i, ts in enumerate((ref, nxt)):
        expected = ground_from_city @ city_from_ego(log_dir, ts) @ ego_from_cam(log_dir)
        np.testing.assert_allclose(item["world_from_cam"][i].numpy(), expected, atol=1e-6)
    assert (
        1.6 < item["world_from_cam"][0, 2, 3] < 1.8
    )  # the camera 1.40 m above the axle, 1.72 m above the road
    pon, bevlab = read_camera_labels(base / "labels", item["token"])
    np.testing.assert_array_equal(item["labels"][0].numpy(), decode_bits(bevlab, 9)[0])
    np.testing.assert_array_equal(item["fov"].numpy(), decode_bits(bevlab, 9)[BIT_FOV])
    assert (
        item["image_labels"].shape == (2, 4, 16, 12) and item["image_labels"][:, 0, -4:].float().mean() > 0.5
    )


def test_log_geometry_is_avs_bit_for_bit(real):
    """Av2Log reads the pose and calibration tables itself (no SE3 object per pose row): every one of the
    log's 2706 poses and the camera are av2's own (read_city_SE3_ego, PinholeCamera.from_feather), exactly."""
    from av2.geometry.camera.pinhole_camera import PinholeCamera
    from av2.utils.io import read_city_SE3_ego

    log_dir = real[0]
    data = Av2Log(log_dir.parent, LOG, CAMERA)
    poses = read_city_SE3_ego(log_dir)
    assert len(poses) == 2706
    for ts, pose in poses.items():
        np.testing.assert_array_equal(data.city_from_ego(int(ts)), pose.transform_matrix)
    camera = PinholeCamera.from_feather(log_dir, CAMERA)
    np.testing.assert_array_equal(data.intrinsics, camera.intrinsics.K)
    np.testing.assert_array_equal(data.ego_from_cam, camera.ego_SE3_cam.transform_matrix)
    assert data.image_hw == (camera.height_px, camera.width_px)

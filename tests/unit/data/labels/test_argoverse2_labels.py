"""Argoverse 2 label pieces: the class layout and category table, cuboid footprints, frame synchronisation."""

import numpy as np
import pandas as pd
import pytest
import shapely

from bevlab.data.labels.argoverse2 import bottom_corners_ego, log_frames, transform_polygons
from bevlab.data.labels.render import CameraKeyframe, render_camera_labels
from bevlab.data.protocol import (
    ARGOVERSE2_CATEGORY_CLASSES,
    ARGOVERSE2_LAYOUT,
    ARGOVERSE_OBJECT_CLASSES,
    BIT_FOV,
    NUSCENES_LAYOUT,
    PON_NUSCENES_CLASSES,
    argoverse2_class,
    decode_bits,
)
from bevlab.geometry import BEVGrid


def test_layouts():
    assert NUSCENES_LAYOUT.pon_ignore_bit == 14 and NUSCENES_LAYOUT.object_classes == PON_NUSCENES_CLASSES[4:]
    assert ARGOVERSE2_LAYOUT.pon_classes == ("drivable_area", *ARGOVERSE_OBJECT_CLASSES)
    assert ARGOVERSE2_LAYOUT.pon_ignore_bit == 8  # PON's Argoverse files: 8 classes + ignore
    assert ARGOVERSE2_LAYOUT.pon_static_classes == ("drivable_area",)
    assert ARGOVERSE2_LAYOUT.object_classes == ARGOVERSE_OBJECT_CLASSES


def test_every_av2_category_has_a_class_or_is_ignored():
    from av2.datasets.sensor.constants import AnnotationCategories

    names = {c.value for c in AnnotationCategories}
    assert set(ARGOVERSE2_CATEGORY_CLASSES) <= names  # no typo in the table
    assert set(ARGOVERSE2_CATEGORY_CLASSES.values()) == set(
        ARGOVERSE_OBJECT_CLASSES
    )  # every class is reachable
    # PON's Argoverse 1 table, carried over where the category kept its meaning
    assert argoverse2_class("REGULAR_VEHICLE") == "vehicle" and argoverse2_class("BICYCLIST") == "bicycle"
    assert (
        argoverse2_class("MOTORCYCLIST") == "motorcycle"
        and argoverse2_class("LARGE_VEHICLE") == "large_vehicle"
    )
    for ignored in (
        "STROLLER",
        "ANIMAL",
        "DOG",
        "BOLLARD",
        "CONSTRUCTION_CONE",
        "WHEELED_RIDER",
        "SOMETHING_NEW",
    ):
        assert argoverse2_class(ignored) is None


def test_label_files_follow_the_av2_layout():
    grid = BEVGrid()
    k = np.array([[100.0, 0, 48], [0, 100.0, 64], [0, 0, 1]])
    world_from_cam = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1.0]])  # level camera
    road = shapely.box(0, -4, 60, 4)  # world x forward: BEV x in [-4, 4]
    box = np.array([[[10, 1], [10, -1], [6, -1], [6, 1]], [[20, 1], [20, 0], [19, 0], [19, 1]]], float)
    frame = CameraKeyframe("log/cam/1", k, world_from_cam, (128, 96), box, ["bus", None])
    labels = render_camera_labels(frame, {"drivable_area": [road], "lane": [road]}, grid, ARGOVERSE2_LAYOUT)
    pon, bevlab = decode_bits(labels.pon_file(), 9), decode_bits(labels.bevlab_file(), 9)
    i, j = int((8 - 1) / 0.25), int((0 + 25) / 0.25)  # the bus at z = 6..10, x = -1..1
    assert pon[0][i, j] and pon[ARGOVERSE2_LAYOUT.pon_classes.index("bus")][i, j]
    assert bevlab[0][i, j] and bevlab[2][i, j] and not bevlab[1].any()  # drivable, lane, no crossing
    assert not bevlab[3:BIT_FOV].any()  # bits of nuScenes' walkway etc. stay 0
    i = int((19.5 - 1) / 0.25)
    assert pon[8][i, j - 2] and bevlab[8][i, j - 2]  # the unmapped box: ignore and unmapped
    with pytest.raises(ValueError, match="unknown object classes"):
        render_camera_labels(
            CameraKeyframe("t", k, world_from_cam, (128, 96), box[:1], ["car"]), {}, grid, ARGOVERSE2_LAYOUT
        )
    with pytest.raises(ValueError, match="unknown static classes"):
        render_camera_labels(frame, {"walkway": [road]}, grid, ARGOVERSE2_LAYOUT)


def test_bottom_corners_are_avs_cuboid_bottom_face():
    from av2.geometry.geometry import quat_to_mat
    from av2.geometry.se3 import SE3
    from av2.structures.cuboid import Cuboid

    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    rows = pd.DataFrame(
        {
            "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3],
            "tx_m": rng.normal(size=5) * 10, "ty_m": rng.normal(size=5) * 10, "tz_m": rng.normal(size=5),
            "length_m": rng.uniform(1, 10, 5), "width_m": rng.uniform(1, 3, 5),
            "height_m": rng.uniform(1, 4, 5),
        }
    )  # fmt: skip
    ours = bottom_corners_ego(rows)
    for n, row in rows.iterrows():
        pose = SE3(quat_to_mat(q[n]), row[["tx_m", "ty_m", "tz_m"]].to_numpy(float))
        cuboid = Cuboid(pose, row.length_m, row.width_m, row.height_m, "X", 0)
        vertices = cuboid.vertices_m  # 8 3; the bottom face: object z = -h/2
        local = (vertices - pose.translation) @ pose.rotation
        bottom = vertices[np.isclose(local[:, 2], -row.height_m / 2)]
        assert len(bottom) == 4
        np.testing.assert_allclose(np.sort(ours[n], axis=0), np.sort(bottom, axis=0), atol=1e-9)
        assert shapely.Polygon(ours[n][:, :2]).is_valid  # ring order


def test_transform_polygons_projects_along_the_target_z():
    square = shapely.Polygon([(0, 0, 1), (2, 0, 1), (2, 2, 3), (0, 2, 3)])
    b_from_a = np.eye(4)
    b_from_a[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # a rotation about x: a's z becomes b's -y
    (moved,) = transform_polygons([square], b_from_a)
    assert not moved.has_z
    np.testing.assert_allclose(np.asarray(moved.exterior.coords)[:4], [[0, -1], [2, -1], [2, -3], [0, -3]])


def test_frames_pair_sweeps_with_images_within_half_a_camera_period(tmp_path):
    log = tmp_path / "split" / "log0"
    (log / "sensors" / "lidar").mkdir(parents=True)
    (log / "sensors" / "cameras" / "ring_front_center").mkdir(parents=True)
    sweeps = [1_000_000_000 + i * 100_000_000 for i in range(6)]
    for ts in sweeps:
        (log / "sensors" / "lidar" / f"{ts}.feather").touch()
    offsets = [0, 5_000_000, -12_000_000, 30_000_000, None, 2_000_000]  # 30 ms: too far; None: no image
    for ts, off in zip(sweeps, offsets, strict=True):
        if off is not None:
            (log / "sensors" / "cameras" / "ring_front_center" / f"{ts + off}.jpg").touch()
    frames = log_frames(tmp_path / "split", "log0", "ring_front_center")
    assert [(f.lidar_ts, f.image_ts - f.lidar_ts) for f in frames] == [
        (sweeps[0], 0),
        (sweeps[1], 5_000_000),
        (sweeps[2], -12_000_000),
        (sweeps[5], 2_000_000),
    ]
    assert frames[1].key == f"log0/ring_front_center/{sweeps[1] + 5_000_000}" and frames[
        1
    ].image.name.endswith(".jpg")
    assert [f.lidar_ts for f in log_frames(tmp_path / "split", "log0", "ring_front_center", every=2)] == [
        sweeps[0],
        sweeps[2],
    ]


def test_frames_pair_like_avs_synchronization_database(tmp_path):
    """log_frames lists one camera's folder but pairs like av2's SynchronizationDB (ties, the 25 ms edge)."""
    from av2.utils.synchronization_database import SynchronizationDB

    rng = np.random.default_rng(0)
    log = tmp_path / "split" / "log0"
    cams = log / "sensors" / "cameras"
    (log / "sensors" / "lidar").mkdir(parents=True)
    sweeps = 1_000_000_000 + 100_000_000 * np.arange(40) + rng.integers(-600_000, 600_000, 40)
    for ts in sweeps:
        (log / "sensors" / "lidar" / f"{ts}.feather").touch()
    images = 1_000_000_000 + 50_000_000 * np.arange(80) + rng.integers(-20_000_000, 20_000_000, 80)
    edge = [sweeps[3] + 7, sweeps[3] - 7, sweeps[9] + 25_000_000, sweeps[11] - 25_000_001]  # ties, 25 ms
    images = np.concatenate([images[rng.random(80) > 0.2], edge])
    for name in ("ring_front_center", "ring_side_left"):
        (cams / name).mkdir(parents=True)
    for ts in np.unique(images):
        (cams / "ring_front_center" / f"{ts}.jpg").touch()
    (cams / "ring_side_left" / f"{images[0]}.jpg").touch()
    (cams / "ring_front_center" / ".tmp.jpg").touch()
    sdb = SynchronizationDB(str(tmp_path / "split"), collect_single_log_id="log0")
    for every in (1, 3):
        expected = [(int(ts), sdb.get_closest_cam_channel_timestamp(int(ts), "ring_front_center", "log0"))
                    for ts in sorted(sweeps)[::every]]  # fmt: skip
        frames = log_frames(tmp_path / "split", "log0", "ring_front_center", every)
        ours = [(f.lidar_ts, f.image_ts) for f in frames]
        assert ours == [(ts, int(cam)) for ts, cam in expected if cam is not None]
    assert log_frames(tmp_path / "split", "log0", "ring_rear_left") == []  # no folder: no frame

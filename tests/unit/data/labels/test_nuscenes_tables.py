"""NuScenesTables reads what nuscenes-devkit reads: the same records, reverse index, boxes, sweeps, maps."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from bevlab.data.labels.maps import load_map_polygons
from bevlab.data.labels.nuscenes_tables import (
    CAMERA_INDEX_TABLES,
    TABLE_NAMES,
    box_bottom_corners,
    category_to_detection_name,
    read_lidar_points,
)
from bevlab.data.nuscenes_records import load_nuscenes, load_tables
from tests.nuscenes_builder import Box, Frame, Scene, write_dataset

CATEGORIES = ["vehicle.car", "human.pedestrian.adult", "vehicle.emergency.police", "movable_object.barrier"]


@pytest.fixture(scope="module")
def dataroot(tmp_path_factory):
    rng = np.random.default_rng(0)
    road = shapely.box(-20, -6, 120, 6).difference(shapely.Point(30, 0).buffer(2.0, 6))
    layers = {
        "drivable_area": [road],
        "walkway": [shapely.box(-20, 6, 120, 9)],
        "lane": [shapely.box(-20, -6, 120, 0)],
        "carpark_area": [],
    }
    boxes = [
        Box(
            (rng.uniform(0, 60), rng.uniform(-8, 8), 0.8),
            (1.8, 4.5, 1.6),
            rng.uniform(-3, 3),
            CATEGORIES[i % 4],
        )
        for i in range(12)
    ]
    frames = [Frame((5.0 * i, 0.3 * i), 0.05 * i, boxes, rng.uniform(-20, 20, (500, 3))) for i in range(3)]
    root = tmp_path_factory.mktemp("tables") / "nuscenes"
    write_dataset(
        root, [Scene("scene-0001", frames), Scene("scene-0002", frames[:2])], {"singapore-onenorth": layers}
    )
    return root


def test_records_and_reverse_index_are_the_devkits(dataroot):
    devkit, ours = load_nuscenes(dataroot, "v1.0-mini"), load_tables(dataroot, "v1.0-mini")
    for table in TABLE_NAMES:
        theirs = getattr(devkit, table)
        if table == "map":
            theirs = [{k: v for k, v in r.items() if k != "mask"} for r in theirs]  # the devkit's map raster
        if table == "log":
            theirs = [{k: v for k, v in r.items() if k != "map_token"} for r in theirs]
        assert getattr(ours, table) == theirs, table
    sample = devkit.sample[0]
    assert ours.get("sample", sample["token"]) == sample and sample["data"] and sample["anns"]
    with pytest.raises(KeyError):
        ours.get("sample", "no such token")


def test_the_camera_index_tables_give_the_devkits_camera_index(dataroot, tmp_path):
    """What ``NuScenesDataModule.setup`` reads (7 tables, no annotations) indexes the same keyframes, files,
    intrinsics and poses as the devkit's ``NuScenes``."""
    from bevlab.data.nuscenes import index_scenes

    devkit = load_nuscenes(dataroot, "v1.0-mini")
    ours = load_tables(dataroot, "v1.0-mini", CAMERA_INDEX_TABLES)
    assert ours.table_names == [t for t in TABLE_NAMES if t in CAMERA_INDEX_TABLES]
    assert not hasattr(ours, "sample_annotation") and all(s["anns"] == [] for s in ours.sample)
    assert [s["data"] for s in ours.sample] == [s["data"] for s in devkit.sample]
    scenes = [s["name"] for s in devkit.scene]
    expected, got = index_scenes(devkit, "CAM_FRONT", scenes), index_scenes(ours, "CAM_FRONT", scenes)
    assert list(got) == scenes and [len(v) for v in got.values()] == [3, 2]
    for name in scenes:
        for a, b in zip(expected[name], got[name], strict=True):
            assert (a.token, a.image, a.image_hw) == (b.token, b.image, b.image_hw)
            np.testing.assert_array_equal(a.intrinsics, b.intrinsics)
            np.testing.assert_array_equal(a.world_from_cam, b.world_from_cam)
    with pytest.raises(ValueError, match="not nuScenes tables"):
        load_tables(dataroot, "v1.0-mini", ["sample", "samples"])
    # the annotation table is not needed: a dataroot without it still indexes
    partial = tmp_path / "partial"
    (partial / "v1.0-mini").mkdir(parents=True)
    for table in CAMERA_INDEX_TABLES:
        (partial / "v1.0-mini" / f"{table}.json").symlink_to(dataroot / "v1.0-mini" / f"{table}.json")
    assert len(load_tables(partial, "v1.0-mini", CAMERA_INDEX_TABLES).sample) == 5


def test_boxes_sweeps_and_classes_are_the_devkits(dataroot):
    from nuscenes.eval.detection.utils import category_to_detection_name as devkit_name
    from nuscenes.utils.data_classes import LidarPointCloud

    devkit, ours = load_nuscenes(dataroot, "v1.0-mini"), load_tables(dataroot, "v1.0-mini")
    for sample in devkit.sample:
        sd = sample["data"]["CAM_FRONT"]
        expected = np.array([b.bottom_corners()[:2].T for b in devkit.get_boxes(sd)])
        records = [ours.get("sample_annotation", t) for t in ours.get("sample", sample["token"])["anns"]]
        np.testing.assert_array_equal(box_bottom_corners(records), expected)  # bit for bit
        lidar = devkit.get("sample_data", sample["data"]["LIDAR_TOP"])
        path = f"{dataroot}/{lidar['filename']}"
        np.testing.assert_array_equal(
            read_lidar_points(path), LidarPointCloud.from_file(path).points[:3].T.astype(np.float64)
        )
    for category in [c["name"] for c in devkit.category] + ["no.such.category"]:
        assert category_to_detection_name(category) == devkit_name(category)
    assert box_bottom_corners([]).shape == (0, 4, 2)


def test_map_polygons_are_the_devkits(dataroot):
    from nuscenes.map_expansion.map_api import NuScenesMap

    nusc_map = NuScenesMap(str(dataroot), "singapore-onenorth")
    ours = load_map_polygons(dataroot, "singapore-onenorth")
    for name, layer in (("drivable_area", "drivable_area"), ("walkway", "walkway"), ("lane", "lane")):
        tokens = [
            t for r in getattr(nusc_map, layer) for t in r.get("polygon_tokens", [r.get("polygon_token")])
        ]
        expected = [nusc_map.extract_polygon(t) for t in tokens]
        assert len(ours.polygons[name]) == len(expected) > 0
        for a, b in zip(ours.polygons[name], expected, strict=True):
            assert shapely.equals_exact(a, b, tolerance=0.0) and a.wkb == b.wkb
    assert ours.polygons["carpark"] == []

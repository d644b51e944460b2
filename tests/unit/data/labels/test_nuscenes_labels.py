"""Hand-built nuScenes cases through the devkit and the whole generator, against masks computed by hand.

The expected masks map every cell to the world with the camera pose written out by hand (ego pose, camera
1.7 m ahead and 1.5 m up, looking along the ego's x axis) and test it with shapely's point-in-polygon.
"""

import numpy as np
import pytest
import shapely

from bevlab.data.labels.manifest import read_stats
from bevlab.data.labels.nuscenes import prepare_nuscenes, read_camera_labels
from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    PON_IGNORE_BIT,
    PON_NUSCENES_CLASSES,
    decode_bits,
)
from bevlab.geometry import BEVGrid
from tests.nuscenes_builder import Box, Frame, Scene, far_wall, intrinsics, tok, write_dataset

GRID = BEVGrid()
X = np.broadcast_to(-25.0 + 0.25 * np.arange(200), (196, 200))
Z = np.broadcast_to(1.0 + 0.25 * np.arange(196)[:, None], (196, 200))
HW = (90, 160)

U_CARPARK = shapely.Polygon(
    [
        (20.05, -5.05),
        (20.05, -2.05),
        (28.05, -2.05),
        (28.05, 2.05),
        (20.05, 2.05),
        (20.05, 5.05),
        (32.15, 5.05),
        (32.15, -5.05),
    ]
)  # opens towards the camera
ROAD_WITH_HOLE = shapely.Polygon(
    [(-10.1, -8.1), (80.1, -8.1), (80.1, 8.1), (-10.1, 8.1)],
    [[(40.1, -3.1), (50.1, -3.1), (50.1, 3.1), (40.1, 3.1)]],
)
EDGE_RATIO = -intrinsics(HW)[0, 2] / intrinsics(HW)[0, 0]  # x / z of the image's left edge


def world_of_cells(ego_xy=(0.0, 0.0), ego_yaw=0.0):
    forward, left = 1.7 + Z, -X  # camera 1.7 m ahead of the ego origin; camera x points right = -left
    c, s = np.cos(ego_yaw), np.sin(ego_yaw)
    return ego_xy[0] + c * forward - s * left, ego_xy[1] + s * forward + c * left


def footprint(cx, cy, w, length, yaw):
    dx = np.array([1, 1, -1, -1]) * length / 2
    dy = np.array([1, -1, -1, 1]) * w / 2
    c, s = np.cos(yaw), np.sin(yaw)
    return shapely.Polygon(np.stack([cx + c * dx - s * dy, cy + s * dx + c * dy], axis=1))


def shadow_sweep():
    pts = far_wall(60.0)
    ratio = pts[:, 0] / pts[:, 2]
    wall = (ratio >= 0.1 - 1e-9) & (ratio <= 0.2 + 1e-9)
    pts[wall] /= 6.0
    return pts


STRADDLE = Box((1.7 + 20.0, -EDGE_RATIO * 20.0, 0.8), (1.8, 4.5, 1.6), 0.3)  # on the left FOV edge at z = 20
POLICE = Box((1.7 + 15.0, -3.0, 0.8), (1.9, 4.8, 1.6), -0.2, "vehicle.emergency.police")
TRUCK = Box((1.7 + 35.0, 6.0, 1.5), (2.5, 8.0, 3.0), 0.05, "vehicle.truck")
ROTATED = Frame((100.0, 50.0), 0.7, [Box((110.0, 58.0, 0.8), (1.8, 4.5, 1.6), 1.1)])


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    root = tmp_path_factory.mktemp("nusc")
    frames = [Frame(boxes=[STRADDLE, POLICE, TRUCK], lidar_cam=shadow_sweep()), ROTATED]
    maps = {
        "singapore-onenorth": {
            "drivable_area": [ROAD_WITH_HOLE],
            "carpark_area": [U_CARPARK],
            "lane": [ROTATED_LANE],
        }
    }
    write_dataset(root / "data", [Scene("scene-0001", frames)], maps, image_hw=HW)
    report = prepare_nuscenes(root / "data", "v1.0-mini", root / "labels", progress=False)
    tokens = [tok("sd", "scene-0001", i, "CAM_FRONT") for i in range(len(frames))]
    assert report.tokens == tokens
    return root / "labels", [read_camera_labels(root / "labels", t) for t in tokens]


ROTATED_LANE = shapely.Polygon([(95.0, 40.0), (140.0, 80.0), (135.0, 85.0), (90.0, 45.0)])


def pon_bit(label, name):
    return decode_bits(label, 15)[PON_NUSCENES_CLASSES.index(name)]


def test_u_shaped_car_park_and_road_with_hole_are_exact(labelled):
    _, [(pon, bevlab), _] = labelled
    wx, wy = world_of_cells()
    np.testing.assert_array_equal(pon_bit(pon, "carpark"), shapely.contains_xy(U_CARPARK, wx, wy))
    np.testing.assert_array_equal(pon_bit(pon, "drivable_area"), shapely.contains_xy(ROAD_WITH_HOLE, wx, wy))
    notch = shapely.contains_xy(shapely.box(20.1, -2.0, 28.0, 2.0), wx, wy)
    hole = shapely.contains_xy(shapely.box(40.2, -3.0, 50.0, 3.0), wx, wy)
    assert notch.sum() > 300 and hole.sum() > 700
    assert not pon_bit(pon, "carpark")[notch].any() and not pon_bit(pon, "drivable_area")[hole].any()
    # both files hold the same static classes
    np.testing.assert_array_equal(decode_bits(pon, 4), decode_bits(bevlab, 4))


def test_box_straddling_the_fov_edge_is_labelled_whole(labelled):
    _, [(pon, _), _] = labelled
    wx, wy = world_of_cells()
    box = shapely.contains_xy(footprint(STRADDLE.center[0], STRADDLE.center[1], 1.8, 4.5, 0.3), wx, wy)
    hfov = X / Z >= EDGE_RATIO
    assert (box & hfov).sum() > 20 and (box & ~hfov).sum() > 20
    np.testing.assert_array_equal(pon_bit(pon, "car"), box)
    ignore = decode_bits(pon, 15)[PON_IGNORE_BIT]
    assert ignore[box & ~hfov].all()


def test_police_car_goes_to_ignore_and_unmapped(labelled):
    _, [(pon, bevlab), _] = labelled
    wx, wy = world_of_cells()
    police = shapely.contains_xy(footprint(POLICE.center[0], POLICE.center[1], 1.9, 4.8, -0.2), wx, wy)
    truck = shapely.contains_xy(footprint(TRUCK.center[0], TRUCK.center[1], 2.5, 8.0, 0.05), wx, wy)
    assert police.sum() > 100
    np.testing.assert_array_equal(decode_bits(bevlab, 9)[BIT_UNMAPPED], police)
    assert decode_bits(pon, 15)[PON_IGNORE_BIT][police].all()
    assert not decode_bits(pon, 14)[4:][:, police].any()  # no object class under the police car
    np.testing.assert_array_equal(pon_bit(pon, "truck"), truck)


def test_lidar_shadow_and_fov_bits(labelled):
    _, [(pon, bevlab), _] = labelled
    bits = decode_bits(bevlab, 9)
    k = intrinsics(HW)
    u, v = k[0, 0] * X / Z + k[0, 2], k[1, 1] * 1.5 / Z + k[1, 2]
    fov = (u >= -0.5) & (u < HW[1] - 0.5) & (v >= -0.5) & (v < HW[0] - 0.5)
    shadow = (X / Z > 0.1025) & (X / Z < 0.1975) & (Z > 10.0)
    np.testing.assert_array_equal(bits[BIT_FOV], fov)
    np.testing.assert_array_equal(bits[BIT_OCCLUDED], fov & shadow)
    hfov = (u >= 0) & (u < HW[1])
    police = bits[BIT_UNMAPPED]
    np.testing.assert_array_equal(
        decode_bits(pon, 15)[PON_IGNORE_BIT], ~hfov | shadow | police | ((X == -25) & (Z == 1))
    )


def test_rotated_ego_pose(labelled):
    _, [_, (pon, bevlab)] = labelled
    wx, wy = world_of_cells(ROTATED.ego_xy, ROTATED.ego_yaw)
    car = footprint(110.0, 58.0, 1.8, 4.5, 1.1)
    np.testing.assert_array_equal(pon_bit(pon, "car"), shapely.contains_xy(car, wx, wy))
    lane = decode_bits(bevlab, 6)[5]
    expected = shapely.contains_xy(ROTATED_LANE, wx, wy)
    assert expected.sum() > 500
    boundary = shapely.distance(ROTATED_LANE.boundary, shapely.points(wx, wy)) < 1e-9
    np.testing.assert_array_equal(lane[~boundary], expected[~boundary])


def test_statistics_count_visible_cells(labelled):
    folder, [(pon, bevlab), (pon2, bevlab2)] = labelled
    stats = read_stats(folder)["scene-0001"]["CAM_FRONT"]
    assert stats.samples == 2
    bits = [decode_bits(b, 9) for b in (bevlab, bevlab2)]
    visible = [b[BIT_FOV] & ~b[BIT_OCCLUDED] & ~b[BIT_UNMAPPED] for b in bits]
    assert stats.static_visible.cells == sum(v.sum() for v in visible)
    carpark = sum((b[3] & v).sum() for b, v in zip(bits, visible, strict=True))
    assert stats.static_visible.positive["carpark"] == carpark
    freqs = stats.frequencies()
    assert 0 < freqs["drivable_area"] < 1 and freqs["occlusion"] > 0 and freqs["walkway"] == 0


def test_refuses_labels_of_another_grid(labelled):
    folder, _ = labelled
    data = folder.parent / "data"
    before = sorted(p.stat().st_mtime_ns for p in folder.rglob("*.png"))
    with pytest.raises(ValueError, match="the grid is .* there"):
        prepare_nuscenes(data, "v1.0-mini", folder, grid=BEVGrid(resolution=0.5), progress=False)
    assert sorted(p.stat().st_mtime_ns for p in folder.rglob("*.png")) == before

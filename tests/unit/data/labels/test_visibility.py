"""FOV and LiDAR occlusion masks: hand-computed cases and PON's rules written out independently."""

import numpy as np

from bevlab.data.labels.visibility import horizontal_fov_mask, occlusion_mask, true_fov_mask
from bevlab.geometry import BEVGrid
from tests.nuscenes_builder import ego_from_cam, far_wall, intrinsics

GRID = BEVGrid()
X = -25.0 + 0.25 * np.arange(200)
Z = 1.0 + 0.25 * np.arange(196)[:, None]


def test_horizontal_fov_is_the_column_test():
    k = intrinsics((900, 1600))
    got = horizontal_fov_mask(k, 1600, GRID)
    # a cell is in the horizontal FOV when the ray through it leaves the camera between the image's side edges
    left, right = (0 - k[0, 2]) / k[0, 0], (1600 - k[0, 2]) / k[0, 0]
    np.testing.assert_array_equal(got, (X / Z >= left) & (X / Z < right))
    assert got[-1, 100] and not got[0, 0] and not got[0, -1]


def test_true_fov_of_a_level_camera_by_hand():
    k = intrinsics((900, 1600))
    fov = true_fov_mask(k, ego_from_cam(), (900, 1600), GRID)
    # a level camera 1.5 m above the ground sees ground point (x, z) at u = fx x / z + cx, v = fy 1.5 / z + cy
    u = k[0, 0] * X / Z + k[0, 2]
    v = k[1, 1] * 1.5 / Z + k[1, 2] + 0 * X
    np.testing.assert_array_equal(fov, (u >= -0.5) & (u < 1599.5) & (v >= -0.5) & (v < 899.5))
    assert not fov[Z[:, 0] < 4.6].any() and fov[Z[:, 0] > 4.7, 100].all()  # ground below the image is out


def test_no_return_occludes_everything_and_a_far_wall_nothing():
    assert occlusion_mask(np.zeros((0, 3)), GRID).all()
    occ = occlusion_mask(far_wall(60.0), GRID)
    # only the far-left corner cell's ray falls in PON's dropped bin 0
    assert occ.sum() == 1 and occ[0, 0]


def test_a_wall_casts_a_known_shadow():
    # returns at 60 m on every ray, except the rays 0.1 <= x / z <= 0.2 that hit a wall 10 m ahead
    pts = far_wall(60.0)
    ratio = pts[:, 0] / pts[:, 2]
    wall = (ratio >= 0.1 - 1e-9) & (ratio <= 0.2 + 1e-9)
    pts[wall] = pts[wall] / 6.0
    occ = occlusion_mask(pts, GRID)
    # bins are 0.005 wide around multiples of 0.005; bins 20 and 40 also hold a far return, so the shadow
    # covers the cells of bins 21-39: x / z in (0.1025, 0.1975)
    expected = (X / Z > 0.1025) & (X / Z < 0.1975) & (Z > 10.0)
    expected[0, 0] = True
    np.testing.assert_array_equal(occ, expected)
    assert occ[int((15 - 1) / 0.25), int((2 + 25) / 0.25)]  # x = 2, z = 15 is behind the wall
    assert not occ[int((9 - 1) / 0.25), int((1 + 25) / 0.25)]  # x = 1, z = 9 is in front of it


def test_points_behind_the_camera_are_ignored():
    pts = np.concatenate([far_wall(60.0), -far_wall(60.0) * [1, 1, 1]])
    np.testing.assert_array_equal(occlusion_mask(pts, GRID), occlusion_mask(far_wall(60.0), GRID))

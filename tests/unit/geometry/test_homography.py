"""The homography against independent projections (numpy by hand, nuscenes-devkit) and its invariances."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from nuscenes.utils.geometry_utils import view_points

from bevlab.geometry import (
    BEVGrid,
    bev_from_bev,
    fov_mask,
    img_from_bev,
    invert_rigid,
    perturb_img_from_bev,
    project_bev,
    scale_intrinsics,
)

from .cameras import bev_to_world_ground, make_camera, make_intrinsics, project

GRID = BEVGrid()
IMAGE_HW = (900, 1600)


def _h(k, world_from_cam_n, world_from_cam_ref):
    return img_from_bev(
        torch.tensor(k), invert_rigid(torch.tensor(world_from_cam_n)), torch.tensor(world_from_cam_ref)
    )


def _cells():
    z, x = np.meshgrid(GRID.z_coords().numpy(), GRID.x_coords().numpy(), indexing="ij")
    return x, z


def test_homography_matches_numpy_projection_of_ground_points():
    k = make_intrinsics()
    ref = make_camera(height=1.5, pitch=0.02, roll=0.01)
    other = make_camera(height=1.5, pitch=0.03, ego_xy=(6.0, 0.8), ego_yaw=0.1)
    x, z = _cells()
    ground = bev_to_world_ground(ref, x, z)
    uv_np, depth_np = project(k, other, ground)
    uv, depth = project_bev(_h(k, other, ref), GRID)
    front = depth_np > 0.5
    assert np.allclose(depth.numpy(), depth_np, atol=1e-9)
    assert np.allclose(uv.numpy()[front], uv_np[front], atol=1e-6)


def test_homography_matches_nuscenes_view_points():
    k = make_intrinsics(fx=1252.8, cx=826.6, cy=469.98)
    ref = make_camera(height=1.51, pitch=-0.01, roll=0.005, yaw=0.01, ego_xy=(411.3, 1180.9), ego_yaw=2.1)
    x, z = _cells()
    ground = bev_to_world_ground(ref, x, z).reshape(-1, 3)
    cam_from_world = np.linalg.inv(ref)
    pts_cam = (ground @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]).T  # 3 x n
    uv_devkit = view_points(pts_cam, k, normalize=True)[:2].T.reshape(*x.shape, 2)
    uv, depth = project_bev(_h(k, ref, ref), GRID)
    # for the reference camera every BEV cell is in front of it
    assert (depth > 0.9).all()
    assert np.allclose(uv.numpy(), uv_devkit, atol=1e-6)


def test_reference_depth_is_the_cell_depth_for_a_level_camera():
    k = make_intrinsics()
    ref = make_camera(height=1.7)
    _, depth = project_bev(_h(k, ref, ref), GRID)
    assert torch.allclose(depth, GRID.z_coords()[:, None].expand(196, 200), atol=1e-9)


def test_points_behind_the_camera_are_never_visible():
    k = make_intrinsics()
    ref = make_camera()
    # a camera that looks backwards at the same place: the reference BEV region is behind it
    backwards = make_camera(yaw=np.pi)
    h = _h(k, backwards, ref)
    uv, depth = project_bev(h, GRID)
    assert (depth < 0).all()
    # the homography alone would put many of these points inside the image
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= 0) & (u < IMAGE_HW[1]) & (v >= 0) & (v < IMAGE_HW[0])
    assert inside.any()
    assert not fov_mask(h, GRID, IMAGE_HW).any()


angles = st.floats(-0.15, 0.15)


@given(
    fx=st.floats(300, 2500),
    aspect=st.floats(0.8, 1.25),
    cx_frac=st.floats(0.3, 0.7),
    cy_frac=st.floats(0.3, 0.7),
    height=st.floats(0.8, 3.0),
    pitch=angles,
    roll=angles,
    yaw=st.floats(-0.5, 0.5),
    dx=st.floats(-20, 20),
    dy=st.floats(-5, 5),
    dyaw=st.floats(-0.6, 0.6),
)
@settings(max_examples=60, deadline=None)
def test_property_homography_equals_projection_and_fov_is_sound(
    fx, aspect, cx_frac, cy_frac, height, pitch, roll, yaw, dx, dy, dyaw
):
    k = make_intrinsics(fx=fx, fy=fx * aspect, cx=cx_frac * IMAGE_HW[1], cy=cy_frac * IMAGE_HW[0])
    ref = make_camera(height=height, pitch=pitch, roll=roll)
    other = make_camera(height=height, pitch=pitch, roll=roll, yaw=yaw, ego_xy=(dx, dy), ego_yaw=dyaw)
    grid = BEVGrid(resolution=1.0)
    z, x = np.meshgrid(grid.z_coords().numpy(), grid.x_coords().numpy(), indexing="ij")
    uv_np, depth_np = project(k, other, bev_to_world_ground(ref, x, z))
    h = _h(k, other, ref)
    uv, depth = project_bev(h, grid)
    assert np.allclose(depth.numpy(), depth_np, atol=1e-7)
    ok = depth_np > 0.5
    assert np.allclose(uv.numpy()[ok], uv_np[ok], rtol=1e-9, atol=1e-5)
    mask = fov_mask(h, grid, IMAGE_HW).numpy()
    inside = (
        (depth_np > 0.1)
        & (uv_np[..., 0] >= -0.5) & (uv_np[..., 0] < IMAGE_HW[1] - 0.5)
        & (uv_np[..., 1] >= -0.5) & (uv_np[..., 1] < IMAGE_HW[0] - 0.5)
    )
    assert not (mask & (depth_np <= 0.1)).any(), "a point behind the camera was marked visible"
    assert (mask == inside).mean() > 0.999  # only float ties on the image border may differ


@given(
    pitch=angles, roll=angles, yaw=st.floats(-0.4, 0.4),
    dx=st.floats(-15, 15), dy=st.floats(-4, 4), dyaw=st.floats(-0.5, 0.5),
)
@settings(max_examples=40, deadline=None)
def test_property_bev_image_bev_round_trip_is_identity_inside_fov(pitch, roll, yaw, dx, dy, dyaw):
    k = make_intrinsics()
    ref = make_camera(pitch=pitch, roll=roll)
    other = make_camera(pitch=pitch, roll=roll, yaw=yaw, ego_xy=(dx, dy), ego_yaw=dyaw)
    h = _h(k, other, ref)
    grid = BEVGrid(resolution=1.0)
    mask = fov_mask(h, grid, IMAGE_HW)
    uv, _ = project_bev(h, grid)
    q = torch.cat([uv, torch.ones_like(uv[..., :1])], -1)
    p = torch.einsum("ij,hwj->hwi", torch.linalg.inv(h), q)
    back = p[..., :2] / p[..., 2:]
    pts = grid.cell_points()[..., :2]
    assert torch.allclose(back[mask], pts[mask], atol=1e-6)


@given(scale_h=st.floats(0.2, 2.0), scale_w=st.floats(0.2, 2.0), u=st.floats(0, 1599), v=st.floats(500, 899))
@settings(max_examples=50, deadline=None)
def test_property_resized_image_gives_the_same_ground_points(scale_h, scale_w, u, v):
    k = make_intrinsics()
    ref = make_camera(pitch=0.05)
    dst = (max(1, round(IMAGE_HW[0] * scale_h)), max(1, round(IMAGE_HW[1] * scale_w)))
    h = _h(k, ref, ref)
    h2 = _h(scale_intrinsics(torch.tensor(k), IMAGE_HW, dst).numpy(), ref, ref)
    # the same physical image location in both images (pixel edges map to pixel edges)
    u2 = (u + 0.5) * dst[1] / IMAGE_HW[1] - 0.5
    v2 = (v + 0.5) * dst[0] / IMAGE_HW[0] - 0.5
    p1 = torch.linalg.inv(h) @ torch.tensor([u, v, 1.0], dtype=torch.float64)
    p2 = torch.linalg.inv(h2) @ torch.tensor([u2, v2, 1.0], dtype=torch.float64)
    assert torch.allclose(p1[:2] / p1[2], p2[:2] / p2[2], rtol=1e-9, atol=1e-7)


def test_scale_intrinsics_matches_opencv_resize_of_a_dot():
    cv2 = pytest.importorskip("cv2")
    vv, uu = np.mgrid[:90, :160]
    img = np.exp(
        -((uu - 101.0) ** 2 + (vv - 41.0) ** 2) / (2 * 5.0**2)
    ).astype(np.float32)  # blob at (101, 41)
    small = cv2.resize(img, (64, 36), interpolation=cv2.INTER_AREA)
    vv, uu = np.mgrid[:36, :64]
    centre = np.array([(uu * small).sum(), (vv * small).sum()]) / small.sum()
    k = torch.tensor(make_intrinsics(fx=100, cx=0, cy=0))
    k2 = scale_intrinsics(k, (90, 160), (36, 64))
    expect = (k2 @ torch.linalg.inv(k) @ torch.tensor([101.0, 41.0, 1.0], dtype=torch.float64))[:2]
    assert np.allclose(centre, expect.numpy(), atol=0.02)


def test_bev_from_bev_maps_ground_points_between_frames():
    a = make_camera(pitch=0.02, ego_xy=(3.0, 1.0), ego_yaw=0.3)
    b = make_camera(pitch=0.01, ego_xy=(10.0, 2.0), ego_yaw=0.1)
    xs, zs = np.array([-3.0, 0.0, 7.5]), np.array([5.0, 20.0, 33.0])
    world = bev_to_world_ground(a, xs, zs)
    t = bev_from_bev(torch.tensor(b), torch.tensor(a))
    pb = (t @ torch.tensor(np.stack([xs, zs, np.ones(3)]), dtype=torch.float64)).T
    # pb must lift to the same world points through b's BEV map
    assert np.allclose(bev_to_world_ground(b, pb[:, 0].numpy(), pb[:, 1].numpy()), world, atol=1e-9)


def test_pose_noise_moves_the_warp_by_about_its_std():
    k = make_intrinsics()
    ref = make_camera()
    h = _h(k, ref, ref)
    assert perturb_img_from_bev(h, GRID, 0.0) is h
    gen = torch.Generator().manual_seed(0)
    hs = perturb_img_from_bev(h.expand(200, 3, 3), GRID, 0.5, generator=gen)
    corners = torch.tensor(
        [[GRID.x_min, GRID.z_min, 1.0], [GRID.x_max, GRID.z_max, 1.0]], dtype=torch.float64
    )
    q = torch.einsum("nij,kj->nki", hs, corners)
    # where the noisy warp sends the true corners, pulled back through the true warp, is the noisy point
    back = torch.einsum("ij,nkj->nki", torch.linalg.inv(h), q)
    err = back[..., :2] / back[..., 2:] - corners[:, :2]
    assert 0.4 < err.std().item() < 0.6

"""Warps with grid_sample against analytic scenes."""

import numpy as np
import torch

from bevlab.geometry import (
    BEVGrid,
    bev_from_bev,
    fov_mask,
    img_from_bev,
    invert_rigid,
    scale_intrinsics,
    warp_bev_to_bev,
    warp_bev_to_image,
    warp_image_to_bev,
)

from .cameras import bev_to_world_ground, make_camera, make_intrinsics

IMAGE_HW = (900, 1600)
SQUARE = 8.0  # metres (at 50 m a 900 px image resolves less than 1 px per metre in depth)


def checker(x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
    return ((np.floor(x_world / SQUARE) + np.floor(y_world / SQUARE)) % 2).astype(np.float32)


def render_ground_checkerboard(
    k: np.ndarray, world_from_cam: np.ndarray, hw, supersample: int = 4
) -> np.ndarray:
    """Ray-cast the ground plane z = 0 textured with a checkerboard (plain numpy), box-filtered."""
    h, w = hw
    s = supersample
    offs = (np.arange(s) + 0.5) / s - 0.5
    v = (np.arange(h)[:, None] + offs[None]).reshape(-1)
    u = (np.arange(w)[:, None] + offs[None]).reshape(-1)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    rays_cam = np.stack([uu, vv, np.ones_like(uu)], -1) @ np.linalg.inv(k).T
    rays = rays_cam @ world_from_cam[:3, :3].T
    centre = world_from_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -centre[2] / rays[..., 2]
    hit = t > 0
    px = centre[0] + t * rays[..., 0]
    py = centre[1] + t * rays[..., 1]
    img = np.where(hit, checker(np.where(hit, px, 0), np.where(hit, py, 0)), 0.5)
    return img.reshape(h, s, w, s).mean(axis=(1, 3)).astype(np.float32)


def _h(k, world_from_cam_n, world_from_cam_ref):
    return img_from_bev(
        torch.tensor(k), invert_rigid(torch.tensor(world_from_cam_n)), torch.tensor(world_from_cam_ref)
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_checkerboard_warps_to_the_analytic_checkerboard():
    k = make_intrinsics()
    ref = make_camera(height=1.6, pitch=0.03, roll=0.01, ego_xy=(2.0, 1.0), ego_yaw=0.2)
    img = render_ground_checkerboard(k, ref, IMAGE_HW)
    grid = BEVGrid()
    h = _h(k, ref, ref)[None]
    bev, mask = warp_image_to_bev(torch.from_numpy(img)[None, None], h, grid, IMAGE_HW)
    mask = mask[0, 0].numpy()
    assert mask.mean() > 0.4  # the FOV covers a good part of the grid
    pts = bev_to_world_ground(ref, *np.meshgrid(grid.x_coords().numpy(), grid.z_coords().numpy()))
    truth = checker(pts[..., 0], pts[..., 1]) > 0.5
    pred = bev[0, 0].numpy() > 0.5
    assert iou(pred & mask, truth & mask) >= 0.98
    assert iou(~pred & mask, ~truth & mask) >= 0.98
    # the test can fail: the authors' 1-1.5 m misregistration, even 0.5 m, or fy := fx, is far below
    shifted = make_camera(height=1.6, pitch=0.03, roll=0.01, ego_xy=(2.5, 1.0), ego_yaw=0.2)
    wrong_k = make_intrinsics(fy=1.1 * k[0, 0])
    for h_wrong in (_h(k, ref, shifted)[None], _h(wrong_k, ref, ref)[None]):
        bev_w, mask_w = warp_image_to_bev(torch.from_numpy(img)[None, None], h_wrong, grid, IMAGE_HW)
        m = mask_w[0, 0].numpy()
        assert iou((bev_w[0, 0].numpy() > 0.5) & m, truth & m) < 0.9


def test_the_same_checkerboard_from_a_second_frame_and_a_smaller_feature_map():
    """Frame n (moved, turned) warped to the reference BEV at stride 4 of the image and of the grid."""
    k = make_intrinsics()
    # (an axis-aligned reference at the origin would put checker edges exactly on cell centres: ties)
    ref = make_camera(height=1.6, pitch=0.02, ego_xy=(0.37, 0.23), ego_yaw=0.05)
    other = make_camera(height=1.6, pitch=0.02, ego_xy=(-6.0, 1.5), ego_yaw=-0.15)
    hw_small = (450, 800)
    k_small = scale_intrinsics(torch.tensor(k), IMAGE_HW, hw_small).numpy()
    img = render_ground_checkerboard(k_small, other, hw_small)
    feat = torch.nn.functional.avg_pool2d(torch.from_numpy(img)[None, None], 2)  # a stride-2 "feature map"
    grid = BEVGrid(resolution=0.5)
    bev, mask = warp_image_to_bev(feat, _h(k_small, other, ref)[None], grid, hw_small)
    mask = mask[0, 0].numpy()
    pts = bev_to_world_ground(ref, *np.meshgrid(grid.x_coords().numpy(), grid.z_coords().numpy()))
    truth = checker(pts[..., 0], pts[..., 1]) > 0.5
    near = grid.z_coords().numpy()[:, None] < 20  # a stride-2 map of a 800 px image resolves less far away
    m = mask & near
    assert iou((bev[0, 0].numpy() > 0.5) & m, truth & m) >= 0.97


def test_masking_outside_the_fov_and_behind_the_camera():
    k = make_intrinsics()
    ref = make_camera()
    grid = BEVGrid(resolution=1.0)
    ones = torch.ones(1, 3, 90, 160)
    h = _h(k, ref, ref)[None]
    bev, mask = warp_image_to_bev(ones, h, grid, IMAGE_HW)
    expect = fov_mask(h, grid, IMAGE_HW)
    assert torch.equal(mask[:, 0], expect)
    assert torch.all(bev[:, :, ~expect[0]] == 0)
    back = make_camera(yaw=np.pi)
    bev, mask = warp_image_to_bev(ones, _h(k, back, ref)[None], grid, IMAGE_HW)
    assert not mask.any() and not bev.any()


def test_bev_to_image_and_back_is_identity_inside_the_fov():
    """Labels warped into the image and back land on the same cells (nearest, exact geometry)."""
    k = make_intrinsics()
    ref = make_camera(pitch=0.04)
    grid = BEVGrid()
    h = _h(k, ref, ref)[None]
    rng = np.random.default_rng(0)
    blocks = torch.from_numpy(rng.random((1, 1, 49, 50)) > 0.5).float()
    labels = torch.nn.functional.interpolate(blocks, size=grid.shape, mode="nearest")  # 1 m blocks
    img, img_mask = warp_bev_to_image(labels, h, grid, IMAGE_HW, IMAGE_HW, mode="nearest")
    assert img_mask.any() and not img_mask[0, 0, :300].any()  # the sky never meets the ground
    back, mask = warp_image_to_bev(img, h, grid, IMAGE_HW, mode="nearest")
    near = grid.z_coords()[:, None].expand(grid.shape) < 25
    m = mask[0, 0] & near
    assert (back[0, 0][m] == labels[0, 0][m]).float().mean() > 0.995


def test_bool_labels_keep_their_dtype():
    k = make_intrinsics()
    ref = make_camera()
    grid = BEVGrid(resolution=0.5)
    labels = torch.zeros(2, 3, *grid.shape, dtype=torch.bool)
    labels[:, 1, 10:40] = True
    out, mask = warp_bev_to_image(labels, _h(k, ref, ref)[None].expand(2, 3, 3), grid, IMAGE_HW, (225, 400))
    assert out.dtype == torch.bool and out.shape == (2, 3, 225, 400) and mask.shape == (2, 1, 225, 400)
    assert out[:, 1].any() and not out[:, 0].any()


def test_warp_bev_to_bev_moves_a_landmark():
    a = make_camera(ego_xy=(0.0, 0.0))
    b = make_camera(ego_xy=(10.0, 0.0))  # 10 m further forward
    grid = BEVGrid(resolution=0.5)
    src = torch.zeros(1, 1, *grid.shape)
    # a landmark at x = 2 m, z = 30 m in a's BEV -> z = 20 m in b's BEV (x unchanged)
    i, j = int((30 - grid.z_min) / 0.5), int((2 - grid.x_min) / 0.5)
    src[0, 0, i, j] = 1.0
    out, cover = warp_bev_to_bev(src, bev_from_bev(torch.tensor(b), torch.tensor(a))[None], grid, grid,
                                 mode="nearest")
    ii, jj = np.unravel_index(out[0, 0].argmax().item(), grid.shape)
    assert grid.z_coords()[ii].item() == 20.0 and grid.x_coords()[jj].item() == 2.0
    # b's cells beyond z = 40 m lie beyond a's grid (a's z = 50 m)
    z = grid.z_coords()
    assert cover[0, 0, z < 39.5].all() and not cover[0, 0, z > 40.0].any()


def test_half_precision_inputs_sample_at_float32_positions():
    """bf16 features (autocast) are sampled where float32 ones are: a column-index map (integers below 256 are
    exact in bf16) warped with nearest sampling picks the same columns, and the dtype is kept."""
    k = make_intrinsics()
    ref = make_camera()
    grid = BEVGrid(resolution=0.5)
    columns = torch.arange(200, dtype=torch.float32).expand(1, 1, 90, 200).contiguous()
    h = _h(k, ref, ref)[None]
    expected, _ = warp_image_to_bev(columns, h, grid, IMAGE_HW, mode="nearest")
    got, _ = warp_image_to_bev(columns.to(torch.bfloat16), h, grid, IMAGE_HW, mode="nearest")
    assert got.dtype == torch.bfloat16 and torch.equal(got.float(), expected)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        auto, _ = warp_image_to_bev(columns.to(torch.bfloat16), h, grid, IMAGE_HW, mode="nearest")
    assert torch.equal(auto.float(), expected)


def test_sample_bilinear_is_sample_at_up_to_round_off():
    """The gather of pixel vectors gives grid_sample's values (zeros outside, rejected cells 0) in any input
    layout and dtype, channels-last, and an infinite pixel outside every footprint stays hidden."""
    from bevlab.geometry import bev_sampling_grid, sample_at, sample_bilinear

    torch.manual_seed(0)
    k = make_intrinsics()
    h = _h(k, make_camera(), make_camera())[None].expand(2, 3, 3)
    coords, mask = bev_sampling_grid(h, BEVGrid(resolution=1.0), IMAGE_HW)
    edge = torch.rand(2, 7, 11, 2, dtype=torch.float64) * 2.6 - 1.3  # beyond the borders too
    for grid in (coords, edge):
        x = torch.randn(2, 16, 9, 16)
        expected = sample_at(x, grid)
        for layout in (x, x.contiguous(memory_format=torch.channels_last)):
            got = sample_bilinear(layout, grid)
            assert got.is_contiguous(memory_format=torch.channels_last)
            assert (got - expected).abs().max() < 1e-5
        half = sample_bilinear(x.to(torch.bfloat16), grid)
        assert half.dtype == torch.bfloat16
        assert (half.float() - sample_at(x.to(torch.bfloat16), grid).float()).abs().max() < 0.05
    assert torch.equal(sample_bilinear(torch.ones(2, 1, 9, 16), coords)[:, 0] > 0, mask)  # 0 where rejected
    x = torch.rand(1, 2, 9, 16)
    x[..., 0, 0] = float("inf")
    far = torch.full((1, 3, 3, 2), 0.5, dtype=torch.float64)  # nowhere near pixel (0, 0)
    assert torch.isfinite(sample_bilinear(x, far)).all() and torch.isfinite(sample_at(x, far)).all()

"""Exact ground-plane homographies between the reference BEV grid and the images of a clip.

See docs/protocol.md, "Frames and grid".

Every matrix here is float64 and batched over leading dimensions.

- ``ground_from_bev``: PON's affine lift of the reference camera's x-z plane onto the world ground plane:
  the BEV point ``(x, z)`` goes to world ``(X, Y) = R[:2, [0, 2]] (x, z) + t[:2]`` at ``Z = 0``, with
  ``R, t`` from ``world_from_cam_ref``. This is the map PON's label generator uses, so labels line up.
- ``img_from_bev``: ``H_n = K_n [cam_n_from_world @ ground_from_bev]_{3x3}`` maps homogeneous BEV metres
  ``(x, z, 1)`` to pixels of frame ``n``. For ``p = (x, z, 1)`` the third coordinate of ``H_n p`` is the
  depth of the ground point in camera ``n`` (``K``'s last row is ``(0, 0, 1)``), which is what the FOV
  depth test reads: a homography alone maps points behind the camera to valid-looking pixels.

Pixel convention: pixel ``(u, v)`` has its centre at integer coordinates (OpenCV, nuScenes), so an image of
width ``W`` spans ``u`` in ``[-0.5, W - 0.5]``.
"""

from __future__ import annotations

import functools

import torch

from bevlab.geometry.grid import BEVGrid
from bevlab.geometry.transforms import invert_rigid

MIN_DEPTH = 0.1
"""Ground points closer than this (metres, along the optical axis) are outside the FOV."""


def ground_from_bev(world_from_cam_ref: torch.Tensor) -> torch.Tensor:
    """``(..., 4, 3)``: BEV ``(x, z, 1)`` of the reference camera -> world ground ``(X, Y, 0, 1)``."""
    t = world_from_cam_ref.to(torch.float64)
    out = torch.zeros(*t.shape[:-2], 4, 3, dtype=torch.float64, device=t.device)
    out[..., :2, 0] = t[..., :2, 0]
    out[..., :2, 1] = t[..., :2, 2]
    out[..., :2, 2] = t[..., :2, 3]
    out[..., 3, 2] = 1.0
    return out


def ground2d_from_bev(world_from_cam: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` affine: BEV ``(x, z, 1)`` of a camera -> world ground ``(X, Y, 1)``."""
    a = ground_from_bev(world_from_cam)
    return a[..., [0, 1, 3], :]


def bev_from_bev(world_from_cam_dst: torch.Tensor, world_from_cam_src: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` affine: BEV metres of camera ``src`` -> BEV metres of camera ``dst`` (same ground)."""
    return torch.linalg.inv(ground2d_from_bev(world_from_cam_dst)) @ ground2d_from_bev(world_from_cam_src)


def img_from_bev(
    intrinsics: torch.Tensor, cam_from_world: torch.Tensor, world_from_cam_ref: torch.Tensor
) -> torch.Tensor:
    """``(..., 3, 3)`` homography: reference BEV ``(x, z, 1)`` metres -> pixels of the camera ``cam``.

    Args:
        intrinsics: ``(..., 3, 3)`` K of the (possibly resized) image of frame n.
        cam_from_world: ``(..., 4, 4)`` pose of frame n's camera.
        world_from_cam_ref: ``(..., 4, 4)`` pose of the reference camera (defines the BEV frame).
    """
    k = intrinsics.to(torch.float64)
    if not torch.allclose(k[..., 2, :], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=k.device)):
        raise ValueError("img_from_bev: the last row of the intrinsics must be (0, 0, 1)")
    cam_from_bev = (cam_from_world.to(torch.float64) @ ground_from_bev(world_from_cam_ref))[..., :3, :]
    return k @ cam_from_bev


def clip_img_from_bev(
    intrinsics: torch.Tensor, world_from_cam: torch.Tensor, ref_index: torch.Tensor | int
) -> torch.Tensor:
    """Homographies of every frame of a clip to the reference BEV.

    Args:
        intrinsics: ``b t 3 3`` K of the (possibly resized) images.
        world_from_cam: ``b t 4 4`` camera poses in the world frame.
        ref_index: ``b`` (or an int) index of the reference frame, whose camera defines the BEV frame.

    Returns:
        ``b t 3 3`` float64.
    """
    b, t = world_from_cam.shape[:2]
    idx = torch.as_tensor(ref_index, device=world_from_cam.device).long().expand(b)
    world_from_ref = world_from_cam[torch.arange(b, device=world_from_cam.device), idx]  # b 4 4
    cam_from_world = invert_rigid(world_from_cam.to(torch.float64))
    return img_from_bev(intrinsics, cam_from_world, world_from_ref[:, None].expand(b, t, 4, 4))


def project_bev(img_from_bev_: torch.Tensor, grid: BEVGrid) -> tuple[torch.Tensor, torch.Tensor]:
    """Project every cell of ``grid`` into the image.

    Returns:
        ``uv`` ``(..., h, w, 2)`` pixel coordinates and ``depth`` ``(..., h, w)`` metres (float64). ``uv`` is
        meaningless where ``depth <= 0``.
    """
    h = img_from_bev_.to(torch.float64)
    p = _cell_points(grid, h.device)  # h w 3
    q = torch.einsum("...ij,hwj->...hwi", h, p)
    depth = q[..., 2]
    safe = torch.where(depth.abs() < 1e-12, torch.full_like(depth, 1e-12), depth)
    return q[..., :2] / safe[..., None], depth


@functools.lru_cache(maxsize=32)
def _cell_points(grid: BEVGrid, device: torch.device) -> torch.Tensor:
    """``grid.cell_points`` (float64) made once per grid and device: every warp of a stream reads them."""
    return grid.cell_points(device=device)


def fov_mask(
    img_from_bev_: torch.Tensor, grid: BEVGrid, image_hw: tuple[int, int], min_depth: float = MIN_DEPTH
) -> torch.Tensor:
    """Cells of ``grid`` whose ground point is in front of the camera and projects into the image.

    Returns ``(..., h, w)`` bool. The image of size ``image_hw = (H, W)`` spans ``[-0.5, W - 0.5]`` x
    ``[-0.5, H - 0.5]``; depth must exceed ``min_depth`` metres.
    """
    uv, depth = project_bev(img_from_bev_, grid)
    height, width = image_hw
    u, v = uv[..., 0], uv[..., 1]
    return (depth > min_depth) & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)


def scale_intrinsics(
    intrinsics: torch.Tensor, src_hw: tuple[int, int], dst_hw: tuple[int, int]
) -> torch.Tensor:
    """K for an image resized (not cropped) from ``src_hw`` to ``dst_hw`` = (H, W).

    Exact for resampling that maps pixel edges to pixel edges (OpenCV ``resize``, ``F.interpolate`` with
    ``align_corners=False``): ``u' + 0.5 = (u + 0.5) * W' / W``.
    """
    k = torch.as_tensor(intrinsics).to(torch.float64).clone()
    sy = dst_hw[0] / src_hw[0]
    sx = dst_hw[1] / src_hw[1]
    k[..., 0, :] *= sx
    k[..., 1, :] *= sy
    k[..., 0, 2] += 0.5 * sx - 0.5
    k[..., 1, 2] += 0.5 * sy - 0.5
    return k


def perturb_img_from_bev(
    img_from_bev_: torch.Tensor, grid: BEVGrid, std_m: float, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Simulate pose error the paper's way: noisy ground points, and the homography refitted from them.

    Gaussian noise (std in metres) moves the four ground points that define each warp (paper Fig. "pose
    noise"). The four points are the corners of ``grid``; the result maps each true corner to the image
    location of its noisy counterpart.
    """
    if std_m <= 0:
        return img_from_bev_
    from kornia.geometry.transform import get_perspective_transform

    h = img_from_bev_.to(torch.float64)
    batch = h.shape[:-2]
    corners = torch.tensor(
        [
            [grid.x_min, grid.z_min],
            [grid.x_max, grid.z_min],
            [grid.x_max, grid.z_max],
            [grid.x_min, grid.z_max],
        ],
        dtype=torch.float64,
        device=h.device,
    )
    src = corners.expand(*batch, 4, 2).reshape(-1, 4, 2)
    noise = torch.randn(src.shape, generator=generator, dtype=torch.float64) * std_m
    noisy_from_true = get_perspective_transform(src, src + noise.to(h.device))  # n 3 3
    return h @ noisy_from_true.reshape(*batch, 3, 3)

"""Checks that the written sensor data agrees with the world, computed from the WRITTEN files and calibration.

Shared by the nuScenes and Argoverse 2 format tests. Each check returns a score, so tests can also show that a
wrong calibration or pose makes it fail.
"""

from __future__ import annotations

import colorsys

import numpy as np
import shapely
import torch

from bevlab.geometry import BEVGrid, img_from_bev, invert_rigid, warp_image_to_bev


def project(k: np.ndarray, cam_from_world: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(n, 2)`` and depths ``(n,)`` of world points ``(n, 3)``."""
    cam = points @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    uv = cam @ k.T
    return uv[:, :2] / np.maximum(uv[:, 2:], 1e-9), cam[:, 2]


def box_sdf(points: np.ndarray, centers: np.ndarray, sizes_wlh: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """Signed distance ``(n,)`` of points to the nearest upright box surface (negative inside)."""
    best = np.full(len(points), np.inf)
    for c, (w, length, h), yaw in zip(centers, sizes_wlh, yaws, strict=True):
        rel = points - c
        ca, sa = np.cos(yaw), np.sin(yaw)
        local = np.stack([ca * rel[:, 0] + sa * rel[:, 1], -sa * rel[:, 0] + ca * rel[:, 1], rel[:, 2]], 1)
        q = np.abs(local) - np.array([length, w, h]) / 2
        d = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
        best = np.where(np.abs(d) < np.abs(best), d, best)
    return best


def share_on_surfaces(points: np.ndarray, centers, sizes, yaws, tol: float = 0.06) -> float:
    """Fraction of LiDAR returns (world) on the ground plane or on a box surface, within ``tol`` metres."""
    on_ground = np.abs(points[:, 2]) < tol
    rest = ~on_ground
    on_box = np.zeros(len(points), bool)
    if rest.any() and len(centers):
        on_box[rest] = (
            np.abs(box_sdf(points[rest], np.asarray(centers), np.asarray(sizes), np.asarray(yaws))) < tol
        )
    return float((on_ground | on_box).mean())


def box_rects(k, cam_from_world, centers, sizes, yaws, hw, pad: int = 2) -> list[tuple[int, int, int, int]]:
    """Image rectangles ``(u0, v0, u1, v1)`` covering the projections of the boxes in front of the camera."""
    rects = []
    h, w = hw
    g = np.linspace(-0.5, 0.5, 9)
    lattice = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(
        -1, 3
    )  # points through the box volume
    for c, (bw, bl, bh), yaw in zip(centers, sizes, yaws, strict=True):
        ca, sa = np.cos(yaw), np.sin(yaw)
        local = lattice * np.array([bl, bw, bh])
        world = local @ np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]).T + c
        uv, depth = project(k, cam_from_world, world)
        front = depth > 0.1
        if not front.any():
            continue
        u0, v0 = np.floor(uv[front].min(0)).astype(int) - pad
        u1, v1 = np.ceil(uv[front].max(0)).astype(int) + pad
        if front.all() or (u1 - u0) * (v1 - v0) < 4 * w * h:
            rects.append((u0, v0, u1, v1))
        else:  # straddles the camera plane: the sampled part in front is a good enough bound
            rects.append((max(u0, -w), max(v0, -h), min(u1, 2 * w), min(v1, 2 * h)))
    return rects


def ground_colour_agreement(
    image, k, cam_from_world, polygons: dict[str, object], rects, rng, n: int = 400, max_depth: float = 25.0
) -> tuple[float, int]:
    """Sample ground points deep inside each class polygon, keep those that project into the image outside
    every box rectangle, and classify each pixel by the nearest class-median colour.

    Returns the share of points whose pixel is nearest to its own class's median colour, and the point count.
    """
    h, w = image.shape[:2]
    world_from_cam = np.linalg.inv(cam_from_world)
    fan = np.array(
        [[-1.0, 1.0], [1.0, 1.0], [max_depth * 0.7, max_depth], [-max_depth * 0.7, max_depth]]
    )  # x, z
    view = shapely.Polygon(fan @ world_from_cam[:2][:, [0, 2]].T + world_from_cam[:2, 3])
    samples: dict[str, np.ndarray] = {}
    for name, poly in polygons.items():
        region = poly.intersection(view)
        if region.is_empty:
            continue
        x0, y0, x1, y1 = region.bounds
        pts = rng.uniform([x0, y0], [x1, y1], size=(n * 8, 2))
        pts = pts[shapely.contains_xy(region, pts[:, 0], pts[:, 1])][: n * 4]
        uv, depth = project(k, cam_from_world, np.concatenate([pts, np.zeros((len(pts), 1))], 1))
        ok = (
            (depth > 1.0)
            & (depth < max_depth)
            & (uv[:, 0] >= 1)
            & (uv[:, 0] < w - 1)
            & (uv[:, 1] >= 1)
            & (uv[:, 1] < h - 1)
        )
        for u0, v0, u1, v1 in rects:
            ok &= ~((uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1))
        uv = np.round(uv[ok]).astype(int)[:n]
        samples[name] = image[uv[:, 1], uv[:, 0]].astype(np.float64)
    samples = {k_: v for k_, v in samples.items() if len(v) >= 10}
    if len(samples) < 2:
        return float("nan"), 0
    medians = {name: np.median(v, axis=0) for name, v in samples.items()}
    names = list(medians)
    centres = np.stack([medians[m] for m in names])
    right = total = 0
    for i, name in enumerate(names):
        d = np.linalg.norm(samples[name][:, None] - centres[None], axis=-1)
        right += int((d.argmin(1) == i).sum())
        total += len(d)
    return right / total, total


def hue(rgb) -> float:
    r, g, b = (float(v) for v in rgb)
    return colorsys.rgb_to_hsv(r, g, b)[0]


def hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def warped_consistency(images, ks, world_from_cams, ref: int, grid: BEVGrid) -> float:
    """Normalised cross-correlation of two frames warped onto the ground BEV of frame ``ref`` (cells seen by
    both); high when the poses and calibration agree with the images."""
    world = torch.as_tensor(np.stack(world_from_cams), dtype=torch.float64)
    k = torch.as_tensor(np.stack(ks), dtype=torch.float64)
    h = img_from_bev(k, invert_rigid(world), world[ref].expand_as(world))
    imgs = torch.as_tensor(np.stack(images)).permute(0, 3, 1, 2).float().mean(1, keepdim=True) / 255
    bev, mask = warp_image_to_bev(imgs, h, grid, tuple(images[0].shape[:2]))
    both = mask[0, 0] & mask[1, 0]
    a, b = bev[0, 0][both], bev[1, 0][both]
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / (a.norm() * b.norm() + 1e-9))

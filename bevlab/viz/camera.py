"""BEV maps projected back into the camera image (the ground under each pixel, coloured by class)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from bevlab.geometry import BEVGrid, img_from_bev, invert_rigid, warp_bev_to_image
from bevlab.viz.bev import class_colour

NOT_IN_THE_IMAGE = ("occlusion",)
"""Maps left out of camera overlays by default (occlusion is a property of the view, not of the ground)."""


def own_img_from_bev(intrinsics: torch.Tensor, world_from_cam: torch.Tensor) -> torch.Tensor:
    """``3 3`` homography from a frame's own BEV grid to its image (``intrinsics`` of the image as shown)."""
    world_from_cam = torch.as_tensor(world_from_cam, dtype=torch.float64)
    return img_from_bev(
        torch.as_tensor(intrinsics, dtype=torch.float64), invert_rigid(world_from_cam), world_from_cam
    )


def to_rgb_uint8(image: np.ndarray | torch.Tensor) -> np.ndarray:
    """``3 h w`` float in [0, 1] (a tensor of the batch contract) or ``h w 3`` uint8 -> ``h w 3`` uint8."""
    if isinstance(image, torch.Tensor):
        image = (
            image.detach().float().cpu().clamp(0, 1).mul(255).round().to(torch.uint8).permute(1, 2, 0).numpy()
        )
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image: expected 3 h w floats or h w 3 uint8, got {image.shape} {image.dtype}")
    return np.ascontiguousarray(image)


def project_to_image(
    masks: torch.Tensor,
    img_from_bev_: torch.Tensor,
    grid: BEVGrid,
    image_hw: tuple[int, int],
) -> torch.Tensor:
    """``K gh gw`` bool BEV masks -> ``K h w`` bool masks of the pixels whose ground point is in a True cell.

    ``image_hw`` is the image's ``(h, w)``; the pixel's nearest cell counts; pixels above the horizon or
    outside the grid are False.
    """
    warped, hit = warp_bev_to_image(
        masks[None].float().cpu(), img_from_bev_[None].cpu(), grid, image_hw, image_hw, mode="nearest"
    )
    return (warped[0] > 0.5) & hit[0]


def camera_overlay(
    image: np.ndarray | torch.Tensor,
    masks: torch.Tensor,
    class_names: Sequence[str],
    img_from_bev_: torch.Tensor,
    grid: BEVGrid,
    alpha: float = 0.5,
    skip: Sequence[str] = NOT_IN_THE_IMAGE,
) -> np.ndarray:
    """The image with the BEV ``masks`` painted onto the ground in class colours; ``h w 3`` uint8.

    ``masks`` are ``K gh gw`` bool (e.g. thresholded predictions); later classes are painted over earlier
    ones, blended with ``alpha``.
    """
    rgb = to_rgb_uint8(image)
    h, w = rgb.shape[:2]
    keep = [i for i, n in enumerate(class_names) if n not in skip]
    painted = rgb.astype(np.float32)
    if keep:
        in_image = project_to_image(masks[keep], img_from_bev_, grid, (h, w)).numpy()  # k h w
        for j, i in enumerate(keep):
            colour = np.asarray(class_colour(class_names[i], i), dtype=np.float32)
            m = in_image[j]
            painted[m] = (1 - alpha) * rgb[m].astype(np.float32) + alpha * colour
    return painted.round().clip(0, 255).astype(np.uint8)


__all__ = ["NOT_IN_THE_IMAGE", "camera_overlay", "own_img_from_bev", "project_to_image", "to_rgb_uint8"]

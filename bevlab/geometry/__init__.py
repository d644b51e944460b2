"""Geometry core: BEV grids, rigid transforms, ground-plane homographies, FOV masks and warps.

Pure torch (no Lightning), batched, device-agnostic; matrices in float64. Names state their frames
(``world_from_cam``, ``img_from_bev``). See docs/protocol.md ("Frames and grid") and docs/geometry.md.

:class:`BEVGrid` imports without torch; everything else is imported from its module on first access, so that
label generation (``bevlab prepare``, numpy only) starts without paying seconds for importing torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from bevlab.geometry.grid import BEVGrid

_HOMOGRAPHY = (
    "MIN_DEPTH",
    "bev_from_bev",
    "clip_img_from_bev",
    "fov_mask",
    "ground2d_from_bev",
    "ground_from_bev",
    "img_from_bev",
    "perturb_img_from_bev",
    "project_bev",
    "scale_intrinsics",
)
_TRANSFORMS = (
    "invert_rigid",
    "quaternion_to_matrix",
    "rigid",
    "rigid_from_av2",
    "rigid_from_nuscenes",
    "transform_points",
)
_WARP = (
    "bev_sampling_grid",
    "image_sampling_grid",
    "resample_bev",
    "sample_at",
    "sample_bilinear",
    "warp_bev_to_bev",
    "warp_bev_to_image",
    "warp_image_to_bev",
)
_LAZY = {
    **dict.fromkeys(_HOMOGRAPHY, "bevlab.geometry.homography"),
    **dict.fromkeys(_TRANSFORMS, "bevlab.geometry.transforms"),
    **dict.fromkeys(_WARP, "bevlab.geometry.warp"),
}

if TYPE_CHECKING:
    from bevlab.geometry.homography import (
        MIN_DEPTH,
        bev_from_bev,
        clip_img_from_bev,
        fov_mask,
        ground2d_from_bev,
        ground_from_bev,
        img_from_bev,
        perturb_img_from_bev,
        project_bev,
        scale_intrinsics,
    )
    from bevlab.geometry.transforms import (
        invert_rigid,
        quaternion_to_matrix,
        rigid,
        rigid_from_av2,
        rigid_from_nuscenes,
        transform_points,
    )
    from bevlab.geometry.warp import (
        bev_sampling_grid,
        image_sampling_grid,
        resample_bev,
        sample_at,
        sample_bilinear,
        warp_bev_to_bev,
        warp_bev_to_image,
        warp_image_to_bev,
    )


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'bevlab.geometry' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "BEVGrid",
    "MIN_DEPTH",
    "bev_from_bev",
    "bev_sampling_grid",
    "clip_img_from_bev",
    "fov_mask",
    "ground2d_from_bev",
    "ground_from_bev",
    "image_sampling_grid",
    "img_from_bev",
    "invert_rigid",
    "perturb_img_from_bev",
    "project_bev",
    "quaternion_to_matrix",
    "resample_bev",
    "rigid",
    "rigid_from_av2",
    "rigid_from_nuscenes",
    "sample_at",
    "sample_bilinear",
    "scale_intrinsics",
    "transform_points",
    "warp_bev_to_bev",
    "warp_bev_to_image",
    "warp_image_to_bev",
]

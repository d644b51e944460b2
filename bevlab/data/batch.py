"""The batch contract between data modules and models.

Every BEV data module yields dicts with these keys (after default collation); models, losses, metrics,
streaming and visualisation read nothing else. ``K = len(datamodule.class_names)`` (static classes, then
object classes, then ``"occlusion"`` when predicted); ``gh gw`` is the target BEV grid; ``ih iw`` the
image-label size (the image at ``image_label_stride``).
"""

from __future__ import annotations

from typing import TypedDict

import torch


class Clip(TypedDict, total=False):
    """A batch of ``b`` clips of ``t`` frames each: the keys below, with their dtypes and shapes."""

    images: torch.Tensor
    """float32 ``b t 3 H W``, RGB in [0, 1], resized (not cropped) to the configured size."""
    intrinsics: torch.Tensor
    """float64 ``b t 3 3``, K of the resized images."""
    world_from_cam: torch.Tensor
    """float64 ``b t 4 4``, camera poses in the clip's ground frame (plane z = 0 is the road)."""
    ref_index: torch.Tensor
    """int64 ``b``, index of the reference frame (the one whose BEV map is predicted)."""
    labels: torch.Tensor
    """bool ``b K gh gw``, BEV labels of the reference frame; the occlusion channel is ``fov & occluded``."""
    fov: torch.Tensor
    """bool ``b gh gw``, reference cells inside the camera's field of view."""
    visible: torch.Tensor
    """bool ``b gh gw``, ``fov`` and not LiDAR-occluded (the paper's standard evaluation region)."""
    valid: torch.Tensor
    """bool ``b gh gw``, not ignored for other reasons (e.g. under a box of an unmapped category)."""
    image_labels: torch.Tensor
    """bool ``b t K ih iw``, every frame's own BEV labels warped into its image (nearest)."""
    image_mask: torch.Tensor
    """bool ``b t 1 ih iw``, pixels whose ray meets the frame's own label grid in front of the camera at a
    valid cell."""
    token: list[str]
    """The reference frame's label key: camera sample_data token (nuScenes) or
    ``log_id/camera/image timestamp`` (Argoverse 2)."""
    scene: list[str]
    """Scene name or log id of the clip."""
    skipped: torch.Tensor
    """int64 ``b``, optional: how many bad samples each clip replaced (only with a data module's
    ``on_bad_sample="skip"``; :class:`bevlab.callbacks.SkippedSamples` sums them per epoch)."""


OPTIONAL_KEYS = ("skipped",)
"""Keys of :class:`Clip` a data module may leave out; every other key is in every batch."""


TENSOR_KEYS = ("images", "intrinsics", "world_from_cam", "ref_index", "labels", "fov", "visible", "valid",
               "image_labels", "image_mask")

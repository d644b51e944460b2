"""``--check K``: render label files next to their image for a person to look at.

Each render shows the camera image with the static and object labels warped into it by the exact ground
homography (so misaligned grids are obvious), the BEV static classes, the BEV objects, and the masks (true
FOV, LiDAR occlusion, unmapped boxes, PON's ignore bit). BEV panels put far at the top.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from bevlab.data.labels.manifest import CHECK_DIR
from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    NUSCENES_LAYOUT,
    LabelLayout,
    decode_bits,
)
from bevlab.errors import DataError
from bevlab.geometry import BEVGrid, img_from_bev, invert_rigid, warp_bev_to_image
from bevlab.io import atomic_write_bytes

T = TypeVar("T")


def class_colours(names: Sequence[str]) -> np.ndarray:
    """``(n, 3)`` float RGB colours in [0, 1], one per class (matplotlib's tab20)."""
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return np.array([cmap(i % 20)[:3] for i in range(len(names))])


def composite(masks: np.ndarray, colours: np.ndarray, background: float = 1.0) -> np.ndarray:
    """``(h, w, 3)`` picture of overlapping ``(n, h, w)`` masks: each cell takes its last class's colour."""
    out = np.full((*masks.shape[1:], 3), background)
    for mask, colour in zip(masks, colours, strict=True):
        out[mask] = colour
    return out


def render_check(
    path: str | Path,
    image: np.ndarray,
    intrinsics: np.ndarray,
    world_from_cam: np.ndarray,
    pon: np.ndarray,
    bevlab: np.ndarray,
    grid: BEVGrid,
    title: str = "",
    layout: LabelLayout = NUSCENES_LAYOUT,
) -> Path:
    """Write one check PNG: the image with the FOV and labels drawn on it, and both label files.

    Args:
        path: the PNG to write.
        image: ``(H, W, 3)`` uint8 RGB at the size ``intrinsics`` belong to.
        intrinsics: ``(3, 3)`` K of ``image``.
        world_from_cam: ``(4, 4)`` camera pose in the ground frame the labels were made in.
        pon: ``(gh, gw)`` uint16 PON file.
        bevlab: ``(gh, gw)`` uint16 bevlab file.
        grid: the labels' BEV grid.
        title: the figure's title (e.g. scene, camera and token).
        layout: the dataset's classes and bits.

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    static_names, object_names = layout.static_classes, layout.object_classes
    pon_bits = decode_bits(pon, layout.pon_ignore_bit + 1)
    bits = decode_bits(bevlab, BIT_UNMAPPED + 1)
    static = bits[: len(static_names)]
    objects = pon_bits[[layout.pon_classes.index(c) for c in object_names]]
    s_col, o_col = class_colours(static_names), class_colours(object_names)

    # labels warped into the image with the exact homography of this camera's own BEV frame
    h, w = image.shape[:2]
    t = torch.as_tensor(np.asarray(world_from_cam, dtype=np.float64))
    hom = img_from_bev(torch.as_tensor(np.asarray(intrinsics, dtype=np.float64)), invert_rigid(t), t)[None]
    stack = torch.from_numpy(np.concatenate([static, objects]).astype(np.float32))[None]
    warped, valid = warp_bev_to_image(stack, hom, grid, (h, w), (h, w), mode="nearest")
    warped = warped[0].numpy() > 0.5
    overlay = composite(warped, np.concatenate([s_col, o_col]), background=np.nan)
    painted = ~np.isnan(overlay[..., 0])
    picture = image.astype(np.float64) / 255.0
    picture[painted] = 0.5 * picture[painted] + 0.5 * overlay[painted]

    masks = np.zeros((*grid.shape, 3))
    masks[..., 0] = bits[BIT_OCCLUDED]
    masks[..., 1] = bits[BIT_FOV] & ~bits[BIT_OCCLUDED]
    masks[..., 2] = bits[BIT_UNMAPPED]
    ignore = pon_bits[layout.pon_ignore_bit]

    ratio = 1.07 * w / h  # the image panel as wide as its picture (landscape nuScenes: 1.9, portrait av2)
    fig, axes = plt.subplots(
        1, 5, figsize=(14.4 + 4 * ratio, 4.6), gridspec_kw={"width_ratios": [ratio, 1, 1, 1, 1]}
    )
    extent = (grid.x_min, grid.x_max, grid.z_min, grid.z_max)
    axes[0].imshow(picture)
    axes[0].grid(False)
    axes[0].set_title("image + labels warped into it")
    panels = [
        (composite(static, s_col), "static classes (bevlab file)", static_names, s_col),
        (composite(objects, o_col), "objects (PON file)", object_names, o_col),
        (masks, "FOV visible (green), occluded (red), unmapped (blue)", (), ()),
        (np.where(ignore[..., None], 0.3, 1.0) * np.ones(3), "PON ignore bit (dark)", (), ()),
    ]
    for ax, (img, name, names, cols) in zip(axes[1:], panels, strict=True):
        ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
        ax.grid(False)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x (m)")
        for n, c in zip(names, cols, strict=True):
            ax.plot([], [], "s", color=c, label=n)
        if names:
            ax.legend(fontsize=6, loc="upper left", framealpha=0.7)
    axes[1].set_ylabel("z (m)")
    for ax in axes:
        ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    return path


def pick_evenly(tokens: Sequence[T], k: int) -> list[T]:
    """``k`` items spread evenly over ``tokens`` (deterministic)."""
    if k <= 0 or not tokens:
        return []
    idx = np.unique(np.linspace(0, len(tokens) - 1, min(k, len(tokens))).round().astype(int))
    return [tokens[i] for i in idx]


@dataclass(frozen=True)
class CheckFrame:
    """One labelled camera frame to render: where its image and labels are and its geometry."""

    key: str
    """The label file's name (without ``.png``)."""
    image: Path
    intrinsics: np.ndarray
    """``(3, 3)`` K of the stored image."""
    world_from_cam: np.ndarray
    """``(4, 4)`` in the ground frame the labels were made in."""
    title: str
    distortion: tuple[float, float, float] | None = None
    """Radial distortion of the image (undistorted before the labels are drawn into it)."""


def render_checks(
    frames: Sequence[CheckFrame],
    out: str | Path,
    k: int,
    grid: BEVGrid,
    layout: LabelLayout = NUSCENES_LAYOUT,
) -> list[Path]:
    """Render ``k`` of ``frames`` (spread evenly) of a label folder into ``out/check/<key>.png``."""
    import cv2

    from bevlab.data.labels.io import read_label
    from bevlab.data.labels.manifest import BEVLAB_DIR, PON_DIR

    out = Path(out)
    paths = []
    for frame in pick_evenly(list(frames), k):
        bgr = cv2.imread(str(frame.image), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DataError(
                f"the image of {frame.key} is missing or unreadable", path=frame.image, field="check"
            )
        if frame.distortion is not None:
            from bevlab.data.images import undistort

            bgr = undistort(bgr, frame.intrinsics, frame.distortion)
        path = out / CHECK_DIR / f"{frame.key.replace('/', '_')}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        paths.append(
            render_check(
                path,
                bgr[..., ::-1].copy(),
                frame.intrinsics,
                frame.world_from_cam,
                read_label(out / PON_DIR / f"{frame.key}.png", grid.shape),
                read_label(out / BEVLAB_DIR / f"{frame.key}.png", grid.shape),
                grid,
                title=frame.title,
                layout=layout,
            )
        )
    return paths


__all__ = ["CheckFrame", "class_colours", "composite", "pick_evenly", "render_check", "render_checks"]

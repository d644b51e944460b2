"""``--check K``: render label files next to their image for a person to look at.

Each render shows the camera image with the static and object labels warped into it by the exact ground
homography (so misaligned grids are obvious), the BEV static classes, the BEV objects, and the masks (true
FOV, LiDAR occlusion, unmapped boxes, PON's ignore bit). BEV panels put far at the top.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from bevlab.data.labels.io import atomic_write_bytes
from bevlab.data.labels.manifest import CHECK_DIR
from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    OBJECT_CLASSES,
    PON_IGNORE_BIT,
    STATIC_CLASSES,
    decode_bits,
)
from bevlab.geometry import BEVGrid, img_from_bev, invert_rigid, warp_bev_to_image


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
) -> Path:
    """Write one check PNG. ``image`` ``(H, W, 3)`` uint8 RGB at the size ``intrinsics`` belong to."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    pon_bits = decode_bits(pon, PON_IGNORE_BIT + 1)
    bits = decode_bits(bevlab, BIT_UNMAPPED + 1)
    static = bits[: len(STATIC_CLASSES)]
    objects = pon_bits[4:PON_IGNORE_BIT]
    s_col, o_col = class_colours(STATIC_CLASSES), class_colours(OBJECT_CLASSES)

    # labels warped into the image with the exact homography of this camera's own BEV frame
    h, w = image.shape[:2]
    t = torch.as_tensor(np.asarray(world_from_cam, dtype=np.float64))
    hom = img_from_bev(torch.as_tensor(np.asarray(intrinsics, dtype=np.float64)), invert_rigid(t), t)[None]
    stack = torch.from_numpy(np.concatenate([static, objects]).astype(np.float32))[None]
    warped, valid = warp_bev_to_image(stack, hom, grid, (h, w), (h, w), mode="nearest")
    warped = warped[0].numpy() > 0.5
    overlay = composite(
        np.concatenate([warped[: len(STATIC_CLASSES)], warped[len(STATIC_CLASSES) :]]),
        np.concatenate([s_col, o_col]),
        background=np.nan,
    )
    painted = ~np.isnan(overlay[..., 0])
    picture = image.astype(np.float64) / 255.0
    picture[painted] = 0.5 * picture[painted] + 0.5 * overlay[painted]

    masks = np.zeros((*grid.shape, 3))
    masks[..., 0] = bits[BIT_OCCLUDED]
    masks[..., 1] = bits[BIT_FOV] & ~bits[BIT_OCCLUDED]
    masks[..., 2] = bits[BIT_UNMAPPED]
    ignore = pon_bits[PON_IGNORE_BIT]

    fig, axes = plt.subplots(1, 5, figsize=(22, 4.6), gridspec_kw={"width_ratios": [1.9, 1, 1, 1, 1]})
    extent = (grid.x_min, grid.x_max, grid.z_min, grid.z_max)
    axes[0].imshow(picture)
    axes[0].grid(False)
    axes[0].set_title("image + labels warped into it")
    panels = [
        (composite(static, s_col), "static classes (bevlab file)", STATIC_CLASSES, s_col),
        (composite(objects, o_col), "objects (PON file)", OBJECT_CLASSES, o_col),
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


def pick_evenly(tokens: Sequence[str], k: int) -> list[str]:
    """``k`` tokens spread evenly over ``tokens`` (deterministic)."""
    if k <= 0 or not tokens:
        return []
    idx = np.unique(np.linspace(0, len(tokens) - 1, min(k, len(tokens))).round().astype(int))
    return [tokens[i] for i in idx]


def render_checks(nusc, out: str | Path, tokens: Sequence[str], k: int, grid: BEVGrid) -> list[Path]:
    """Render ``k`` of the camera keyframes ``tokens`` of a nuScenes label folder into ``out/check/``."""
    import cv2

    from bevlab.data.labels.nuscenes import read_camera_labels, world_from_sensor

    out = Path(out)
    (out / CHECK_DIR).mkdir(parents=True, exist_ok=True)
    paths = []
    for token in pick_evenly(tokens, k):
        sd = nusc.get("sample_data", token)
        image_path = Path(nusc.dataroot) / sd["filename"]
        bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"--check: image {image_path} of sample_data {token} is missing or unreadable")
        calib = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
        pon, bevlab = read_camera_labels(out, token, grid)
        scene = nusc.get("scene", nusc.get("sample", sd["sample_token"])["scene_token"])["name"]
        paths.append(
            render_check(
                out / CHECK_DIR / f"{token}.png",
                bgr[..., ::-1].copy(),
                np.asarray(calib["camera_intrinsic"]),
                world_from_sensor(nusc, sd),
                pon,
                bevlab,
                grid,
                title=f"{scene}  {sd['channel']}  {token}",
            )
        )
    return paths


__all__ = ["class_colours", "composite", "pick_evenly", "render_check", "render_checks"]

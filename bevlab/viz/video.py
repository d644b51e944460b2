"""Videos of a scene from its pictures: MP4 (OpenCV, ``mp4v``) or GIF (Pillow)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

VIDEO_FORMATS = ("mp4", "gif")


def _read(frame: np.ndarray | str | Path) -> np.ndarray:
    if isinstance(frame, np.ndarray):
        return frame
    bgr = cv2.imread(str(frame))
    if bgr is None:
        raise ValueError(f"video frame {frame} is missing or unreadable")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_video(
    frames: Iterable[np.ndarray | str | Path], path: str | Path, fps: float = 2.0, scale: float = 1.0
) -> Path:
    """Write ``h w 3`` uint8 RGB frames (arrays or picture files, all the same size) as a video.

    The format is ``path``'s (``.mp4`` or ``.gif``); ``scale`` resizes every frame (GIFs get large: e.g.
    0.5).

    The file is written next to its final name and renamed at the end, so an interrupted run leaves no
    truncated video.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in VIDEO_FORMATS:
        raise ValueError(f"video {path}: the name must end in .mp4 or .gif")
    if fps <= 0:
        raise ValueError(f"video fps must be > 0, got {fps}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    images = []
    size = None
    writer = None
    for frame in frames:
        rgb = _read(frame)
        if scale != 1.0:
            rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if size is None:
            size = rgb.shape[:2]
        elif rgb.shape[:2] != size:
            raise ValueError(f"video {path}: frames differ in size ({rgb.shape[:2]} after {size})")
        if fmt == "gif":
            images.append(rgb)
            continue
        if writer is None:
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size[1], size[0]))
            if not writer.isOpened():
                raise OSError(f"video {path}: OpenCV cannot write MP4 here (no mp4v encoder); use .gif")
        writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if size is None:
        raise ValueError(f"video {path}: no frames")
    if writer is not None:
        writer.release()
    if fmt == "gif":
        from PIL import Image

        pictures = [Image.fromarray(f) for f in images]
        pictures[0].save(
            tmp, save_all=True, append_images=pictures[1:], duration=round(1000 / fps), loop=0, optimize=True
        )
    tmp.replace(path)
    return path


__all__ = ["VIDEO_FORMATS", "write_video"]

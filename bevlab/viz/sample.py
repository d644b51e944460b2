"""Pictures of predictions for whole samples and the files ``bevlab predict`` / ``bevlab viz`` write.

A picture of one sample: on top the reference camera image with the predicted classes projected onto the
ground; below the ground truth and the prediction in class colours and one TP/FN/FP tile per class (green /
blue / red as in the paper; far is up), on the evaluated region ``valid & fov``.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from bevlab.geometry import BEVGrid
from bevlab.viz.bev import _caption, colour_labels, panel_tiles, save_png, tile_sheet
from bevlab.viz.camera import camera_overlay, own_img_from_bev
from bevlab.viz.video import VIDEO_FORMATS, write_video


@dataclass
class Sample:
    """One reference frame with its prediction (tensors on the CPU)."""

    image: torch.Tensor
    """``3 H W`` float in [0, 1], the reference image as the network saw it."""
    intrinsics: torch.Tensor
    """``3 3`` K of ``image``."""
    world_from_cam: torch.Tensor
    """``4 4`` pose of the reference camera (any ground frame: only its own BEV is drawn)."""
    logits: torch.Tensor
    """``K gh gw`` BEV logits."""
    labels: torch.Tensor | None = None
    """``K gh gw`` bool, or None (no ground truth: only the prediction is drawn)."""
    region: torch.Tensor | None = None
    """``gh gw`` bool evaluated cells (``valid & fov``)."""
    token: str = ""
    scene: str = ""


def batch_samples(batch: Mapping, logits: torch.Tensor) -> Iterator[Sample]:
    """The samples of a batch of the contract (:mod:`bevlab.data.batch`) and its ``b K gh gw`` logits."""
    ref = batch["ref_index"].long().cpu()
    b = logits.shape[0]
    tokens = batch.get("token") or [f"sample{i}" for i in range(b)]
    scenes = batch.get("scene") or ["" for _ in range(b)]
    for i in range(b):
        r = int(ref[i])
        labels = batch.get("labels")
        region = None
        if "fov" in batch:
            region = batch["fov"][i].cpu() & (batch["valid"][i].cpu() if "valid" in batch else True)
        yield Sample(
            image=batch["images"][i, r].detach().float().cpu(),
            intrinsics=batch["intrinsics"][i, r].cpu(),
            world_from_cam=batch["world_from_cam"][i, r].cpu(),
            logits=logits[i].detach().float().cpu(),
            labels=None if labels is None else labels[i].cpu().bool(),
            region=region,
            token=str(tokens[i]),
            scene=str(scenes[i]),
        )


def sample_picture(
    sample: Sample,
    class_names: Sequence[str],
    grid: BEVGrid,
    thresholds: float | Sequence[float] = 0.5,
    columns: int = 4,
) -> np.ndarray:
    """The picture of one sample (module docstring) as ``h w 3`` uint8 RGB.

    A first row holds the camera image (two tiles wide), the truth and the prediction; the TP/FN/FP tiles
    follow, ``columns`` per row.
    """
    thr = torch.as_tensor(thresholds, dtype=torch.float32).expand(sample.logits.shape[0])
    predicted = sample.logits.sigmoid() > thr[:, None, None]  # K gh gw
    camera = camera_overlay(
        sample.image, predicted, class_names, own_img_from_bev(sample.intrinsics, sample.world_from_cam), grid
    )
    if sample.labels is not None:
        region = (
            sample.region if sample.region is not None else torch.ones(sample.logits.shape[-2:], dtype=bool)
        )
        tiles = panel_tiles(sample.logits, sample.labels, region, class_names, thr.tolist())
        first, rest = tiles[:2], tiles[2:]
    else:
        factor = max(1, -(-160 // max(grid.shape)))
        only = colour_labels(predicted, class_names).repeat(factor, 0).repeat(factor, 1)
        first, rest = [_caption(np.ascontiguousarray(only), "prediction")], []
    th, tw = first[0].shape[:2]
    title = " ".join(s for s in (sample.scene, sample.token) if s)
    slot = _letterbox(camera, (th, 2 * tw + GAP))  # the camera spans two tiles
    if title:
        slot = _caption(slot, title)
    row = np.concatenate([np.pad(t, ((0, GAP), (0, GAP), (0, 0))) for t in (slot, *first)], axis=1)
    if not rest:
        return row
    sheet = tile_sheet(rest, max(columns, 1), GAP)
    width = max(row.shape[1], sheet.shape[1])
    return np.concatenate([_pad_right(row, width), _pad_right(sheet, width)])


GAP = 2
"""Black pixels between the tiles of a picture."""


def _letterbox(rgb: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Resize to fit ``size_hw`` keeping the aspect ratio, centred on black."""
    h, w = size_hw
    scale = min(h / rgb.shape[0], w / rgb.shape[1])
    nh, nw = max(1, round(rgb.shape[0] * scale)), max(1, round(rgb.shape[1] * scale))
    out = np.zeros((h, w, 3), np.uint8)
    top, left = (h - nh) // 2, (w - nw) // 2
    out[top : top + nh, left : left + nw] = cv2.resize(
        rgb, (nw, nh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    )
    return out


def _pad_right(rgb: np.ndarray, width: int) -> np.ndarray:
    if rgb.shape[1] >= width:
        return rgb
    return np.concatenate([rgb, np.zeros((rgb.shape[0], width - rgb.shape[1], 3), np.uint8)], axis=1)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "sample"


class PredictionFiles:
    """Writes what ``bevlab predict`` and ``bevlab viz`` produce under ``out``.

    Files:

    - ``<scene>/<NNNN>_<token>.png``: the picture of every sample (``pictures``), NNNN counting the scene's
      samples in the order written (time order for clip data modules);
    - ``<scene>/<NNNN>_<token>.npz``: the probabilities as uint8 (value / 255) with the class names
      (``probabilities``);
    - ``<scene>.mp4`` / ``<scene>.gif``: a video of each scene's pictures (``video``), by :meth:`finish`;
    - ``index.csv``: one row per sample (scene, number, token, files).

    Args:
        out: the output folder.
        class_names: the channel order of the samples' logits.
        grid: the BEV grid of the logits.
        thresholds: probability threshold(s) of the drawn prediction.
        pictures: write a picture per sample.
        probabilities: write the probabilities per sample.
        video: ``mp4`` or ``gif``: a video of each scene, made by :meth:`finish`; None, ``""`` or ``none``:
            no video.
        fps: frames per second of the videos.
        video_scale: resize factor of the video frames.
    """

    def __init__(
        self,
        out: str | Path,
        class_names: Sequence[str],
        grid: BEVGrid,
        thresholds: float | Sequence[float] = 0.5,
        pictures: bool = True,
        probabilities: bool = False,
        video: str | None = None,
        fps: float = 2.0,
        video_scale: float = 1.0,
    ) -> None:
        """Check the options; nothing is written yet.

        Raises:
            ValueError: an unknown ``video`` format, or a video without pictures.
        """
        if video in ("", "none"):
            video = None
        if video is not None and video not in VIDEO_FORMATS:
            raise ValueError(f"video must be none, mp4 or gif, got {video!r}")
        if video is not None and not pictures:
            raise ValueError("a video is made of the pictures: keep pictures on")
        self.out = Path(out)
        self.class_names, self.grid, self.thresholds = tuple(class_names), grid, thresholds
        self.pictures, self.probabilities = pictures, probabilities
        self.video, self.fps, self.video_scale = video, fps, video_scale
        self.frames: dict[str, list[Path]] = {}
        self.rows: list[dict[str, str]] = []

    def _next_stem(self, scene_name: str, token: str) -> tuple[str, int, Path]:
        """The folder name, number and file stem of the next sample of a scene."""
        scene = _safe(scene_name or "samples")
        number = len(self.frames.setdefault(scene, []))
        return scene, number, self.out / scene / f"{number:04d}_{_safe(token)}"

    def write(self, sample: Sample) -> list[Path]:
        """Write the files of one sample; returns their paths."""
        scene, number, stem = self._next_stem(sample.scene, sample.token)
        written = []
        if self.pictures:
            picture = save_png(
                stem.with_suffix(".png"), sample_picture(sample, self.class_names, self.grid, self.thresholds)
            )
            self.frames[scene].append(picture)
            written.append(picture)
        else:
            self.frames[scene].append(stem)
        if self.probabilities:
            stem.parent.mkdir(parents=True, exist_ok=True)
            probs = (sample.logits.sigmoid() * 255).round().to(torch.uint8).numpy()
            path = stem.with_suffix(".npz")
            np.savez_compressed(path, probabilities=probs, class_names=np.array(self.class_names))
            written.append(path)
        self._add_row(sample.scene, number, sample.token, written)
        return written

    def adopt(self, scene_name: str, token: str, files: Sequence[Path]) -> list[Path]:
        """Take over the files of a sample that another writer wrote, as the next sample of its scene here.

        The other writer is e.g. another process's, under another folder; the files are moved to the names
        :meth:`write` would have given them. Returns their new paths.
        """
        scene, number, stem = self._next_stem(scene_name, token)
        stem.parent.mkdir(parents=True, exist_ok=True)
        moved = []
        for file in map(Path, files):
            target = stem.with_suffix(file.suffix)
            os.replace(file, target)
            moved.append(target)
        pictures = [p for p in moved if p.suffix == ".png"]
        self.frames[scene].append(pictures[0] if pictures else stem)
        self._add_row(scene_name, number, token, moved)
        return moved

    def _add_row(self, scene: str, number: int, token: str, files: Sequence[Path]) -> None:
        self.rows.append(
            {
                "scene": scene,
                "number": str(number),
                "token": token,
                "files": " ".join(p.relative_to(self.out).as_posix() for p in files),
            }
        )

    def finish(self) -> list[Path]:
        """Write the videos and ``index.csv``; returns the videos."""
        videos = []
        if self.video is not None:
            for scene, frames in self.frames.items():
                videos.append(
                    write_video(frames, self.out / f"{scene}.{self.video}", self.fps, self.video_scale)
                )
        if self.rows:
            self.out.mkdir(parents=True, exist_ok=True)
            with open(self.out / "index.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=["scene", "number", "token", "files"])
                writer.writeheader()
                writer.writerows(self.rows)
        return videos


__all__ = ["PredictionFiles", "Sample", "batch_samples", "sample_picture"]

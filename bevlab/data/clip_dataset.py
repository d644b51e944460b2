"""Clips of camera frames with their labels: the dataset-neutral ``Dataset`` behind every BEV data module.

A data module indexes its frames as :class:`FrameRecord` lists per scene (nuScenes scene, Argoverse 2 log);
:class:`ClipDataset` turns them into clips that follow :mod:`bevlab.data.batch`: ``N`` frames around a
reference frame (:mod:`bevlab.data.clip_sampler`), every frame's resized image, scaled K and camera pose in
the clip's ground frame, the reference's BEV labels and masks, and every frame's own labels warped into its
image.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from bevlab.data.clip_sampler import ClipSampler
from bevlab.data.images import load_image, undistort
from bevlab.data.labels.reader import LabelReader
from bevlab.errors import BadSampleError, ConfigError
from bevlab.geometry import img_from_bev, invert_rigid, scale_intrinsics, warp_bev_to_image

log = logging.getLogger("bevlab.data")
BadSamplePolicy = Literal["fail", "skip"]
MAX_CONSECUTIVE_SKIPS = 16
"""With ``on_bad_sample="skip"``, this many bad samples in a row stop the run (the data is broken, not a
sample)."""


@dataclass(frozen=True)
class FrameRecord:
    """What a clip needs of one camera frame (small and picklable; no dataset API object)."""

    token: str
    """The label file's name (nuScenes: sample_data token; Argoverse 2: ``log_id/camera/timestamp``)."""
    image: str
    """Absolute image path."""
    image_hw: tuple[int, int]
    """Stored image size."""
    intrinsics: np.ndarray
    """``(3, 3)`` float64 K of the stored image."""
    world_from_cam: np.ndarray
    """``(4, 4)`` float64 camera pose in the dataset's fixed frame (nuScenes: global; Argoverse 2: city)."""
    world_from_ground: np.ndarray | None = None
    """``(4, 4)`` float64 the frame's own ground frame (its plane z = 0 is the road under the frame; the
    frame its labels were made in) in the fixed frame; ``None`` when the fixed frame's z = 0 is the road
    (nuScenes)."""
    distortion: tuple[float, float, float] | None = None
    """Radial distortion ``(k1, k2, k3)`` of the stored image (Argoverse 2); the image is undistorted on
    loading so that the pinhole ``intrinsics`` hold. ``None``: already undistorted (nuScenes)."""

    def ground_from_cam(self, ground_from_world: np.ndarray | None = None) -> np.ndarray:
        """The camera pose in a ground frame (default: the frame's own)."""
        if ground_from_world is None:
            ground_from_world = self.ground_from_world
        return self.world_from_cam if ground_from_world is None else ground_from_world @ self.world_from_cam

    @property
    def ground_from_world(self) -> np.ndarray | None:
        """``(4, 4)`` float64 inverse of ``world_from_ground`` (fixed frame -> the frame's ground frame)."""
        return None if self.world_from_ground is None else np.linalg.inv(self.world_from_ground)


class EpochShuffle(Sampler):
    """Shuffled ``(index, seed)`` pairs that depend only on ``seed`` and the epoch.

    A run resumed from an end-of-epoch checkpoint thus sees the same clips, gaps and jitter as an
    uninterrupted one, with any number of workers.

    The epoch is ``epoch_of()`` when it gives one (a data module passes its trainer's ``current_epoch``, which
    also holds when Lightning wraps this sampler for distributed training), else the last ``set_epoch``.
    """

    def __init__(self, size: int, seed: int, epoch_of: Callable[[], int | None] | None = None) -> None:
        """Shuffle ``range(size)``.

        Args:
            size: the dataset's length.
            seed: the run's seed (the same on every process).
            epoch_of: the current epoch, or None where it does not know it (then ``set_epoch``'s counts).
        """
        self.size, self.seed, self.epoch, self.epoch_of = size, int(seed), 0, epoch_of

    def set_epoch(self, epoch: int) -> None:
        """The epoch to use when ``epoch_of`` gives none (Lightning and DataLoader wrappers call this)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        """The dataset's length (every index once per epoch)."""
        return self.size

    def __iter__(self):
        """This epoch's ``(index, seed)`` pairs, in shuffled order; each ``seed`` is in ``[0, 2**62)``."""
        epoch = self.epoch_of() if self.epoch_of is not None else None
        base = (self.seed * 1_000_003 + (self.epoch if epoch is None else int(epoch))) % 2**62
        order = torch.randperm(self.size, generator=torch.Generator().manual_seed(base)).tolist()
        return iter([(i, (base * 1_000_033 + i) % 2**62) for i in order])


class ClipDataset(Dataset):
    """Clips of one split: item ``i`` is the clip whose reference is the ``i``-th frame (scene order).

    ``world_from_cam`` of a clip is in the reference frame's ground frame (docs/protocol.md, "Frames and
    grid"); each frame's image labels use its own ground frame, the one its label files were made in.
    """

    def __init__(
        self,
        scenes: dict[str, list[FrameRecord]],
        sampler: ClipSampler,
        reader: LabelReader,
        image_size: tuple[int, int],
        image_label_stride: int,
        augment: torch.nn.Module | None = None,
        on_bad_sample: BadSamplePolicy = "fail",
    ):
        """Index the clips of ``scenes``: one per frame, that frame as the reference.

        Args:
            scenes: the frames of each scene (log), in time order.
            sampler: which frames around a reference form a clip.
            reader: the label folder's reader.
            image_size: ``(H, W)`` the images are resized to (K scaled to match).
            image_label_stride: the image-level labels are at ``ceil(image_size / stride)``.
            augment: photometric jitter applied to the whole clip (same parameters on every frame), or None.
            on_bad_sample: ``fail`` raises on a sample that cannot be loaded; ``skip`` replaces it by the next
                good one with a warning.

        Raises:
            ConfigError: ``on_bad_sample`` is neither ``fail`` nor ``skip``.
        """
        if on_bad_sample not in ("fail", "skip"):
            raise ConfigError(f"must be fail or skip, got {on_bad_sample!r}", field="on_bad_sample")
        self.scenes = scenes
        self.on_bad_sample = on_bad_sample
        for name, frames in scenes.items():
            if len(frames) < sampler.num_frames:
                log.warning(
                    "scene %s has %d frames, fewer than %s_num_frames=%d: its clips repeat its end frames",
                    name,
                    len(frames),
                    sampler.name,
                    sampler.num_frames,
                )
        self.names = list(scenes)
        self.items = [(s, p) for s, name in enumerate(self.names) for p in range(len(scenes[name]))]
        self.sampler, self.reader = sampler, reader
        self.image_size = tuple(image_size)
        self.label_hw = (
            -(-self.image_size[0] // image_label_stride),
            -(-self.image_size[1] // image_label_stride),
        )
        self.augment = augment

    def __len__(self) -> int:
        """The number of clips: one per frame of every scene."""
        return len(self.items)

    def __getitem__(self, index: int | tuple[int, int]) -> dict:
        """The clip of ``index`` (a dict of :class:`~bevlab.data.batch.Clip`'s keys, without the batch axis).

        ``(index, seed)`` (from :class:`EpochShuffle`) draws its random gaps and jitter from ``seed`` alone,
        so that a run resumed at an epoch sees the same clips.

        A sample that cannot be loaded (:class:`~bevlab.errors.BadSampleError`) raises
        (``on_bad_sample="fail"``) or is replaced by the next good one with a warning; then the sample's
        ``skipped`` entry counts the bad samples it replaces (the task sums them per epoch).
        """
        if isinstance(index, tuple):
            index, seed = index
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                return self[index]
        if self.on_bad_sample == "fail":
            return self.load(index)
        for skipped in range(MAX_CONSECUTIVE_SKIPS):
            i = (index + skipped) % len(self.items)
            try:
                sample = self.load(i)
            except BadSampleError as err:
                s, ref = self.items[i]
                log.warning("skipping bad sample %d (scene %s, frame %d): %s", i, self.names[s], ref, err)
                continue
            sample["skipped"] = torch.tensor(skipped, dtype=torch.int64)
            return sample
        raise BadSampleError(
            f"{MAX_CONSECUTIVE_SKIPS} bad samples in a row from sample {index}: the data is broken",
            field="on_bad_sample=skip",
            hint="see the warnings above for the files",
        )

    def load(self, index: int) -> dict:
        """The clip of ``index``, loaded once, without replacing a bad sample.

        Raises:
            BadSampleError: an image or label file cannot be read (the error names it).
        """
        s, ref = self.items[index]
        name = self.names[s]
        frames = self.scenes[name]
        positions = self.sampler.positions(ref, len(frames))
        records = [frames[p] for p in positions]
        h, w = self.image_size
        images = torch.from_numpy(
            np.stack([load_image(r.image, r.image_hw, (h, w), r.intrinsics, r.distortion) for r in records])
        )
        images = images.permute(0, 3, 1, 2).float().div_(255.0)  # t 3 h w
        if self.augment is not None:
            images = self.augment(images).clamp_(0.0, 1.0)
        intrinsics = torch.stack(
            [scale_intrinsics(torch.from_numpy(r.intrinsics), r.image_hw, (h, w)) for r in records]
        )  # t 3 3
        reference = records[self.sampler.ref_index]
        ground_from_world = reference.ground_from_world
        world_from_cam = torch.from_numpy(
            np.stack([r.ground_from_cam(ground_from_world) for r in records])
        )  # t 4 4, in the reference's ground frame
        own_from_cam = torch.from_numpy(np.stack([r.ground_from_cam() for r in records]))  # t 4 4
        labels = [self.reader.read(r.token, r.intrinsics, r.image_hw[1]) for r in records]
        ref_labels = labels[self.sampler.ref_index]
        image_labels, image_mask = self._image_labels(labels, intrinsics, own_from_cam)
        return {
            "images": images,
            "intrinsics": intrinsics,
            "world_from_cam": world_from_cam,
            "ref_index": torch.tensor(self.sampler.ref_index, dtype=torch.int64),
            "labels": torch.from_numpy(ref_labels["labels"]),
            "fov": torch.from_numpy(ref_labels["fov"]),
            "visible": torch.from_numpy(ref_labels["visible"]),
            "valid": torch.from_numpy(ref_labels["valid"]),
            "image_labels": image_labels,
            "image_mask": image_mask,
            "token": reference.token,
            "scene": name,
        }

    def _image_labels(self, labels: list[dict], intrinsics: torch.Tensor, own_from_cam: torch.Tensor):
        """Every frame's own BEV labels (and validity) warped into its image plane (nearest)."""
        bev = torch.from_numpy(
            np.stack([np.concatenate([lab["labels"], lab["valid"][None]]) for lab in labels])
        )
        homographies = img_from_bev(intrinsics, invert_rigid(own_from_cam), own_from_cam)  # t 3 3
        warped, hit = warp_bev_to_image(
            bev.float(), homographies, self.reader.grid, self.image_size, self.label_hw, mode="nearest"
        )
        warped = warped > 0.5
        return warped[:, :-1], hit & warped[:, -1:]


__all__ = ["ClipDataset", "EpochShuffle", "FrameRecord", "load_image", "undistort"]

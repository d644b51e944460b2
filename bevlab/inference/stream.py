"""``BEVStream``: online BEV inference one frame at a time (docs/protocol.md, "Streaming").

The network's per-frame work (:meth:`BEVNet.encode`: backbone features, skip, static image heatmaps) does
not depend on the reference frame, so the encodings of the last frames are kept in a ring buffer; a new frame
costs one ``encode`` and one :meth:`BEVNet.decode` (object decoder on the new frame, the warps of every
buffered frame to the new reference, aggregation, BEV decoder). The output equals the batch network's on the
clip the data module builds for the online setting (reference = the newest frame, ``configs/online.yaml``).
"""

from __future__ import annotations

import contextlib
import logging
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from bevlab.geometry import invert_rigid, scale_intrinsics
from bevlab.inference.inputs import check_frame
from bevlab.models.network import BEVNet, FrameEncoding

log = logging.getLogger("bevlab.inference")

AUTOCAST_DTYPES = {
    "bf16": torch.bfloat16,
    "bfloat16": torch.bfloat16,
    "fp16": torch.float16,
    "float16": torch.float16,
}


class StreamPrediction(NamedTuple):
    """The prediction for one pushed frame (no batch dimension)."""

    bev: torch.Tensor
    """``K gh gw`` float32 logits on the target grid, channels in the model's ``class_names`` order."""
    image_static: torch.Tensor | None
    """``s h/4 w/4`` static image logits of the pushed frame (None without an image branch)."""
    image_objects: torch.Tensor | None
    """``o h/4 w/4`` object image logits of the pushed frame (None without objects)."""
    frames: tuple[int, ...]
    """Push counters (0 = the first frame since :meth:`BEVStream.reset`) of the frames fused, oldest first;
    the last is the pushed frame. Early in a stream the oldest available frame repeats, as the data module
    clamps clips at the start of a scene."""


class _Frame(NamedTuple):
    encoding: FrameEncoding  # leading dim 1
    intrinsics: torch.Tensor  # 3 3 float64, of the resized image
    world_from_cam: torch.Tensor  # 4 4 float64
    counter: int


def resize_image(image: np.ndarray | torch.Tensor, size_hw: tuple[int, int]) -> torch.Tensor:
    """An RGB image as the network takes it: ``3 H W`` float32 in [0, 1] at ``size_hw``, resized, not cropped.

    ``image``: a numpy ``h w 3`` array (uint8, or float in [0, 1]), resized with OpenCV's area interpolation
    as the data modules do; or a tensor ``3 h w`` (uint8 or float in [0, 1]), resized on its device with
    torch's antialiased bilinear interpolation.

    Raises:
        ValueError: ``image`` is neither an ``h w 3`` array nor a ``3 h w`` tensor.
    """
    h, w = size_hw
    if isinstance(image, np.ndarray):
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image: expected an h w 3 RGB array, got shape {image.shape}")
        if image.shape[:2] != (h, w):
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)
        return x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
    if not isinstance(image, torch.Tensor) or image.ndim != 3 or image.shape[0] != 3:
        shape = tuple(image.shape) if hasattr(image, "shape") else type(image).__name__
        raise ValueError(f"image: expected a 3 h w RGB tensor or an h w 3 array, got {shape}")
    x = image.float().div(255.0) if image.dtype == torch.uint8 else image.float()
    if tuple(x.shape[-2:]) != (h, w):
        x = F.interpolate(x[None], size=(h, w), mode="bilinear", align_corners=False, antialias=True)[0]
    return x


class BEVStream:
    """Push one camera frame at a time, get the BEV prediction of that frame (online: past frames only).

    Args:
        net: the network (``BEVSegmentationTask.net``) of an online model (trained with the reference as the
            newest frame, ``configs/online.yaml``). It is put in eval mode and moved to ``device`` (and to
            channels-last) in place. A ``ReferenceOnly`` network streams too (one frame, no buffer).
        image_size: ``(H, W)`` the network was trained at; pushed images of any size are resized to it and K
            is scaled to match.
        num_frames: frames fused per prediction (the data module's ``eval_num_frames``).
        gap: frames between two fused frames (the data module's ``eval_gap``, in pushed frames: push every
            keyframe). The ring buffer holds ``(num_frames - 1) * gap + 1`` encodings.
        device: where to run (default: where ``net`` is).
        autocast: None (float32), ``torch.bfloat16`` (CPU or GPU) or ``torch.float16`` (GPU), or the names
            ``"bf16"`` / ``"fp16"``: mixed precision for the convolutions; warps sample in float32.
        channels_last: convert the network and the images to the channels-last memory format.
        compile: wrap ``encode`` and ``decode`` with ``torch.compile`` (the first pushes compile; every
            push has the same shapes, so it compiles once); a string names the ``torch.compile`` backend
            (default ``"inductor"``; ``"eager"`` traces without generating code, e.g. to check a setup fast).

    Poses are ``world_from_cam`` in a frame whose plane z = 0 is the road (nuScenes: global). Where the ground
    is given per frame (Argoverse 2), pass the newest frame's ``world_from_ground``: every buffered pose is
    then expressed in that frame, as the data module does for a clip's reference.
    """

    def __init__(
        self,
        net: BEVNet,
        image_size: tuple[int, int],
        num_frames: int = 5,
        gap: int = 1,
        *,
        device: torch.device | str | None = None,
        autocast: torch.dtype | str | None = None,
        channels_last: bool = False,
        compile: bool | str = False,
    ) -> None:
        """Check the options and put ``net`` in eval mode on ``device``; the ring buffer starts empty.

        Raises:
            ValueError: ``net`` is the post-mean baseline, or an option is out of its range.
        """
        if net.post_mean:
            raise ValueError("BEVStream: the post-mean baseline does not stream (use a temporal aggregator)")
        if not isinstance(num_frames, int) or num_frames < 1:
            raise ValueError(f"BEVStream: num_frames must be an integer >= 1, got {num_frames!r}")
        if not isinstance(gap, int) or gap < 1:
            raise ValueError(f"BEVStream: gap must be an integer >= 1, got {gap!r}")
        if len(tuple(image_size)) != 2 or min(image_size) < 8:
            raise ValueError(f"BEVStream: image_size must be (H, W) with both >= 8, got {image_size!r}")
        if isinstance(autocast, str):
            if autocast not in AUTOCAST_DTYPES:
                raise ValueError(
                    f"BEVStream: autocast must be one of {sorted(AUTOCAST_DTYPES)}, got {autocast!r}"
                )
            autocast = AUTOCAST_DTYPES[autocast]
        if autocast is not None and autocast not in (torch.bfloat16, torch.float16):
            raise ValueError(f"BEVStream: autocast must be torch.bfloat16 or torch.float16, got {autocast}")
        self.device = torch.device(device) if device is not None else next(net.parameters()).device
        self.net = net.to(self.device).eval()
        if channels_last:
            self.net.to(memory_format=torch.channels_last)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.num_frames = 1 if net.reference_only else num_frames
        if net.reference_only and num_frames > 1:
            log.info("BEVStream: the network aggregates no frames (ReferenceOnly): streaming one frame")
        self.gap = gap
        self.autocast = autocast
        self.channels_last = channels_last
        self._encode: Callable[[torch.Tensor], FrameEncoding] = net.encode
        self._decode = net.decode
        if compile:
            backend = compile if isinstance(compile, str) else "inductor"
            self._encode = torch.compile(net.encode, dynamic=False, backend=backend)
            self._decode = torch.compile(net.decode, dynamic=False, backend=backend)
        self._frames: deque[_Frame] = deque(maxlen=(self.num_frames - 1) * gap + 1)
        self._counter = 0

    @classmethod
    def from_checkpoint(cls, path: str | Path, **kwargs) -> BEVStream:
        """A stream of a ``bevlab fit`` checkpoint's network, with its data module's evaluation clips.

        ``image_size``, ``num_frames`` and ``gap`` come from the checkpoint unless given in ``kwargs`` (see
        :func:`bevlab.inference.load_checkpoint`).

        Args:
            path: the checkpoint.
            **kwargs: further arguments of :class:`BEVStream`.

        Raises:
            ValueError: the checkpoint does not say an option that ``kwargs`` does not give.
        """
        from bevlab.inference.checkpoint import load_checkpoint

        loaded = load_checkpoint(path, map_location=kwargs.get("device") or "cpu")
        clip = loaded.clip_options()
        if clip.get("ref_index") is not None and clip["ref_index"] != clip["num_frames"] - 1:
            log.warning(
                "BEVStream: %s was evaluated with the reference at frame %d of %d, not the newest: it is not "
                "an online model (configs/online.yaml), and its streamed predictions see only past frames",
                path,
                clip["ref_index"],
                clip["num_frames"],
            )
        for key in ("image_size", "num_frames", "gap"):
            if key not in kwargs:
                if clip.get(key) is None:
                    raise ValueError(f"BEVStream.from_checkpoint: {path} does not say {key}: pass {key}=...")
                kwargs[key] = clip[key]
        return cls(loaded.task.net, **kwargs)

    # state
    def reset(self) -> None:
        """Forget every buffered frame (a new scene, a camera restart)."""
        self._frames.clear()
        self._counter = 0

    @property
    def buffered(self) -> int:
        """Frames in the ring buffer."""
        return len(self._frames)

    @property
    def buffered_bytes(self) -> int:
        """Memory held by the ring buffer's encodings."""
        return sum(v.numel() * v.element_size() for f in self._frames for v in f.encoding if v is not None)

    def autocast_context(self):
        """The autocast context the stream runs the network in (a null context in float32)."""
        if self.autocast is None:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device.type, dtype=self.autocast)

    # push
    @torch.inference_mode()
    def push(
        self,
        image: np.ndarray | torch.Tensor,
        intrinsics: np.ndarray | torch.Tensor,
        world_from_cam: np.ndarray | torch.Tensor,
        world_from_ground: np.ndarray | torch.Tensor | None = None,
    ) -> StreamPrediction:
        """Add the newest frame and predict its BEV map.

        Args:
            image: RGB, any size (see :func:`resize_image`).
            intrinsics: ``3 3`` K of ``image`` at its own size.
            world_from_cam: ``4 4`` camera pose (metres).
            world_from_ground: ``4 4`` the newest frame's ground frame in the pose frame, or None when the
                pose frame's plane z = 0 is the road.

        An empty or non-finite image, a K that is not a finite pinhole matrix and a pose that is not a finite
        rigid transform are a :class:`~bevlab.errors.DataError` naming the argument (they would corrupt every
        later prediction of the stream).
        """
        check_frame(image, intrinsics, world_from_cam, world_from_ground)
        src_hw = tuple(image.shape[:2]) if isinstance(image, np.ndarray) else tuple(image.shape[-2:])
        x = resize_image(image, self.image_size).to(self.device)[None]  # 1 3 H W
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        k = _matrix(intrinsics, (3, 3), "intrinsics", self.device)
        pose = _matrix(world_from_cam, (4, 4), "world_from_cam", self.device)
        k = scale_intrinsics(k, src_hw, self.image_size)
        with self.autocast_context():
            encoding = self._encode(x)  # 1 ...
        self._frames.append(_Frame(encoding, k, pose, self._counter))
        self._counter += 1

        newest = len(self._frames) - 1
        chosen = [
            self._frames[max(newest - (self.num_frames - 1 - i) * self.gap, 0)]
            for i in range(self.num_frames)
        ]
        t = len(chosen)
        fields = zip(*(f.encoding for f in chosen), strict=True)  # per field: t tensors 1 ...
        clip = FrameEncoding(*(None if v[0] is None else torch.cat(v)[None] for v in fields))  # 1 t ...
        poses = torch.stack([f.world_from_cam for f in chosen])[None]  # 1 t 4 4
        if world_from_ground is not None:
            ground_from_world = invert_rigid(
                _matrix(world_from_ground, (4, 4), "world_from_ground", self.device)
            )
            poses = ground_from_world @ poses
        ref_index = torch.full((1,), t - 1, dtype=torch.long, device=self.device)
        h = self.net.clip_homographies(
            {
                "intrinsics": torch.stack([f.intrinsics for f in chosen])[None],
                "world_from_cam": poses,
                "ref_index": ref_index,
            }
        )  # 1 t 3 3
        with self.autocast_context():
            out = self._decode(clip, h, self.image_size, ref_index)
        return StreamPrediction(
            out.bev[0].float(),
            None if encoding.static is None else encoding.static[0].float(),
            None if out.image_objects is None else out.image_objects[0].float(),
            tuple(f.counter for f in chosen),
        )


def _matrix(value, shape: tuple[int, int], name: str, device: torch.device) -> torch.Tensor:
    m = torch.as_tensor(np.asarray(value) if not isinstance(value, torch.Tensor) else value)
    if tuple(m.shape) != shape:
        raise ValueError(f"{name}: expected a {shape[0]} x {shape[1]} matrix, got shape {tuple(m.shape)}")
    return m.to(device=device, dtype=torch.float64)


__all__ = ["AUTOCAST_DTYPES", "BEVStream", "StreamPrediction", "resize_image"]

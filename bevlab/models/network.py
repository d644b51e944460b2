"""``BEVNet``: the pure-torch network (docs/model.md) composed of injected components (no Lightning).

``forward(batch)`` = :meth:`BEVNet.encode` every frame (backbone, static image decoder: nothing that depends
on the reference) + :meth:`BEVNet.decode` (object decoder on the reference, warps to the reference BEV,
temporal aggregation, BEV decoder). Streaming caches the encodings of past frames and calls ``decode`` only.

Shape letters in comments: ``b`` clips, ``t`` frames, ``n`` frames of all clips, ``c`` backbone channels
(stride 8), ``cs`` skip channels (stride 4), ``s`` static channels (classes, occlusion last), ``o`` object
classes, ``K`` outputs; ``g8``/``g4`` the cells of the extended BEV grid at stride 8/4, ``gh gw`` the
BEV grid.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import torch
from torch import nn

from bevlab.geometry import (
    BEVGrid,
    bev_from_bev,
    bev_sampling_grid,
    clip_img_from_bev,
    fov_mask,
    img_from_bev,
    invert_rigid,
    perturb_img_from_bev,
    sample_at,
    sample_bilinear,
    warp_bev_to_bev,
    warp_image_to_bev,
)
from bevlab.models.aggregators import MaskedMax
from bevlab.models.base import Backbone, BEVDecoder, ImageBranch, TemporalAggregator
from bevlab.models.bev_decoder import ResidualBEVDecoder
from bevlab.models.checks import (
    build,
    check_backbone,
    check_backbone_output,
    check_objects_output,
    check_once,
)
from bevlab.models.image_branch import StaticObjectImageBranch
from bevlab.models.layers import resize_to

OUTSIDE_LOGIT = -20.0
"""Logit given to cells that no frame sees when there is no BEV decoder (probability ~ 0)."""

ImageBranchFactory = Callable[[int, int, int, int], ImageBranch]
AggregatorFactory = Callable[[int], TemporalAggregator]
BEVDecoderFactory = Callable[[int, int, int, BEVGrid, BEVGrid], BEVDecoder]


class FrameEncoding(NamedTuple):
    """Everything computed from one image alone (cacheable per frame). Leading dims ``n`` or ``b t``."""

    features: torch.Tensor
    """``n c h/8 w/8`` backbone features."""
    skip: torch.Tensor
    """``n cs h/4 w/4`` backbone skip features."""
    static: torch.Tensor | None
    """``n s h/4 w/4`` logits of the static image decoder (static classes, occlusion last), or None."""

    def map(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> FrameEncoding:
        """Apply ``fn`` to every tensor (e.g. ``lambda x: x.unflatten(0, (b, t))``)."""
        return FrameEncoding(*(None if v is None else fn(v) for v in self))


class BEVNetOutput(NamedTuple):
    """What :class:`BEVNet` returns: the BEV logits and the image logits the losses supervise."""

    bev: torch.Tensor
    """``b K gh gw`` logits on the target grid, channels in ``class_names`` order (static, objects,
    occlusion)."""
    image_static: torch.Tensor | None
    """``b f s h/4 w/4`` static image logits of the encoded frames (None without an image branch)."""
    image_objects: torch.Tensor | None
    """``b o h/4 w/4`` object image logits of the reference frames (None without objects or image branch)."""
    frames: torch.Tensor
    """``b f`` int64: clip index of each frame in ``image_static`` (only the reference without temporal
    aggregation)."""


class WarpedClip(NamedTuple):
    """The frames of a clip warped to the reference's extended BEV grid (:meth:`BEVNet.warp`)."""

    features8: torch.Tensor
    """``b t (c + s) g8h g8w`` backbone features and static heatmaps (probabilities) at stride 8."""
    mask8: torch.Tensor
    """``b t 1 g8h g8w`` bool FOV masks at stride 8."""
    objects8: torch.Tensor | None
    """``b o g8h g8w`` object heatmaps (probabilities) of the reference, or None."""
    skip4: torch.Tensor
    """``b t cs g4h g4w`` skip features at stride 4."""
    mask4: torch.Tensor
    """``b t 1 g4h g4w`` bool FOV masks at stride 4."""


def _batch_rows(x: torch.Tensor) -> torch.Tensor:
    """``0 .. b-1`` on ``x``'s device: with a ``b`` index tensor, picks one entry per batch row."""
    return torch.arange(x.shape[0], device=x.device)


def _memory_format(x: torch.Tensor) -> torch.memory_format:
    """Channels-last for a channels-last ``b c h w`` tensor, else contiguous."""
    channels_last = x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()
    return torch.channels_last if channels_last else torch.contiguous_format


def _cat_channels(parts: list[torch.Tensor], memory_format: torch.memory_format) -> torch.Tensor:
    """``torch.cat(parts, dim=1)`` of ``b c h w`` maps, in ``memory_format``.

    Without autograd, a channels-last part joins a contiguous result by one 2D transposing copy per batch row
    (``copy_``'s blocked transposition: a ``torch.cat`` of mixed formats is 3-4 x slower, and a BEV decoder
    built for contiguous inputs slows down on channels-last ones).
    """
    if memory_format != torch.contiguous_format or (
        torch.is_grad_enabled() and any(p.requires_grad for p in parts)
    ):
        return torch.cat([p.contiguous(memory_format=memory_format) for p in parts], dim=1)
    b, _, h, w = parts[0].shape
    out = parts[0].new_empty((b, sum(p.shape[1] for p in parts), h, w))
    rows = out.view(b, -1, h * w)
    start = 0
    for p in parts:
        c = p.shape[1]
        if _memory_format(p) == torch.channels_last:
            for i in range(b):  # c (h w) <- the transpose of (h w) c
                rows[i, start : start + c].copy_(p[i].permute(1, 2, 0).reshape(h * w, c).t())
        else:
            out[:, start : start + c].copy_(p)
        start += c
    return out


def _pad_to_8(n: int) -> int:
    return max(8, 8 * round(n / 8))


class BEVNet(nn.Module):
    """The network of the paper (docs/protocol.md, "Network"), every part injected.

    The defaults are the full method.

    Args:
        backbone: shared image encoder (stride 8 + stride-4 skip).
        grid: the target BEV grid (from the data module).
        num_static: static classes (without occlusion). The output channels are
            ``num_static + num_objects (+ 1)``, in that order.
        num_objects: object classes.
        predict_occlusion: add the occlusion map (the last channel).
        image_branch: factory ``(in_channels, skip_channels, num_static (+1), num_objects) -> ImageBranch``,
            or None for no image-level branch.
        aggregator: factory ``channels -> TemporalAggregator``; :class:`ReferenceOnly` encodes the reference
            frame only (no Temp).
        bev_decoder: factory ``(in_channels, skip_channels, num_outputs, extended_grid, target_grid) ->
            BEVDecoder``, or None: then the image-level logits warped to the target grid (and aggregated over
            the frames) are the prediction (the paper's "Img" rows; needs an image branch).
        margins: extended-grid margins in metres (left/right, near, far), default 12 m.
        post_mean: the "Post" baseline: at evaluation run the (single-frame) network with every frame as its
            own reference, warp the BEV probabilities to the reference and average them over the frames whose
            FOV holds each cell. Training is unchanged (reference only). Needs ``ReferenceOnly``.
        pose_noise_std: at evaluation, Gaussian noise (metres) on the four ground points defining the warp of
            every non-reference frame (paper Fig. 4 sweep); 0 disables. It does not apply to ``post_mean``.
        pose_noise_seed: seed of the pose noise, so that it is repeatable (None: a fresh seed).
    """

    def __init__(
        self,
        backbone: Backbone,
        grid: BEVGrid,
        num_static: int,
        num_objects: int = 0,
        predict_occlusion: bool = True,
        image_branch: ImageBranchFactory | None = StaticObjectImageBranch,
        aggregator: AggregatorFactory = MaskedMax,
        bev_decoder: BEVDecoderFactory | None = ResidualBEVDecoder,
        margins: tuple[float, float, float] = (12.0, 12.0, 12.0),
        post_mean: bool = False,
        pose_noise_std: float = 0.0,
        pose_noise_seed: int | None = 0,
    ) -> None:
        """Build the extended grids and every component through its factory.

        Raises:
            ValueError: neither an image branch nor a BEV decoder, no output class, or ``post_mean`` without
                ``ReferenceOnly``.
            ComponentError: a component does not fit its extension point (:mod:`bevlab.models.checks`).
        """
        super().__init__()
        if image_branch is None and bev_decoder is None:
            raise ValueError(
                "BEVNet: without a BEV decoder the image branch is the prediction: give one of them"
            )
        if num_static < 0 or num_objects < 0 or num_static + num_objects + predict_occlusion < 1:
            raise ValueError("BEVNet: there must be at least one output class")
        self.backbone = backbone
        self.grid = grid
        self.extended_grid = grid.extended(*margins, multiple=8)
        self.grid8 = self.extended_grid.at_stride(8)
        self.grid4 = self.extended_grid.at_stride(4)
        self.num_static = num_static
        self.num_objects = num_objects
        self.predict_occlusion = predict_occlusion
        self.num_outputs = num_static + num_objects + int(predict_occlusion)
        self.post_mean = post_mean
        self.pose_noise_std = float(pose_noise_std)
        self.pose_noise_seed = pose_noise_seed
        self._noise: torch.Generator | None = None
        self._checked: set[str] = set()  # outputs checked against their contract (the first forward pass)

        # components are built as bevlab.models.base says; one that does not fit is a ComponentError
        feature_channels, skip_channels = check_backbone(backbone)
        static_channels = num_static + int(predict_occlusion)
        self.image_branch = (
            build(
                image_branch,
                (feature_channels, skip_channels, static_channels, num_objects),
                ImageBranch,
                "image_branch",
            )
            if image_branch is not None
            else None
        )
        with_heatmaps = self.image_branch is not None
        with_objects = with_heatmaps and num_objects > 0
        if bev_decoder is not None:
            heatmap_channels = static_channels if with_heatmaps else 0
            self.aggregator8 = build(
                aggregator, (feature_channels + heatmap_channels,), TemporalAggregator, "aggregator"
            )
            self.aggregator4 = build(aggregator, (skip_channels,), TemporalAggregator, "aggregator")
            # the decoder's stride-8 input: aggregated features and heatmaps, object heatmaps, own features
            decoder_channels = 2 * feature_channels + heatmap_channels + (num_objects if with_objects else 0)
            self.bev_decoder = build(
                bev_decoder,
                (decoder_channels, 2 * skip_channels, self.num_outputs, self.extended_grid, grid),
                BEVDecoder,
                "bev_decoder",
            )
        else:
            self.aggregator_img = build(aggregator, (static_channels,), TemporalAggregator, "aggregator")
            self.bev_decoder = None
        self.reference_only = bool(getattr(self._aggregator, "reference_only", False))
        if post_mean and not self.reference_only:
            raise ValueError(
                "BEVNet: post_mean averages single-frame predictions; use the ReferenceOnly aggregator"
            )

    @property
    def _aggregator(self) -> TemporalAggregator:
        return self.aggregator8 if self.bev_decoder is not None else self.aggregator_img

    # encode
    def encode(self, images: torch.Tensor) -> FrameEncoding:
        """Per-frame work: ``images`` ``n 3 h w`` (RGB in [0, 1], any size) -> :class:`FrameEncoding`.

        Images are resized to the nearest multiple of 8 first (a few pixels), so that feature maps cover the
        image exactly and the warps stay exact at every stride.
        """
        height, width = images.shape[-2:]
        x = resize_to(images, (_pad_to_8(height), _pad_to_8(width)))
        out = self.backbone(x)
        check_backbone_output(self._checked, self.backbone, out, x)  # the first call only, as every check_*
        features, skip = out  # n c h/8 w/8, n cs h/4 w/4
        static = None
        if self.image_branch is not None:
            static = self.image_branch.decode_static(features, skip)  # n s h/4 w/4
            shape = (skip.shape[0], self.num_static + int(self.predict_occlusion), *skip.shape[-2:])
            self._check("static", self.image_branch, "image_branch", "decode_static", static, shape, features)
        return FrameEncoding(features, skip, static)

    # decode
    def decode(
        self,
        encoding: FrameEncoding,
        img_from_bev: torch.Tensor,
        image_hw: tuple[int, int],
        ref_index: torch.Tensor,
    ) -> BEVNetOutput:
        """Fuse the encodings of a clip into the reference BEV.

        Args:
            encoding: per-frame encodings with leading dims ``b t``.
            img_from_bev: ``b t 3 3`` reference BEV -> image of each frame
                (``bevlab.geometry.clip_img_from_bev``).
            image_hw: size ``(H, W)`` of the images the homographies are for.
            ref_index: ``b`` int64, the reference frame among the ``t``.

        Returns:
            The output; its ``bev`` holds ``b K gh gw`` logits on the target grid.
        """
        b, t = img_from_bev.shape[:2]
        rows = _batch_rows(img_from_bev)
        ref_index = ref_index.to(img_from_bev.device).long()
        img_from_bev_flat = img_from_bev.flatten(0, 1)  # (b t) 3 3
        ref_img_from_bev = img_from_bev[rows, ref_index]  # b 3 3
        flat = encoding.map(lambda v: v.flatten(0, 1))
        objects = None
        if self.image_branch is not None:
            ref_skip = encoding.skip[rows, ref_index]  # b cs h/4 w/4
            objects = self.image_branch.decode_objects(encoding.features[rows, ref_index], ref_skip)
            check_objects_output(self._checked, self.image_branch, objects, self.num_objects, ref_skip)

        if self.bev_decoder is None:
            bev = self._image_prediction(
                flat.static, objects, img_from_bev_flat, ref_img_from_bev, image_hw, b, t
            )
        else:
            warped = self.warp(encoding, objects, img_from_bev, image_hw, ref_index)
            agg8 = self.aggregator8(warped.features8, warped.mask8)  # b (c + s) g8
            self._check_aggregated("aggregator8", agg8, warped.features8)
            fused = [agg8]
            if warped.objects8 is not None:
                fused.append(warped.objects8)  # b o g8
            own = warped.features8[rows, ref_index, : self.backbone.out_channels]
            fused.append(own)  # b c g8: the reference's own features
            agg4 = self.aggregator4(warped.skip4, warped.mask4)  # b cs g4
            self._check_aggregated("aggregator4", agg4, warped.skip4)
            # the decoder's inputs in the memory format of the encodings (the network's), whatever the warps'
            memory_format = _memory_format(encoding.features.flatten(0, 1))
            skip = _cat_channels([agg4, warped.skip4[rows, ref_index]], memory_format)  # b 2cs g4
            x = _cat_channels(fused, memory_format)
            bev = self.bev_decoder(x, skip)  # b K gh gw
            shape = (b, self.num_outputs, *self.grid.shape)
            self._check("bev", self.bev_decoder, "bev_decoder", "the logits", bev, shape, x)
        frames = torch.arange(t, device=rows.device).expand(b, t)
        return BEVNetOutput(bev, encoding.static, objects, frames)

    def warp(
        self,
        encoding: FrameEncoding,
        objects: torch.Tensor | None,
        img_from_bev: torch.Tensor,
        image_hw: tuple[int, int],
        ref_index: torch.Tensor,
    ) -> WarpedClip:
        """All the warping of :meth:`decode` with a BEV decoder, onto the extended reference grid.

        Every frame's features and static heatmaps go to stride 8, its skips to stride 4, the reference's
        object heatmaps to stride 8. Arguments as in :meth:`decode`; ``objects`` are ``b o h/4 w/4`` logits or
        None.
        """
        b, t = img_from_bev.shape[:2]
        rows = _batch_rows(img_from_bev)
        img_from_bev_flat = img_from_bev.flatten(0, 1)  # (b t) 3 3
        flat = encoding.map(lambda v: v.flatten(0, 1))
        # one sampling grid for features and heatmaps: (b t) g8 2 coordinates, (b t) g8 mask
        coords8, mask8 = bev_sampling_grid(img_from_bev_flat, self.grid8, image_hw)
        # features and skips: by a gather of pixel vectors (channels-last results) where it pays on a CPU,
        # i.e. on channels-last encodings or several frames; a single contiguous frame samples faster with
        # grid_sample than the gather and the transposition of its result (the same values up to round-off).
        # Other devices keep grid_sample (the gather is not measured there).
        memory_format = _memory_format(flat.features)
        cpu = flat.features.device.type == "cpu"
        gather = cpu and (memory_format == torch.channels_last or t > 1)
        sample_features = sample_bilinear if gather else sample_at
        memory_format = torch.channels_last if gather else memory_format
        feat8 = sample_features(flat.features, coords8)  # (b t) c g8
        if flat.static is not None:
            static8 = sample_at(flat.static.sigmoid(), coords8)  # (b t) s g8
            # in the features' memory format: a cat of mixed formats transposes (slowly)
            static8 = static8.contiguous(memory_format=memory_format)
            feat8 = torch.cat([feat8, static8], dim=1)  # (b t) (c + s) g8
        objects8 = None
        if objects is not None:
            ref_coords8 = coords8.unflatten(0, (b, t))[rows, ref_index]  # b g8 2
            objects8 = sample_at(objects.sigmoid(), ref_coords8)  # b o g8
            objects8 = objects8.contiguous(memory_format=memory_format)
        coords4, mask4 = bev_sampling_grid(img_from_bev_flat, self.grid4, image_hw)
        skip4 = sample_features(flat.skip, coords4)  # (b t) cs g4
        mask8, mask4 = mask8[:, None], mask4[:, None]  # (b t) 1 g
        return WarpedClip(
            feat8.unflatten(0, (b, t)),
            mask8.unflatten(0, (b, t)),
            objects8,
            skip4.unflatten(0, (b, t)),
            mask4.unflatten(0, (b, t)),
        )

    def _image_prediction(
        self,
        static: torch.Tensor,
        objects: torch.Tensor | None,
        img_from_bev_flat: torch.Tensor,
        ref_img_from_bev: torch.Tensor,
        image_hw: tuple[int, int],
        b: int,
        t: int,
    ) -> torch.Tensor:
        """No BEV decoder: image logits warped to the target grid and aggregated, then the objects added."""
        warped, mask = warp_image_to_bev(static, img_from_bev_flat, self.grid, image_hw)  # (b t) s gh gw
        mask = mask.unflatten(0, (b, t))
        agg = self.aggregator_img(warped.unflatten(0, (b, t)), mask)  # b s gh gw
        self._check_aggregated("aggregator_img", agg, warped.unflatten(0, (b, t)))
        parts = [agg[:, : self.num_static]]
        if self.num_objects:
            if objects is None:
                raise ValueError("BEVNet: objects need an image branch with an object decoder")
            parts.append(warp_image_to_bev(objects, ref_img_from_bev, self.grid, image_hw)[0])
        parts.append(agg[:, self.num_static :])
        bev = torch.cat(parts, dim=1)
        return torch.where(mask.any(dim=1), bev, torch.full_like(bev, OUTSIDE_LOGIT))

    def _check(self, key: str, component: nn.Module, option: str, what: str, out, shape, like) -> None:
        """The first ``out`` of ``key`` against the contract (:func:`bevlab.models.checks.check_once`)."""
        check_once(self._checked, key, component, option, what, out, shape, like)

    def _check_aggregated(self, name: str, out: torch.Tensor, x: torch.Tensor) -> None:
        """The first output of the aggregator ``name``: ``b c h w`` for its input ``x`` ``b t c h w``."""
        self._check(
            name, getattr(self, name), "aggregator", "the output", out, (*x.shape[:1], *x.shape[2:]), x
        )

    # forward
    def clip_homographies(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """``b t 3 3`` reference BEV -> image homographies of a batch, with pose noise at evaluation."""
        homographies = clip_img_from_bev(batch["intrinsics"], batch["world_from_cam"], batch["ref_index"])
        if self.training or self.pose_noise_std <= 0:
            return homographies
        if self._noise is None:
            self._noise = torch.Generator()
            if self.pose_noise_seed is None:
                self._noise.seed()
            else:
                self._noise.manual_seed(self.pose_noise_seed)
        noisy = perturb_img_from_bev(homographies, self.grid, self.pose_noise_std, self._noise)
        t, device = homographies.shape[1], homographies.device
        is_ref = torch.arange(t, device=device)[None] == batch["ref_index"].to(device)[:, None]  # b t
        return torch.where(is_ref[..., None, None], homographies, noisy)

    def forward(self, batch: Mapping[str, torch.Tensor]) -> BEVNetOutput:
        """A clip batch -> BEV logits (``bev`` ``b K gh gw`` on the target grid) and image logits.

        The batch is that of ``bevlab.data.batch``: ``images`` ``b t 3 h w``, ``intrinsics``,
        ``world_from_cam``, ``ref_index``.
        """
        images = batch["images"]  # b t 3 h w
        b, t = images.shape[:2]
        image_hw = (int(images.shape[-2]), int(images.shape[-1]))
        ref_index = batch["ref_index"].to(images.device).long()
        if self.post_mean and not self.training and t > 1:
            return self._post_mean(batch)
        homographies = self.clip_homographies(batch).to(images.device)  # b t 3 3
        if self.reference_only:
            rows = _batch_rows(images)
            images, homographies = images[rows, ref_index][:, None], homographies[rows, ref_index][:, None]
            frames = ref_index[:, None]
            ref_index = torch.zeros_like(ref_index)
        else:
            frames = torch.arange(t, device=images.device).expand(b, t)
        enc = self.encode(images.flatten(0, 1)).map(lambda v: v.unflatten(0, images.shape[:2]))
        out = self.decode(enc, homographies, image_hw, ref_index)
        return out._replace(frames=frames)

    def _post_mean(self, batch: Mapping[str, torch.Tensor]) -> BEVNetOutput:
        """``post_mean``: every frame's BEV probabilities warped to the reference, averaged where seen."""
        images = batch["images"]
        b, t = images.shape[:2]
        image_hw = (int(images.shape[-2]), int(images.shape[-1]))
        rows = _batch_rows(images)
        ref_index = batch["ref_index"].to(images.device).long()
        k = batch["intrinsics"].to(images.device, torch.float64)  # b t 3 3
        world_from_cam = batch["world_from_cam"].to(images.device, torch.float64)  # b t 4 4
        own_img_from_bev = img_from_bev(k, invert_rigid(world_from_cam), world_from_cam)  # b t 3 3: own BEV
        ref_img_from_bev = clip_img_from_bev(k, world_from_cam, ref_index)  # b t 3 3: reference BEV, no noise
        world_from_ref = world_from_cam[rows, ref_index][:, None].expand(b, t, 4, 4)
        ref_from_own = bev_from_bev(world_from_ref, world_from_cam).flatten(0, 1)  # (b t) 3 3
        enc = self.encode(images.flatten(0, 1))  # (b t) ...
        single = self.decode(
            enc.map(lambda v: v[:, None]),
            own_img_from_bev.flatten(0, 1)[:, None],
            image_hw,
            torch.zeros(b * t, dtype=torch.long, device=images.device),
        )
        probs, cover = warp_bev_to_bev(single.bev.sigmoid(), ref_from_own, self.grid, self.grid)
        # probs, cover: (b t) K gh gw
        seen = cover & fov_mask(ref_img_from_bev.flatten(0, 1), self.grid, image_hw)[:, None]  # (b t) 1 gh gw
        probs, seen = probs.unflatten(0, (b, t)), seen.unflatten(0, (b, t))
        seen_sum = torch.where(seen, probs, torch.zeros_like(probs)).sum(1)  # b K gh gw
        mean = seen_sum / seen.sum(1).clamp_min(1)  # b K gh gw
        own = single.bev.unflatten(0, (b, t))[rows, ref_index]  # b K gh gw: the reference's own logits
        eps = 1e-6
        bev = torch.where(seen.any(1), torch.logit(mean.clamp(eps, 1 - eps)), own)
        static = None if single.image_static is None else single.image_static.unflatten(0, (b, t)).squeeze(2)
        objects = (
            None
            if single.image_objects is None
            else single.image_objects.unflatten(0, (b, t))[rows, ref_index]
        )
        frames = torch.arange(t, device=images.device).expand(b, t)
        return BEVNetOutput(bev, static, objects, frames)


__all__ = [
    "BEVNet",
    "BEVNetOutput",
    "FrameEncoding",
    "OUTSIDE_LOGIT",
    "WarpedClip",
]

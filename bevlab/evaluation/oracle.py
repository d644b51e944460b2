"""Oracle predictions: perfect estimates at the resolution of one part of :class:`~bevlab.models.BEVNet`.

They pass through the network's own warps, aggregation and upsampling (``bevlab ceiling``, docs/ceiling.md).

"Perfect at a resolution": the ground-truth labels area-averaged into the cells of that resolution give a
probability per cell and class (the best any calibrated estimate at that resolution can hold), its logit
(clamped to ``±logit(1 - eps)``) is what the oracle outputs there; from there on the network's code runs
unchanged and the IoU protocol thresholds the result. At the resolution of the labels themselves the oracle
reproduces them exactly (100 % IoU). The oracles (:data:`ORACLES`):

- ``img`` / ``img_temp``: perfect image logits at the image branch's output stride (4, of the image padded
  to a multiple of 8, as :meth:`BEVNet.encode` does), from each frame's image-level labels (the batch's
  ``image_labels``); warped to the target grid by :meth:`BEVNet.decode` without a BEV decoder (the Img rows:
  ``_image_prediction``, ``warp_image_to_bev``), of the reference frame only (Img) or of every frame,
  aggregated by the configured temporal aggregator (Img+Temp; masked max when the model has none).
- ``img8`` / ``img8_temp``: perfect image heatmaps at the backbone's stride 8, sampled onto the extended
  grid at stride 8 by :meth:`BEVNet.warp` (``bev_sampling_grid`` on ``grid8``, what the BEV decoder reads),
  aggregated like the decoder's input, then bilinearly upsampled to the target grid: what a BEV decoder
  without learned priors could recover from image-level information.
- ``bev4``: perfect BEV logits on the extended grid at stride 4 (where ``ResidualBEVDecoder``'s heads run),
  upsampled to the target grid with :func:`~bevlab.geometry.resample_bev` like the decoder: the bound of the
  whole BEV family.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid, resample_bev
from bevlab.models.aggregators import MaskedMax, ReferenceOnly
from bevlab.models.base import Backbone, BackboneOutput, ImageBranch, TemporalAggregator
from bevlab.models.network import BEVNet, BEVNetOutput, FrameEncoding, _pad_to_8

ORACLES: dict[str, str] = {
    "img": "Img: perfect image logits at stride 4 of the reference frame, warped to the BEV",
    "img_temp": "Img+Temp: perfect image logits at stride 4 of every frame, warped and aggregated",
    "img8": "perfect image heatmaps at stride 8 of the reference, on the stride-8 grid, upsampled",
    "img8_temp": "perfect image heatmaps at stride 8 of every frame, on the stride-8 grid, aggregated",
    "bev4": "BEV head: perfect BEV logits on the stride-4 extended grid, upsampled like the decoder",
}
"""The oracles by name, with what each one is (details: the module docstring)."""

IMAGE_STRIDE = 4
"""Stride of the image branch's logits (``ImageBranch``: stride 4 of the padded image)."""
FEATURE_STRIDE = 8
"""Stride of the backbone features the BEV decoder samples (``BEVNet.grid8``)."""
BEV_STRIDE = 4
"""Stride of the BEV decoder's heads on the extended grid (``ResidualBEVDecoder``)."""
EPS = 1e-6
"""Probabilities are clamped to ``[EPS, 1 - EPS]`` before the logit (so logits are about ±13.8)."""


class _NoBackbone(Backbone):
    """A stand-in for the backbone of a network whose image features an oracle replaces (never called)."""

    out_channels = 1
    skip_channels = 1

    def forward(self, images: torch.Tensor) -> BackboneOutput:
        raise RuntimeError("an oracle network has no backbone: it builds its image maps from the labels")


class _PassThroughBranch(ImageBranch):
    """Image "decoders" that return the oracle's image logits, given as the features.

    The channels are ``[static (+ occlusion), objects]``, the layout :meth:`OracleNet.image_logits` builds.
    """

    def __init__(self, in_channels: int, skip_channels: int, num_static: int, num_objects: int) -> None:
        super().__init__()
        self.num_static, self.num_objects = num_static, num_objects

    def decode_static(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return features[:, : self.num_static]  # n s h w

    def decode_objects(self, features: torch.Tensor, skip: torch.Tensor) -> torch.Tensor | None:
        return features[:, self.num_static :] if self.num_objects else None  # b o h w


def probability_logits(p: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """Logits of probabilities ``p`` clamped to ``[eps, 1 - eps]`` (float32)."""
    return torch.logit(p.float().clamp(eps, 1.0 - eps))


def image_fraction(labels: torch.Tensor, out_hw: tuple[int, int]) -> torch.Tensor:
    """Area fractions of image-level labels in the cells of an ``out_hw`` map covering the same image.

    ``labels`` ``n c ih iw`` (bool) -> ``n c oh ow`` float in [0, 1]: the mean over the label pixels that fall
    in each output cell (``adaptive_avg_pool2d``; pixels are repeated when the map is finer than the labels).
    """
    return F.adaptive_avg_pool2d(labels.float(), out_hw)


def bev_fraction(labels: torch.Tensor, grid: BEVGrid, extended: BEVGrid, stride: int) -> torch.Tensor:
    """Area fractions of BEV labels in the cells of ``extended.at_stride(stride)``.

    ``labels`` ``b K gh gw`` on ``grid`` (a sub-grid of ``extended``, aligned; cells outside it count as
    negative) -> ``b K eh/s ew/s`` float: the mean of the ``s x s`` cells each coarse cell groups.
    """
    rows, cols = extended.window_of(grid)
    full = labels.new_zeros((*labels.shape[:2], *extended.shape), dtype=torch.float32)  # b K eh ew
    full[..., rows, cols] = labels.float()
    return F.avg_pool2d(full, stride) if stride > 1 else full


def padded_hw(image_hw: tuple[int, int], stride: int) -> tuple[int, int]:
    """Size of the maps at ``stride`` of an image padded to a multiple of 8 (:meth:`BEVNet.encode`)."""
    h, w = (_pad_to_8(n) for n in image_hw)
    if h % stride or w % stride:
        raise ValueError(f"stride {stride} does not divide the padded image {h} x {w}")
    return h // stride, w // stride


class OracleNet(nn.Module):
    """Oracle predictions in the layout of :class:`~bevlab.models.BEVNet` (see the module docstring).

    ``forward(batch)`` returns a :class:`BEVNetOutput` whose ``bev`` holds the logits of oracle ``kind``
    (no image outputs), so that :class:`~bevlab.tasks.BEVSegmentationTask` scores it like a network
    (:class:`~bevlab.evaluation.OracleTask`); :meth:`predict` returns several oracles of one batch at once.

    The class layout (static, objects, occlusion last) is the channel order of ``labels`` and
    ``image_labels``.

    Args:
        grid: the target BEV grid.
        num_static: static classes.
        num_objects: object classes.
        predict_occlusion: whether an occlusion channel comes last.
        margins: extended-grid margins in metres (as the model's).
        temporal: the aggregator of the ``*_temp`` oracles (the model's; ``MaskedMax`` when it has none or
            aggregates the reference only).
        kind: the oracle ``forward`` returns (a key of :data:`ORACLES`).
        image_stride: the resolution of the ``img`` oracles (tests vary it; the network's is 4).
        bev_stride: the resolution of the ``bev4`` oracle (tests vary it; the network's is 4).
        pose_noise_std: the evaluation pose noise, as the model's.
        pose_noise_seed: the seed of the evaluation pose noise, as the model's.
    """

    def __init__(
        self,
        grid: BEVGrid,
        num_static: int,
        num_objects: int = 0,
        predict_occlusion: bool = True,
        margins: tuple[float, float, float] = (12.0, 12.0, 12.0),
        temporal: TemporalAggregator | None = None,
        kind: str = "bev4",
        image_stride: int = IMAGE_STRIDE,
        bev_stride: int = BEV_STRIDE,
        pose_noise_std: float = 0.0,
        pose_noise_seed: int | None = 0,
    ) -> None:
        """Build the reference and clip networks of the oracles on the model's geometry.

        Raises:
            ValueError: ``kind`` is not a key of :data:`ORACLES`.
        """
        super().__init__()
        if kind not in ORACLES:
            raise ValueError(f"OracleNet: kind must be one of {list(ORACLES)}, got {kind!r}")
        if temporal is None or getattr(temporal, "reference_only", False):
            temporal = MaskedMax()
        self.kind = kind
        self.image_stride, self.bev_stride = image_stride, bev_stride
        self.num_static, self.num_objects, self.predict_occlusion = num_static, num_objects, predict_occlusion
        common = dict(
            backbone=_NoBackbone(),
            grid=grid,
            num_static=num_static,
            num_objects=num_objects,
            predict_occlusion=predict_occlusion,
            image_branch=_PassThroughBranch,
            bev_decoder=None,
            margins=tuple(margins),
            pose_noise_std=pose_noise_std,
            pose_noise_seed=pose_noise_seed,
        )
        self.reference = BEVNet(aggregator=ReferenceOnly, **common)
        """The Img row's network (reference frame only, no BEV decoder); also the one geometry of all."""
        self.clip = BEVNet(aggregator=lambda channels: temporal, **common)
        """The Img+Temp row's network (every frame, ``temporal``)."""
        self.temporal = temporal
        self.grid, self.extended_grid, self.grid8 = grid, self.reference.extended_grid, self.reference.grid8
        self.bev_grid = self.extended_grid.at_stride(bev_stride)

    @classmethod
    def from_net(cls, net: BEVNet, kind: str = "bev4", **kwargs) -> OracleNet:
        """The oracle of ``net``'s geometry.

        It takes ``net``'s grid, extended grid, class layout, temporal aggregator and evaluation pose noise.

        Args:
            net: the model's network.
            kind: the oracle ``forward`` returns (a key of :data:`ORACLES`).
            **kwargs: further arguments of :class:`OracleNet` (the strides).

        Raises:
            ValueError: the oracle's extended grid differs from ``net``'s.
        """
        grid, ext = net.grid, net.extended_grid
        margins = (grid.x_min - ext.x_min, grid.z_min - ext.z_min, ext.z_max - grid.z_max)
        temporal = None if net.reference_only else net._aggregator
        oracle = cls(
            grid,
            net.num_static,
            net.num_objects,
            net.predict_occlusion,
            margins=margins,
            temporal=temporal,
            kind=kind,
            pose_noise_std=net.pose_noise_std,
            pose_noise_seed=net.pose_noise_seed,
            **kwargs,
        )
        if oracle.extended_grid != ext:
            raise ValueError(f"OracleNet: extended grid {oracle.extended_grid} differs from the net's {ext}")
        return oracle

    # image maps
    def _image_channels(self) -> list[int]:
        """Channels of ``image_labels`` in the image branch's layout: static, occlusion, objects."""
        ns, no, occ = self.num_static, self.num_objects, self.predict_occlusion
        k = ns + no + int(occ)
        return [*range(ns), *([k - 1] if occ else []), *range(ns, ns + no)]

    def image_logits(self, batch: Mapping[str, torch.Tensor], stride: int) -> torch.Tensor:
        """Perfect image logits of every frame at ``stride`` of the padded image, from ``image_labels``.

        The batch's ``image_labels`` ``b t K ih iw`` give ``b t (s + o) h/stride w/stride`` logits, channels
        static, occlusion, objects.
        """
        labels = batch["image_labels"][:, :, self._image_channels()]  # b t (s + o) ih iw
        b, t = labels.shape[:2]
        out_hw = padded_hw(tuple(batch["images"].shape[-2:]), stride)
        fraction = image_fraction(labels.flatten(0, 1), out_hw)  # (b t) (s + o) oh ow
        return probability_logits(fraction).unflatten(0, (b, t))

    # oracles
    def predict(self, batch: Mapping[str, torch.Tensor], kinds: tuple[str, ...] | None = None) -> dict:
        """``{kind: b K gh gw logits}`` of the oracles ``kinds`` (default: every oracle) for one batch.

        One draw of the evaluation pose noise is shared by all of them.

        Raises:
            ValueError: a kind is not a key of :data:`ORACLES`.
        """
        kinds = tuple(ORACLES) if kinds is None else tuple(kinds)
        unknown = [k for k in kinds if k not in ORACLES]
        if unknown:
            raise ValueError(f"OracleNet: unknown oracles {unknown}; known: {list(ORACLES)}")
        dev = batch["images"].device
        h = self.reference.clip_homographies(batch).to(dev)  # b t 3 3
        ref_index = batch["ref_index"].to(dev).long()
        image_hw = (int(batch["images"].shape[-2]), int(batch["images"].shape[-1]))
        out: dict[str, torch.Tensor] = {}
        if any(k in kinds for k in ("img", "img_temp")):
            maps = self.image_logits(batch, self.image_stride).to(dev)  # b t (s + o) h4 w4
            if "img" in kinds:
                out["img"] = self._warped_image(self.reference, maps, h, image_hw, ref_index)
            if "img_temp" in kinds:
                out["img_temp"] = self._warped_image(self.clip, maps, h, image_hw, ref_index)
        if any(k in kinds for k in ("img8", "img8_temp")):
            maps8 = self.image_logits(batch, FEATURE_STRIDE).to(dev)  # b t (s + o) h8 w8
            if "img8" in kinds:
                out["img8"] = self._sampled8(ReferenceOnly(), maps8, h, image_hw, ref_index, True)
            if "img8_temp" in kinds:
                out["img8_temp"] = self._sampled8(self.temporal, maps8, h, image_hw, ref_index, False)
        if "bev4" in kinds:
            out["bev4"] = self.bev_logits(batch["labels"].to(dev))
        return {k: out[k] for k in kinds}

    def forward(self, batch: Mapping[str, torch.Tensor]) -> BEVNetOutput:
        """Oracle ``kind``'s logits as the network's output: ``bev`` ``b K gh gw``, no image outputs."""
        bev = self.predict(batch, (self.kind,))[self.kind]
        b, t = batch["images"].shape[:2]
        frames = torch.arange(t, device=bev.device).expand(b, t)
        return BEVNetOutput(bev, None, None, frames)

    def _reference_frames(self, x: torch.Tensor, h: torch.Tensor, ref_index: torch.Tensor):
        """The reference frame alone (``t = 1``), as ``BEVNet.forward`` passes it to a reference-only net."""
        bi = torch.arange(x.shape[0], device=x.device)
        return x[bi, ref_index][:, None], h[bi, ref_index][:, None], torch.zeros_like(ref_index)

    def _warped_image(
        self,
        net: BEVNet,
        maps: torch.Tensor,
        h: torch.Tensor,
        image_hw: tuple[int, int],
        ref_index: torch.Tensor,
    ) -> torch.Tensor:
        """The Img rows: ``net.decode`` of the oracle's image logits (returned by the pass-through branch)."""
        if net.reference_only:
            maps, h, ref_index = self._reference_frames(maps, h, ref_index)
        s = self.num_static + int(self.predict_occlusion)
        encoding = FrameEncoding(maps, maps, maps[:, :, :s])  # b t ...: features = skip = the logits
        return net.decode(encoding, h, image_hw, ref_index).bev  # b K gh gw

    def _sampled8(
        self,
        aggregator: TemporalAggregator,
        maps8: torch.Tensor,
        h: torch.Tensor,
        image_hw: tuple[int, int],
        ref_index: torch.Tensor,
        reference_only: bool,
    ) -> torch.Tensor:
        """Image heatmaps at stride 8 on ``grid8``, aggregated, as logits upsampled to the target grid.

        As ``BEVNet.warp`` samples them: static heatmaps of the frames, object heatmaps of the reference.
        """
        if reference_only:
            maps8, h, ref_index = self._reference_frames(maps8, h, ref_index)
        b, t = maps8.shape[:2]
        s, ns = self.num_static + int(self.predict_occlusion), self.num_static
        bi = torch.arange(b, device=maps8.device)
        objects = maps8[bi, ref_index, s:] if self.num_objects else None  # b o h8 w8
        encoding = FrameEncoding(
            maps8.new_zeros(b, t, 1, *maps8.shape[-2:]),  # no features: only the heatmaps matter
            maps8.new_zeros(b, t, 1, 1, 1),
            maps8[:, :, :s],
        )
        warped = self.reference.warp(encoding, objects, h, image_hw, ref_index)
        heat = aggregator(warped.features8[:, :, 1:], warped.mask8)  # b s g8h g8w probabilities
        parts = [heat[:, :ns]]
        if warped.objects8 is not None:
            parts.append(warped.objects8)  # b o g8h g8w
        parts.append(heat[:, ns:])
        logits8 = probability_logits(torch.cat(parts, dim=1))  # b K g8h g8w
        return resample_bev(logits8, self.grid8, self.grid)  # b K gh gw

    def bev_logits(self, labels: torch.Tensor) -> torch.Tensor:
        """``bev4``: the labels area-averaged on the extended grid at ``bev_stride``, as target-grid logits.

        ``labels`` ``b K gh gw`` -> ``b K gh gw`` logits, upsampled with ``resample_bev`` as
        ``ResidualBEVDecoder`` does with its head's logits.
        """
        fraction = bev_fraction(labels, self.grid, self.extended_grid, self.bev_stride)
        return resample_bev(probability_logits(fraction), self.bev_grid, self.grid)  # b K gh gw


__all__ = [
    "BEV_STRIDE",
    "EPS",
    "FEATURE_STRIDE",
    "IMAGE_STRIDE",
    "ORACLES",
    "OracleNet",
    "bev_fraction",
    "image_fraction",
    "padded_hw",
    "probability_logits",
]

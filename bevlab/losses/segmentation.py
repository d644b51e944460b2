"""The training objective (docs/model.md, "Losses").

Focal loss on the BEV, image static, image object and image occlusion outputs, with occluded cells
down-weighted.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import nn

from bevlab.losses.focal import ClassWeights, focal_loss
from bevlab.models.layers import resize_to
from bevlab.models.network import BEVNetOutput


@dataclass(frozen=True)
class LossWeights:
    """Weight of every loss term (defaults: the authors' code)."""

    bev: float = 1.0
    image_static: float = 2.0
    image_objects: float = 20.0
    image_occlusion: float = 0.002


class BEVSegmentationLoss(nn.Module):
    """Focal loss (per-class weights) on every supervised output of :class:`~bevlab.models.BEVNet`.

    Regions: BEV cells that are ``valid & fov``; image pixels of ``image_mask``. Static and object classes
    weigh ``occluded_weight`` (default 0.1; 1.0 = the FOV setting) on occluded cells (BEV: ``fov & ~visible``;
    image: the pixels whose occlusion label is set, when occlusion is predicted); the occlusion map itself
    weighs 1 on the whole region. Image logits are resampled to the label size (``image_labels``), bilinearly.

    The class layout is static classes, then objects, then occlusion last (``K`` channels).

    Args:
        num_static: static classes.
        num_objects: object classes.
        predict_occlusion: whether an occlusion channel comes last.
        class_weights: ``K`` per-class weights of positives and negatives (None: none), see
            :func:`~bevlab.losses.class_weights_from_frequencies`.
        gamma: the focal loss's focusing exponent.
        occluded_weight: weight of static and object classes on occluded cells and pixels, in [0, 1].
        weights: the weight of every term in ``loss`` (:class:`LossWeights` or a mapping of its fields).
        supervise_bev: apply the BEV term. False for the paper's Img rows (no BEV decoder, trained on
            image-level labels only): then no BEV-space loss is computed and none reaches the network.
    """

    def __init__(
        self,
        num_static: int,
        num_objects: int,
        predict_occlusion: bool,
        class_weights: ClassWeights | None = None,
        gamma: float = 2.0,
        occluded_weight: float = 0.1,
        weights: LossWeights | Mapping[str, float] = LossWeights(),
        supervise_bev: bool = True,
    ) -> None:
        """Check the options and keep the class weights as buffers (not saved in the state dict).

        Raises:
            ValueError: ``occluded_weight`` is outside [0, 1], or ``class_weights`` do not have ``K`` values.
        """
        super().__init__()
        if not 0.0 <= occluded_weight <= 1.0:
            raise ValueError(f"occluded_weight must be in [0, 1], got {occluded_weight}")
        self.num_static, self.num_objects, self.predict_occlusion = num_static, num_objects, predict_occlusion
        self.num_classes = num_static + num_objects + int(predict_occlusion)
        for name, value in zip(("positive", "negative"), class_weights or (None, None), strict=True):
            if value is not None and value.shape != (self.num_classes,):
                raise ValueError(
                    f"class_weights.{name}: expected {self.num_classes} values, "
                    f"got shape {tuple(value.shape)}"
                )
            self.register_buffer(f"{name}_weight", None if value is None else value.float(), persistent=False)
        self.supervise_bev = supervise_bev
        self.gamma = gamma
        self.occluded_weight = occluded_weight
        self.weights = weights if isinstance(weights, LossWeights) else LossWeights(**dict(weights))

    @property
    def class_weights(self) -> ClassWeights | None:
        """The per-class weights (on the module's device), or None."""
        if self.positive_weight is None:
            return None
        return ClassWeights(self.positive_weight, self.negative_weight)

    def _weights(self, sl: slice) -> ClassWeights | None:
        cw = self.class_weights
        return None if cw is None else cw.select(sl)

    def forward(self, out: BEVNetOutput, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The loss terms, unweighted, and ``loss``, their weighted sum.

        The terms are ``bev``, ``image_static``, ``image_occlusion`` and ``image_objects``, each when it
        applies.

        Raises:
            ValueError: the labels or the BEV logits do not have ``K`` channels.
        """
        ns, no, occ = self.num_static, self.num_objects, self.predict_occlusion
        k = self.num_classes
        labels = batch["labels"]  # b K gh gw
        if labels.shape[1] != k or out.bev.shape[1] != k:
            raise ValueError(
                f"loss: labels have {labels.shape[1]} and logits {out.bev.shape[1]} channels, expected {k}"
            )
        ow = self.occluded_weight
        terms: dict[str, torch.Tensor] = {}
        if self.supervise_bev:
            region = (batch["valid"] & batch["fov"])[:, None].float()  # b 1 gh gw
            down = torch.where(batch["visible"][:, None], 1.0, ow) * region
            bev_weight = torch.cat(
                [down.expand(-1, ns + no, -1, -1), region.expand(-1, int(occ), -1, -1)], dim=1
            )  # b K gh gw
            terms["bev"] = focal_loss(out.bev, labels, bev_weight, self.class_weights, self.gamma)

        if out.image_static is not None:
            b, f = out.image_static.shape[:2]
            bi = torch.arange(b, device=labels.device)
            img_labels = batch["image_labels"][bi[:, None], out.frames].flatten(0, 1)  # (b f) K ih iw
            img_mask = batch["image_mask"][bi[:, None], out.frames].flatten(0, 1).float()  # (b f) 1 ih iw
            logits = resize_to(out.image_static.flatten(0, 1), img_labels.shape[-2:])  # (b f) s ih iw
            occluded = img_labels[:, k - 1 : k] if occ else torch.zeros_like(img_mask, dtype=torch.bool)
            img_down = torch.where(occluded, ow, 1.0) * img_mask
            if ns:
                terms["image_static"] = focal_loss(
                    logits[:, :ns], img_labels[:, :ns], img_down, self._weights(slice(0, ns)), self.gamma
                )
            if occ:
                terms["image_occlusion"] = focal_loss(
                    logits[:, ns:],
                    img_labels[:, k - 1 :],
                    img_mask,
                    self._weights(slice(k - 1, k)),
                    self.gamma,
                )
            if out.image_objects is not None and no:
                ref = batch["ref_index"].to(labels.device).long()
                obj_labels = batch["image_labels"][bi, ref]  # b K ih iw
                obj_mask = batch["image_mask"][bi, ref].float()
                obj_occluded = (
                    obj_labels[:, k - 1 : k] if occ else torch.zeros_like(obj_mask, dtype=torch.bool)
                )
                obj_logits = resize_to(out.image_objects, obj_labels.shape[-2:])
                terms["image_objects"] = focal_loss(
                    obj_logits,
                    obj_labels[:, ns : ns + no],
                    torch.where(obj_occluded, ow, 1.0) * obj_mask,
                    self._weights(slice(ns, ns + no)),
                    self.gamma,
                )
        if not terms:
            raise ValueError(
                "loss: nothing is supervised (no BEV term and no image-level output): an image-only network "
                "needs its image branch's labels"
            )
        terms["loss"] = sum(getattr(self.weights, name) * value for name, value in terms.items())
        return terms

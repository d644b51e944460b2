"""The contract checkers fail, with a message naming the rule, for components that break each rule."""

from __future__ import annotations

import functools

import pytest
import torch
from torch import nn

from bevlab.data.batch import TENSOR_KEYS
from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.geometry import BEVGrid
from bevlab.models import MaskedMean, ResidualBEVDecoder, ResNetBackbone, StaticObjectImageBranch
from bevlab.models.base import BackboneOutput, TemporalAggregator
from bevlab.testing import (
    WarpedWorldDataModule,
    check_aggregator,
    check_backbone,
    check_batch,
    check_bev_decoder,
    check_datamodule,
    check_image_branch,
    random_clip,
)
from bevlab.testing.data_contracts import BATCH_DTYPES


# ------------------------------------------------------------------------------------------- aggregators
class _Agg(TemporalAggregator):
    def __init__(self, channels: int = 0) -> None:
        super().__init__()


class FrameWeighted(_Agg):
    """Later frames weigh more: not symmetric."""

    def forward(self, x, mask):
        w = torch.arange(1, x.shape[1] + 1, dtype=x.dtype).view(1, -1, 1, 1, 1) * mask
        return (x * w).sum(1) / w.sum(1).clamp_min(1)


class ZerosForAbsent(_Agg):
    """The classic bug: multiply by the mask, then take the maximum (masked cells become zeros)."""

    def forward(self, x, mask):
        return (x * mask).amax(1)


class Leaky(_Agg):
    """Averages every frame, masked or not, and zeroes unseen cells."""

    def forward(self, x, mask):
        return torch.where(mask.any(1), x.mean(1), torch.zeros(()))


class NonzeroOutside(MaskedMean):
    def forward(self, x, mask):
        return super().forward(x, mask) + 1


class BatchMixing(MaskedMean):
    def forward(self, x, mask):
        out = super().forward(x, mask)
        return torch.where(mask.any(1), out - out.mean(0, keepdim=True), out)


class UnusedParameter(MaskedMean):
    def __init__(self, channels: int = 0) -> None:
        super().__init__(channels)
        self.unused = nn.Linear(2, 2)


class WrongShape(MaskedMean):
    def forward(self, x, mask):
        return super().forward(x, mask)[:, :1]


class NotAnAggregator(nn.Module):
    def __init__(self, channels: int = 0) -> None:
        super().__init__()


@pytest.mark.parametrize(
    ("aggregator", "message"),
    [
        (FrameWeighted, "must not depend on the order of the frames"),
        (ZerosForAbsent, "a frame that sees nothing must change nothing"),
        (Leaky, "masked-out cells must not change the output"),
        (NonzeroOutside, "a cell that no frame sees must get exactly 0"),
        (BatchMixing, "clips of a batch must be independent"),
        (UnusedParameter, r"every trainable parameter .*no gradient for \['unused.weight', 'unused.bias'\]"),
        (WrongShape, r"must have shape \(2, 4, 6, 7\)"),
        (NotAnAggregator, "built a NotAnAggregator, which is not a TemporalAggregator"),
    ],
)
def test_check_aggregator_catches(aggregator, message):
    with pytest.raises(AssertionError, match=message):
        # from t = 2 on: with one frame, Leaky's mean is over exactly the frames that see a cell
        check_aggregator(aggregator, channels=4, frames=(2, 3))


def test_check_aggregator_takes_a_built_module_and_leaves_it_alone():
    agg = UnusedParameter(4)
    with pytest.raises(AssertionError, match=r"^UnusedParameter: every trainable parameter"):
        check_aggregator(agg, channels=4)
    assert agg.training and agg.unused.weight.grad is None and agg.unused.weight.dtype == torch.float32


# --------------------------------------------------------------------------------------------- backbones
class _Backbone(ResNetBackbone):
    def __init__(self) -> None:
        super().__init__("resnet18", 2, out_channels=8)


class StrideFour(_Backbone):
    def forward(self, images):
        out = super().forward(images)
        return BackboneOutput(out.skip[:, :8], out.skip)


class InPlace(_Backbone):
    def forward(self, images):
        return super().forward(images.mul_(0.5))


class MixesImages(_Backbone):
    def forward(self, images):
        out = super().forward(images)
        return BackboneOutput(out.features - out.features.mean(0), out.skip)


class NoChannels(_Backbone):
    def __init__(self) -> None:
        super().__init__()
        del self.out_channels


class NeedsTwoImages(_Backbone):
    def __init__(self) -> None:
        super().__init__()
        self.norm = nn.BatchNorm1d(8)

    def forward(self, images):
        out = super().forward(images)
        scale = self.norm(out.features.mean((2, 3)))[:, :, None, None]
        return BackboneOutput(out.features * scale, out.skip)


class ReturnsDict(_Backbone):
    def forward(self, images):
        return super().forward(images)._asdict()


@pytest.mark.parametrize(
    ("backbone", "message"),
    [
        (StrideFour, r"features of a 64x96 image must have shape \(2, 8, 8, 12\)"),
        (InPlace, "must not modify the images in place"),
        (MixesImages, "images of a batch must be independent"),
        (NoChannels, "out_channels must be set in __init__"),
        (NeedsTwoImages, "must train on a single image"),
        (ReturnsDict, "must return BackboneOutput"),
    ],
)
def test_check_backbone_catches(backbone, message):
    with pytest.raises(AssertionError, match=message):
        check_backbone(backbone, image_sizes=((64, 96),))


def test_check_backbone_refuses_sizes_the_network_never_uses():
    with pytest.raises(ValueError, match="multiples of 8"):
        check_backbone(_Backbone, image_sizes=((60, 90),))


# ------------------------------------------------------------------------------ image branch, BEV decoder
class ObjectsWithoutClasses(StaticObjectImageBranch):
    def decode_objects(self, features, skip):
        return super().decode_objects(features, skip) if self.num_objects else skip[:, :1]


class OneStaticTooMany(StaticObjectImageBranch):
    def __init__(self, in_channels, skip_channels, num_static, num_objects):
        super().__init__(in_channels, skip_channels, num_static + 1, num_objects, channels=8)


class ExtendedGridOutput(ResidualBEVDecoder):
    def forward(self, x, skip):
        return super().forward(x, skip)[..., 1:, :]


def test_check_image_branch_catches():
    with pytest.raises(AssertionError, match=r"num_objects=0\): decode_objects must return None"):
        check_image_branch(functools.partial(ObjectsWithoutClasses, channels=8))
    with pytest.raises(
        AssertionError, match="num_static and num_objects must be the values it was built with"
    ):
        check_image_branch(OneStaticTooMany)


def test_check_bev_decoder_catches():
    with pytest.raises(
        AssertionError, match=r"ExtendedGridOutput: the output must have shape \(2, 3, 32, 32\)"
    ):
        check_bev_decoder(functools.partial(ExtendedGridOutput, channels=8, blocks=1, up_channels=8))


# -------------------------------------------------------------------------------------------------- data
GRID = BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5)
NAMES = (*STATIC_CLASSES, OCCLUSION)


def _batch() -> dict:
    return random_clip(2, 3, (40, 64), GRID, NAMES, seed=1)


def _set(key, value):
    def edit(batch):
        batch[key] = value(batch) if callable(value) else value

    return edit


def _not_rigid(batch):
    batch["world_from_cam"][0, 1, 0, 0] *= 1.1


def _wrong_occlusion(batch):
    batch["labels"][:, -1] = batch["fov"]


def _outside_fov(batch):
    batch["visible"] = ~batch["fov"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda b: b.pop("valid"), "keys of the batch contract are missing .*valid"),
        (_set("labels", lambda b: b["labels"].to(torch.uint8)), "'labels' must be a torch.bool tensor"),
        (_set("images", lambda b: b["images"] * 255), r"'images' must be RGB in \[0, 1\]"),
        (_set("ref_index", torch.tensor([0, 3])), "'ref_index' must index one of the 3 frames"),
        (_set("fov", lambda b: b["fov"][:, 1:]), r"'fov' must have shape \(2, 32, 32\)"),
        (_set("image_labels", lambda b: b["image_labels"][..., :5, :]), "image-level maps must be at ceil"),
        (_not_rigid, "'world_from_cam' must be rigid"),
        (_outside_fov, "'visible' must lie inside 'fov'"),
        (_wrong_occlusion, "the occlusion channel must be 'fov' and not 'visible'"),
        (_set("token", "one-token"), "'token' must be a list of 2 strings"),
        (_set("skipped", torch.tensor([0, 1]).int()), r"'skipped' must be an int64 tensor of shape"),
        (_set("skipped", torch.tensor([1])), r"'skipped' must be an int64 tensor of shape \(2,\)"),
        (_set("skipped", torch.tensor([0, -1])), r"'skipped' must count bad samples \(>= 0\)"),
    ],
)
def test_check_batch_catches(edit, message):
    check_batch(_batch(), NAMES, GRID, image_label_stride=4)
    batch = _batch()
    edit(batch)
    with pytest.raises(AssertionError, match=message):
        check_batch(batch, NAMES, GRID)


def test_check_batch_knows_every_key_of_the_contract():
    assert set(BATCH_DTYPES) == set(TENSOR_KEYS)


def test_skipped_is_an_optional_key_of_the_contract():
    from bevlab.data.batch import OPTIONAL_KEYS, Clip

    assert OPTIONAL_KEYS == ("skipped",) and "skipped" in Clip.__annotations__
    batch = _batch()
    check_batch(batch, NAMES, GRID)  # without it (on_bad_sample="fail")
    batch["skipped"] = torch.tensor([0, 3])
    check_batch(batch, NAMES, GRID)  # with it (on_bad_sample="skip")


class NoGrid(WarpedWorldDataModule):
    def __init__(self) -> None:
        super().__init__(train_clips=2, val_clips=2)
        del self.grid


class WrongLayout(WarpedWorldDataModule):
    """Says it predicts occlusion, yields batches without the channel."""

    def __init__(self) -> None:
        super().__init__(train_clips=2, val_clips=2, image_size=(32, 48), grid=GRID)

    @property
    def class_names(self):
        return (*super().class_names, OCCLUSION)


def test_check_datamodule_catches():
    with pytest.raises(AssertionError, match="NoGrid: 'grid' must be set in __init__"):
        check_datamodule(NoGrid())
    with pytest.raises(
        AssertionError, match=r"WrongLayout train batch: 'labels' must have shape \(2, 5, 32, 32\)"
    ):
        check_datamodule(WrongLayout())
    with pytest.raises(ValueError, match="unknown loaders"):
        check_datamodule(WarpedWorldDataModule(), loaders=("training",))

"""bevlab.testing.data: contract-exact batches and a warped world whose pictures agree with its labels."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bevlab.data.batch import OPTIONAL_KEYS, Clip
from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.geometry import BEVGrid
from bevlab.testing import (
    WarpedWorldDataModule,
    check_batch,
    check_datamodule,
    random_clip,
    warped_world_clip,
)
from bevlab.testing.data import _COLOURS


def check_contract(batch: dict, b: int, t: int, class_names, image_hw, grid: BEVGrid) -> None:
    """The contract checker, the exact key set and the sizes asked for."""
    check_batch(batch, class_names, grid, image_label_stride=4)
    assert set(batch) == set(Clip.__annotations__) - set(OPTIONAL_KEYS)
    assert tuple(batch["images"].shape) == (b, t, 3, *image_hw)


def test_random_clip_follows_the_batch_contract():
    names = (*STATIC_CLASSES, OCCLUSION)
    grid = BEVGrid(-10.0, 10.0, 1.0, 21.0, 0.5)
    batch = random_clip(3, 4, (37, 61), grid, names, seed=1)
    check_contract(batch, 3, 4, names, (37, 61), grid)
    occ = batch["labels"][:, -1]
    assert torch.equal(occ, batch["fov"] & ~batch["visible"])  # the occlusion channel is fov & occluded
    assert (
        0.2 < batch["fov"].float().mean() < 0.9 and batch["image_mask"].any() and batch["image_labels"].any()
    )
    assert torch.equal(random_clip(3, 4, (37, 61), grid, names, seed=1)["labels"], batch["labels"])
    fixed = random_clip(2, 3, ref_index=2, grid=grid)
    assert fixed["ref_index"].tolist() == [2, 2]


def test_warped_world_pictures_agree_with_the_labels():
    """Images and labels take different paths (world -> image, world -> BEV -> image): they must agree."""
    static = ("drivable_area", "ped_crossing", "walkway", "carpark")
    clip = warped_world_clip(
        3,
        frames=3,
        ref_index=1,
        image_hw=(96, 160),
        static_classes=static,
        object_classes=("car",),
        image_label_stride=1,
    )
    img = clip["images"]  # t 3 h w
    for frame in range(3):
        labels, mask = clip["image_labels"][frame], clip["image_mask"][frame, 0]
        for cls, colour in (("drivable_area", "drivable_area"), ("walkway", "walkway")):
            i = static.index(cls)
            only = mask & labels[i] & (labels.sum(0) == 1)
            # keep pixels whose neighbours carry the same label (edges blend in bilinear sampling)
            core = only.clone()
            core[1:-1, 1:-1] &= only[:-2, 1:-1] & only[2:, 1:-1] & only[1:-1, :-2] & only[1:-1, 2:]
            assert core.sum() > 20, (frame, cls)
            pixels = img[frame][:, core].median(1).values  # the divider line is drivable area too
            assert torch.allclose(pixels, torch.tensor(_COLOURS[colour]), atol=0.04), (frame, cls, pixels)


def test_warped_world_data_module():
    grid = BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5)
    dm = WarpedWorldDataModule(
        train_clips=3,
        val_clips=2,
        frames=2,
        ref_index=0,
        image_size=(40, 64),
        grid=grid,
        object_classes=("car", "pedestrian"),
        predict_occlusion=True,
        batch_size=2,
    )
    assert dm.class_names == (
        "drivable_area",
        "ped_crossing",
        "walkway",
        "carpark",
        "car",
        "pedestrian",
        OCCLUSION,
    )
    batch = next(iter(dm.val_dataloader()))
    check_contract(batch, 2, 2, dm.class_names, (40, 64), grid)
    check_datamodule(dm, loaders=("train", "val", "test", "predict"))
    freq = dm.class_frequencies()
    assert list(freq) == list(dm.class_names) and 0.2 < freq["drivable_area"] < 0.9 and freq[OCCLUSION] == 0
    again = next(
        iter(
            WarpedWorldDataModule(
                train_clips=3,
                val_clips=2,
                frames=2,
                ref_index=0,
                image_size=(40, 64),
                grid=grid,
                object_classes=("car", "pedestrian"),
                predict_occlusion=True,
            ).val_dataloader()
        )
    )
    assert torch.equal(batch["images"], again["images"])
    with pytest.raises(ValueError, match="ref_index 3 is not among 2 frames"):
        WarpedWorldDataModule(frames=2, ref_index=3)
    with pytest.raises(ValueError, match="unknown static classes"):
        warped_world_clip(0, static_classes=("lava",))
    assert np.isfinite(batch["world_from_cam"].numpy()).all()

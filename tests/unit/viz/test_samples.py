"""Camera projections, sample pictures, prediction files and videos."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest
import torch

from bevlab.data.protocol import OCCLUSION
from bevlab.geometry import BEVGrid, invert_rigid
from bevlab.testing import forward_camera, front_intrinsics, random_clip
from bevlab.viz import (
    PredictionFiles,
    batch_samples,
    camera_overlay,
    class_colour,
    own_img_from_bev,
    project_to_image,
    sample_picture,
    write_video,
)

GRID = BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5)
HW = (60, 96)


def _camera():
    pose = forward_camera(torch.tensor([3.0, -2.0]), torch.tensor(0.4))
    return front_intrinsics(HW), pose


def _pixel_of(k: torch.Tensor, world_from_cam: torch.Tensor, x: float, z: float) -> tuple[int, int]:
    """By hand: the BEV point (x, z) of the camera's own grid is the ground point below the camera's x-z
    plane; project it with K [R | t]."""
    r, t = world_from_cam[:3, :3], world_from_cam[:3, 3]
    ground = t + x * r[:, 0] + z * r[:, 2]
    ground[2] = 0.0
    cam = invert_rigid(world_from_cam) @ torch.cat([ground, torch.ones(1, dtype=torch.float64)])
    uvw = k @ cam[:3]
    return int(round(float(uvw[1] / uvw[2]))), int(round(float(uvw[0] / uvw[2])))


def test_projected_cells_land_where_the_camera_sees_their_ground():
    k, pose = _camera()
    mask = torch.zeros(1, *GRID.shape, dtype=torch.bool)
    rows = (GRID.z_coords() >= 8) & (GRID.z_coords() < 11)
    cols = (GRID.x_coords() >= -2) & (GRID.x_coords() < 2)
    mask[0, rows[:, None] & cols[None, :]] = True
    in_image = project_to_image(mask, own_img_from_bev(k, pose), GRID, HW)[0]
    v, u = _pixel_of(k, pose, 0.0, 9.5)
    assert in_image[v, u]
    v_far, u_far = _pixel_of(k, pose, 0.0, 15.0)
    assert not in_image[v_far, u_far]
    assert not in_image[: HW[0] // 3].any()  # the sky above the horizon holds no ground
    image = torch.full((3, *HW), 0.5)
    names = ["drivable_area", OCCLUSION]
    both = torch.cat([mask, mask])
    rgb = camera_overlay(image, both, names, own_img_from_bev(k, pose), GRID, alpha=0.5)
    expected = np.round(0.5 * 128 + 0.5 * np.asarray(class_colour("drivable_area")))
    assert np.array_equal(rgb[v, u], expected.astype(np.uint8))  # occlusion is not painted over it
    assert np.array_equal(rgb[0, 0], [128, 128, 128])


def test_batch_samples_take_the_reference_frame():
    names = ("drivable_area", "walkway", OCCLUSION)
    batch = random_clip(2, 3, HW, GRID, names, ref_index=[2, 0], seed=1)
    logits = torch.randn(2, 3, *GRID.shape)
    samples = list(batch_samples(batch, logits))
    assert torch.equal(samples[0].image, batch["images"][0, 2]) and torch.equal(
        samples[1].image, batch["images"][1, 0]
    )
    assert torch.equal(samples[1].world_from_cam, batch["world_from_cam"][1, 0])
    assert torch.equal(samples[0].region, batch["fov"][0] & batch["valid"][0])
    assert samples[1].token == batch["token"][1]
    picture = sample_picture(samples[0], names, GRID)
    assert picture.dtype == np.uint8 and picture.ndim == 3 and picture.shape[2] == 3


def test_prediction_files_pictures_probabilities_index_and_video(tmp_path):
    names = ("drivable_area", "walkway", OCCLUSION)
    batch = random_clip(3, 2, HW, GRID, names, ref_index=1, seed=2)
    batch["scene"] = ["scene a", "scene a", "scene-b"]
    logits = torch.randn(3, 3, *GRID.shape)
    files = PredictionFiles(tmp_path, names, GRID, probabilities=True, video="gif")
    for sample in batch_samples(batch, logits):
        files.write(sample)
    videos = files.finish()
    assert sorted(p.name for p in videos) == ["scene-b.gif", "scene_a.gif"]
    assert sorted(p.name for p in (tmp_path / "scene_a").glob("*.png")) == [
        f"0000_{batch['token'][0]}.png",
        f"0001_{batch['token'][1]}.png",
    ]
    saved = np.load(tmp_path / "scene-b" / f"0000_{batch['token'][2]}.npz")
    assert list(saved["class_names"]) == list(names)
    assert np.abs(saved["probabilities"] / 255.0 - logits[2].sigmoid().numpy()).max() <= 0.5 / 255 + 1e-6
    rows = list(csv.DictReader(open(tmp_path / "index.csv")))
    assert [r["scene"] for r in rows] == ["scene a", "scene a", "scene-b"]
    from PIL import Image

    assert Image.open(tmp_path / "scene_a.gif").n_frames == 2
    with pytest.raises(ValueError, match="video"):
        PredictionFiles(tmp_path, names, GRID, video="avi")


def test_videos_round_trip_and_refuse_bad_frames(tmp_path):
    frames = [np.full((24, 32, 3), 40 * i, np.uint8) for i in range(4)]
    mp4 = write_video(frames, tmp_path / "v.mp4", fps=2)
    capture = cv2.VideoCapture(str(mp4))
    count = 0
    while capture.read()[0]:
        count += 1
    assert count == 4
    assert not list(tmp_path.glob(".*partial*"))
    with pytest.raises(ValueError, match="differ in size"):
        write_video([frames[0], np.zeros((10, 10, 3), np.uint8)], tmp_path / "bad.gif")
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        write_video(frames, tmp_path / "v.avi")
    assert not (tmp_path / "bad.gif").exists()

"""The Argoverse 2 scale root (the sensor dataset's shape), reduced to 5 train and 2 val logs of a tiny, short
base world: av2's own loaders read it (10 Hz sweeps, 20 Hz images on every ring camera, a pose at every sensor
timestamp), its label folders are complete, and ``Argoverse2DataModule`` sets up and batches on it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bevlab.data.synth.av2_scale import RING_CAMERAS, SPLIT_LOGS, scale_logs, write_av2_scale
from bevlab.data.synth.presets import SynthParams

TINY_BASE = SynthParams(
    scenes=4,
    samples_per_scene=4,
    image_size=(24, 44),
    av2_image_size=(32, 24),
    blocks=(2, 2),
    block_size=(70.0, 90.0),
    lidar_azimuths=16,
    material_resolution=0.5,
)
"""4 logs of 16 sweeps with tiny images (the real preset's base: 156 sweeps, 512 x 388)."""
SWEEPS = 16
LOGS = {"train": 5, "val": 2}


@pytest.fixture(scope="module")
def scale_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("av2scale") / "root"
    counts = write_av2_scale(root, logs=LOGS["train"], val_logs=LOGS["val"], base_params=TINY_BASE)
    return root, counts


def test_the_full_size_is_the_real_split():
    assert SPLIT_LOGS == {"train": 700, "val": 150}
    ids = scale_logs(SPLIT_LOGS)
    assert len(set(ids["train"]) | set(ids["val"])) == 850


def test_counts_and_files(scale_root):
    root, counts = scale_root
    assert counts["logs"] == LOGS
    assert counts["per_log"]["sweeps"] == SWEEPS and counts["per_log"]["images"] == 2 * SWEEPS * 7
    assert counts["labelled_frames"] == {s: n * len(range(0, SWEEPS, 5)) for s, n in LOGS.items()}
    log_dir = next((root / "train").iterdir())
    sweep = next((log_dir / "sensors" / "lidar").iterdir())
    assert sweep.stat().st_nlink >= 2  # a hard link to the base's
    assert write_av2_scale(root, logs=LOGS["train"], val_logs=LOGS["val"], base_params=TINY_BASE) == counts


def test_av2_reads_it(scale_root):
    from av2.datasets.sensor.av2_sensor_dataloader import AV2SensorDataLoader
    from av2.map.map_api import ArgoverseStaticMap
    from av2.structures.sweep import Sweep
    from av2.utils.io import read_city_SE3_ego, read_feather

    root, _ = scale_root
    loader = AV2SensorDataLoader(root / "train", root / "train")
    ids = scale_logs(LOGS)
    assert sorted(loader.get_log_ids()) == sorted(ids["train"])
    lid = ids["train"][1]
    lidar = loader.get_ordered_log_lidar_timestamps(lid)
    assert len(lidar) == SWEEPS and set(np.diff(lidar)) == {100_000_000}  # 10 Hz
    for cam in RING_CAMERAS:
        images = loader.get_ordered_log_cam_fpaths(lid, cam)
        stamps = np.array([int(p.stem) for p in images])
        assert len(images) == 2 * SWEEPS and set(np.diff(stamps)) == {50_000_000}  # 20 Hz
    # ring_front_center fires with the LiDAR: every sweep has its image; every sensor timestamp has a pose
    pairs = [loader.get_closest_img_fpath(lid, "ring_front_center", ts) for ts in lidar]
    assert [int(p.stem) for p in pairs] == list(lidar)
    poses = read_city_SE3_ego(root / "train" / lid)
    assert len(poses) == 2 * SWEEPS * 7 and all(int(ts) in poses for ts in lidar)
    cam = loader.get_log_pinhole_camera(lid, "ring_front_left")
    assert cam.height_px == TINY_BASE.av2_image_size[0]
    ann = read_feather(root / "train" / lid / "annotations.feather")
    assert set(ann["timestamp_ns"]) <= set(lidar)
    sweep = root / "train" / lid / "sensors" / "lidar" / f"{lidar[0]}.feather"
    assert Sweep.from_feather(sweep).xyz.shape[1] == 3
    assert ArgoverseStaticMap.from_map_dir(root / "train" / lid / "map", build_raster=False).log_id == lid


def test_the_data_module_sets_up_and_batches_on_it(scale_root, tmp_path, monkeypatch):
    from bevlab.data import Argoverse2DataModule
    from bevlab.data.argoverse2 import default_labels

    root, counts = scale_root
    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    manifest = json.loads((default_labels(root) / "train" / "manifest.json").read_text())
    assert manifest["complete"] and len(manifest["scenes"]) == LOGS["train"]
    dm = Argoverse2DataModule(root=str(root), image_size=(32, 24), batch_size=2, train_num_frames=2,
                              train_gap=(1, 1))  # fmt: skip
    dm.setup("fit")
    assert len(dm.dataset("train").scenes) == LOGS["train"] and len(dm.dataset("val").scenes) == LOGS["val"]
    batch = next(iter(dm.train_dataloader()))
    assert batch["images"].shape[-2:] == (32, 24)

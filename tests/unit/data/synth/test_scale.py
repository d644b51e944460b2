"""The scale dataroot (nuScenes v1.0-trainval's shape), reduced to 4 scenes with a tiny base world: its
tables have the real tables' per-scene shape, nuscenes-devkit loads it, ``bevlab prepare`` labels it and
``NuScenesDataModule`` sets up and batches on it (default split: PON's, as on the real dataset)."""

from __future__ import annotations

import json
import os
from collections import Counter

import pytest

from bevlab.data.synth.presets import SynthParams
from bevlab.data.synth.scale import (
    CAMERAS,
    RADARS,
    TRAINVAL_COUNTS,
    ScaleShape,
    keyframe_tokens,
    scene_names,
    spread,
    write_scale,
)

SCENES = 4
TINY_BASE = SynthParams(
    scenes=4,
    samples_per_scene=41,
    image_size=(24, 44),
    av2_image_size=(16, 16),
    blocks=(2, 2),
    block_size=(70.0, 90.0),
    lidar_azimuths=16,
    material_resolution=0.5,
)
"""The base world at its cheapest (about 17 s of CPU; the real preset's base renders 450 x 800 images)."""
VERSION = "v1.0-trainval"


@pytest.fixture(scope="module")
def scale_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("scale") / "root"
    counts = write_scale(root, scenes=SCENES, base_params=TINY_BASE)
    return root, counts


@pytest.fixture(scope="module")
def nusc(scale_root):
    from nuscenes.nuscenes import NuScenes

    return NuScenes(VERSION, str(scale_root[0]), verbose=False)


def test_spread_sums_and_differs_by_at_most_one():
    parts = spread(34149, 850)
    assert sum(parts) == 34149 and set(parts) == {40, 41}


def test_full_shape_matches_the_real_counts_exactly():
    assert ScaleShape(850).expected() == TRAINVAL_COUNTS
    assert len(scene_names(850)) == 850 == len(set(scene_names(850)))


def test_counts_are_the_scaled_real_ones(scale_root):
    _, counts = scale_root
    expected = ScaleShape(SCENES).expected()
    for table, n in counts.items():
        tolerance = 0.03 * expected[table] if table == "instance" else 0  # instances: tracks are whole
        assert abs(n - expected[table]) <= tolerance, table
    assert counts["sample"] == round(34149 * SCENES / 850)
    assert counts["sample_data"] / counts["sample"] == pytest.approx(2631083 / 34149, rel=0.01)


def test_devkit_loads_it_with_twelve_sensors_and_sweeps(nusc, scale_root):
    root, counts = scale_root
    assert {t: len(getattr(nusc, t)) for t in nusc.table_names} == counts
    assert sorted(s["name"] for s in nusc.scene) == scene_names(SCENES)
    assert {s["nbr_samples"] for s in nusc.scene} <= {40, 41}
    sample = nusc.sample[3]
    assert set(sample["data"]) == {*CAMERAS, "LIDAR_TOP", *RADARS}
    per_channel = Counter(sd["channel"] for sd in nusc.sample_data if sd["sample_token"] == sample["token"])
    assert per_channel["CAM_BACK"] == 6 and per_channel["LIDAR_TOP"] == 10  # 12 Hz and 20 Hz sweeps
    cam = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
    assert cam["is_key_frame"] and (root / cam["filename"]).stat().st_nlink >= 2  # a hard link
    # the CAM_FRONT chain of a scene: every record once, in time order, keyframes every 6th
    chain, token = [], nusc.get("sample_data", nusc.sample[0]["data"]["CAM_FRONT"])["token"]
    while token:
        chain.append(nusc.get("sample_data", token))
        token = chain[-1]["next"]
    assert [r["timestamp"] for r in chain] == sorted(r["timestamp"] for r in chain)
    assert [r["is_key_frame"] for r in chain[:7]] == [True, False, False, False, False, False, True]
    assert [r["token"] for r in chain if r["is_key_frame"]] == keyframe_tokens(SCENES)[0]
    for ann in nusc.sample_annotation[:50]:  # the instance chains hold together
        if ann["next"]:
            assert nusc.get("sample_annotation", ann["next"])["instance_token"] == ann["instance_token"]


def test_prepare_and_the_data_module_work_on_it(scale_root, tmp_path, monkeypatch):
    from bevlab.data import NuScenesDataModule
    from bevlab.data.labels.nuscenes import prepare_nuscenes

    root, counts = scale_root
    labels = tmp_path / "labels"
    report = prepare_nuscenes(root, VERSION, labels, cameras=["CAM_FRONT"], progress=False)
    assert report.scenes == SCENES and len(report.tokens) == counts["sample"]
    assert json.loads((labels / "manifest.json").read_text())["complete"]
    dm = NuScenesDataModule(dataroot=str(root), version=VERSION, labels=str(labels), image_size=(32, 56))
    dm.setup("fit")
    assert dm.resolved_split() == "pon"  # as on the real v1.0-trainval
    assert len(dm.stage_scenes("train")) == 3 and len(dm.stage_scenes("val")) == 1
    batch = next(iter(dm.train_dataloader()))
    assert batch["images"].shape[-2:] == (32, 56)

    # a second setup reads the index cache: no table is loaded, the same index comes back
    import bevlab.data.nuscenes_records as nuscenes_labels

    def no_tables(*args):
        raise AssertionError("the tables were loaded again")

    with monkeypatch.context() as patch:
        patch.setattr(nuscenes_labels, "load_tables", no_tables)
        again = NuScenesDataModule(
            dataroot=str(root), version=VERSION, labels=str(labels), image_size=(32, 56)
        )
        again.setup("fit")
    first, second = dm.dataset("train").scenes, again.dataset("train").scenes
    assert list(first) == list(second)
    assert all(a.token == b.token and (a.world_from_cam == b.world_from_cam).all()
               for n in first for a, b in zip(first[n], second[n], strict=True))  # fmt: skip
    # a changed table file rebuilds it
    sample_json = root / VERSION / "sample.json"
    stat = sample_json.stat()
    os.utime(sample_json, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    with monkeypatch.context() as patch:
        patch.setattr(nuscenes_labels, "load_tables", no_tables)
        changed = NuScenesDataModule(dataroot=str(root), version=VERSION, labels=str(labels))
        with pytest.raises(AssertionError, match="loaded again"):
            changed.setup("fit")



@pytest.mark.parametrize("short", [0, 5])
def test_the_fewest_tracks_hold_a_scenes_boxes(short):
    """A base scene with few long and many short tracks, too few boxes (copies needed): the longest tracks and
    copies come first, so a scene has its share of the real instance count (the old order, every base track
    before any copy, took 107 tracks for 75 instances; at full size 3.1 % more instances than the real)."""
    from types import SimpleNamespace

    from bevlab.data.synth.scale import _SceneWriter

    shape = ScaleShape(850)
    writer = _SceneWriter(None, [], shape, 0)
    k_count = writer.keyframes[0]
    tracks = [[(k, {"translation": [float(t), 0.0, 0.0]}) for k in range(k_count)] for t in range(12)]
    tracks += [[(k, {"translation": [float(t), 9.0, 0.0]}) for k in range(short)] for t in range(60)]
    base = SimpleNamespace(tracks=tracks, categories=["car"] * len(tracks))
    rows: dict[str, list] = {"instance": []}
    writer._annotations(0, base, [f"s{k}" for k in range(k_count)], rows)
    assert len(rows["sample_annotation"]) == writer.annotations[0]
    assert len(rows["instance"]) == writer.instances[0]

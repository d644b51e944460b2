"""NuScenesDataModule on a tiny nuScenes-format dataset: the batch contract, clips, image labels by hand,
augmentation, determinism, PON-generated folders and errors that name the option."""

import shutil

import numpy as np
import pytest
import shapely
import torch

from bevlab.data import NuScenesDataModule
from bevlab.data.batch import TENSOR_KEYS
from bevlab.data.labels.nuscenes import prepare_nuscenes, read_camera_labels
from bevlab.data.protocol import BIT_FOV, BIT_OCCLUDED, BIT_UNMAPPED, STATIC_CLASSES, decode_bits
from bevlab.geometry import scale_intrinsics
from bevlab.testing import check_datamodule
from tests.nuscenes_builder import Box, Frame, Scene, intrinsics, tok, write_dataset

HW = (90, 160)
ROAD = shapely.box(-10, -4, 400, 4)  # world x along the road, 8 m wide
SCENES = ["scene-0001", "scene-0002", "scene-0003"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "data"
    scenes = [
        Scene(
            name,
            [
                Frame(
                    (i * 5.0, 0.0),
                    0.0,
                    [
                        Box((20 + i, 2, 0.8), (1.8, 4.5, 1.6), 0.1),
                        Box((30, -2, 0.8), (1.8, 4.5, 1.6), 0, "vehicle.emergency.police"),
                    ],
                )
                for i in range(6)
            ],
        )
        for name in SCENES
    ]
    write_dataset(root, scenes, {"singapore-onenorth": {"drivable_area": [ROAD]}}, image_hw=HW)
    prepare_nuscenes(root, "v1.0-mini", root.parent / "data-labels" / "v1.0-mini", progress=False)
    return root


def module(root, **kwargs):
    args = dict(
        dataroot=str(root),
        version="v1.0-mini",
        train_scenes=SCENES[:2],
        val_scenes=SCENES[2:],
        image_size=(61, 97),
        batch_size=2,
    )
    args.update(kwargs)
    return NuScenesDataModule(**args)


def test_batch_contract(dataset):
    dm = module(dataset)
    batch = next(iter(dm.val_dataloader()))
    k = len(dm.class_names)
    assert dm.class_names == (*STATIC_CLASSES, "occlusion")
    expected = {
        "images": (torch.float32, (2, 5, 3, 61, 97)),
        "intrinsics": (torch.float64, (2, 5, 3, 3)),
        "world_from_cam": (torch.float64, (2, 5, 4, 4)),
        "ref_index": (torch.int64, (2,)),
        "labels": (torch.bool, (2, k, 196, 200)),
        "fov": (torch.bool, (2, 196, 200)),
        "visible": (torch.bool, (2, 196, 200)),
        "valid": (torch.bool, (2, 196, 200)),
        "image_labels": (torch.bool, (2, 5, k, 16, 25)),
        "image_mask": (torch.bool, (2, 5, 1, 16, 25)),
    }
    assert set(TENSOR_KEYS) == set(expected)
    for key, (dtype, shape) in expected.items():
        assert batch[key].dtype == dtype and tuple(batch[key].shape) == shape, key
    assert batch["images"].min() >= 0 and batch["images"].max() <= 1
    assert batch["scene"] == [SCENES[2]] * 2 and (batch["ref_index"] == 1).all()
    # K of the resized image
    k_expected = scale_intrinsics(torch.from_numpy(intrinsics(HW)), HW, (61, 97))
    torch.testing.assert_close(batch["intrinsics"][0, 0], k_expected)


def test_the_datamodule_contract(dataset):
    check_datamodule(module(dataset, image_label_stride=3), loaders=("train", "val", "test"))
    check_datamodule(module(dataset, classes="static_object"), loaders=("val",))


def test_reference_labels_and_masks_are_the_files(dataset):
    dm = module(dataset)
    batch = next(iter(dm.val_dataloader()))
    token = batch["token"][1]
    assert token == tok("sd", SCENES[2], 1, "CAM_FRONT")
    _, bevlab = read_camera_labels(dataset.parent / "data-labels" / "v1.0-mini", token)
    bits = decode_bits(bevlab, 9)
    np.testing.assert_array_equal(batch["labels"][1, :6].numpy(), bits[:6])
    np.testing.assert_array_equal(batch["labels"][1, 6].numpy(), bits[BIT_FOV] & bits[BIT_OCCLUDED])
    np.testing.assert_array_equal(batch["fov"][1].numpy(), bits[BIT_FOV])
    np.testing.assert_array_equal(batch["visible"][1].numpy(), bits[BIT_FOV] & ~bits[BIT_OCCLUDED])
    np.testing.assert_array_equal(batch["valid"][1].numpy(), ~bits[BIT_UNMAPPED])
    assert not batch["valid"][1].all()  # the police car


def test_eval_clip_frames_and_poses(dataset):
    dm = module(dataset)
    ds = dm.dataset("val")
    item = ds[2]  # reference = keyframe 2: frames 2-3, 2, 2+3, 2+6 -> clamped [0, 2, 5, 5, 5]
    ego_x = item["world_from_cam"][:, 0, 3].numpy()
    np.testing.assert_allclose(ego_x, np.array([0, 2, 5, 5, 5]) * 5.0 + 1.7)
    assert item["token"] == tok("sd", SCENES[2], 2, "CAM_FRONT")


def test_image_labels_by_hand(dataset):
    dm = module(dataset, image_size=(90, 160), image_label_stride=2)
    item = dm.dataset("val")[3]
    k = intrinsics(HW)
    lab, mask = item["image_labels"].numpy(), item["image_mask"].numpy()
    assert lab.shape == (5, 7, 45, 80)
    # pixel centre of label pixel (i, j) in the image; its ray meets the ground of a level camera 1.5 m up at
    # z = fy 1.5 / (v - cy), x = (u - cx) z / fx
    v = (np.arange(45) + 0.5) * 2 - 0.5
    u = (np.arange(80) + 0.5) * 2 - 0.5
    vv, uu = np.meshgrid(v, u, indexing="ij")
    with np.errstate(divide="ignore"):
        z = np.where(vv > k[1, 2], k[1, 1] * 1.5 / (vv - k[1, 2]), np.inf)
    x = (uu - k[0, 2]) * z / k[0, 0]
    inside = (np.abs(x) < 3.7) & (z > 2) & (z < 48)
    outside = (np.abs(x) > 4.3) & (z > 2) & (z < 48)
    assert inside.sum() > 100 and outside.sum() > 100
    for t in range(5):
        assert lab[t, 0][inside].all() and not lab[t, 0][outside].any()
        assert not mask[t, 0][vv < k[1, 2] - 1].any()  # sky: no ground
        assert mask[t, 0][inside].mean() > 0.9  # all but the pixels of the police car (unmapped)


def test_training_augmentation_is_identical_across_frames(dataset, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    shutil.copytree(dataset.parent / "data-labels", tmp_path / "data-labels")
    images = sorted((root / "samples" / "CAM_FRONT").glob("*.jpg"))
    for p in images[1:]:
        shutil.copy(images[0], p)
    torch.manual_seed(0)
    item = module(root, augment=True, train_gap=(1, 2)).dataset("train")[4]
    plain = module(root, augment=False).dataset("train")[4]
    frames = item["images"]
    assert all(torch.equal(frames[0], f) for f in frames[1:])
    assert not torch.allclose(frames[0], plain["images"][0], atol=1e-3)


def test_evaluation_is_deterministic_with_workers(dataset):
    a = next(iter(module(dataset).val_dataloader()))
    b = next(iter(module(dataset, num_workers=2, augment=True).val_dataloader()))
    for key in TENSOR_KEYS:
        assert torch.equal(a[key], b[key]), key


def test_static_object_setting_and_class_frequencies(dataset):
    dm = module(dataset, classes="static_object")
    assert len(dm.class_names) == 14 and not dm.predict_occlusion
    freqs = dm.class_frequencies()
    assert set(freqs) == set(dm.class_names)
    assert 0.1 < freqs["drivable_area"] < 0.5 and freqs["car"] > 0 and freqs["bus"] == 0
    dm2 = module(dataset, classes=["lane", "car", "occlusion", "drivable_area"])
    assert dm2.class_names == ("lane", "drivable_area", "car", "occlusion")
    assert dm2.class_frequencies()["occlusion"] >= 0


def test_reads_a_pon_generated_folder(dataset, tmp_path):
    flat = tmp_path / "pon_labels"
    shutil.copytree(dataset.parent / "data-labels" / "v1.0-mini" / "pon", flat)
    dm = module(dataset, labels=str(flat), classes="static_object")
    ref = module(dataset, classes="static_object")
    a, b = dm.dataset("val")[1], ref.dataset("val")[1]
    assert torch.equal(a["labels"], b["labels"])
    assert not (a["visible"] & ~a["fov"]).any() and a["valid"].all()
    with pytest.raises(ValueError, match="not in PON-generated label folders"):
        module(dataset, labels=str(flat), classes="static").setup()
    with pytest.raises(ValueError, match="not in PON-generated"):
        module(dataset, label_format="pon")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"classes": "everything"}, "classes: must be one of"),
        ({"classes": ["car", "tree"]}, "classes"),
        ({"train_ref_index": 4}, "train_ref_index"),
        ({"eval_gap": (3, 2)}, "eval_gap"),
        ({"image_size": (4, 100)}, "image_size"),
        ({"image_label_stride": 0}, "image_label_stride"),
        ({"split": "random"}, "split"),
        ({"train_scenes": []}, "train_scenes"),
    ],
)
def test_bad_options_name_themselves(dataset, kwargs, match):
    with pytest.raises(ValueError, match=match):
        module(dataset, **kwargs)


def test_data_errors_say_what_to_do(dataset, tmp_path):
    with pytest.raises(ValueError, match="bevlab prepare nuscenes --dataroot"):
        module(dataset, labels=str(tmp_path / "nothing")).setup()
    with pytest.raises(ValueError, match="val_scenes: scene-9999"):
        module(dataset, val_scenes=["scene-9999"]).setup()
    with pytest.raises(ValueError, match="split=official"):
        module(dataset, train_scenes=None, split="official").setup()
    with pytest.raises(ValueError, match="camera"):
        module(dataset, camera="CAM_BACK").setup()


@pytest.fixture
def fake_generator(monkeypatch):
    """``bevlab.data.synth.generate`` replaced by a tiny 2-scene world; the list of its calls."""
    import json
    import sys
    import types

    calls = []

    def generate(out, fmt="nuscenes", preset="small", *, seed=0, version="v1.0-synth", **kwargs):
        calls.append((str(out), fmt, preset, seed, version))
        scenes = [Scene(f"scene-500{k}", [Frame((i * 5.0, 0.0)) for i in range(3)]) for k in range(2)]
        write_dataset(
            out, scenes, {"singapore-onenorth": {"drivable_area": [ROAD]}}, version=version, image_hw=HW
        )
        (out / version / "bevlab_split.json").write_text(
            json.dumps({"train": ["scene-5000"], "val": ["scene-5001"]})
        )
        return out

    monkeypatch.setitem(sys.modules, "bevlab.data.synth", types.SimpleNamespace(generate=generate))
    return calls


def test_default_synthetic_dataroot_is_made_by_prepare_data_in_the_data_home(
    tmp_path, monkeypatch, fake_generator
):
    from bevlab.errors import DataError

    home = tmp_path / "home"
    monkeypatch.setenv("BEVLAB_DATA", str(home))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    dm = NuScenesDataModule(image_size=(32, 48))
    assert dm.is_default_synthetic and dm.dataroot == home / "synthetic"
    assert dm.labels_dir == home / "synthetic-labels" / "v1.0-synth"
    # setup and the statistics read what exists: before prepare_data they say what to do, and make nothing
    for first_use in (dm.setup, dm.class_frequencies):
        with pytest.raises(DataError, match="prepare_data") as err:
            first_use()
        assert f"bevlab synth --out {home / 'synthetic'}" in str(err.value)
    assert fake_generator == [] and not (home / "synthetic").exists()
    dm.prepare_data()
    assert fake_generator == [(str(home / "synthetic"), "nuscenes", "small", 0, "v1.0-synth")]
    assert (home / "synthetic-labels/v1.0-synth/manifest.json").is_file()
    batch = next(iter(dm.train_dataloader()))
    assert batch["scene"] == ["scene-5000", "scene-5000"]
    assert not any(elsewhere.iterdir())  # nothing in the working directory
    again = NuScenesDataModule(image_size=(32, 48))  # second use: nothing generated again
    again.prepare_data()
    again.setup()
    assert len(fake_generator) == 1


def test_the_cli_prepares_the_data_before_it_builds_the_model(tmp_path, monkeypatch, fake_generator):
    """The model needs the class frequencies when it is built, before ``trainer.fit`` calls prepare_data:
    the CLI runs prepare_data first (its link of class_frequencies)."""
    import warnings
    from pathlib import Path

    from bevlab.cli.lightning import run_lightning_cli

    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    configs = Path(__file__).resolve().parents[3] / "configs"
    args = ["fit", "--config", str(configs / "base.yaml"), "--config", str(configs / "model/light.yaml"),
            "--data", "NuScenesDataModule", "--data.init_args.image_size", "[32, 48]",
            "--data.init_args.batch_size", "1", "--trainer.fast_dev_run", "true",
            "--trainer.accelerator", "cpu", "--trainer.enable_progress_bar", "false",
            "--trainer.enable_model_summary", "false"]  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cli = run_lightning_cli(args)
    assert len(fake_generator) == 1 and cli.trainer.global_step == 1
    frequencies = cli.model.hparams["class_frequencies"]
    assert set(frequencies) == set(cli.datamodule.class_names) and frequencies["drivable_area"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]  # fast_dev_run: no file here


def test_a_relative_dataroot_only_in_the_working_directory_says_how_to_use_it(dataset, tmp_path, monkeypatch):
    from bevlab.errors import DataError

    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    monkeypatch.chdir(dataset.parent)  # holds data/ and data-labels/
    with pytest.raises(DataError, match=r"does not exist in the data home .*write './data'") as err:
        module("data").setup()
    assert str(tmp_path / "home" / "data") in str(err.value)
    dm = module("./data")  # explicitly the working directory
    assert dm.dataroot == dataset and dm.labels_dir == dataset.parent / "data-labels" / "v1.0-mini"
    dm.setup()

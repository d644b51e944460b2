"""A tiny nuScenes-layout dataset with prepared labels, copied per test so that tests can break it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import shapely

from tests.nuscenes_builder import Frame, Scene, write_dataset

VERSION = "v1.0-mini"
SCENES = ["scene-0001", "scene-0002"]
ROAD = shapely.box(-10, -4, 200, 4)


@pytest.fixture(scope="session")
def pristine(tmp_path_factory) -> Path:
    """``<tmp>/data`` (2 scenes x 3 keyframes, 45 x 80 images) and ``<tmp>/data-labels/v1.0-mini``."""
    from bevlab.data.labels.nuscenes import prepare_nuscenes

    root = tmp_path_factory.mktemp("reliability") / "data"
    scenes = [Scene(name, [Frame((4.0 * i, 0.0)) for i in range(3)]) for name in SCENES]
    write_dataset(root, scenes, {"singapore-onenorth": {"drivable_area": [ROAD]}}, image_hw=(45, 80))
    prepare_nuscenes(root, VERSION, root.parent / "data-labels" / VERSION, progress=False)
    return root


@pytest.fixture
def data(pristine: Path, tmp_path: Path) -> Path:
    """A private copy of the dataset and its labels (``<tmp_path>/data``, ``<tmp_path>/data-labels``)."""
    shutil.copytree(pristine, tmp_path / "data")
    shutil.copytree(pristine.parent / "data-labels", tmp_path / "data-labels")
    return tmp_path / "data"


def data_module(root: Path, **kwargs):
    from bevlab.data import NuScenesDataModule

    args = dict(
        dataroot=str(root),
        version=VERSION,
        train_scenes=SCENES[:1],
        val_scenes=SCENES[1:],
        image_size=(32, 48),
        train_num_frames=2,
        train_ref_index=1,
        train_gap=(1, 1),
        eval_num_frames=2,
        eval_ref_index=1,
        eval_gap=(1, 1),
        batch_size=1,
        augment=False,
    )
    args.update(kwargs)
    return NuScenesDataModule(**args)

"""Shared fixtures of the integration tests: a tiny dataset in nuScenes layout with prepared labels."""

from __future__ import annotations

from pathlib import Path

import pytest

SCENES = ["scene-0001", "scene-0002"]


def _builder_dataset(root: Path) -> tuple[str, dict]:
    """A hand-built two-scene dataset in nuScenes layout (tests/nuscenes_builder.py)."""
    import shapely

    from tests.nuscenes_builder import Box, Frame, Scene, write_dataset

    road = shapely.box(-10, -4, 200, 4)  # along world x, where the ego drives
    layers = {
        "drivable_area": [road], "road_segment": [road], "lane": [shapely.box(-10, -4, 200, 0)],
        "walkway": [shapely.box(-10, 4, 200, 6.5), shapely.box(-10, -6.5, 200, -4)],
        "ped_crossing": [shapely.box(25, -4, 28, 4)], "carpark_area": [shapely.box(10, 7, 30, 20)],
    }
    car = [Box((20, 2, 0.8), (1.8, 4.5, 1.6), 0.0)]
    frames = [Frame((4.0 * i, -2.0), 0.0, car) for i in range(5)]
    maps = {"singapore-onenorth": layers}
    write_dataset(root, [Scene(n, frames) for n in SCENES], maps, image_hw=(90, 160))
    return "v1.0-mini", {"train_scenes": SCENES[:1], "val_scenes": SCENES[1:]}


TINY = dict(preset="tiny", scenes=2, samples_per_scene=4, seed=0)
"""The world of ``tiny_nuscenes`` (and of tests/integration/test_synthetic_labels.py)."""


def make_tiny_nuscenes(base: Path) -> dict:
    """``tiny_nuscenes`` in ``base``: the dataset ``base/nuscenes``, its labels ``base/nuscenes-labels``."""
    from bevlab.data.labels.nuscenes import prepare_nuscenes

    root = base / "nuscenes"
    try:
        from bevlab.data.synth import generate
    except ImportError:
        version, split = _builder_dataset(root)
    else:
        generate(root, "nuscenes", progress=False, **TINY)
        version, split = "v1.0-synth", {"split": "synthetic"}
    prepare_nuscenes(root, version, root.parent / "nuscenes-labels" / version, progress=False)
    init_args = {"dataroot": str(root), "version": version, "image_size": [48, 88], "batch_size": 1,
                 "num_workers": 0, "pin_memory": False, **split}
    return {"data": {"class_path": "bevlab.data.nuscenes.NuScenesDataModule", "init_args": init_args}}


@pytest.fixture(scope="session")
def tiny_nuscenes(tmp_path_factory) -> dict:
    """The synthetic world's ``tiny`` preset (2 scenes x 4 keyframes; a hand-built dataset in nuScenes layout
    where ``bevlab.data.synth`` is not installed) with prepared labels, and the data overlay that uses it."""
    return make_tiny_nuscenes(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory) -> Path:
    """The synthetic world's ``tiny`` preset as it comes (4 scenes x 4 keyframes, seed 0) in nuScenes format,
    without labels: read-only for the tests that share it (test_label_bytes.py, test_selection.py)."""
    synth = pytest.importorskip("bevlab.data.synth")
    return synth.generate(tmp_path_factory.mktemp("tiny-world") / "nuscenes", "nuscenes", "tiny", seed=0,
                          progress=False)  # fmt: skip

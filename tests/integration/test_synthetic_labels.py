"""Labels of the synthetic world against the world's own ground truth (the polygons and boxes the generator
placed), rasterised independently here; then prepare + data module end to end on it.

Skipped while the synthetic generator (``bevlab.data.synth``) is not installed.
"""

from pathlib import Path

import numpy as np
import pytest
import shapely

synth = pytest.importorskip("bevlab.data.synth")

from nuscenes.eval.detection.utils import category_to_detection_name  # noqa: E402

from bevlab.data.labels.nuscenes import read_camera_labels  # noqa: E402
from bevlab.data.nuscenes_records import load_nuscenes  # noqa: E402
from bevlab.data.protocol import (  # noqa: E402
    BIT_UNMAPPED,
    OBJECT_CLASSES,
    PON_NUSCENES_CLASSES,
    STATIC_CLASSES,
    decode_bits,
)
from tests.integration.conftest import TINY  # noqa: E402

X = np.broadcast_to(-25.0 + 0.25 * np.arange(200), (196, 200))
Z = np.broadcast_to(1.0 + 0.25 * np.arange(196)[:, None], (196, 200))


@pytest.fixture(scope="module")
def synthetic(tiny_nuscenes):
    """The world of ``tiny_nuscenes`` (tests/integration/conftest.py): dataroot, labels, ground truth."""
    data = Path(tiny_nuscenes["data"]["init_args"]["dataroot"])
    args = dict(TINY)
    world = synth.build_world(args.pop("preset"), args.pop("seed"), **args)
    return data, data.parent / "nuscenes-labels" / "v1.0-synth", world


def world_of_cells(world_from_cam: np.ndarray):
    """PON's BEV -> world map written out: (X, Y) = R[:2, [0, 2]] (x, z) + t[:2]."""
    r, t = world_from_cam[:3, :3], world_from_cam[:3, 3]
    return r[0, 0] * X + r[0, 2] * Z + t[0], r[1, 0] * X + r[1, 2] * Z + t[1]


def pose(nusc, sd) -> np.ndarray:
    from pyquaternion import Quaternion

    def rigid(rec):
        m = np.eye(4)
        m[:3, :3] = Quaternion(rec["rotation"]).rotation_matrix
        m[:3, 3] = rec["translation"]
        return m

    return rigid(nusc.get("ego_pose", sd["ego_pose_token"])) @ rigid(
        nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    )


def footprints(boxes):
    c, s = np.cos(boxes.yaw), np.sin(boxes.yaw)
    half_l, half_w = boxes.size[:, 1] / 2, boxes.size[:, 0] / 2
    polys = []
    for i in range(len(boxes)):
        dx = np.array([1, 1, -1, -1]) * half_l[i]
        dy = np.array([1, -1, -1, 1]) * half_w[i]
        polys.append(
            shapely.Polygon(
                np.stack(
                    [boxes.center[i, 0] + c[i] * dx - s[i] * dy, boxes.center[i, 1] + s[i] * dx + c[i] * dy],
                    1,
                )
            )
        )
    return polys


def box_cells(poly, wx, wy):
    x0, y0, x1, y1 = poly.bounds
    near = (wx >= x0) & (wx <= x1) & (wy >= y0) & (wy <= y1)
    out = np.zeros(wx.shape, bool)
    out[near] = shapely.contains_xy(poly, wx[near], wy[near])
    return out


def test_labels_agree_with_the_worlds_ground_truth(synthetic):
    data, labels, world = synthetic
    nusc = load_nuscenes(data, "v1.0-synth")
    inter, union = {}, {}

    def add(name, got, expected):
        inter[name] = inter.get(name, 0) + int((got & expected).sum())
        union[name] = union.get(name, 0) + int((got | expected).sum())

    for plan in world.scenes:
        scene = world.scene(plan.index)
        record = next(s for s in nusc.scene if s["name"] == plan.name)
        location = world.location(plan.location)
        token = record["first_sample_token"]
        for step in scene.keyframe_steps:
            sample = nusc.get("sample", token)
            sd = nusc.get("sample_data", sample["data"]["CAM_FRONT"])
            pon, bevlab = read_camera_labels(labels, sd["token"])
            wx, wy = world_of_cells(pose(nusc, sd))
            static_bits, pon_bits = decode_bits(bevlab, 9), decode_bits(pon, 15)
            for k, name in enumerate(STATIC_CLASSES):
                shapely.prepare(location.static[name])
                add(name, static_bits[k], shapely.contains_xy(location.static[name], wx, wy))
            boxes = scene.boxes(step).subset(scene.annotated(step))
            names = [category_to_detection_name(n) for n in boxes.name]
            cells = [box_cells(p, wx, wy) for p in footprints(boxes)]
            for name in OBJECT_CLASSES:
                expected = np.zeros(X.shape, bool)
                for n, c in zip(names, cells, strict=True):
                    if n == name:
                        expected |= c
                add(name, pon_bits[PON_NUSCENES_CLASSES.index(name)], expected)
            unmapped = np.zeros(X.shape, bool)
            for n, c in zip(names, cells, strict=True):
                if n is None:
                    unmapped |= c
            add("unmapped", static_bits[BIT_UNMAPPED], unmapped)
            token = sample["next"]
    ious = {name: inter[name] / union[name] for name in union if union[name] > 0}
    assert {"drivable_area", "walkway", "lane", "road_segment", "car"} <= set(ious)
    print({k: round(v, 6) for k, v in ious.items()})
    assert all(iou >= 0.98 for iou in ious.values()), ious


def test_prepare_and_data_module_end_to_end(synthetic):
    from bevlab.data import NuScenesDataModule

    data, labels, world = synthetic
    dm = NuScenesDataModule(str(data), "v1.0-synth", labels=str(labels), image_size=(48, 88), batch_size=2)
    # 2 scenes: one train, one val; no separate test scene, so the test stage reports val (and says so)
    assert dm.split_scenes() == {"train": ["scene-5000"], "val": ["scene-5001"], "test": ["scene-5001"]}
    assert dm.split_description("test").startswith("test = val (NuScenesDataModule")
    batch = next(iter(dm.train_dataloader()))
    assert batch["labels"].shape == (2, 7, 196, 200) and batch["image_labels"].shape == (2, 4, 7, 12, 22)
    assert batch["labels"][:, 0].any() and batch["visible"].any()
    freqs = dm.class_frequencies()
    assert 0.05 < freqs["drivable_area"] < 0.95 and 0 < freqs["occlusion"] < 1

"""The Argoverse 2 index cache (``Argoverse2DataModule(cache_index=True)``, :mod:`bevlab.data.index_cache`).

On a tiny scale root (:mod:`bevlab.data.synth.av2_scale`: 3 train logs and 1 val log of 16 sweeps, label
folders complete): a second ``setup`` reads the cache and builds the same index; a changed input of a log
rebuilds that log only, and the result is what indexing without the cache gives; a broken cache is ignored
with a log line; ``cache_index=False`` writes nothing.
"""

from __future__ import annotations

import logging
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bevlab.data import Argoverse2DataModule
from bevlab.data import argoverse2 as av2_module
from bevlab.data.synth.av2_scale import write_av2_scale

from .test_av2_scale import TINY_BASE

CAMERA = "ring_front_center"


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("av2cache") / "root"
    write_av2_scale(root, logs=3, val_logs=1, cameras=(CAMERA,), base_params=TINY_BASE)
    return root


@pytest.fixture
def home(tmp_path, monkeypatch) -> Path:
    """A data home of the test's own (empty: no cache of another test)."""
    home = tmp_path / "home"
    monkeypatch.setenv("BEVLAB_DATA", str(home))
    return home


@pytest.fixture
def indexed(monkeypatch) -> list[str]:
    """The log ids :func:`bevlab.data.argoverse2.index_logs` indexes from their files (not from the cache)."""
    calls: list[str] = []
    index_log = av2_module._index_log

    def counting(split_dir, log_id, camera, every):
        calls.append(log_id)
        return index_log(split_dir, log_id, camera, every)

    monkeypatch.setattr(av2_module, "_index_log", counting)
    return calls


def index_of(root: Path, **options) -> dict[str, dict[str, list]]:
    dm = Argoverse2DataModule(root=str(root), image_size=(32, 24), batch_size=2, **options)
    dm.setup("fit")
    return {split: dict(dm.dataset(split).scenes) for split in ("train", "val")}


def assert_same_index(a: dict, b: dict) -> None:
    assert {s: list(logs) for s, logs in a.items()} == {s: list(logs) for s, logs in b.items()}
    for split, logs in a.items():
        for log_id, records in logs.items():
            other = b[split][log_id]
            assert len(records) == len(other) > 0
            for r, o in zip(records, other, strict=True):
                fields = ("token", "image", "image_hw", "distortion")
                assert [getattr(r, n) for n in fields] == [getattr(o, n) for n in fields]
                for name in ("intrinsics", "world_from_cam", "world_from_ground"):
                    assert np.array_equal(getattr(r, name), getattr(o, name)), (log_id, r.token, name)


def train_logs(root: Path) -> list[str]:
    return sorted(p.name for p in (root / "train").iterdir())


def test_a_second_setup_reads_the_cache_and_builds_an_equal_index(root, home, indexed):
    first = index_of(root)
    assert sorted(indexed) == sorted([*train_logs(root), *os.listdir(root / "val")])
    assert len(list((home / "index").glob("*.pkl"))) == 2  # one per split folder
    indexed.clear()
    again = index_of(root)
    assert indexed == []
    assert_same_index(again, first)
    assert_same_index(again, index_of(root, cache_index=False))


def test_a_subset_of_the_logs_reads_the_split_cache(root, home, indexed):
    index_of(root)
    indexed.clear()
    chosen = train_logs(root)[1:]
    assert list(index_of(root, train_logs=chosen)["train"]) == chosen and indexed == []


def _touch(path: Path) -> None:
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))


def touch_pose_table(log_dir: Path) -> None:
    _touch(log_dir / "city_SE3_egovehicle.feather")


def replace_pose_table(log_dir: Path) -> None:
    """A new pose table (a new file renamed over the old one) with every pose 1 m further along x."""
    path = log_dir / "city_SE3_egovehicle.feather"
    poses = pd.read_feather(path)
    poses["tx_m"] += 1.0
    tmp = path.with_name("new.feather")
    poses.to_feather(tmp)
    os.replace(tmp, path)


def touch_calibration(log_dir: Path) -> None:
    _touch(log_dir / "calibration" / "egovehicle_SE3_sensor.feather")


def add_image(log_dir: Path) -> None:
    """One more image, 10 ms after the last one (a new file in the camera's folder)."""
    folder = log_dir / "sensors" / "cameras" / CAMERA
    last = max(folder.iterdir(), key=lambda p: int(p.stem))
    shutil.copyfile(last, folder / f"{int(last.stem) + 10_000_000}.jpg")


def remove_sweep(log_dir: Path) -> None:
    """The LiDAR folder loses its last sweep (and the log its last labelled frame: every 5th of 16)."""
    folder = log_dir / "sensors" / "lidar"
    max(folder.iterdir(), key=lambda p: int(p.stem)).unlink()


@pytest.mark.parametrize(
    "change", [touch_pose_table, replace_pose_table, touch_calibration, add_image, remove_sweep]
)
def test_a_changed_input_rebuilds_its_log(root, home, indexed, change):
    before = index_of(root)
    log_id = train_logs(root)[0]
    change(root / "train" / log_id)
    indexed.clear()
    after = index_of(root)
    assert indexed == [log_id]
    assert_same_index(after, index_of(root, cache_index=False))
    if change is replace_pose_table:  # the new poses are in the index
        moved = [r.world_from_cam[0, 3] - o.world_from_cam[0, 3]
                 for r, o in zip(after["train"][log_id], before["train"][log_id], strict=True)]  # fmt: skip
        assert np.allclose(moved, 1.0)


@pytest.mark.parametrize("content", [b"not a pickle", "truncated", "other object"])
def test_a_broken_cache_is_ignored_with_a_log_line(root, home, indexed, caplog, content):
    first = index_of(root)
    for path in (home / "index").glob("*.pkl"):
        if content == "truncated":
            path.write_bytes(path.read_bytes()[:100])
        elif content == "other object":
            path.write_bytes(pickle.dumps({"logs": {}}))
        else:
            path.write_bytes(content)
    indexed.clear()
    with caplog.at_level(logging.INFO, logger="bevlab.data"):
        again = index_of(root)
    assert sorted(indexed) == sorted([*train_logs(root), *os.listdir(root / "val")])
    assert "ignoring the" in caplog.text and "index cache" in caplog.text
    assert_same_index(again, first)
    indexed.clear()
    index_of(root)  # rewritten
    assert indexed == []


def test_an_unwritable_data_home_is_logged_not_raised(root, tmp_path, monkeypatch, caplog):
    home = tmp_path / "home"
    home.write_text("a file, not a folder")
    monkeypatch.setenv("BEVLAB_DATA", str(home))
    with caplog.at_level(logging.INFO, logger="bevlab.data"):
        index = index_of(root)
    assert len(index["train"]) == 3 and "could not write the index cache" in caplog.text


def test_cache_index_false_reads_and_writes_nothing(root, home, indexed):
    index_of(root, cache_index=False)
    assert not (home / "index").exists()
    index_of(root)  # makes the cache
    indexed.clear()
    index_of(root, cache_index=False)
    assert len(indexed) == 4  # indexed again, the cache not read


def test_the_inputs_of_a_log(root):
    log_dir = root / "train" / train_logs(root)[0]
    inputs = av2_module.log_inputs(root / "train", log_dir.name, CAMERA)
    names = [p.relative_to(log_dir).as_posix() for p in inputs]
    assert names[:6] == ["city_SE3_egovehicle.feather", "calibration/intrinsics.feather",
                         "calibration/egovehicle_SE3_sensor.feather", "sensors/lidar",
                         f"sensors/cameras/{CAMERA}", "map"]  # fmt: skip
    rasters = [n for n in os.listdir(log_dir / "map") if not n.startswith("log_map_archive_")]
    assert len(rasters) == 2 and sorted(names[6:]) == sorted(f"map/{n}" for n in rasters)
    from bevlab.data.index_cache import input_stats

    assert input_stats(inputs) is not None and input_stats([*inputs, log_dir / "missing"]) is None

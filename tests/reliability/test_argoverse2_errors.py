"""Argoverse 2 logs with a missing calibration file, a NaN ego pose or broken intrinsics give a DataError
naming the file and field (issue 9: data), on one synthetic log."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bevlab.data.argoverse2 import index_logs
from bevlab.errors import DataError

CAMERA = "ring_front_center"


@pytest.fixture(scope="module")
def av2_pristine(tmp_path_factory) -> Path:
    synth = pytest.importorskip("bevlab.data.synth")
    return synth.generate(tmp_path_factory.mktemp("av2") / "av2", "av2", preset="tiny", scenes=1,
                          samples_per_scene=1, image_size=(40, 24), progress=False) / "train"  # fmt: skip


@pytest.fixture
def log_dir(av2_pristine, tmp_path) -> Path:
    (log_id,) = [p.name for p in av2_pristine.iterdir()]
    shutil.copytree(av2_pristine / log_id, tmp_path / "train" / log_id)
    return tmp_path / "train" / log_id


def _index(log_dir: Path):
    return index_logs(log_dir.parent, [log_dir.name], CAMERA, 1)


def _edit(path: Path, edit) -> None:
    table = pd.read_feather(path)
    edit(table)
    table.to_feather(path)


def test_missing_calibration_file_is_named(log_dir):
    (log_dir / "calibration" / "egovehicle_SE3_sensor.feather").unlink()
    with pytest.raises(DataError) as info:
        _index(log_dir)
    assert info.value.path == str(log_dir / "calibration" / "egovehicle_SE3_sensor.feather")


def test_nan_ego_pose_names_file_and_timestamp(log_dir):
    path = log_dir / "city_SE3_egovehicle.feather"
    _edit(path, lambda t: t.__setitem__("tx_m", np.nan))
    with pytest.raises(DataError) as info:
        _index(log_dir)
    assert info.value.path == str(path) and "NaN or inf" in info.value.what and "tx_m" in info.value.field


def test_broken_intrinsics_name_the_camera(log_dir):
    path = log_dir / "calibration" / "intrinsics.feather"
    _edit(path, lambda t: t.__setitem__("fx_px", 0.0))
    with pytest.raises(DataError) as info:
        _index(log_dir)
    assert info.value.path == str(path) and info.value.field.startswith(CAMERA)

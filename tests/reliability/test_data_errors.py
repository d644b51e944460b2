"""Broken data on disk gives one clear error naming the file and field and saying what to do (issue 9: data).

Each test breaks a private copy of a tiny nuScenes-layout dataset and its labels in one way.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from bevlab.cli import main
from bevlab.data.labels.nuscenes import prepare_nuscenes
from bevlab.errors import BadSampleError, DataError
from tests.reliability.conftest import SCENES, VERSION, data_module


def _table(root: Path, name: str) -> Path:
    return root / VERSION / f"{name}.json"


def _edit_table(root: Path, name: str, edit) -> None:
    path = _table(root, name)
    records = json.loads(path.read_text())
    path.write_text(json.dumps(edit(records)))


def _camera_files(root: Path) -> list[Path]:
    return sorted((root / "samples" / "CAM_FRONT").glob(f"{SCENES[0]}__*.jpg"))


def _error(call) -> DataError:
    with pytest.raises(DataError) as info:
        call()
    return info.value


# --------------------------------------------------------------------------------------- dataroot, tables
def test_missing_dataroot_names_the_folder_and_option(data):
    err = _error(lambda: data_module(data.parent / "nowhere").setup())
    assert err.field == "dataroot" and err.path == str(data.parent / "nowhere")


def test_missing_version_lists_the_versions_there(data):
    err = _error(lambda: data_module(data, version="v1.0-trainval").setup())
    assert err.field == "version" and err.path.endswith("v1.0-trainval") and VERSION in err.hint


def test_missing_table_names_the_file(data):
    _table(data, "ego_pose").unlink()
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(_table(data, "ego_pose")) and "missing" in err.what


def test_malformed_table_names_the_file(data):
    path = _table(data, "sample")
    path.write_text(path.read_text()[:50])
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(path) and "JSON" in err.what


def test_missing_calibration_record_is_named(data):
    token = json.loads(_table(data, "calibrated_sensor").read_text())[0]["token"]
    _edit_table(data, "calibrated_sensor", lambda rs: rs[1:])
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(_table(data, "calibrated_sensor"))
    assert err.what == (
        f"the tables are inconsistent: calibrated_sensor '{token}' is missing, but other records refer to it"
    )


def test_missing_ego_pose_of_a_frame_names_table_and_frame(data):
    sample_data = json.loads(_table(data, "sample_data").read_text())
    camera_sd = next(sd for sd in sample_data if "CAM_FRONT" in sd["filename"])
    _edit_table(data, "ego_pose", lambda rs: [r for r in rs if r["token"] != camera_sd["ego_pose_token"]])
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(_table(data, "ego_pose"))
    assert camera_sd["token"] in err.what and camera_sd["ego_pose_token"] in err.what


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_pose_names_record_and_field(data, bad):
    def poison(records):
        records[0]["translation"][1] = bad
        return records

    _edit_table(data, "ego_pose", poison)
    token = json.loads(_table(data, "ego_pose").read_text())[0]["token"]
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(_table(data, "ego_pose"))
    assert err.field == f"ego_pose {token!r}: translation" and "NaN or inf" in err.what


def test_broken_intrinsics_name_the_calibration_record(data):
    def poison(records):
        for r in records:
            if r["camera_intrinsic"]:
                r["camera_intrinsic"][0][0] = 0.0
        return records

    _edit_table(data, "calibrated_sensor", poison)
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(_table(data, "calibrated_sensor")) and err.field.endswith("camera_intrinsic")


# --------------------------------------------------------------------------------------- maps and LiDAR
def test_missing_map_file_says_what_to_download(data, tmp_path):
    (data / "maps" / "expansion" / "singapore-onenorth.json").unlink()
    err = _error(lambda: prepare_nuscenes(data, VERSION, tmp_path / "labels", progress=False))
    assert err.path.endswith("maps/expansion/singapore-onenorth.json") and "map expansion v1.3" in err.hint


def test_malformed_map_file_is_named(data, tmp_path):
    (data / "maps" / "expansion" / "singapore-onenorth.json").write_text('{"version": "1.3", "polygon": [')
    err = _error(lambda: prepare_nuscenes(data, VERSION, tmp_path / "labels", progress=False))
    assert err.path.endswith("singapore-onenorth.json") and "malformed" in err.what


@pytest.mark.parametrize("damage", ["missing", "truncated"])
def test_broken_lidar_sweep_is_named_and_nothing_partial_is_written(data, tmp_path, damage):
    sweep = sorted((data / "samples" / "LIDAR_TOP").glob("*.pcd.bin"))[0]
    if damage == "missing":
        sweep.unlink()
    else:
        sweep.write_bytes(sweep.read_bytes()[:-7])
    err = _error(lambda: prepare_nuscenes(data, VERSION, tmp_path / "labels", progress=False))
    assert err.path == str(sweep) and ("missing" in err.what or "truncated" in err.what)
    assert not list((tmp_path / "labels").rglob("*.tmp"))


# ------------------------------------------------------------------------------------------ images, labels
@pytest.mark.parametrize("damage", ["missing", "truncated", "corrupt"])
def test_broken_camera_image_names_the_file(data, damage):
    image = _camera_files(data)[0]
    if damage == "missing":
        image.unlink()
    elif damage == "truncated":
        image.write_bytes(image.read_bytes()[: image.stat().st_size // 2])
    else:
        image.write_bytes(np.random.default_rng(0).bytes(image.stat().st_size))
    dm = data_module(data)
    with pytest.raises(BadSampleError) as info:
        for _ in dm.train_dataloader():
            pass
    assert info.value.path == str(image.absolute())


def test_label_png_that_does_not_decode_says_to_rerun_prepare(data):
    label = next((data.parent / "data-labels" / VERSION / "bevlab").glob("*.png"))
    label.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    dm = data_module(data, train_scenes=SCENES, val_scenes=SCENES)
    with pytest.raises(BadSampleError) as info:
        for _ in dm.val_dataloader():
            pass
    assert info.value.path == str(label) and "bevlab prepare" in info.value.hint


@pytest.mark.parametrize(
    "field, value",
    [("generator_version", 0), ("grid", {"x_min": -20.0, "x_max": 20.0, "z_min": 1.0, "z_max": 41.0,
                                          "resolution": 0.25})],
)  # fmt: skip
def test_labels_of_another_generator_version_or_grid_are_refused(data, field, value):
    manifest = data.parent / "data-labels" / VERSION / "manifest.json"
    content = json.loads(manifest.read_text())
    content[field] = value
    manifest.write_text(json.dumps(content))
    err = _error(lambda: data_module(data).setup())
    assert err.path == str(manifest) and err.field == field and "bevlab prepare nuscenes" in err.hint


def test_scene_shorter_than_the_clip_is_a_warning_naming_scene_and_option(data, caplog):
    with caplog.at_level(logging.WARNING, logger="bevlab.data"):
        data_module(data, train_num_frames=5, train_ref_index=1).setup()
    assert re.search(rf"scene {SCENES[0]} has 3 frames, fewer than train_num_frames=5", caplog.text)


# ------------------------------------------------------------------------------------- bad-sample policy
def test_skip_policy_replaces_bad_samples_counts_them_and_fail_stops(data, caplog):
    image = _camera_files(data)[1]
    image.unlink()
    with pytest.raises(BadSampleError):
        list(data_module(data, batch_size=3).train_dataloader())
    with caplog.at_level(logging.WARNING, logger="bevlab.data"):
        dm = data_module(data, batch_size=3, on_bad_sample="skip")
        batches = list(dm.train_dataloader())
    from bevlab.testing import check_batch

    check_batch(batches[0], dm.class_names, dm.grid, image_label_stride=dm.image_label_stride)  # with skipped
    skipped = int(sum(b["skipped"].sum() for b in batches))
    assert skipped >= 1 and sum(len(b["token"]) for b in batches) == 3  # every item still yields a clip
    assert caplog.text.count("skipping bad sample") == skipped and str(image.absolute()) in caplog.text


def test_cli_prints_data_errors_in_one_line_without_traceback(data, tmp_path, capsys):
    sweep = sorted((data / "samples" / "LIDAR_TOP").glob("*.pcd.bin"))[0]
    sweep.write_bytes(b"")
    code = main(["prepare", "nuscenes", "--dataroot", str(data), "--version", VERSION,
                 "--out", str(tmp_path / "labels"), "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"{sweep}: LiDAR sweep is truncated or corrupt (0 bytes" in err and "rerun the same command" in err

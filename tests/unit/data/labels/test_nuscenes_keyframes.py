"""The keyframe scan of sample_data / ego_pose gives exactly what filtering json.load's records gives.

Whatever the formatting (indentation, separators, whitespace, key order, escapes), piece size or the strings
inside the records; where it cannot tell (a brace inside a string), it says so (ScanError) and the tables
reader falls back to the whole file, with the same result. Against nuscenes-devkit: on a dataroot with sweeps
(non-keyframes) and on the real fixture.
"""

from __future__ import annotations

import json
import logging
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bevlab.data.labels.nuscenes_keyframes import (
    ScanError,
    keyframe_sample_data,
    records_by_token,
    sample_data_of,
)
from bevlab.data.labels.nuscenes_tables import CAMERA_INDEX_TABLES, TABLE_NAMES, NuScenesTables
from bevlab.data.nuscenes_records import load_nuscenes, load_tables

NASTY = [
    "samples/CAM_FRONT/n015-2018-07-24-11-22-45+0800__CAM_FRONT__1532402927612460.jpg",
    "",
    'a "quoted" name',
    "back\\slash\\",
    '"is_key_frame": true',
    '", "is_key_frame": true, "x": "',
    '\\"token\\": \\"t0\\"',
    "ünïcødé ✓ \u2028",
    "tab\tnew\nline",
    "[1, 2]",
    ":,",
]
BRACES = ["{", "}", '{"is_key_frame": true}', "}{", "{}"]
CALIBRATIONS = ["c0", "c1", "c2", "c-unknown"]
FLAGS = [True, False, True, True, 0, 1, None, "", "yes"]


def _write(path, records: list[dict], style: dict, rnd: random.Random) -> None:
    """``records`` as JSON in one of several layouts (the devkit's indent 0, one per line, random blanks)."""
    kind = style["kind"]
    if kind == "dumps":
        text = json.dumps(records, indent=style["indent"], separators=style["separators"],
                          ensure_ascii=style["ascii"])  # fmt: skip
    elif kind == "lines":  # bevlab's scale writer: one record per line
        text = "[\n" + ",\n".join(json.dumps(r, ensure_ascii=style["ascii"]) for r in records) + "\n]"
    else:  # every blank JSON allows, random
        blanks = [" ", "\n", "\t", "\r\n", "", "  ", "\n    "]

        def b() -> str:
            return rnd.choice(blanks)

        parts = []
        for r in records:
            items = []
            for k, v in r.items():
                value = json.dumps(v, ensure_ascii=style["ascii"])
                if isinstance(v, list):
                    value = value.replace(", ", "," + b()).replace("[", "[" + b())
                items.append(f"{b()}{json.dumps(k, ensure_ascii=style['ascii'])}{b()}:{b()}{value}{b()}")
            parts.append(f"{b()}{{{','.join(items)}}}{b()}")
        text = f"{b()}[{','.join(parts)}{b()}]{b()}"
    path.write_bytes(text.encode())


def _shuffled(record: dict, rnd: random.Random) -> dict:
    keys = list(record)
    rnd.shuffle(keys)
    return {k: record[k] for k in keys}


def _sample_data(rnd: random.Random, n: int, strings: list[str]) -> list[dict]:
    out = []
    for i in range(n):
        r = {
            "token": f"{rnd.getrandbits(128):032x}",
            "sample_token": f"s{i // 3}",
            "ego_pose_token": f"e{rnd.randrange(2 * n + 1)}",
            "calibrated_sensor_token": rnd.choice(CALIBRATIONS),
            "timestamp": 1532402927612460 + i,
            "fileformat": "jpg",
            "is_key_frame": rnd.choice(FLAGS),
            "height": 900,
            "width": 1600,
            "filename": rnd.choice(strings),
            "prev": "",
            "next": rnd.choice(strings),
        }
        if rnd.random() < 0.05:
            del r["calibrated_sensor_token"]
        out.append(_shuffled(r, rnd))
    return out


def _ego_poses(rnd: random.Random, n: int, strings: list[str]) -> list[dict]:
    out = []
    for i in range(n):
        r = {
            "token": f"e{i}",
            "timestamp": 1532402927612460 + i,
            "rotation": [rnd.uniform(-1, 1) for _ in range(4)],
            "translation": [rnd.uniform(-1e4, 1e4), rnd.uniform(-1e4, 1e4), 0.0],
        }
        if rnd.random() < 0.2:
            r["note"] = rnd.choice(strings)
        out.append(_shuffled(r, rnd))
    return out


STYLES = st.one_of(
    st.fixed_dictionaries({
        "kind": st.just("dumps"),
        "indent": st.sampled_from([None, 0, 1, 2, 4, "\t"]),
        "separators": st.sampled_from([None, (",", ":"), (", ", ": "), (" ,", " : ")]),
        "ascii": st.booleans(),
    }),
    st.fixed_dictionaries({"kind": st.sampled_from(["lines", "blanks"]), "ascii": st.booleans()}),
)  # fmt: skip


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 25),
    style=STYLES,
    chunk=st.sampled_from([1, 7, 64, 300, 1 << 20]),
    braces=st.booleans(),
    channels=st.sampled_from([None, ["c0"], ["c0", "c2"], ["c-none"]]),
)
def test_the_scan_equals_filtering_the_whole_table(tmp_path, seed, n, style, chunk, braces, channels):
    rnd = random.Random(seed)
    strings = NASTY + (BRACES if braces else [])
    sample_data, ego_pose = _sample_data(rnd, n, strings), _ego_poses(rnd, 2 * n + 1, strings)
    _write(tmp_path / "sample_data.json", sample_data, style, rnd)
    _write(tmp_path / "ego_pose.json", ego_pose, style, rnd)
    other = set() if channels is None else {c for c in CALIBRATIONS if c not in channels and c != "c-unknown"}
    expected = sample_data_of(json.loads((tmp_path / "sample_data.json").read_bytes()), other)
    assert expected == [
        r for r in sample_data
        if r.get("is_key_frame", True) and r.get("calibrated_sensor_token") not in other
    ]  # fmt: skip
    try:
        got = keyframe_sample_data(tmp_path / "sample_data.json", other, chunk_bytes=chunk)
    except ScanError:
        got = None
        assert braces, "the scan gave up on a table without braces in its strings"
    if got is not None:
        assert got == expected and [list(r) for r in got] == [list(r) for r in expected]  # key order too
    wanted = {r["ego_pose_token"] for r in expected}
    all_poses = json.loads((tmp_path / "ego_pose.json").read_bytes())
    expected_poses = [r for r in all_poses if r["token"] in wanted]
    try:
        poses = records_by_token(tmp_path / "ego_pose.json", wanted, chunk_bytes=chunk)
    except ScanError:
        assert braces, "the scan gave up on a table without braces in its strings"
    else:
        assert poses == expected_poses


def test_what_the_scan_refuses(tmp_path):
    path = tmp_path / "t.json"
    for text in ['{"token": "a"}', '[{"token": "a", "is_key_frame": true}',
                 '[{"a": {"token": "t", "is_key_frame": true}}]',
                 '[{"token": "a", "is_key_frame": true, "x": "}"}]']:  # fmt: skip
        path.write_text(text)
        with pytest.raises(ScanError):
            keyframe_sample_data(path)
    path.write_text('[{"token": "\\u0061"}]')  # an escaped token: the bytes cannot tell
    with pytest.raises(ScanError, match="escape"):
        records_by_token(path, {"a"})
    with pytest.raises(ScanError, match="not a string"):
        records_by_token(path, {None})
    for text in ["[]", " [ \n ] ", "[\n]"]:
        path.write_text(text)
        assert keyframe_sample_data(path) == [] and records_by_token(path, {"a"}) == []


# the tables
@pytest.fixture(scope="module")
def dataroot(tmp_path_factory):
    """A builder dataroot (two cameras and LiDAR), with sweeps (non-keyframes) and their poses added."""
    from tests.nuscenes_builder import Box, Frame, Scene, write_dataset

    rng = np.random.default_rng(0)
    boxes = [Box((rng.uniform(0, 40), rng.uniform(-5, 5), 0.8), (1.8, 4.5, 1.6), 0.3, "vehicle.car")]
    frames = [Frame((4.0 * i, 0.2 * i), 0.05 * i, boxes, rng.uniform(-20, 20, (200, 3))) for i in range(3)]
    root = tmp_path_factory.mktemp("keyframes") / "nuscenes"
    scenes = [Scene("scene-0001", frames), Scene("scene-0002", frames[:2])]
    write_dataset(root, scenes, {"singapore-onenorth": {}}, cameras=("CAM_FRONT", "CAM_BACK"))
    tables = root / "v1.0-mini"
    sample_data = json.loads((tables / "sample_data.json").read_text())
    ego_pose = json.loads((tables / "ego_pose.json").read_text())
    rnd = random.Random(0)
    out_sd, out_pose = [], list(ego_pose)
    for sd in sample_data:
        out_sd.append(sd)
        pose = next(p for p in ego_pose if p["token"] == sd["ego_pose_token"])
        for k in range(3):  # sweeps between keyframes, in the tables' interleaved order
            token = f"{rnd.getrandbits(128):032x}"
            sweep = {**sd, "token": token, "ego_pose_token": token, "is_key_frame": False}
            out_sd.append({**sweep, "timestamp": sd["timestamp"] + 1 + k, "filename": f"sweeps/{token}.jpg"})
            out_pose.insert(rnd.randrange(len(out_pose) + 1), {**pose, "token": token})
    # the real files' layout: indent 0
    (tables / "sample_data.json").write_text(json.dumps(out_sd, indent=0))
    (tables / "ego_pose.json").write_text(json.dumps(out_pose, indent=0))
    return root


def _filtered(full, channels):
    """What keyframes_only / channels must give: the full tables' records, filtered."""
    sd = [r for r in full.sample_data if r["is_key_frame"] and (channels is None or r["channel"] in channels)]
    poses = {r["ego_pose_token"] for r in sd}
    return sd, [r for r in full.ego_pose if r["token"] in poses]


@pytest.mark.parametrize("channels", [None, ["CAM_FRONT"], ["CAM_BACK", "LIDAR_TOP"]])
def test_keyframes_only_is_the_full_tables_filtered(dataroot, channels, caplog):
    full = load_tables(dataroot, "v1.0-mini")
    with caplog.at_level(logging.WARNING, "bevlab.data"):
        ours = load_tables(dataroot, "v1.0-mini", keyframes_only=True, channels=channels)
    assert not caplog.records  # the scan read them (no fallback)
    sd, poses = _filtered(full, channels)
    assert len(full.sample_data) == 4 * len(sd) if channels is None else len(sd) < len(full.sample_data)
    assert ours.sample_data == sd and ours.ego_pose == poses
    for table in TABLE_NAMES:
        if table not in ("sample_data", "ego_pose", "sample"):
            assert getattr(ours, table) == getattr(full, table), table
    for a, b in zip(ours.sample, full.sample, strict=True):
        assert a["data"] == {c: t for c, t in b["data"].items() if channels is None or c in channels}
        assert a["anns"] == b["anns"]
    for r in sd:
        assert ours.get("sample_data", r["token"]) == r
        assert ours.get("ego_pose", r["ego_pose_token"]) == full.get("ego_pose", r["ego_pose_token"])


def test_the_camera_index_equals_the_devkits_and_a_fallback_says_why(dataroot, tmp_path, caplog):
    from bevlab.data.nuscenes import index_scenes

    devkit = load_nuscenes(dataroot, "v1.0-mini")
    scenes = [s["name"] for s in devkit.scene]
    expected = index_scenes(devkit, "CAM_FRONT", scenes)
    # a copy where a CAM_FRONT keyframe has a brace inside a string: the scan gives up, reads the whole table
    odd = tmp_path / "odd"
    (odd / "v1.0-mini").mkdir(parents=True)
    for table in TABLE_NAMES:
        (odd / "v1.0-mini" / f"{table}.json").symlink_to(dataroot / "v1.0-mini" / f"{table}.json")
    (odd / "samples").symlink_to(dataroot / "samples")
    records = json.loads((dataroot / "v1.0-mini" / "sample_data.json").read_text())
    next(r for r in records if r["is_key_frame"] and "CAM_FRONT" in r["filename"])["note"] = "}"
    (odd / "v1.0-mini" / "sample_data.json").unlink()
    (odd / "v1.0-mini" / "sample_data.json").write_text(json.dumps(records))
    for root, fallback in ((dataroot, False), (odd, True)):
        caplog.clear()
        with caplog.at_level(logging.WARNING, "bevlab.data"):
            ours = load_tables(root, "v1.0-mini", CAMERA_INDEX_TABLES, True, ["CAM_FRONT"])
        assert bool(caplog.records) == fallback
        if fallback:
            assert "reading the whole table" in caplog.text and "sample_data.json" in caplog.text
        got = index_scenes(ours, "CAM_FRONT", scenes)
        assert list(got) == scenes and [len(v) for v in got.values()] == [3, 2]
        for name in scenes:
            for a, b in zip(expected[name], got[name], strict=True):
                assert (a.token, a.image, a.image_hw) == (b.token, b.image.replace(str(odd), str(dataroot)),
                                                          b.image_hw)  # fmt: skip
                np.testing.assert_array_equal(a.intrinsics, b.intrinsics)
                np.testing.assert_array_equal(a.world_from_cam, b.world_from_cam)


def test_the_options_are_checked(dataroot):
    with pytest.raises(ValueError, match="only with keyframes_only"):
        NuScenesTables(dataroot, "v1.0-mini", channels=["CAM_FRONT"])
    with pytest.raises(ValueError, match="needs the sample_data"):
        NuScenesTables(dataroot, "v1.0-mini", ["sample", "scene"], keyframes_only=True)


@pytest.mark.fixtures
def test_the_real_tables_keyframes_are_the_devkits(nuscenes_real_root, caplog):
    """The real v1.0 layout (indent 0, the devkit's key order): the scan reads it, the devkit agrees."""
    devkit = load_nuscenes(nuscenes_real_root, "v1.0-mini")
    for channels in (None, ["CAM_FRONT"], ["CAM_BACK_LEFT", "LIDAR_TOP"]):
        with caplog.at_level(logging.WARNING, "bevlab.data"):
            ours = NuScenesTables(nuscenes_real_root, "v1.0-mini", keyframes_only=True, channels=channels)
        assert not caplog.records
        sd, poses = _filtered(devkit, channels)
        assert sd and ours.sample_data == sd and ours.ego_pose == poses

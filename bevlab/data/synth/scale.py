"""A nuScenes dataroot at v1.0-trainval size and shape, for measuring bevlab's start-up, memory and labels.

``write_scale(out)`` writes ``<out>/v1.0-trainval/`` with the record counts of the real tables
(:data:`TRAINVAL_COUNTS`), 850 scenes named like the real ones (nuscenes-devkit's official train + val
names, so ``split=auto`` picks PON's split as on the real dataset) of 40-41 keyframes, 12 sensors (six
cameras at 12 Hz, LIDAR_TOP at 20 Hz, five radars at ~12 Hz) with their sweeps between keyframes, 68 logs over
the four map locations, ``maps/`` (expansion JSON and legacy rasters). ``scenes=N`` writes a reduced version
of the same shape (the same records per scene; PON train and val scenes both present).

Where the content comes from: a *base* synthetic world (:func:`bevlab.data.synth.generate`, 4 scenes of 41
keyframes, one per location) is rendered once into ``<out>/.bevlab_scale_base/``. Scale scene ``i`` replays
base scene ``log(i) % 4``: its keyframe ego poses, calibration and annotations (the longest of its tracks and
of copies of them moved aside, some split into two instances, to match the real annotation and instance
counts), with new tokens and timestamps. The CAM_FRONT and LIDAR_TOP keyframe files are hard links (one
per record, real-style names under ``samples/``) to the base's files, so every keyframe bevlab reads is a
real, consistent image and sweep; every other ``sample_data`` record (other cameras, sweeps, radars) names
a file of the small pool (the base's images and clouds; radar records a placeholder file, bevlab never reads
radar). The disk cost is the tables (~1.6 GB) and the base (~0.1 GB). Sweep ego poses are interpolated
between keyframes.

Tables are streamed to disk scene by scene (constant memory), one JSON record per line.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bevlab.data.synth.io import write_json
from bevlab.data.synth.nuscenes_writer import TABLES, static_tables
from bevlab.data.synth.presets import SynthParams
from bevlab.data.synth.sensors import matrix_to_quaternion

log = logging.getLogger("bevlab")

TRAINVAL_COUNTS: dict[str, int] = {
    "category": 23,
    "attribute": 8,
    "visibility": 4,
    "instance": 64386,
    "sensor": 12,
    "calibrated_sensor": 10200,
    "ego_pose": 2631083,
    "log": 68,
    "scene": 850,
    "sample": 34149,
    "sample_data": 2631083,
    "sample_annotation": 1166187,
    "map": 4,
}
"""Record counts of nuScenes v1.0-trainval (v1.0 metadata, devkit 1.1/1.2): what
``NuScenes("v1.0-trainval", verbose=True)`` prints when it loads the real tables ("23 category, 8
attribute, 4 visibility, 64386 instance, 12 sensor, 10200 calibrated_sensor, 2631083 ego_pose, 68 log, 850
scene, 34149 sample, 2631083 sample_data, 1166187 sample_annotation, 4 map"), as quoted in many public logs
(e.g. mmdetection3d's ``create_data.py`` output); 850 scenes / 34149 keyframes are also the figures of the
nuScenes paper (Caesar et al., CVPR 2020) and the devkit's ``splits.py`` (700 train + 150 val)."""

CAMERAS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")
RADARS = ("RADAR_FRONT", "RADAR_FRONT_LEFT", "RADAR_FRONT_RIGHT", "RADAR_BACK_LEFT", "RADAR_BACK_RIGHT")
LIDAR = "LIDAR_TOP"
CAMERA_YAW_DEG = {"CAM_FRONT": 0, "CAM_FRONT_RIGHT": -55, "CAM_FRONT_LEFT": 55, "CAM_BACK": 180,
                  "CAM_BACK_LEFT": 110, "CAM_BACK_RIGHT": -110}  # fmt: skip
"""Yaw of each camera relative to CAM_FRONT (the real rig's layout, rounded)."""
CAMERA_FRAMES_PER_KEYFRAME = 6
"""12 Hz cameras: the keyframe and 5 sweeps per 0.5 s keyframe interval."""
LIDAR_FRAMES_PER_KEYFRAME = 10
"""20 Hz LiDAR: the keyframe and 9 sweeps per interval."""
KEYFRAME_US = 500_000
FIRST_TIMESTAMP_US = 1_530_000_000_000_000
BASE_DIR = ".bevlab_scale_base"
BASE_VERSION = "v1.0-base"
MANIFEST = "bevlab_scale.json"
SCALE_VERSION = "2"
"""Bumped when the same arguments would write different tables."""
BASE_PARAMS = SynthParams(
    scenes=4, samples_per_scene=41, image_size=(450, 800), av2_image_size=(512, 388), blocks=(4, 5)
)
"""The base world: one scene per location, enough keyframes for the longest scale scene."""


@dataclass(frozen=True)
class ScaleShape:
    """Record counts of a scale dataroot with ``scenes`` scenes.

    They are the trainval counts scaled by ``scenes / 850``, with at least 4 logs when there are 4 scenes, so
    that every location has scenes.
    """

    scenes: int

    def total(self, table: str) -> int:
        """The trainval record count of ``table`` scaled by ``scenes / 850``, rounded."""
        return int(round(TRAINVAL_COUNTS[table] * self.scenes / TRAINVAL_COUNTS["scene"]))

    @property
    def logs(self) -> int:
        """The number of logs: the scaled count, but at least ``min(scenes, 4)`` (one per location)."""
        return max(min(self.scenes, 4), self.total("log"))

    def expected(self) -> dict[str, int]:
        """The record count of every table this shape writes."""
        fixed = ("category", "attribute", "visibility", "sensor", "map")
        out = {t: TRAINVAL_COUNTS[t] for t in fixed}
        out.update(
            scene=self.scenes,
            log=self.logs,
            calibrated_sensor=12 * self.scenes,
            sample=self.total("sample"),
            sample_data=self.total("sample_data"),
            ego_pose=self.total("sample_data"),
            sample_annotation=self.total("sample_annotation"),
            instance=self.total("instance"),
        )
        return out


def spread(total: int, parts: int) -> list[int]:
    """``total`` split into ``parts`` whole numbers differing by at most one (Bresenham)."""
    return [(i + 1) * total // parts - i * total // parts for i in range(parts)]


def scene_names(scenes: int) -> list[str]:
    """The names of the scale scenes, sorted.

    850 scenes get the official v1.0-trainval names (train + val). Fewer get PON train and val names in the
    ratio of PON's split (at least one of each), so that the default split finds both stages.

    Raises:
        ValueError: ``scenes`` is below 2 or above 850.
    """
    from bevlab.data.splits import pon_split

    if scenes >= TRAINVAL_COUNTS["scene"]:
        if scenes > TRAINVAL_COUNTS["scene"]:
            raise ValueError(f"scale: at most {TRAINVAL_COUNTS['scene']} scenes, got {scenes}")
        from bevlab.data.splits import official_split

        split = official_split("v1.0-trainval")
        return sorted(split["train"] + split["val"])
    pon = pon_split()
    if scenes < 2:
        raise ValueError(f"scale: at least 2 scenes (a train and a val one), got {scenes}")
    n_val = max(1, round(scenes * len(pon["val"]) / (len(pon["train"]) + len(pon["val"]))))
    return sorted(pon["train"][: scenes - n_val] + pon["val"][:n_val])


# ---------------------------------------------------------------------------------------------- the base
@dataclass
class _BaseScene:
    location: str
    samples: list[dict]
    """Keyframes in time order."""
    cam_sd: list[dict]
    lidar_sd: list[dict]
    poses: np.ndarray
    """``(k, 7)`` ego pose per keyframe: x, y, z, qw, qx, qy, qz."""
    calib: dict[str, dict]
    """``CAM_FRONT`` and ``LIDAR_TOP`` calibrated_sensor records."""
    tracks: list[list[tuple[int, dict]]]
    """Per instance: its ``(keyframe index, sample_annotation)`` in time order."""
    categories: list[str]
    """Per instance: its category token."""


def _read(path: Path) -> list[dict]:
    return json.loads(path.read_text())


def load_base(base: Path) -> list[_BaseScene]:
    tables = {t: _read(base / BASE_VERSION / f"{t}.json") for t in TABLES}
    by_token = {t: {r["token"]: r for r in tables[t]} for t in ("log", "sample", "ego_pose", "instance")}
    calib = {r["token"]: r for r in tables["calibrated_sensor"]}
    sensor = {r["token"]: r["channel"] for r in tables["sensor"]}
    keyframe_sd: dict[tuple[str, str], dict] = {}
    for sd in tables["sample_data"]:
        keyframe_sd[(sd["sample_token"], sensor[calib[sd["calibrated_sensor_token"]]["sensor_token"]])] = sd
    anns_by_instance: dict[str, list[dict]] = {}
    for a in tables["sample_annotation"]:
        anns_by_instance.setdefault(a["instance_token"], []).append(a)
    out = []
    for scene in sorted(tables["scene"], key=lambda s: s["name"]):
        samples, token = [], scene["first_sample_token"]
        while token:
            samples.append(by_token["sample"][token])
            token = samples[-1]["next"]
        index = {s["token"]: k for k, s in enumerate(samples)}
        cams = [keyframe_sd[(s["token"], "CAM_FRONT")] for s in samples]
        lidars = [keyframe_sd[(s["token"], LIDAR)] for s in samples]
        poses = np.array(
            [by_token["ego_pose"][sd["ego_pose_token"]]["translation"]
             + by_token["ego_pose"][sd["ego_pose_token"]]["rotation"] for sd in cams]
        )  # fmt: skip
        tracks, categories = [], []
        for inst in tables["instance"]:
            anns = [a for a in anns_by_instance.get(inst["token"], []) if a["sample_token"] in index]
            if anns:
                tracks.append(sorted(((index[a["sample_token"]], a) for a in anns), key=lambda p: p[0]))
                categories.append(inst["category_token"])
        out.append(
            _BaseScene(
                location=by_token["log"][scene["log_token"]]["location"],
                samples=samples,
                cam_sd=cams,
                lidar_sd=lidars,
                poses=poses,
                calib={
                    "CAM_FRONT": calib[cams[0]["calibrated_sensor_token"]],
                    LIDAR: calib[lidars[0]["calibrated_sensor_token"]],
                },
                tracks=tracks,
                categories=categories,
            )  # fmt: skip
        )
    return out


# --------------------------------------------------------------------------------------------- writing
class _Tokens:
    def __init__(self, seed: int):
        self.prefix = f"bevlab-scale/{seed}/"

    def __call__(self, *keys: object) -> str:
        return hashlib.md5((self.prefix + "/".join(map(str, keys))).encode()).hexdigest()


class _TableFiles:
    """One JSON list per table, streamed record by record into temporary files (renamed by ``commit``)."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.files = {t: open(folder / f".{t}.json.tmp", "w") for t in TABLES}  # noqa: SIM115
        self.counts = dict.fromkeys(TABLES, 0)
        for f in self.files.values():
            f.write("[\n")

    def add(self, table: str, records: list[dict]) -> None:
        if not records:
            return
        f = self.files[table]
        if self.counts[table]:
            f.write(",\n")
        f.write(",\n".join(map(json.dumps, records)))
        self.counts[table] += len(records)

    def commit(self) -> None:
        for table, f in self.files.items():
            f.write("\n]\n")
            f.close()
            os.replace(self.folder / f".{table}.json.tmp", self.folder / f"{table}.json")


def _rotation_z(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _quaternion_matrix(q) -> np.ndarray:
    from bevlab.data.labels.frames import rigid_from_nuscenes

    return rigid_from_nuscenes([0.0, 0.0, 0.0], q)[:3, :3]


def _link(src: Path, dst: Path) -> None:
    if not dst.exists():
        os.link(src, dst)


def _radar_placeholder() -> bytes:
    """A PCD v0.7 header of an empty radar cloud (bevlab never reads radar)."""
    return (
        b"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
        b"COUNT 1 1 1\nWIDTH 0\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA binary\n"
    )


class _SceneWriter:
    """The rows of one scale scene (see the module docstring)."""

    def __init__(self, root: Path, base: list[_BaseScene], shape: ScaleShape, seed: int):
        self.root, self.base, self.shape, self.seed = root, base, shape, seed
        self.tok = _Tokens(seed)
        n = shape.scenes
        self.names = scene_names(n)
        self.keyframes = spread(shape.total("sample"), n)
        self.first_sample = np.concatenate([[0], np.cumsum(self.keyframes)])
        self.annotations = spread(shape.total("sample_annotation"), n)
        self.instances = spread(shape.total("instance"), n)
        fixed = (len(CAMERAS) * CAMERA_FRAMES_PER_KEYFRAME + LIDAR_FRAMES_PER_KEYFRAME) * shape.total(
            "sample"
        )
        self.radar_per_sample = spread(shape.total("sample_data") - fixed, shape.total("sample"))
        self.log_of = [i * shape.logs // n for i in range(n)]
        self.sensor = {ch: r["token"] for ch, r in _sensor_records().items()}

    def log_token(self, log_index: int) -> str:
        return self.tok("log", log_index)

    def base_of(self, i: int) -> _BaseScene:
        return self.base[self.log_of[i] % len(self.base)]

    def logfile(self, log_index: int) -> str:
        return f"bevscale-{self.seed}-log{log_index:03d}"

    def log_record(self, log_index: int) -> dict:
        scene = next(i for i, lg in enumerate(self.log_of) if lg == log_index)
        return {
            "token": self.log_token(log_index),
            "logfile": self.logfile(log_index),
            "vehicle": "bevscale",
            "date_captured": time.strftime("%Y-%m-%d", time.gmtime(self.t0(scene) / 1e6)),
            "location": self.base_of(scene).location,
        }

    def t0(self, i: int) -> int:
        return FIRST_TIMESTAMP_US + i * 3_600_000_000

    def scene(self, i: int) -> dict[str, list[dict]]:
        b, k_count, tok = self.base_of(i), self.keyframes[i], self.tok
        rows: dict[str, list[dict]] = {t: [] for t in TABLES}
        samples = [tok("sample", i, k) for k in range(k_count)]
        ts = [self.t0(i) + k * KEYFRAME_US for k in range(k_count)]
        for k in range(k_count):
            rows["sample"].append(
                {"token": samples[k], "timestamp": ts[k], "prev": samples[k - 1] if k else "",
                 "next": samples[k + 1] if k + 1 < k_count else "", "scene_token": tok("scene", i)}
            )  # fmt: skip
        calib = self._calibration(i, b)
        rows["calibrated_sensor"] = list(calib.values())
        for channel in (*CAMERAS, LIDAR, *RADARS):
            self._channel(i, b, channel, calib[channel]["token"], samples, ts, rows)
        self._annotations(i, b, samples, rows)
        rows["scene"].append(
            {"token": tok("scene", i), "log_token": self.log_token(self.log_of[i]), "nbr_samples": k_count,
             "first_sample_token": samples[0], "last_sample_token": samples[-1], "name": self.names[i],
             "description": f"bevlab scale dataroot, seed {self.seed}, replays base scene at {b.location}"}
        )  # fmt: skip
        return rows

    def _calibration(self, i: int, b: _BaseScene) -> dict[str, dict]:
        front = b.calib["CAM_FRONT"]
        front_r = _quaternion_matrix(front["rotation"])
        out = {}
        for cam in CAMERAS:
            rz = _rotation_z(CAMERA_YAW_DEG[cam])
            out[cam] = {
                "token": self.tok("calibrated_sensor", i, cam), "sensor_token": self.sensor[cam],
                "translation": (rz @ np.asarray(front["translation"])).tolist(),
                "rotation": matrix_to_quaternion(rz @ front_r).tolist(),
                "camera_intrinsic": front["camera_intrinsic"],
            }  # fmt: skip
        lidar = b.calib[LIDAR]
        out[LIDAR] = {**lidar, "token": self.tok("calibrated_sensor", i, LIDAR),
                      "sensor_token": self.sensor[LIDAR]}  # fmt: skip
        for r, radar in enumerate(RADARS):
            yaw = (0, 90, -90, 150, -150)[r]
            out[radar] = {
                "token": self.tok("calibrated_sensor", i, radar), "sensor_token": self.sensor[radar],
                "translation": (_rotation_z(yaw) @ np.array([2.0, 0.0, 0.5])).tolist(),
                "rotation": matrix_to_quaternion(_rotation_z(yaw)).tolist(), "camera_intrinsic": [],
            }  # fmt: skip
        return out

    def _frames(self, i: int, channel: str, k_count: int) -> list[int]:
        """Frames of ``channel`` in each keyframe interval (the keyframe first)."""
        if channel in CAMERAS:
            return [CAMERA_FRAMES_PER_KEYFRAME] * k_count
        if channel == LIDAR:
            return [LIDAR_FRAMES_PER_KEYFRAME] * k_count
        r = RADARS.index(channel)
        first = int(self.first_sample[i])
        return [spread(self.radar_per_sample[first + k], len(RADARS))[r] for k in range(k_count)]

    def _channel(self, i, b: _BaseScene, channel, calib_token, samples, ts, rows) -> None:
        k_count, tok = len(samples), self.tok
        per = self._frames(i, channel, k_count)
        total = sum(per)
        tokens = [tok("sample_data", i, channel, j) for j in range(total)]
        cam = channel in CAMERAS
        h, w = (b.cam_sd[0]["height"], b.cam_sd[0]["width"]) if cam else (0, 0)
        fmt = "jpg" if cam else "pcd"
        j = 0
        for k in range(k_count):
            here, there = b.poses[k], b.poses[min(k + 1, len(b.poses) - 1)]
            for f in range(per[k]):
                t = ts[k] + f * KEYFRAME_US // per[k]
                key = f == 0
                if key and channel in ("CAM_FRONT", LIDAR):
                    src = b.cam_sd[k] if channel == "CAM_FRONT" else b.lidar_sd[k]
                    ext = "jpg" if cam else "pcd.bin"
                    filename = f"samples/{channel}/{self.logfile(self.log_of[i])}__{channel}__{t}.{ext}"
                    _link(self.root / BASE_DIR / src["filename"], self.root / filename)
                elif cam or channel == LIDAR:
                    src = b.cam_sd[(k + f) % len(b.cam_sd)] if cam else b.lidar_sd[(k + f) % len(b.lidar_sd)]
                    filename = f"{BASE_DIR}/{src['filename']}"
                else:
                    filename = f"{BASE_DIR}/radar/{channel}.pcd"
                a = f / per[k]
                xyz = ((1 - a) * here[:3] + a * there[:3]).tolist()
                rows["ego_pose"].append(
                    {"token": tokens[j], "timestamp": t, "rotation": here[3:].tolist(), "translation": xyz}
                )
                rows["sample_data"].append(
                    {"token": tokens[j], "sample_token": samples[k], "ego_pose_token": tokens[j],
                     "calibrated_sensor_token": calib_token, "timestamp": t, "fileformat": fmt,
                     "is_key_frame": key, "height": h, "width": w, "filename": filename,
                     "prev": tokens[j - 1] if j else "", "next": tokens[j + 1] if j + 1 < total else ""}
                )  # fmt: skip
                j += 1

    def _annotations(self, i: int, b: _BaseScene, samples: list[str], rows) -> None:
        """Fill the ``instance`` and ``sample_annotation`` rows of scale scene ``i`` from base scene ``b``.

        The longest of the base tracks and of their copies moved by multiples of (37, -23) m, holding
        ``annotations[i]`` boxes (the last one cut short): as few tracks as that takes (within 3 % of the real
        instance count at full size, where the old order, copies only after every base track, was 3.1 %
        over), then split into ``instances[i]`` instances.
        """
        k_count, want_anns, want_inst = len(samples), self.annotations[i], self.instances[i]
        rng = np.random.default_rng([self.seed, i])
        tracks: list[tuple[str, list[tuple[int, dict]]]] = []
        draw = rng.permutation(len(b.tracks))
        length = {t: len([p for p in b.tracks[t] if p[0] < k_count]) for t in draw}
        # longest tracks first (ties in random order), over the base tracks and their copies (moved by
        # multiples of (37, -23) m, for a base scene with too few boxes): the fewest instances
        count, order = 0, sorted(((copy, t) for copy in range(8) for t in draw), key=lambda c: -length[c[1]])
        for copy, t in order:
            track = [p for p in b.tracks[t] if p[0] < k_count][: want_anns - count]
            if copy:
                shift = np.array([37.0, -23.0, 0.0]) * copy
                track = [(k, {**a, "translation": (np.asarray(a["translation"]) + shift).tolist()})
                         for k, a in track]  # fmt: skip
            if track:
                tracks.append((b.categories[t], track))
                count += len(track)
            if count >= want_anns:
                break
        while len(tracks) < want_inst:
            longest = max(range(len(tracks)), key=lambda n: len(tracks[n][1]))
            cat, track = tracks[longest]
            if len(track) < 2:
                break
            half = len(track) // 2
            tracks[longest] = (cat, track[:half])
            tracks.append((cat, track[half:]))
        by_sample: list[list[dict]] = [[] for _ in range(k_count)]
        for n, (cat, track) in enumerate(tracks):
            inst = self.tok("instance", i, n)
            toks = [self.tok("sample_annotation", i, n, m) for m in range(len(track))]
            for m, (k, a) in enumerate(track):
                by_sample[k].append(
                    {**a, "token": toks[m], "sample_token": samples[k], "instance_token": inst,
                     "prev": toks[m - 1] if m else "", "next": toks[m + 1] if m + 1 < len(track) else ""}
                )  # fmt: skip
            rows["instance"].append(
                {"token": inst, "category_token": cat, "nbr_annotations": len(track),
                 "first_annotation_token": toks[0], "last_annotation_token": toks[-1]}
            )  # fmt: skip
        rows["sample_annotation"] = [a for anns in by_sample for a in anns]


def _sensor_records() -> dict[str, dict]:
    from bevlab.data.synth.nuscenes_writer import _fixed_token

    modality = {**dict.fromkeys(CAMERAS, "camera"), LIDAR: "lidar", **dict.fromkeys(RADARS, "radar")}
    return {ch: {"token": _fixed_token("sensor", ch), "channel": ch, "modality": m}
            for ch, m in modality.items()}  # fmt: skip


# ------------------------------------------------------------------------------------------- the command
def _identity(shape: ScaleShape, seed: int, version: str, base: SynthParams) -> dict:
    return {"generator": "bevlab.data.synth.scale", "scale_version": SCALE_VERSION, "scenes": shape.scenes,
            "seed": seed, "version": version, "base": base.to_dict()}  # fmt: skip


def keyframe_tokens(scenes: int, seed: int = 0) -> list[list[str]]:
    """Per scene (in :func:`scene_names` order), the CAM_FRONT keyframe sample_data tokens.

    They are the tokens that a scale dataroot of ``scenes`` scenes holds, computed without reading its tables.
    """
    tok = _Tokens(seed)
    counts = spread(ScaleShape(scenes).total("sample"), scenes)
    return [[tok("sample_data", i, "CAM_FRONT", CAMERA_FRAMES_PER_KEYFRAME * k) for k in range(n)]
            for i, n in enumerate(counts)]  # fmt: skip


def base_scene_of(scenes: int) -> list[int]:
    """Per scene: the index of the base scene it replays."""
    logs = ScaleShape(scenes).logs
    return [(i * logs // scenes) % BASE_PARAMS.scenes for i in range(scenes)]


def write_scale(
    out: str | Path,
    scenes: int = TRAINVAL_COUNTS["scene"],
    seed: int = 0,
    version: str = "v1.0-trainval",
    workers: int = 1,
    progress: bool = False,
    base_from: str | Path | None = None,
    base_params: SynthParams = BASE_PARAMS,
) -> dict[str, int]:
    """Write the scale dataroot (see the module docstring) and return its record counts per table.

    A finished folder with the same arguments is kept as it is; an unfinished one is rewritten (the base
    world resumes); another folder that is not empty is refused. ``base_from``: another scale dataroot (same
    seed, same filesystem) whose base world is hard-linked instead of rendered again. ``base_params``: the
    base world (4 scenes, one per location, at least 41 keyframes; tests use tiny images).
    """
    from bevlab.data.synth.runner import SynthError, generate

    root = Path(out)
    shape = ScaleShape(int(scenes))
    names = scene_names(shape.scenes)  # checks the count
    if base_params.scenes != BASE_PARAMS.scenes or base_params.samples_per_scene < 41:
        raise ValueError("scale: the base world needs 4 scenes of at least 41 keyframes")
    identity = _identity(shape, seed, version, base_params)
    manifest = root / MANIFEST
    if manifest.is_file():
        found = json.loads(manifest.read_text())
        if {k: found.get(k) for k in identity} != identity:
            raise SynthError(f"scale: --out {root} holds a scale dataroot made with other arguments")
        if found.get("complete"):
            return found["counts"]
    elif root.exists() and any(p.name != BASE_DIR for p in root.iterdir()):
        raise SynthError(f"scale: --out {root} is not empty and was not written by the scale generator")
    root.mkdir(parents=True, exist_ok=True)
    write_json(manifest, {**identity, "complete": False}, indent=2)
    start = time.perf_counter()
    if base_from is not None and not (root / BASE_DIR).exists():
        shutil.copytree(Path(base_from) / BASE_DIR, root / BASE_DIR, copy_function=os.link)
    generate(root / BASE_DIR, "nuscenes", base_params, seed=seed, version=BASE_VERSION, workers=workers,
             progress=progress)  # fmt: skip
    log.info("scale: base world ready (%.0f s)", time.perf_counter() - start)
    base = load_base(root / BASE_DIR)
    (root / BASE_DIR / "radar").mkdir(exist_ok=True)
    for radar in RADARS:
        (root / BASE_DIR / "radar" / f"{radar}.pcd").write_bytes(_radar_placeholder())
    for folder in ("samples/CAM_FRONT", f"samples/{LIDAR}", "maps/expansion"):
        (root / folder).mkdir(parents=True, exist_ok=True)
    base_maps = {r["log_tokens"][0]: r for r in _read(root / BASE_DIR / BASE_VERSION / "map.json")}
    base_logs = {r["token"]: r["location"] for r in _read(root / BASE_DIR / BASE_VERSION / "log.json")}
    writer = _SceneWriter(root, base, shape, seed)
    tables = _TableFiles(root / version)
    statics = static_tables()
    for name in ("category", "attribute", "visibility"):
        tables.add(name, statics[name])
    tables.add("sensor", list(_sensor_records().values()))
    tables.add("log", [writer.log_record(lg) for lg in range(shape.logs)])
    maps = []
    for log_token, record in sorted(base_maps.items(), key=lambda kv: base_logs[kv[0]]):
        location = base_logs[log_token]
        src = root / BASE_DIR / record["filename"]
        _link(src, root / record["filename"])
        _link(root / BASE_DIR / "maps" / "expansion" / f"{location}.json",
              root / "maps" / "expansion" / f"{location}.json")  # fmt: skip
        logs = [writer.log_token(lg) for lg in range(shape.logs) if base[lg % len(base)].location == location]
        maps.append({**record, "log_tokens": logs})
    tables.add("map", maps)
    for i in _progress(range(shape.scenes), progress, f"scale tables ({shape.scenes} scenes)"):
        rows = writer.scene(i)
        for table in ("scene", "sample", "sample_data", "ego_pose", "calibrated_sensor", "instance",
                      "sample_annotation"):  # fmt: skip
            tables.add(table, rows[table])
    tables.commit()
    assert len(names) == shape.scenes
    write_json(manifest, {**identity, "complete": True, "counts": tables.counts}, indent=2)
    log.info("scale: %s written (%.0f s)", root / version, time.perf_counter() - start)
    return tables.counts


def _progress(items: range, enabled: bool, description: str) -> Iterator[int]:
    if not enabled:
        yield from items
        return
    from rich.progress import track

    yield from track(items, description=description)


def remove_scale(out: str | Path) -> None:
    """Delete a scale dataroot (only a folder with the scale manifest)."""
    root = Path(out)
    if not (root / MANIFEST).is_file():
        raise ValueError(f"{root} is not a scale dataroot (no {MANIFEST})")
    shutil.rmtree(root)


__all__ = [
    "TRAINVAL_COUNTS",
    "ScaleShape",
    "base_scene_of",
    "keyframe_tokens",
    "scene_names",
    "spread",
    "write_scale",
]

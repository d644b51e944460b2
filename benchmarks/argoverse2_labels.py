"""Speed of ``bevlab prepare argoverse2`` on real-sized inputs, and of Argoverse 2 clips.

Labels: the real Argoverse 2 sample log (../shared/fixtures/av2 or $BEVLAB_FIXTURES: ~99,000-point sweeps,
81 cuboids a sweep, a Pittsburgh intersection's vector map) with placeholder images (the log has none),
labelled ``--repeat`` times; prints camera frames per second on one core and the one-off cost of opening a
log. Clips: evaluation clips of the built-in synthetic Argoverse 2 world (generated on first use
into synthetic-av2 of the data home), frames per second at the data module's default size.

    PYTHONPATH=$PWD python benchmarks/argoverse2_labels.py [--repeat 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

LOG = "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"


def label_speed(repeat: int) -> None:
    import torch

    from bevlab.data.labels.argoverse2 import Av2Log, log_frames, prepare_argoverse2
    from bevlab.geometry import BEVGrid
    from tests.av2_fixture import mirror_with_placeholder_images

    fixtures = Path(os.environ.get("BEVLAB_FIXTURES", REPO.parent / "shared" / "fixtures"))
    src = fixtures / "av2" / "sensor" / "val"
    if not (src / LOG).is_dir():
        print(f"labels: the real Argoverse 2 log is not at {src / LOG}; skipped")
        return
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sensor"
        mirror_with_placeholder_images(src, root / "val", LOG)
        start = time.perf_counter()
        data = Av2Log(root / "val", LOG, "ring_front_center")
        frames = log_frames(root / "val", LOG, "ring_front_center")
        data.map_polygons, data.cuboids(frames[0].lidar_ts)  # noqa: B018 (load the map and annotations)
        opened = time.perf_counter() - start
        grid = BEVGrid()
        start = time.perf_counter()
        for _ in range(repeat):
            for frame in frames:
                labels = data.render(frame, grid)
                labels.pon_file(), labels.bevlab_file()
        per_frame = (time.perf_counter() - start) / (repeat * len(frames))
        start = time.perf_counter()
        prepare_argoverse2(root, "val", Path(tmp) / "labels", every=1, progress=False)
        command = time.perf_counter() - start
    print(f"labels: opening the log (av2 imports, poses, calibration, map, annotations): {opened:.2f} s")
    print(
        f"labels: {1 / per_frame:.1f} camera frames / s on one core ({per_frame * 1000:.0f} ms each: "
        f"LiDAR sweep, 81 cuboids, map polygons, FOV, occlusion, two PNGs)"
    )
    print(f"labels: the whole command on the 2-sweep log (folder, manifest, statistics): {command:.2f} s")


def clip_speed(batches: int) -> None:
    import torch

    from bevlab.data import Argoverse2DataModule

    torch.set_num_threads(1)
    dm = Argoverse2DataModule(batch_size=1, augment=False)
    dm.prepare_data()  # the built-in world, generated on first use (in the data home)
    ds = dm.dataset("val")
    ds[0]
    start = time.perf_counter()
    n = min(batches, len(ds))
    for i in range(n):
        ds[i]
    seconds = (time.perf_counter() - start) / n
    frames = dm.eval_clips.num_frames
    print(
        f"clips: {1 / seconds:.1f} evaluation clips / s ({frames} frames at {dm.image_size}, "
        f"{frames / seconds:.0f} frames / s, one core)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeat", type=int, default=10, help="label the log this many times")
    parser.add_argument("--clips", type=int, default=16, help="clips to load")
    args = parser.parse_args()
    label_speed(args.repeat)
    clip_speed(args.clips)


if __name__ == "__main__":
    main()

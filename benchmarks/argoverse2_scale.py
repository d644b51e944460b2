"""bevlab at Argoverse 2 sensor-dataset scale: data module start-up and DataLoader worker memory.

    nice -n 5 env OMP_NUM_THREADS=1 python benchmarks/argoverse2_scale.py --root /work/data/av2scale/w \\
        [--logs 700] [--val-logs 150] [--small-logs 70] [--batches 200] [--workers 0 2 4] \\
        [--skip generate av2 loading] [--json out.json]

On a scale root (:mod:`bevlab.data.synth.av2_scale`, written into ``<root>/full`` when missing: 700 train and
150 val logs of 156 sweeps at 10 Hz and 312 images per ring camera at 20 Hz, files hard-linked from a base
world, label folders hard-linked from the base's labels) it measures, each in a fresh process:

- ``av2``: ``AV2SensorDataLoader(train, train)`` (av2's own index of the split, what a user of av2 waits
  for): wall time and peak RSS.
- ``loading``: ``Argoverse2DataModule.setup`` (bound 60 s) in a data home of its own (``<root>/../data-home``)
  whose index cache is emptied first, so the first ``setup`` indexes every log and writes the cache; a second
  ``setup`` in the same process, which reads it; one in a new process (what a later run or a DDP process
  pays; the imports before it are timed apart); the first training batch,
  then RSS and USS of the main process and of each DataLoader worker after ``--batches`` batches with 0, 2, 4
  workers, on the full root and on a small root of ``--small-logs`` train logs (and a proportional val
  split) of the same shape: a worker's USS must not grow with the dataset (bound: full <= small + 64 MiB).

Prints every figure next to its bound and the load average. Helpers (memory, process trees, rows) are
``benchmarks/nuscenes_scale.py``'s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.nuscenes_scale import (  # noqa: E402
    ROWS,
    SETUP_BOUND_S,
    USS_GROWTH_BOUND_MB,
    _ok,
    load_average,
    measure_batches,
    report_batches,
    row,
)
from benchmarks.nuscenes_scale import run_child as nuscenes_run_child  # noqa: E402


def run_child(args: list[str]) -> dict:
    """This script's ``--child`` mode in a fresh process (:func:`benchmarks.nuscenes_scale.run_child`)."""
    return nuscenes_run_child(args, script=__file__)


# ------------------------------------------------------------------------------------------- child modes
def data_home(root: str | Path) -> Path:
    """The data home of the children on ``root`` (only the index cache is in it)."""
    return Path(root).parent / "data-home"


def child(argv: list[str]) -> None:
    mode, root = argv[0], argv[1]
    if mode == "av2":
        start = time.perf_counter()
        from av2.datasets.sensor.av2_sensor_dataloader import AV2SensorDataLoader

        loader = AV2SensorDataLoader(Path(root) / "train", Path(root) / "train")
        print(json.dumps({"seconds": time.perf_counter() - start, "cpu": time.process_time(),
                          "logs": len(loader.get_log_ids())}))  # fmt: skip
    elif mode == "setup":
        start = time.perf_counter()
        from bevlab.data.argoverse2 import Argoverse2DataModule

        imports, cpu = time.perf_counter() - start, time.process_time()
        os.environ["BEVLAB_DATA"] = str(data_home(root))
        start = time.perf_counter()
        Argoverse2DataModule(root=root, num_workers=0, batch_size=2).setup("fit")
        print(json.dumps({"seconds": time.perf_counter() - start, "cpu": time.process_time() - cpu,
                          "imports_s": imports}))  # fmt: skip
    elif mode == "loading":
        loading_child(root, int(argv[2]), [int(w) for w in argv[3].split(",")])
    else:
        raise SystemExit(f"unknown child mode {mode}")


def loading_child(root: str, batches: int, workers: list[int]) -> None:
    import gc

    import torch

    from bevlab.data.argoverse2 import Argoverse2DataModule

    torch.set_num_threads(1)
    home = data_home(root)  # the index cache's home: emptied, so the first setup indexes every log
    shutil.rmtree(home / "index", ignore_errors=True)
    os.environ["BEVLAB_DATA"] = str(home)
    out: dict = {}
    start = time.perf_counter()
    dm = Argoverse2DataModule(root=root, num_workers=0, batch_size=2)
    dm.setup("fit")
    out["setup_s"] = time.perf_counter() - start
    out["setup_cpu_s"] = time.process_time()
    del dm
    gc.collect()
    start, cpu = time.perf_counter(), time.process_time()
    dm = Argoverse2DataModule(root=root, num_workers=0, batch_size=2)
    dm.setup("fit")
    out["setup_again_s"] = time.perf_counter() - start
    out["setup_again_cpu_s"] = time.process_time() - cpu
    out["train_clips"] = len(dm.dataset("train"))
    out["train_logs"] = len(dm.dataset("train").scenes)
    out["train_frames"] = sum(len(v) for v in dm.dataset("train").scenes.values())
    measure_batches(dm, batches, workers, out)
    print(json.dumps(out))


# ------------------------------------------------------------------------------------------------ steps
def generate(root: Path, logs: int, val_logs: int, base_from: Path | None = None) -> None:
    from bevlab.data.synth.av2_scale import write_av2_scale

    start, cpu = time.perf_counter(), time.process_time()
    counts = write_av2_scale(root, logs=logs, val_logs=val_logs, workers=2, base_from=base_from)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    row(f"generate/keep {root.name} ({logs} + {val_logs} logs)", f"{wall:.0f} s (CPU {cpu:.0f} s)", "minutes")
    size = subprocess.run(["du", "-sh", str(root), f"{root}-labels"], capture_output=True, text=True).stdout
    row(f"  disk of {root.name} and its labels", " + ".join(ln.split()[0] for ln in size.splitlines()),
        "a few GB")  # fmt: skip
    per = counts["per_log"]
    row("  per log: sweeps, images per ring camera, pose rows",
        f"{per['sweeps']}, {per['images'] // 7}, {per['poses']}", "real: ~156, ~312, 2706 (sample log)")
    row("  labelled frames (every 5th sweep)", json.dumps(counts.get("labelled_frames")), "")


def av2_load(root: Path) -> None:
    r = run_child(["av2", str(root)])
    row(f"AV2SensorDataLoader(train) ({r['logs']} logs)",
        f"{r['seconds']:.1f} s (CPU {r['cpu']:.1f} s), peak RSS {r['peak_rss_mb']:.0f} MiB", "")  # fmt: skip


def loading(root: Path, batches: int, workers: list[int], tag: str) -> dict:
    r = run_child(["loading", str(root), str(batches), ",".join(map(str, workers))])
    row(f"[{tag}] Argoverse2DataModule.setup ({r['train_logs']} train logs, {r['train_frames']} frames, "
        f"{r['train_clips']} clips)", f"{r['setup_s']:.1f} s (CPU incl. imports {r['setup_cpu_s']:.1f} s)",
        f"< {SETUP_BOUND_S:.0f} s", _ok(r["setup_s"] < SETUP_BOUND_S))  # fmt: skip
    row(f"[{tag}] setup again (reads the index cache; warm file cache)",
        f"{r['setup_again_s']:.1f} s (CPU {r['setup_again_cpu_s']:.1f} s)",
        f"< {SETUP_BOUND_S:.0f} s", _ok(r["setup_again_s"] < SETUP_BOUND_S))  # fmt: skip
    fresh = run_child(["setup", str(root)])
    r["setup_new_process"] = fresh
    row(f"[{tag}] setup in a new process (reads the index cache)",
        f"{fresh['seconds']:.1f} s (CPU {fresh['cpu']:.1f} s; imports before it {fresh['imports_s']:.1f} s)",
        f"< {SETUP_BOUND_S:.0f} s",
        _ok(fresh["seconds"] < SETUP_BOUND_S))  # fmt: skip
    row(f"[{tag}] peak RSS of the process (setups, batches)", f"{r['peak_rss_mb']:.0f} MiB", "")
    report_batches(r, batches, tag)
    return r


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(sys.argv[2:])
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, required=True, help="work folder (the scale roots and their labels)")
    p.add_argument("--logs", type=int, default=700)
    p.add_argument("--val-logs", type=int, default=150)
    p.add_argument("--small-logs", type=int, default=70)
    p.add_argument("--batches", type=int, default=200)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2, 4])
    p.add_argument("--skip", nargs="*", default=[], choices=["generate", "av2", "loading"])
    p.add_argument("--json", type=Path, default=None)
    cfg = p.parse_args()
    skip = set(cfg.skip)
    full = cfg.root / "full"
    small_val = max(1, round(cfg.small_logs * cfg.val_logs / cfg.logs))
    small = cfg.root / f"small-{cfg.small_logs}"
    print(f"Argoverse 2 scale benchmark, {os.cpu_count()} CPUs, load {load_average()}", flush=True)
    if "generate" not in skip:
        generate(full, cfg.logs, cfg.val_logs)
        if "loading" not in skip:
            generate(small, cfg.small_logs, small_val, base_from=full)
    if "av2" not in skip:
        av2_load(full)
    results = {}
    if "loading" not in skip:
        results["small"] = loading(small, cfg.batches, cfg.workers, f"{cfg.small_logs} logs")
        results["full"] = loading(full, cfg.batches, cfg.workers, f"{cfg.logs} logs")
        for w in cfg.workers:
            a = results["small"]["workers"][str(w)]["workers"]
            b = results["full"]["workers"][str(w)]["workers"]
            if a and b:
                grow = max(x["uss"] for x in b) - max(x["uss"] for x in a)
                row(f"worker USS growth {cfg.small_logs} -> {cfg.logs} logs ({w} workers)",
                    f"{grow:+.0f} MiB", f"<= {USS_GROWTH_BOUND_MB:.0f} MiB",
                    _ok(grow <= USS_GROWTH_BOUND_MB))  # fmt: skip
    print(f"load {load_average()}", flush=True)
    if cfg.json:
        cfg.json.write_text(json.dumps({"rows": ROWS, "results": results}, indent=2))


if __name__ == "__main__":
    main()

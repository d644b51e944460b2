"""bevlab at nuScenes v1.0-trainval scale: table loading, data module start-up, worker memory, labels.

    nice -n 19 env OMP_NUM_THREADS=1 python benchmarks/nuscenes_scale.py --root /work/data/scale \\
        [--scenes 850] [--small-scenes 85] [--prepare-scenes 85] [--batches 200] [--workers 0 2 4] \\
        [--skip generate load prepare resume loading] [--json out.json]

On a scale dataroot (:mod:`bevlab.data.synth.scale`, written into ``<root>/trainval`` when missing: the real
tables' record counts, images and sweeps shared) it measures, each in a fresh process:

- ``load``: ``NuScenes(version, dataroot)`` (nuscenes-devkit) and bevlab's devkit-free
  :class:`~bevlab.data.labels.nuscenes_tables.NuScenesTables` (all tables, and what ``setup`` reads: the seven
  of a camera index, CAM_FRONT keyframes only): wall time and peak RSS.
- ``prepare``: ``bevlab prepare nuscenes`` (CAM_FRONT) over ``--prepare-scenes`` scenes (every k-th scene,
  a stated fraction; keyframes/s extrapolated to all keyframes) with 1 and 2 processes, and over a tenth of
  them: peak memory of the process tree (sum of USS) must not grow with the keyframes labelled.
- ``resume``: the same command killed (SIGKILL) half-way, then run again: it must keep the files written and
  finish the rest.
- ``loading``: ``NuScenesDataModule.setup`` (bound 60 s), the first training batch, then RSS and USS (unique
  set size, ``/proc/<pid>/smaps_rollup``) of the main process and of each DataLoader worker after
  ``--batches`` batches with 0, 2, 4 workers, on the full root and on a small root of ``--small-scenes``
  scenes of the same shape: a worker's USS must not grow with the dataset (bound: full <= small + 64 MiB).

Label folders for ``loading``: the scenes ``prepare`` labelled, and for every other scene hard links to the
labels of a labelled scene that replays the same base scene (a benchmark fixture: the static classes are the
right ones, the objects those of the other scene). Prints every figure next to its bound and the load
average.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VERSION = "v1.0-trainval"
SETUP_BOUND_S = 60.0
USS_GROWTH_BOUND_MB = 64.0
ROWS: list[tuple[str, str, str, str]] = []


def load_average() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def row(what: str, figure: str, bound: str = "", verdict: str = "") -> None:
    ROWS.append((what, figure, bound, verdict))
    print(f"{what:<58} {figure:<34} {bound:<22} {verdict}  (load {load_average()})", flush=True)


# ----------------------------------------------------------------------------------------------- memory
def memory_mb(pid: int) -> dict[str, float]:
    """``rss``, ``pss`` and ``uss`` (private clean + dirty) of a process in MiB (from smaps_rollup)."""
    fields: dict[str, float] = {}
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                parts = line.split()
                if len(parts) >= 3 and parts[2] == "kB":
                    fields[parts[0].rstrip(":")] = int(parts[1]) / 1024
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return {"rss": 0.0, "pss": 0.0, "uss": 0.0}
    uss = fields.get("Private_Clean", 0.0) + fields.get("Private_Dirty", 0.0)
    return {"rss": fields.get("Rss", 0.0), "pss": fields.get("Pss", 0.0), "uss": uss}


def children(pid: int) -> list[int]:
    """Direct children of ``pid``."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except FileNotFoundError:
        return []
    return [int(p) for p in text.split()]


def tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children(p)
    return out


class TreePeak:
    """Polls a process tree: peak sum of USS, peak RSS of the root process."""

    def __init__(self, pid: int, every: float = 0.2):
        self.pid, self.every = pid, every
        self.peak_uss = self.peak_rss = self.peak_pss = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            mems = [memory_mb(p) for p in tree(self.pid)]
            self.peak_uss = max(self.peak_uss, sum(m["uss"] for m in mems))
            self.peak_pss = max(self.peak_pss, sum(m["pss"] for m in mems))
            self.peak_rss = max(self.peak_rss, mems[0]["rss"] if mems else 0.0)
            self._stop.wait(self.every)

    def stop(self) -> TreePeak:
        self._stop.set()
        self._thread.join()
        return self


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}


def cpu_of_children() -> float:
    """User + system CPU seconds of the waited-for child processes so far."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_child(args: list[str], script: str = __file__) -> dict:
    """A ``--child`` mode of ``script`` (this one by default) in a fresh process; its last line is JSON."""
    start, cpu = time.perf_counter(), cpu_of_children()
    proc = subprocess.Popen([sys.executable, script, "--child", *args], env=env(), stdout=subprocess.PIPE,
                            text=True)  # fmt: skip
    peak = TreePeak(proc.pid)
    out, _ = proc.communicate()
    peak.stop()
    if proc.returncode != 0:
        raise SystemExit(f"child {args} failed (exit {proc.returncode})")
    result = json.loads(out.strip().splitlines()[-1])
    result.update(wall_s=time.perf_counter() - start, peak_tree_uss_mb=peak.peak_uss,
                  peak_rss_mb=peak.peak_rss,
                  cpu_s=cpu_of_children() - cpu)  # fmt: skip
    return result


# ------------------------------------------------------------------------------------------- child modes
def child(argv: list[str]) -> None:
    mode, root = argv[0], argv[1]
    if mode == "load-devkit":
        start = time.perf_counter()
        from bevlab.data.nuscenes_records import load_nuscenes

        nusc = load_nuscenes(root, VERSION)
        counts = {t: len(getattr(nusc, t)) for t in nusc.table_names}
        print(
            json.dumps({"seconds": time.perf_counter() - start, "cpu": time.process_time(), "counts": counts})
        )
    elif mode == "load-tables":
        start = time.perf_counter()
        from bevlab.data.nuscenes_records import load_tables

        load_tables(root, VERSION)
        print(json.dumps({"seconds": time.perf_counter() - start, "cpu": time.process_time()}))
    elif mode == "load-keyframes":  # what NuScenesDataModule.setup reads for a CAM_FRONT index
        start = time.perf_counter()
        from bevlab.data.labels.nuscenes_tables import CAMERA_INDEX_TABLES
        from bevlab.data.nuscenes_records import load_tables

        nusc = load_tables(root, VERSION, CAMERA_INDEX_TABLES, keyframes_only=True, channels=["CAM_FRONT"])
        counts = {t: len(getattr(nusc, t)) for t in ("sample_data", "ego_pose")}
        seconds = time.perf_counter() - start
        print(json.dumps({"seconds": seconds, "cpu": time.process_time(), "counts": counts}))
    elif mode == "loading":
        loading_child(root, argv[2], int(argv[3]), [int(w) for w in argv[4].split(",")])
    else:
        raise SystemExit(f"unknown child mode {mode}")


def measure_batches(dm, batches: int, workers: list[int], out: dict) -> None:
    """Into ``out``: memory after setup, the first batch, then ``batches`` batches with each worker count
    (seconds, RSS / USS of the main process and of each worker)."""
    import gc

    gc.collect()
    out["main_after_setup"] = memory_mb(os.getpid())
    start = time.perf_counter()
    next(iter(dm.train_dataloader()))
    out["first_batch_s"] = time.perf_counter() - start
    out["workers"] = {}
    for w in workers:
        dm.num_workers = w
        loader = dm.train_dataloader()
        it = iter(loader)
        start = time.perf_counter()
        for _ in range(batches):
            next(it)
        seconds = time.perf_counter() - start
        out["workers"][str(w)] = {
            "seconds": seconds,
            "main": memory_mb(os.getpid()),
            "workers": [memory_mb(p) for p in children(os.getpid())],
        }
        del it, loader
        gc.collect()
        time.sleep(1.0)


def report_batches(r: dict, batches: int, tag: str) -> None:
    """The rows of :func:`measure_batches`' figures (and the child's CPU) of one root."""
    m = r["main_after_setup"]
    row(f"[{tag}] main process after setup", f"RSS {m['rss']:.0f} MiB, USS {m['uss']:.0f} MiB", "")
    row(f"[{tag}] first training batch", f"{r['first_batch_s']:.2f} s", "")
    row(f"[{tag}] CPU of the whole child (setups, batches)", f"{r['cpu_s']:.0f} s", "")
    for w, res in r["workers"].items():
        main = res["main"]
        row(f"[{tag}] {batches} batches, {w} workers ({res['seconds']:.1f} s)",
            f"main RSS {main['rss']:.0f} / USS {main['uss']:.0f} MiB", "")  # fmt: skip
        if res["workers"]:
            figs = ", ".join(f"RSS {x['rss']:.0f} / USS {x['uss']:.0f}" for x in res["workers"])
            row(f"[{tag}]   each worker (MiB)", figs, "")


def loading_child(root: str, labels: str, batches: int, workers: list[int]) -> None:
    import gc
    import shutil

    import torch

    from bevlab.data.nuscenes import NuScenesDataModule

    torch.set_num_threads(1)
    home = Path(labels).parent / "data-home"  # the index cache's home: fresh, so the first setup is cold
    shutil.rmtree(home / "index", ignore_errors=True)
    os.environ["BEVLAB_DATA"] = str(home)
    out: dict = {}
    start = time.perf_counter()
    dm = NuScenesDataModule(dataroot=root, version=VERSION, labels=labels, num_workers=0, batch_size=2)
    dm.setup("fit")
    out["setup_s"] = time.perf_counter() - start  # cold: loads the tables (and writes the index cache)
    out["setup_cpu_s"] = time.process_time()
    del dm
    gc.collect()
    start = time.perf_counter()
    dm = NuScenesDataModule(dataroot=root, version=VERSION, labels=labels, num_workers=0, batch_size=2)
    dm.setup("fit")
    out["setup_cached_s"] = time.perf_counter() - start  # warm: reads the index cache
    out["train_clips"] = len(dm.dataset("train"))
    measure_batches(dm, batches, workers, out)
    print(json.dumps(out))


# ------------------------------------------------------------------------------------------------ steps
def generate(root: Path, scenes: int, base_from: Path | None = None) -> None:
    from bevlab.data.synth.scale import write_scale

    start = time.perf_counter()
    counts = write_scale(root, scenes=scenes, version=VERSION, base_from=base_from)
    row(f"generate/keep {root.name} ({scenes} scenes)", f"{time.perf_counter() - start:.0f} s", "minutes")
    size = subprocess.run(["du", "-sh", str(root)], capture_output=True, text=True).stdout.split()[0]
    row(f"  disk of {root.name}", size, "a few GB")
    if scenes == 850:
        from bevlab.data.synth.scale import TRAINVAL_COUNTS

        for table, real in TRAINVAL_COUNTS.items():
            n = counts[table]
            row(
                f"  {table} records",
                f"{n} (real {real})",
                "within a few %",
                _ok(abs(n - real) <= 0.03 * real),
            )


def _ok(ok: bool) -> str:
    return "OK" if ok else "MISSED"


def load(root: Path) -> None:
    dk = run_child(["load-devkit", str(root)])
    row("NuScenes(v1.0-trainval) load (devkit)",
        f"{dk['seconds']:.1f} s (CPU {dk['cpu']:.1f} s), peak RSS {dk['peak_rss_mb'] / 1024:.2f} GiB",
        "real: 20-45 s (public logs)")  # fmt: skip
    tb = run_child(["load-tables", str(root)])
    row("NuScenesTables load (bevlab, devkit-free)",
        f"{tb['seconds']:.1f} s (CPU {tb['cpu']:.1f} s), peak RSS {tb['peak_rss_mb'] / 1024:.2f} GiB",
        "")  # fmt: skip
    kf = run_child(["load-keyframes", str(root)])
    row(f"  7 tables, CAM_FRONT keyframes only ({kf['counts']['sample_data']} sample_data)",
        f"{kf['seconds']:.1f} s (CPU {kf['cpu']:.1f} s), peak RSS {kf['peak_rss_mb'] / 1024:.2f} GiB",
        "")  # fmt: skip


def prepare(root: Path, labels: Path, scenes: list[str], workers: int, kill_at: int | None = None) -> dict:
    """``bevlab prepare nuscenes`` over ``scenes``; with ``kill_at``: SIGKILL once that many label files
    exist."""
    cmd = [sys.executable, "-m", "bevlab", "prepare", "nuscenes", "--dataroot", str(root),
           "--version", VERSION,
           "--out", str(labels), "--cameras", "CAM_FRONT", "--workers", str(workers), "--no-progress",
           "--scenes", *scenes]  # fmt: skip
    start, cpu = time.perf_counter(), cpu_of_children()
    proc = subprocess.Popen(cmd, env=env(), stderr=subprocess.PIPE, text=True, start_new_session=True)
    peak = TreePeak(proc.pid)
    killed = False
    if kill_at is not None:
        while proc.poll() is None:
            done = len(os.listdir(labels / "bevlab")) if (labels / "bevlab").is_dir() else 0
            if done >= kill_at:
                os.killpg(proc.pid, signal.SIGKILL)
                killed = True
                break
            time.sleep(0.2)
    _, err = proc.communicate()
    peak.stop()
    seconds = time.perf_counter() - start
    if not killed and proc.returncode != 0:
        raise SystemExit(f"prepare failed: {err[-2000:]}")
    line = next((ln for ln in reversed(err.splitlines()) if "written" in ln), "")
    return {"seconds": seconds, "peak_uss_mb": peak.peak_uss, "peak_rss_mb": peak.peak_rss, "log": line,
            "killed": killed, "cpu_s": cpu_of_children() - cpu}  # fmt: skip


def _written_kept(log_line: str) -> tuple[int, int]:
    import re

    m = re.search(r"\((\d+) written, (\d+) kept\)", log_line)
    return (int(m.group(1)), int(m.group(2))) if m else (-1, -1)


def prepare_steps(root: Path, work: Path, n_scenes: int, k: int, skip: set[str]) -> Path:
    """The prepare figures; returns the label folder of the ``k`` labelled scenes (2 processes)."""
    from bevlab.data.synth.scale import ScaleShape, scene_names

    names = scene_names(n_scenes)
    chosen = names[:: max(1, n_scenes // k)][:k]
    keyframes = ScaleShape(n_scenes).total("sample")
    per_scene = keyframes / n_scenes
    out2 = work / "labels-2"
    if "prepare" not in skip:
        small = chosen[::10] or chosen[:1]
        r0 = prepare(root, work / "labels-small", small, 1)
        row(f"prepare, 1 process, {len(small)} scenes",
            f"{r0['seconds']:.0f} s (CPU {r0['cpu_s']:.0f} s), peak USS {r0['peak_uss_mb']:.0f} MiB",
            "")  # fmt: skip
        for w, out in ((1, work / "labels-1"), (2, out2)):
            r = prepare(root, out, chosen, w)
            written, kept = _written_kept(r["log"])
            n = written + kept
            rate = n / r["seconds"]
            row(f"prepare, {w} process(es), {len(chosen)} scenes ({n} keyframes)",
                f"{r['seconds']:.0f} s (CPU {r['cpu_s']:.0f} s), {rate:.1f} kf/s", "")  # fmt: skip
            row(f"  extrapolated to all {keyframes} keyframes", f"{keyframes / rate / 60:.0f} min", "")
            row(f"  peak USS of the tree ({w} proc)", f"{r['peak_uss_mb']:.0f} MiB",
                f"~ {len(small)}-scene run's ({r0['peak_uss_mb']:.0f})",
                _ok(r["peak_uss_mb"] <= r0["peak_uss_mb"] * (1.0 if w == 1 else 2.0) + 128))  # fmt: skip
    if "resume" not in skip:
        out3 = work / "labels-resume"
        half = int(len(chosen) * per_scene / 2)
        r = prepare(root, out3, chosen, 1, kill_at=half)
        done = len(os.listdir(out3 / "bevlab"))
        r2 = prepare(root, out3, chosen, 1)
        written, kept = _written_kept(r2["log"])
        ok = r["killed"] and kept >= half - 1 and written + kept == len(os.listdir(out3 / "bevlab"))
        row("prepare killed half-way, then rerun",
            f"killed at {done} files; rerun {written} written, {kept} kept, {r2['seconds']:.0f} s",
            "keeps all, finishes", _ok(ok))  # fmt: skip
    return out2


def fill_labels(labelled: Path, labelled_scenes: int, out: Path, n_scenes: int) -> None:
    """``out``: a complete label folder of an ``n_scenes`` scale root from the labels of some scenes of a
    ``labelled_scenes`` root (see the module docstring)."""
    from bevlab.data.labels.manifest import read_manifest, read_stats, write_stats
    from bevlab.data.synth.scale import base_scene_of, keyframe_tokens, scene_names

    if (out / "manifest.json").is_file() and read_manifest(out).complete:
        return
    have = {p.stem for p in (labelled / "bevlab").iterdir()}
    src_names, src_tokens = scene_names(labelled_scenes), keyframe_tokens(labelled_scenes)
    src_base, stats = base_scene_of(labelled_scenes), read_stats(labelled)
    pools: dict[int, list[tuple[str, list[str]]]] = {}
    for j in range(labelled_scenes):
        if src_names[j] in stats and all(t in have for t in src_tokens[j]):
            pools.setdefault(src_base[j], []).append((src_names[j], src_tokens[j]))
    names, tokens, base = scene_names(n_scenes), keyframe_tokens(n_scenes), base_scene_of(n_scenes)
    for sub in ("pon", "bevlab"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    new_stats = {}
    for i in range(n_scenes):
        pool = pools.get(base[i]) or next(iter(pools.values()))
        src_name, src = pool[i % len(pool)]
        for k, t in enumerate(tokens[i]):
            for sub in ("pon", "bevlab"):
                dst = out / sub / f"{t}.png"
                if not dst.exists():
                    os.link(labelled / sub / f"{src[min(k, len(src) - 1)]}.png", dst)
        new_stats[names[i]] = stats[src_name]
    write_stats(out, new_stats)
    manifest = read_manifest(labelled)
    manifest.scenes = sorted(names)
    manifest.complete = True
    manifest.write(out)


def loading(root: Path, labels: Path, batches: int, workers: list[int], tag: str) -> dict:
    r = run_child(["loading", str(root), str(labels), str(batches), ",".join(map(str, workers))])
    row(f"[{tag}] NuScenesDataModule.setup ({r['train_clips']} train clips)",
        f"{r['setup_s']:.1f} s (CPU incl. imports {r['setup_cpu_s']:.1f} s)",
        f"< {SETUP_BOUND_S:.0f} s", _ok(r["setup_s"] < SETUP_BOUND_S))  # fmt: skip
    if "setup_cached_s" in r:
        row(f"[{tag}] NuScenesDataModule.setup again (index cache)", f"{r['setup_cached_s']:.1f} s",
            f"< {SETUP_BOUND_S:.0f} s", _ok(r["setup_cached_s"] < SETUP_BOUND_S))  # fmt: skip
    row(f"[{tag}] peak RSS of the process (setup)", f"{r['peak_rss_mb'] / 1024:.2f} GiB", "")
    report_batches(r, batches, tag)
    return r


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(sys.argv[2:])
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, required=True, help="work folder (dataroots and label folders)")
    p.add_argument("--scenes", type=int, default=850)
    p.add_argument("--small-scenes", type=int, default=85)
    p.add_argument("--prepare-scenes", type=int, default=85)
    p.add_argument("--batches", type=int, default=200)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2, 4])
    p.add_argument(
        "--skip", nargs="*", default=[], choices=["generate", "load", "prepare", "resume", "loading"]
    )
    p.add_argument("--base-from", type=Path, default=None, help="a scale dataroot whose base world to link")
    p.add_argument("--small-root", type=Path, default=None, help="an existing --small-scenes scale root")
    p.add_argument("--labelled", type=Path, default=None, help="label folder to fill the loading labels from")
    p.add_argument("--labelled-scenes", type=int, default=85, help="scenes of the root --labelled labels")
    p.add_argument("--json", type=Path, default=None)
    cfg = p.parse_args()
    skip = set(cfg.skip)
    root = cfg.root / "trainval"
    print(f"nuScenes scale benchmark, {os.cpu_count()} CPUs, load {load_average()}", flush=True)
    if "generate" not in skip:
        generate(root, cfg.scenes, cfg.base_from)
    if "load" not in skip:
        load(root)
    labelled = prepare_steps(root, cfg.root, cfg.scenes, cfg.prepare_scenes, skip)
    labelled_scenes = cfg.scenes
    if cfg.labelled is not None:
        labelled, labelled_scenes = cfg.labelled, cfg.labelled_scenes
    results = {}
    if "loading" not in skip:
        small = cfg.small_root or cfg.root / f"small-{cfg.small_scenes}"
        if cfg.small_root is None:
            generate(small, cfg.small_scenes, base_from=root)
        fill_labels(
            labelled, labelled_scenes, cfg.root / f"labels-small-{cfg.small_scenes}", cfg.small_scenes
        )
        fill_labels(labelled, labelled_scenes, cfg.root / "labels-full", cfg.scenes)
        results["small"] = loading(small, cfg.root / f"labels-small-{cfg.small_scenes}", cfg.batches,
                                   cfg.workers, f"{cfg.small_scenes} scenes")  # fmt: skip
        results["full"] = loading(root, cfg.root / "labels-full", cfg.batches, cfg.workers,
                                  f"{cfg.scenes} scenes")  # fmt: skip
        for w in cfg.workers:
            a, b = (
                results["small"]["workers"][str(w)]["workers"],
                results["full"]["workers"][str(w)]["workers"],
            )
            if a and b:
                grow = max(x["uss"] for x in b) - max(x["uss"] for x in a)
                row(f"worker USS growth {cfg.small_scenes} -> {cfg.scenes} scenes ({w} workers)",
                    f"{grow:+.0f} MiB", f"<= {USS_GROWTH_BOUND_MB:.0f} MiB",
                    _ok(grow <= USS_GROWTH_BOUND_MB))  # fmt: skip
    if cfg.json:
        cfg.json.write_text(json.dumps({"rows": ROWS, "results": results}, indent=2))


if __name__ == "__main__":
    main()

"""Every bevlab benchmark in one command, then one table with the issue's targets.

    PYTHONPATH=$PWD python benchmarks/run_all.py [--device auto] [--threads 1] [--quick] [--markdown FILE]

Runs, each in a fresh process (so that CPU memory figures are their own):

- benchmarks/streaming.py at the quickstart size (also with channels-last and bf16 autocast, and fp16 on a
  GPU) and at the paper's 448 x 800 (N = 5): per-frame latency of the single-frame model, the temporal model
  recomputing all N frames and the streaming temporal model; the warps' share; inference memory;
- benchmarks/model_step.py: training step throughput and its peak memory at the quickstart's training size
  (and the paper's on a GPU, or with --paper-training on the CPU, where it takes minutes);
- benchmarks/labels_and_loading.py on a small real-sized dataset: label generation keyframes/s (1 and 2
  processes) and clips/s of the data module (0 and 2 workers) at 448 x 800 x 5 and at the quickstart's
  96 x 176 x 3.

About three to five minutes on 2 CPU cores; runs unchanged on CUDA (--device cuda, the default when one is
there), where the paper-sized streaming model is compared with the paper's 21 FPS.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from benchmarks.common import REPO, device_of, load_average, machine  # noqa: E402

PAPER_FPS = 21.0


def run_script(script: str, args: list[str], threads: int) -> dict | list:
    """Run ``benchmarks/<script>`` with ``args`` and ``--json``; return what it wrote."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        cmd = [sys.executable, str(REPO / "benchmarks" / script), *args, "--json", str(out)]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        if threads:
            env["OMP_NUM_THREADS"] = str(threads)
        print(f"\n$ {' '.join(cmd[1:])}", flush=True)
        subprocess.run(cmd, check=True, env=env, cwd=REPO)
        return json.loads(out.read_text())


def streaming_rows(r: dict, label: str) -> list[list[str]]:
    h, w = r["image_size"]
    size = f"{label}, {h} x {w}, N = {r['frames']}"
    fps = 1000 / r["stream_ms"]
    rows = [
        [size, "single-frame model", f"{r['single_ms']:.1f} ms ({1000 / r['single_ms']:.2f} FPS)", ""],
        [
            size,
            "temporal model, recompute all N",
            f"{r['recompute_ms']:.1f} ms ({1000 / r['recompute_ms']:.2f} FPS)",
            f"{r['recompute_vs_single']:.2f} x single (about N x expected)",
        ],
        [
            size,
            "temporal model, streaming (BEVStream)",
            f"{r['stream_ms']:.1f} ms ({fps:.2f} FPS)",
            f"{r['stream_vs_single']:.2f} x single (target <= 1.3): "
            + ("met" if r["stream_vs_single"] <= 1.3 else "NOT met"),
        ],
        [
            size,
            "warps of a streamed frame",
            f"{r['warp_ms']:.1f} ms",
            f"{100 * r['warp_share']:.1f} % of the frame (target <= 10 %): "
            + ("met" if r["warp_share"] <= 0.10 else "NOT met"),
        ],
        [size, "encode of one frame (backbone + static decoder)", f"{r['encode_ms']:.1f} ms", ""],
    ]
    if "memory" in r:
        m = r["memory"]
        rows.append(
            [
                size,
                "peak inference memory (above the models)",
                f"single {m['single']['memory_mb']:.0f} MiB, recompute-all {m['recompute']['memory_mb']:.0f} "
                f"MiB, streaming {m['stream']['memory_mb']:.0f} MiB",
                f"ring buffer of {r['frames']} encodings: {m['stream']['buffer_mb']:.1f} MiB",
            ]
        )
    if r["device"].startswith("cuda") and r["size"] == "paper":
        rows.append([size, "vs the paper's 21 FPS", f"{fps:.1f} FPS", f"{fps / PAPER_FPS:.1f} x 21 FPS"])
    return rows


def training_rows(r: dict, label: str) -> list[list[str]]:
    h, w = r["image_size"]
    size = f"{label}, {h} x {w}, batch {r['batch_size']}, N = {r['train_frames']}"
    return [
        [
            size,
            "training step (forward, loss, backward, Adam)",
            f"{r['train_step_ms']:.0f} ms ({r['train_clips_per_s']:.2f} clips/s)",
            "bf16 autocast" if r["bf16"] else "",
        ],
        [size, "peak memory of the first training step", f"{r['train_memory_mb']:.0f} MiB", ""],
    ]


def data_rows(r: dict, training: dict[tuple, float]) -> list[list[str]]:
    rows = []
    for lab in r["labels"]:
        rows.append(
            [
                f"labels, {lab['workers']} process(es)",
                "bevlab prepare nuscenes (1600 x 900 images, 20k-point sweeps, 40 boxes)",
                f"{lab['per_s']:.1f} keyframes/s ({lab['per_s'] / lab['workers']:.1f} per process)",
                f"{lab['keyframes']} keyframes in {lab['seconds']:.1f} s",
            ]
        )
    for load in r["loading"]:
        h, w = load["image_size"]
        key = (h, w)
        note = ""
        if key in training:
            ratio = load["clips_per_s"] / training[key]
            note = f"{ratio:.1f} x the training step's clips/s (target > 1): " + (
                "met" if ratio > 1 else "NOT met"
            )
        rows.append(
            [
                f"loading, {h} x {w}, N = {load['frames']}, {load['workers']} workers",
                "data module clips from 1600 x 900 JPEGs (batch 1)",
                f"{load['clips_per_s']:.1f} clips/s",
                note,
            ]
        )
    return rows


def markdown(rows: list[list[str]]) -> str:
    lines = ["| setting | what | figure | ratio / target |", "| --- | --- | --- | --- |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="auto", help="auto (cuda when available), cpu, cuda")
    p.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads per benchmark (0: torch's default)"
    )
    p.add_argument("--quick", action="store_true", help="the quickstart size only (no paper-sized model)")
    p.add_argument(
        "--paper-training", action="store_true", help="time the paper-sized training step on the CPU"
    )
    p.add_argument("--skip-data", action="store_true", help="no label generation and data loading benchmarks")
    p.add_argument("--markdown", type=Path, help="also write the table (with the machine) to this file")
    args = p.parse_args(argv)
    device = device_of(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)  # for the machine line: what every benchmark runs with
    common = ["--device", str(device), "--threads", str(args.threads)]
    start, load_before = time.perf_counter(), load_average()
    rows: list[list[str]] = []
    variants = [("quickstart", [])]
    variants += [
        ("quickstart, channels-last", ["--channels-last"]),
        ("quickstart, bf16 autocast", ["--autocast", "bf16"]),
    ]
    if device.type == "cuda":
        variants.append(("quickstart, fp16 autocast", ["--autocast", "fp16"]))

    def streaming(size: str, label: str, extra: list[str], memory: bool) -> None:
        (r,) = run_script("streaming.py", ["--size", size, *common, *extra], args.threads)
        if memory:
            r["memory"] = {
                v: run_script("streaming.py", ["--size", size, *common, *extra, "--memory", v], args.threads)[
                    0
                ]
                for v in ("single", "recompute", "stream")
            }
        rows.extend(streaming_rows(r, label))

    for i, (label, extra) in enumerate(variants):
        streaming("quickstart", label, extra, memory=i == 0)
    if not args.quick:
        if device.type == "cuda":
            streaming("paper", "paper, bf16 autocast", ["--autocast", "bf16"], memory=True)
            streaming("paper", "paper, fp16 autocast", ["--autocast", "fp16"], memory=False)
        streaming("paper", "paper, float32" if device.type == "cuda" else "paper", [], memory=True)
    training: dict[tuple, float] = {}
    quick_train = "--image-size 96 176 --batch-size 4 --train-frames 3 --eval-frames 3 --steps 3".split()
    r = run_script("model_step.py", [*quick_train, *common], args.threads)
    training[(96, 176)] = r["train_clips_per_s"]
    rows += training_rows(r, "quickstart")
    if not args.quick and (device.type == "cuda" or args.paper_training):
        paper_train = (
            "--model configs/model/deeplab.yaml --image-size 448 800 --batch-size 2 --train-frames 4".split()
        )
        # on a CPU a paper-sized step takes minutes: one timed step, no evaluation pass
        paper_train += (
            ["--eval-frames", "5", "--steps", "3"]
            if device.type == "cuda"
            else ["--eval-frames", "0", "--steps", "1"]
        )
        paper_train += ["--bf16"] if device.type == "cuda" else []
        r = run_script("model_step.py", [*paper_train, *common], args.threads)
        training[(448, 800)] = r["train_clips_per_s"]
        rows += training_rows(r, "paper")
    if not args.skip_data:
        r = run_script(
            "labels_and_loading.py",
            ["--scenes", "2", "--frames", "20", "--clips", "20", "--loading", "448x800x5", "96x176x3"],
            args.threads,
        )
        rows += data_rows(r, training)
    minutes = (time.perf_counter() - start) / 60
    header = (
        f"machine: {machine(device)}\n"
        f"load average before: {load_before}, after: {load_average()}; {args.threads} torch thread(s) per "
        f"benchmark; {minutes:.1f} min in all\n"
        f"command: python benchmarks/run_all.py {' '.join(argv if argv is not None else sys.argv[1:])}"
    )
    table = markdown(rows)
    print(f"\n{header}\n\n{table}")
    if args.markdown:
        args.markdown.write_text(f"{header}\n\n{table}\n")
    return table


if __name__ == "__main__":
    main()

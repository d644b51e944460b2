"""Per-frame latency and memory of online inference: single-frame model, temporal model recomputing all N
frames, and the streaming temporal model (bevlab.inference.BEVStream), plus the warps' share of a frame.

    PYTHONPATH=$PWD python benchmarks/streaming.py --size quickstart paper [--device auto] [--frames 5]
        [--autocast bf16] [--channels-last] [--compile] [--json out.json]

- single-frame: the same network with the ReferenceOnly aggregator (no temporal aggregation), streamed;
- recompute-all: the temporal network's forward on a clip of N frames (reference = the newest), what the
  authors' code does for every new frame;
- streaming: BEVStream on the temporal network: one encode + warps + BEV decoder per frame;
- warps: BEVNet.warp alone on the stream's N buffered encodings (every sample of a frame, sampling grids
  included).

The variants are timed in turns, by the wall clock and by the thread's CPU time (see bench_size).

Models have random weights (the figures measure the computation, not the accuracy); images are random, poses a
front camera on a car driving 3 m per frame. ``--memory VARIANT`` measures the peak inference memory of one
variant instead (GPU: allocated by torch; CPU: growth of the process's peak resident memory, so run_all.py
runs each in a fresh process). Runs unchanged on CUDA.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import SIZES, PeakMemory, build_task, device_of, machine, sync  # noqa: E402
from bevlab.inference import BEVStream  # noqa: E402
from bevlab.models.network import FrameEncoding  # noqa: E402
from bevlab.testing import forward_camera, front_intrinsics  # noqa: E402

REFERENCE_ONLY = {"class_path": "bevlab.models.ReferenceOnly"}
PAPER_FPS = 21.0  # the paper's claim (RTX 2080 Ti, 448 x 800)
TARGET_STREAM_RATIO = 1.15  # issue 20: streaming <= 1.15 x the single-frame model
TARGET_WARP_SHARE = 0.10  # issue 7 / 20: the warps <= 10 % of a streamed frame


def frames(count: int, image_hw: tuple[int, int], device: torch.device, seed: int = 0):
    """``count`` random images with a front camera driving 3 m per frame along a gentle curve."""
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(count, 3, *image_hw, generator=g).to(device)
    yaw = torch.linspace(0.0, 0.02 * count, count, dtype=torch.float64)
    xy = torch.stack(
        [3.0 * torch.arange(count, dtype=torch.float64), torch.zeros(count, dtype=torch.float64)], -1
    )
    poses = forward_camera(xy, yaw).to(device)  # count 4 4
    k = front_intrinsics(image_hw).to(device)
    return images, k, poses


class Setup:
    """The networks, frames and streams of one size (single-frame and temporal nets share their weights)."""

    def __init__(self, name: str, args, device: torch.device, frames_needed: int) -> None:
        spec = SIZES[name]
        self.name, self.device = name, device
        self.hw = tuple(args.image_size or spec["image_size"])
        self.n = args.frames
        model = args.model or spec["model"]
        self.temporal = build_task(model).net
        self.single = build_task(model, aggregator=REFERENCE_ONLY).net
        self.single.load_state_dict(self.temporal.state_dict())  # only the aggregation differs
        self.params_m = round(sum(p.numel() for p in self.temporal.parameters()) / 1e6, 2)
        options = dict(
            device=device,
            autocast=args.autocast,
            channels_last=args.channels_last,
            compile=args.compile_backend if args.compile else False,
        )
        self.images, self.k, self.poses = frames(max(frames_needed, self.n), self.hw, device)
        self.stream = BEVStream(self.temporal, self.hw, self.n, 1, **options)
        self.single_stream = BEVStream(self.single, self.hw, 1, **options)
        self.clip = {
            "images": self.images[None, : self.n],
            "intrinsics": self.k.expand(1, self.n, 3, 3),
            "world_from_cam": self.poses[None, : self.n],
            "ref_index": torch.tensor([self.n - 1], device=device),
        }
        self.channels_last = args.channels_last
        self._pushed = {"stream": 0, "single": 0}

    def push(self, which: str) -> None:
        """Push the next frame into the streaming (``stream``) or the single-frame (``single``) model."""
        stream = self.stream if which == "stream" else self.single_stream
        i = self._pushed[which] % len(self.images)
        stream.push(self.images[i], self.k, self.poses[i])
        self._pushed[which] += 1

    def recompute(self) -> None:
        """The temporal network on a whole clip of N frames (what the authors' code does per frame)."""
        with torch.inference_mode(), self.stream.autocast_context():
            self.temporal(self.clip)


def bench_size(name: str, args, device: torch.device) -> dict:
    """Per-frame latencies, their ratios and the warps' share at one size.

    The variants are timed in turns (one call of each per round, the order reversed every other round), so
    that a change of the machine's load hits them alike. Each call is timed by the wall clock and by the CPU
    time of the calling thread (``time.thread_time``: with one torch thread, what the call computed, much less
    sensitive to other jobs than the wall clock; on a GPU only the wall clock means anything). The figures:
    the fastest round (``*_ms``: on a shared machine other jobs only add time), the median (``*_median_ms``)
    and the median CPU time (``*_cpu_ms``); ratios and shares of each.
    """
    paper_cpu = name == "paper" and device.type == "cpu"
    rounds = args.iters if args.iters is not None else (1 if paper_cpu else 30)
    s = Setup(name, args, device, args.frames + 2 * rounds + 2)
    fill = 1 if paper_cpu else s.n  # the cost of a frame does not depend on how full the buffer is
    for _ in range(fill):
        s.push("stream")
    # the warps of a streamed frame, on the stream's own buffered encodings (dtype and memory format)
    chosen = [s.stream._frames[max(len(s.stream._frames) - s.n + i, 0)] for i in range(s.n)]
    fields = zip(*(f.encoding for f in chosen), strict=True)
    enc = FrameEncoding(*(None if v[0] is None else torch.cat(v)[None] for v in fields))  # 1 n ...
    h = s.temporal.clip_homographies(
        {
            "intrinsics": torch.stack([f.intrinsics for f in chosen])[None],
            "world_from_cam": torch.stack([f.world_from_cam for f in chosen])[None],
            "ref_index": s.clip["ref_index"],
        }
    )
    with torch.inference_mode(), s.stream.autocast_context():
        objects = None
        if s.temporal.image_branch is not None:
            objects = s.temporal.image_branch.decode_objects(enc.features[:, -1], enc.skip[:, -1])
    first = s.images[:1]
    if args.channels_last:
        first = first.contiguous(memory_format=torch.channels_last)

    def encode() -> None:
        with torch.inference_mode(), s.stream.autocast_context():
            s.temporal.encode(first)

    def warp() -> None:
        with torch.inference_mode(), s.stream.autocast_context():
            s.temporal.warp(enc, objects, h, s.hw, s.clip["ref_index"])

    variants = {
        "single": lambda: s.push("single"),
        "recompute": s.recompute,
        "stream": lambda: s.push("stream"),
        "encode": encode,
        "warp": warp,
    }
    # warm-up (the stream is warm; a paper-sized clip takes a minute on a CPU)
    for key, fn in variants.items():
        if key != "stream" and not (paper_cpu and key == "recompute"):
            fn()
    wall: dict[str, list[float]] = {key: [] for key in variants}
    cpu: dict[str, list[float]] = {key: [] for key in variants}
    for i in range(rounds):
        for key, fn in list(variants.items())[:: 1 if i % 2 == 0 else -1]:
            sync(device)
            start, start_cpu = time.perf_counter(), time.thread_time()
            fn()
            sync(device)
            wall[key].append(time.perf_counter() - start)
            cpu[key].append(time.thread_time() - start_cpu)
    result = {"size": name, "image_size": list(s.hw), "frames": s.n, "params_m": s.params_m, "rounds": rounds}
    for key in variants:
        result[f"{key}_ms"] = 1000 * min(wall[key])
        result[f"{key}_median_ms"] = 1000 * statistics.median(wall[key])
        result[f"{key}_cpu_ms"] = 1000 * statistics.median(cpu[key])
    for suffix in ("", "_median", "_cpu"):
        stream, single = result[f"stream{suffix}_ms"], result[f"single{suffix}_ms"]
        result[f"stream_vs_single{suffix}"] = stream / single
        result[f"recompute_vs_single{suffix}"] = result[f"recompute{suffix}_ms"] / single
        result[f"warp_share{suffix}"] = result[f"warp{suffix}_ms"] / stream
    return result


def bench_memory(name: str, variant: str, args, device: torch.device) -> dict:
    """Peak inference memory of one variant (``single``, ``recompute``, ``stream``) above the built models:
    run it alone in a fresh process on the CPU. The stream is filled with N frames."""
    s = Setup(name, args, device, args.frames + 1)
    with PeakMemory(device) as mem:
        if variant == "recompute":
            s.recompute()
        else:
            for _ in range(s.n if variant == "stream" else 2):
                s.push(variant)
    buffer_mb = s.stream.buffered_bytes / 2**20 if variant == "stream" else 0.0
    return {"size": name, "variant": variant, "memory_mb": round(mem.mb, 1), "buffer_mb": round(buffer_mb, 1)}


def report(r: dict) -> list[str]:
    h, w = r["image_size"]
    fps = 1000 / r["stream_ms"]
    lines = [
        f"{r['size']}: {h} x {w}, N = {r['frames']}, {r['params_m']} M parameters, "
        f"{r['rounds']} rounds in turns",
        "                         fastest (wall)        median (wall)   median (CPU time)",
    ]
    names = {
        "single": "single-frame model",
        "recompute": "recompute all N",
        "stream": "streaming (BEVStream)",
        "encode": "  of which encode",
        "warp": "  of which warps",
    }
    for key, label in names.items():
        fastest, median, cpu = r[f"{key}_ms"], r[f"{key}_median_ms"], r[f"{key}_cpu_ms"]
        lines.append(f"  {label:22s} {fastest:9.1f} ms {median:17.1f} ms {cpu:16.1f} ms")
    for key, label, target in (
        ("recompute_vs_single", "recompute / single", "about N"),
        ("stream_vs_single", "streaming / single", f"target <= {TARGET_STREAM_RATIO}"),
        ("warp_share", "warps / streamed frame", f"target <= {TARGET_WARP_SHARE:.2f}"),
    ):
        lines.append(
            f"  {label:22s} {r[key]:9.3f} {r[key + '_median']:20.3f} {r[key + '_cpu']:19.3f}     ({target})"
        )
    lines.append(f"  streaming: {fps:.2f} FPS (fastest round)")
    if r["size"] == "paper" and r.get("device", "cpu").startswith("cuda"):
        lines.append(f"  paper's claim {PAPER_FPS:.0f} FPS: streaming is {fps / PAPER_FPS:.1f} x that")
    return lines


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", nargs="+", choices=list(SIZES), default=["quickstart"])
    p.add_argument(
        "--image-size", type=int, nargs=2, default=None, metavar=("H", "W"), help="override the size's"
    )
    p.add_argument(
        "--model", type=Path, nargs="+", default=None, help="model config files instead of the size's"
    )
    p.add_argument("--frames", type=int, default=5, help="N, frames fused per prediction")
    p.add_argument(
        "--iters", type=int, default=None, help="timed rounds (default 30; 1 at paper size on CPU)"
    )
    p.add_argument("--device", default="auto")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (1: a shared CPU oversubscribed by 2 threads "
        "gives erratic figures; 0: torch's default)",
    )
    p.add_argument("--autocast", choices=["bf16", "fp16"], default=None)
    p.add_argument("--channels-last", action="store_true")
    p.add_argument("--compile", action="store_true")
    p.add_argument(
        "--compile-backend",
        default="inductor",
        help="torch.compile backend (eager: a quick check of a setup)",
    )
    p.add_argument(
        "--memory",
        choices=["single", "recompute", "stream"],
        help="only the peak memory of this variant (run each in a fresh process)",
    )
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = device_of(args.device)
    print(machine(device))
    results = []
    for name in args.size:
        if args.memory:
            r = bench_memory(name, args.memory, args, device)
            print(
                f"{name}: peak memory of {args.memory} inference: {r['memory_mb']:.0f} MiB above the models"
                + (f" (ring buffer {r['buffer_mb']:.1f} MiB)" if args.memory == "stream" else "")
            )
        else:
            r = bench_size(name, args, device)
            print("\n".join(report(r)), flush=True)
        r.update(
            device=str(device),
            autocast=args.autocast,
            channels_last=args.channels_last,
            compile=args.compile,
            machine=machine(device),
        )
        results.append(r)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()

"""Time one training step and one evaluation forward pass of the BEV network built from a model config.

    PYTHONPATH=. python benchmarks/model_step.py          # the light model, 112 x 200
    PYTHONPATH=. python benchmarks/model_step.py --model configs/model/deeplab.yaml --image-size 448 800 \
        --batch-size 2 --train-frames 4

Prints milliseconds per training step (forward, loss, backward, Adam) with N training frames and the training
throughput in clips/s, the peak memory of the first training step (GPU: allocated by torch; CPU: growth of the
process's peak resident memory), and milliseconds per evaluation forward pass with N evaluation frames.
Batches are random (bevlab.testing.random_clip): the numbers measure the model, not data loading. Runs
unchanged on CUDA.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import STATIC_NAMES, PeakMemory, build_task, device_of, machine, timed  # noqa: E402
from bevlab.geometry import BEVGrid  # noqa: E402
from bevlab.testing import random_clip  # noqa: E402


def _to(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, nargs="+", default=[Path("configs/model/light.yaml")])
    parser.add_argument("--image-size", type=int, nargs=2, default=(112, 200), metavar=("H", "W"))
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--train-frames", type=int, default=4)
    parser.add_argument("--eval-frames", type=int, default=5, help="0: no evaluation pass")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (0: torch's default)")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--bf16", action="store_true", help="bf16 autocast (as precision: bf16-mixed)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = device_of(args.device)
    grid = BEVGrid()
    task = build_task(args.model, STATIC_NAMES, grid).to(device)
    opt = torch.optim.Adam([p for p in task.parameters() if p.requires_grad], lr=1e-4)
    hw = tuple(args.image_size)
    train = _to(random_clip(args.batch_size, args.train_frames, hw, grid, STATIC_NAMES, seed=0), device)
    evaluation = None
    if args.eval_frames:
        evaluation = _to(
            random_clip(args.batch_size, args.eval_frames, hw, grid, STATIC_NAMES, seed=1), device
        )
    autocast = torch.autocast(device.type, torch.bfloat16, enabled=args.bf16)

    def step() -> None:
        task.train()
        with autocast:
            loss = task.loss(task(train), train)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def forward() -> None:
        task.eval()
        with torch.inference_mode(), autocast:
            task(evaluation)

    with PeakMemory(device) as memory:
        step()  # the first step also allocates Adam's state: the peak of training
    t_train = timed(step, args.steps, device, warmup=0)
    t_eval = timed(forward, args.steps, device) if evaluation is not None else float("nan")
    params = sum(p.numel() for p in task.parameters()) / 1e6
    result = {
        "model": [str(p) for p in args.model],
        "params_m": round(params, 2),
        "image_size": list(hw),
        "batch_size": args.batch_size,
        "train_frames": args.train_frames,
        "eval_frames": args.eval_frames,
        "train_step_ms": 1000 * t_train,
        "train_clips_per_s": args.batch_size / t_train,
        "train_memory_mb": round(memory.mb, 1),
        "eval_ms": 1000 * t_eval,
        "eval_clips_per_s": args.batch_size / t_eval,
        "device": str(device),
        "bf16": args.bf16,
        "machine": machine(device),
    }
    print(result["machine"])
    print(f"model {' + '.join(result['model'])}: {params:.2f} M parameters")
    print(f"images {hw[0]} x {hw[1]}, batch {args.batch_size}, grid {grid.shape[0]} x {grid.shape[1]}")
    print(
        f"training step, N = {args.train_frames}: {1000 * t_train:8.1f} ms  "
        f"({result['train_clips_per_s']:.1f} clips/s; first step's peak memory {memory.mb:.0f} MiB)"
    )
    if evaluation is not None:
        print(
            f"eval forward,  N = {args.eval_frames}: {1000 * t_eval:8.1f} ms  "
            f"({result['eval_clips_per_s']:.1f} clips/s)"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()

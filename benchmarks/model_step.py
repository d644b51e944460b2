"""Time one training step and one evaluation forward pass of the BEV network built from a model config.

    PYTHONPATH=. python benchmarks/model_step.py          # the light model at the quickstart size
    PYTHONPATH=. python benchmarks/model_step.py --model configs/model/deeplab.yaml --image-size 448 800

Prints milliseconds per training step (forward, loss, backward, Adam) with N training frames, per evaluation
forward pass with N evaluation frames, and the ratio of a training step to the 1 s target of the quickstart.
Batches are random (bevlab.testing.random_clip): the numbers measure the model, not data loading.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
import yaml
from lightning.pytorch.cli import instantiate_module

from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.geometry import BEVGrid
from bevlab.tasks import BEVSegmentationTask
from bevlab.testing import random_clip


def build(config_files: list[Path], names: tuple[str, ...], grid: BEVGrid) -> BEVSegmentationTask:
    init_args: dict = {}
    for path in config_files:
        model = (yaml.safe_load(path.read_text()) or {}).get("model", {})
        for key, value in (model.get("init_args") or {}).items():
            if isinstance(value, dict) and isinstance(init_args.get(key), dict) and "class_path" in value:
                merged = dict(init_args[key])
                merged.update({k: v for k, v in value.items() if k != "init_args"})
                merged["init_args"] = {**init_args[key].get("init_args", {}), **value.get("init_args", {})}
                init_args[key] = merged
            else:
                init_args[key] = value
    init_args.pop("optimizer", None)
    static = tuple(n for n in names if n in STATIC_CLASSES)
    config = {
        "_class_path": "bevlab.tasks.BEVSegmentationTask",
        **init_args,
        "class_names": list(names),
        "static_classes": list(static),
        "object_classes": [n for n in names if n not in static and n != OCCLUSION],
        "grid": grid.to_dict(),
        "val_images": 0,
    }
    return instantiate_module(BEVSegmentationTask, config)


def timed(fn, steps: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, nargs="+", default=[Path("configs/model/light.yaml")])
    parser.add_argument("--image-size", type=int, nargs=2, default=(112, 200), metavar=("H", "W"))
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--train-frames", type=int, default=4)
    parser.add_argument("--eval-frames", type=int, default=5)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    names = (*STATIC_CLASSES, OCCLUSION)
    grid = BEVGrid()
    task = build(args.model, names, grid)
    opt = torch.optim.Adam([p for p in task.parameters() if p.requires_grad], lr=1e-4)
    hw = tuple(args.image_size)
    train = random_clip(args.batch_size, args.train_frames, hw, grid, names, seed=0)
    evaluation = random_clip(args.batch_size, args.eval_frames, hw, grid, names, seed=1)

    def step() -> None:
        task.train()
        loss = task.loss(task(train), train)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def forward() -> None:
        task.eval()
        with torch.no_grad():
            task(evaluation)

    params = sum(p.numel() for p in task.parameters()) / 1e6
    t_train, t_eval = timed(step, args.steps), timed(forward, args.steps)
    print(
        f"model {' + '.join(str(p) for p in args.model)}: {params:.2f} M parameters, {args.threads} threads"
    )
    print(f"images {hw[0]} x {hw[1]}, batch {args.batch_size}, grid {grid.shape[0]} x {grid.shape[1]}")
    ratio = t_train / 1.0
    print(f"training step, N = {args.train_frames}: {1000 * t_train:8.1f} ms  ({ratio:.2f} x the 1 s target)")
    print(
        f"eval forward,  N = {args.eval_frames}: {1000 * t_eval:8.1f} ms  "
        f"({args.batch_size / t_eval:.1f} clips/s)"
    )


if __name__ == "__main__":
    main()

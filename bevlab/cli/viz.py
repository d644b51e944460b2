"""``bevlab viz``: pictures and videos of a trained model's predictions on a scene or a whole split.

The checkpoint alone rebuilds the model and its data module (both are plain config values in a
``bevlab fit`` checkpoint); ``--data`` overrides data options. ``--stream`` runs the online model frame by
frame with :class:`bevlab.inference.BEVStream`, as a car would. The files are those of
:class:`bevlab.viz.PredictionFiles`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping

from bevlab.cli.parsing import CommandParser
from bevlab.errors import ConfigError, writable_folder

log = logging.getLogger("bevlab")


def build_parser() -> CommandParser:
    """The parser of ``bevlab viz``: the checkpoint, the scenes and what to draw."""
    parser = CommandParser(
        prog="bevlab viz",
        description="Draw a trained model's BEV predictions for the evaluation split of its data module (or "
        "some of its scenes): per sample the camera image with the prediction projected onto the ground, "
        "ground truth and prediction in class colours, and TP (green) / FN (blue) / FP (red) per class; "
        "optionally one MP4 or GIF per scene.",
    )
    parser.add_argument("--ckpt_path", required=True, help="checkpoint of 'bevlab fit' (e.g. .../last.ckpt)")
    parser.add_argument("--out", default="viz", help="output folder")
    parser.add_argument(
        "--scenes", nargs="+", default=None, help="only these scenes (default: the whole split)"
    )
    parser.add_argument("--limit", type=int, default=None, help="at most this many samples")
    parser.add_argument("--video", choices=["none", "mp4", "gif"], default="none", help="a video per scene")
    parser.add_argument("--fps", type=float, default=2.0, help="video frames per second")
    parser.add_argument("--video-scale", type=float, default=1.0, help="resize factor of video frames")
    parser.add_argument("--probabilities", action="store_true", help="also write uint8 probabilities (.npz)")
    parser.add_argument(
        "--stream",
        action="store_true",
        help="run the online model frame by frame (BEVStream: one backbone pass per frame); the checkpoint's "
        "evaluation clips must end at the reference (configs/online.yaml)",
    )
    parser.add_argument("--device", default="auto", help="auto (cuda when available), cpu, cuda, cuda:1, ...")
    parser.add_argument(
        "--data",
        type=dict,
        default={},
        help="overrides of the data module's options, e.g. "
        '\'{"dataroot": "/data/nuscenes", "batch_size": 4}\'',
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _device(name: str):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError as err:
        raise ConfigError(
            f"not a device ({err})", field="--device", hint="auto, cpu, cuda or cuda:N"
        ) from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"{name}: no CUDA GPU is visible", field="--device", hint="use --device cpu")
    return device


def _to(batch: Mapping, device) -> dict:
    import torch

    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def _stream_for(datamodule, task, image_hw: tuple[int, int], device):
    from bevlab.inference import BEVStream

    clips = getattr(datamodule, "eval_clips", None)
    if clips is None or not clips.deterministic:
        raise ConfigError(
            f"{type(datamodule).__name__} has no fixed evaluation clips (eval_clips with one gap)",
            field="--stream",
        )
    if clips.ref_index != clips.num_frames - 1:
        raise ConfigError(
            f"needs the online model: this checkpoint's evaluation clips put the reference at frame "
            f"{clips.ref_index} of {clips.num_frames}, not the newest", field="--stream",
            hint="train with configs/online.yaml, or leave out --stream",
        )  # fmt: skip
    return BEVStream(task.net, image_hw, clips.num_frames, max(1, clips.gap[0]), device=device)


def run(cfg) -> int:
    """Draw the predictions of ``cfg`` (the parsed options); see the module docstring."""
    import torch
    from rich.progress import Progress

    from bevlab.inference.checkpoint import read_checkpoint

    for name, value in (("--limit", cfg.limit), ("--fps", cfg.fps), ("--video-scale", cfg.video_scale)):
        if value is not None and not 0 < value < float("inf"):
            raise ConfigError(f"must be a positive number, got {value!r}", field=name)
    writable_folder(cfg.out)
    device = _device(cfg.device)
    # a file that is no checkpoint: one line before seconds of imports
    read_checkpoint(cfg.ckpt_path, "--ckpt_path")

    from bevlab.inference import load_checkpoint
    from bevlab.plugins import load_plugins
    from bevlab.viz import PredictionFiles, batch_samples

    load_plugins()  # the checkpoint may name a plugin's classes
    loaded = load_checkpoint(cfg.ckpt_path, map_location=device, option="--ckpt_path")
    overrides = dict(cfg.data or {})
    scenes = set(cfg.scenes or [])
    if scenes and "val_scenes" in loaded.data_hparams:
        overrides["val_scenes"] = sorted(scenes)
    datamodule = loaded.datamodule(**overrides)
    datamodule.prepare_data()
    datamodule.setup("predict")
    loader = datamodule.predict_dataloader()
    task = loaded.task.to(device)
    files = PredictionFiles(
        cfg.out,
        task.class_names,
        task.grid,
        task.thresholds.tolist(),
        probabilities=cfg.probabilities,
        video=cfg.video,
        fps=cfg.fps,
        video_scale=cfg.video_scale,
    )
    stream, scene = None, None
    limit = cfg.limit if cfg.limit is not None else float("inf")
    start = time.perf_counter()
    with Progress(disable=cfg.no_progress) as progress, torch.inference_mode():
        bar = progress.add_task("viz", total=min(len(loader.dataset), limit))
        for batch in loader:
            if len(files.rows) >= limit:
                break
            if cfg.stream:
                if stream is None:
                    stream = _stream_for(datamodule, task, tuple(batch["images"].shape[-2:]), device)
                logits = []
                for i, r in enumerate(batch["ref_index"].tolist()):
                    if batch["scene"][i] != scene:
                        stream.reset()
                        scene = batch["scene"][i]
                    pushed = stream.push(
                        batch["images"][i, r], batch["intrinsics"][i, r], batch["world_from_cam"][i, r]
                    )
                    logits.append(pushed.bev)
                logits = torch.stack(logits)
            else:
                logits = task.net(_to(batch, device)).bev
            for sample in batch_samples(batch, logits.cpu()):
                if scenes and sample.scene not in scenes:
                    continue
                if len(files.rows) >= limit:
                    break
                files.write(sample)
                progress.advance(bar)
    videos = files.finish()
    if not files.rows:
        raise ConfigError(
            f"no sample was drawn: scenes {sorted(scenes)} are not in the split?", field="--scenes"
        )
    log.info(
        "viz: %d samples%s drawn into %s in %.1f s (%s)",
        len(files.rows),
        f" and {len(videos)} videos" if videos else "",
        files.out,
        time.perf_counter() - start,
        "streaming" if cfg.stream else "batch clips",
    )
    return 0


def main(argv: list[str]) -> int:
    """Run ``bevlab viz`` on ``argv``; returns the exit code.

    Errors are :class:`~bevlab.errors.BEVLabError` (:func:`bevlab.cli.main` prints them).
    """
    cfg = build_parser().parse_args(argv)
    return run(cfg)

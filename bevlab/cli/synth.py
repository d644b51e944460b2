"""``bevlab synth``: write the synthetic world as a nuScenes dataroot or an Argoverse 2 sensor dataset."""

from __future__ import annotations

import logging
import time

from bevlab.cli.parsing import CommandParser
from bevlab.data.home import data_path
from bevlab.data.synth.presets import PRESETS

log = logging.getLogger("bevlab")


def build_parser() -> CommandParser:
    """The parser of ``bevlab synth``: preset, output folder, format and the world's sizes."""
    parser = CommandParser(
        prog="bevlab synth",
        description="Generate bevlab's synthetic world (a town with roads, lanes, crossings, walkways, car "
        "parks, "
        "buildings, trees and traffic) and write it in the nuScenes v1.0 format or the Argoverse 2 sensor "
        "format, readable by nuscenes-devkit / av2 like the real datasets. Deterministic for a seed; "
        "resumable. A relative --out is in bevlab's data home ($BEVLAB_DATA, default: the user's cache "
        "folder), where the data modules look for relative paths; write ./DIR for the working directory.",
    )
    parser.add_argument("--format", choices=["nuscenes", "av2"], default="nuscenes", help="output format")
    parser.add_argument(
        "--out",
        required=True,
        help="output folder (new, empty, or an earlier run to resume); relative: in the data home",
    )
    parser.add_argument(
        "--preset",
        choices=[*PRESETS, "scale"],
        default="small",
        help="size: tiny (unit tests), small (quickstart), benchmark (ablation reproduction), "
        "study (the CPU ablation study: kerbs, street furniture, kerb-side parking, soft far field), scale "
        "(nuScenes v1.0-trainval's record counts and shape for start-up and memory measurements: 850 scenes, "
        "or --scenes N of the same shape; images and sweeps shared, see bevlab.data.synth.scale; with "
        "--format av2 the Argoverse 2 sensor dataset's: 700 train + 150 val logs of 156 sweeps at 10 Hz and "
        "20 Hz ring cameras, or --scenes N train logs, with their label folders, see "
        "bevlab.data.synth.av2_scale)",
    )
    parser.add_argument(
        "--scenes", type=int, default=None, help="number of scenes / logs (overrides the preset)"
    )
    parser.add_argument(
        "--samples-per-scene",
        type=int,
        default=None,
        help="keyframes per scene at 2 Hz (Argoverse 2: 5x as many sweeps at 10 Hz)",
    )
    parser.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        default=None,
        help="camera image size (default: the preset's, portrait for av2)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the world")
    parser.add_argument(
        "--version",
        default=None,
        help="nuScenes version folder name (default: v1.0-synth; v1.0-trainval for --preset scale)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="parallel processes (the output does not change)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str]) -> int:
    """Run ``bevlab synth`` on ``argv``; returns the exit code.

    Errors are :class:`~bevlab.errors.BEVLabError` (:func:`bevlab.cli.main` prints them).
    """
    cfg = build_parser().parse_args(argv)
    from bevlab.data.synth import generate
    from bevlab.errors import writable_folder

    start = time.perf_counter()
    out = data_path(cfg.out)
    writable_folder(out)
    if cfg.preset == "scale":
        return _scale(cfg, out, start)
    root = generate(
        out,
        cfg.format,
        cfg.preset,
        scenes=cfg.scenes,
        samples_per_scene=cfg.samples_per_scene,
        image_size=tuple(cfg.image_size) if cfg.image_size else None,
        seed=cfg.seed,
        version="v1.0-synth" if cfg.version is None else cfg.version,
        workers=cfg.workers,
        progress=not cfg.no_progress,
    )
    log.info("synthetic %s dataset ready at %s (%.1f s)", cfg.format, root, time.perf_counter() - start)
    return 0


def _scale(cfg, out, start: float) -> int:
    from bevlab.data.synth.runner import SynthError
    from bevlab.data.synth.scale import TRAINVAL_COUNTS, write_scale

    if cfg.samples_per_scene is not None or cfg.image_size is not None:
        raise SynthError(
            "synth: --preset scale has the real dataset's shape: no --samples-per-scene / --image-size"
        )
    if cfg.format == "av2":
        from bevlab.data.synth.av2_scale import SPLIT_LOGS, write_av2_scale

        logs = cfg.scenes or SPLIT_LOGS["train"]
        val_logs = max(1, round(logs * SPLIT_LOGS["val"] / SPLIT_LOGS["train"]))
        counts = write_av2_scale(out, logs=logs, val_logs=val_logs, seed=cfg.seed, workers=cfg.workers)
        log.info("scale Argoverse 2 root ready at %s (%.1f s): %s", out, time.perf_counter() - start, counts)
        return 0
    counts = write_scale(
        out,
        scenes=cfg.scenes or TRAINVAL_COUNTS["scene"],
        seed=cfg.seed,
        version="v1.0-trainval" if cfg.version is None else cfg.version,
        workers=cfg.workers,
        progress=not cfg.no_progress,
    )
    shown = ", ".join(f"{n} {t}" for t, n in counts.items())
    log.info("scale nuScenes dataroot ready at %s (%.1f s): %s", out, time.perf_counter() - start, shown)
    return 0

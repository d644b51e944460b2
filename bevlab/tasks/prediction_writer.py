"""``BEVPredictionWriter``: the callback with which ``bevlab predict`` writes pictures, probabilities, videos.

    bevlab predict --config RUN/config.yaml --config configs/predict.yaml \
                   --ckpt_path RUN/checkpoints/last.ckpt

The files are those of :class:`bevlab.viz.PredictionFiles` (one picture per sample, optional uint8
probabilities, one video per scene, ``index.csv``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import lightning as L
from lightning.pytorch.callbacks import BasePredictionWriter

from bevlab.viz.sample import PredictionFiles, batch_samples

log = logging.getLogger("bevlab.tasks")


class BEVPredictionWriter(BasePredictionWriter):
    """Write every predicted sample under ``output_dir`` (per scene, in the prediction order).

    Args:
        output_dir: where to write (created).
        pictures: one picture per sample (camera overlay, truth, prediction, TP/FN/FP per class).
        probabilities: the probabilities as uint8 ``.npz`` files (value / 255) with the class names.
        video: ``none``, ``mp4`` or ``gif``: a video of each scene's pictures at the end.
        fps: frames per second of the videos (keyframes come at 2 Hz in nuScenes).
        video_scale: resize factor of video frames (GIFs grow fast: e.g. 0.5).
        keep_predictions: also keep every prediction in memory and return them from ``trainer.predict``
            (off by default: a split's predictions do not fit in memory).

    The task's thresholds draw the prediction; its ``predict_step`` output must hold ``logits`` (``b K gh
    gw``), and the batch the reference images, K and poses of the batch contract.
    """

    def __init__(
        self,
        output_dir: str = "predictions",
        pictures: bool = True,
        probabilities: bool = False,
        video: Literal["none", "mp4", "gif"] = "none",
        fps: float = 2.0,
        video_scale: float = 1.0,
        keep_predictions: bool = False,
    ) -> None:
        super().__init__(write_interval="batch")
        PredictionFiles(output_dir, (), None, pictures=pictures, video=video)  # validates the options early
        self.output_dir = Path(output_dir)
        self.options = dict(
            pictures=pictures, probabilities=probabilities, video=video, fps=fps, video_scale=video_scale
        )
        self.keep_predictions = keep_predictions
        self.files: PredictionFiles | None = None

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage == "predict" and not self.keep_predictions:
            trainer.predict_loop.return_predictions = False

    def on_predict_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        out = self.output_dir
        if trainer.world_size > 1:
            out = out / f"rank{trainer.global_rank}"
        thresholds: Any = getattr(pl_module, "thresholds", 0.5)
        if hasattr(thresholds, "tolist"):
            thresholds = thresholds.tolist()
        self.files = PredictionFiles(out, _class_names(pl_module), pl_module.grid, thresholds, **self.options)

    def write_on_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        prediction: Any,
        batch_indices: Sequence[int] | None,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        if self.files is None or not isinstance(prediction, dict) or "logits" not in prediction:
            raise ValueError("BEVPredictionWriter: predict_step must return a dict with 'logits' (b K gh gw)")
        for sample in batch_samples(batch, prediction["logits"]):
            self.files.write(sample)

    def on_predict_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_predict_epoch_end(trainer, pl_module)
        if self.files is not None:
            videos = self.files.finish()
            log.info(
                "predictions: %d samples written to %s%s",
                len(self.files.rows),
                self.files.out,
                f" ({len(videos)} videos)" if videos else "",
            )


def _class_names(module: L.LightningModule) -> tuple[str, ...]:
    names = getattr(module, "class_names", None)
    if not names:
        raise ValueError("BEVPredictionWriter: the model has no class_names")
    return tuple(names)


__all__ = ["BEVPredictionWriter"]

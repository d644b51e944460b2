r"""``BEVPredictionWriter``: the callback that writes ``bevlab predict``'s pictures, probabilities, videos.

Used as::

    bevlab predict --config RUN/config.yaml --config configs/predict.yaml \
                   --ckpt_path RUN/checkpoints/last.ckpt

The files are those of :class:`bevlab.viz.PredictionFiles` (one picture per sample, optional uint8
probabilities, one video per scene, ``index.csv``). With several processes (``--trainer.devices N``) each
writes its share of the samples under ``output_dir/.rank<r>/``; at the end rank 0 moves them to the names one
process would have given them (dataset order), makes the videos and one ``index.csv``: the same files as one
process. ``output_dir`` must then be on a file system every process sees (one machine, or a shared one).
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import lightning as L
from lightning.pytorch.callbacks import BasePredictionWriter

from bevlab.errors import WriteError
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
        """Check the options (a bad ``video`` fails here, before any prediction); nothing is written yet."""
        super().__init__(write_interval="batch")
        PredictionFiles(output_dir, (), None, pictures=pictures, video=video)  # validates the options early
        self.output_dir = Path(output_dir)
        self.options = dict(
            pictures=pictures, probabilities=probabilities, video=video, fps=fps, video_scale=video_scale
        )
        self.keep_predictions = keep_predictions
        self.files: PredictionFiles | None = None

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        """When predicting, tell the trainer not to keep the predictions unless ``keep_predictions``."""
        if stage == "predict" and not self.keep_predictions:
            trainer.predict_loop.return_predictions = False

    def on_predict_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Open the files under ``output_dir`` (several processes: each under its ``.rank<r>`` folder)."""
        self._samples: list[tuple[int, str, str, list[str]]] = []
        """This process's samples (dataset index, scene, token, files): what several processes merge."""
        if trainer.world_size > 1:  # a share of the samples: videos and the index come from the merge
            self.files = self._files(pl_module, self.output_dir / f".rank{trainer.global_rank}", video="none")
        else:
            self.files = self._files(pl_module, self.output_dir)

    def _files(self, pl_module: L.LightningModule, out: Path, **options: Any) -> PredictionFiles:
        thresholds: Any = getattr(pl_module, "thresholds", 0.5)
        if hasattr(thresholds, "tolist"):
            thresholds = thresholds.tolist()
        return PredictionFiles(
            out, _class_names(pl_module), pl_module.grid, thresholds, **{**self.options, **options}
        )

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
        """Write the files of every sample of the batch and record them for the merge.

        Raises:
            ValueError: ``prediction`` is not a dict with ``logits`` ``b K gh gw``.
        """
        if self.files is None or not isinstance(prediction, dict) or "logits" not in prediction:
            raise ValueError("BEVPredictionWriter: predict_step must return a dict with 'logits' (b K gh gw)")
        for i, sample in enumerate(batch_samples(batch, prediction["logits"])):
            written = self.files.write(sample)
            # the dataset index orders the merged samples (Lightning records the indices when predicting)
            index = int(batch_indices[i]) if batch_indices is not None else len(self._samples)
            self._samples.append((index, sample.scene, sample.token, [str(p) for p in written]))

    def on_predict_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Merge the processes' files on rank 0 (several processes), then make the videos and ``index.csv``.

        Raises:
            WriteError: rank 0 could not merge the files (on every process, so that none waits forever).
        """
        super().on_predict_epoch_end(trainer, pl_module)
        if self.files is None:
            return
        if trainer.world_size > 1:
            shares = _gather(self._samples, trainer.world_size)
            failure: WriteError | None = None
            if trainer.is_global_zero:
                try:
                    self.files = self._merge(pl_module, shares)
                except WriteError as err:
                    failure = err
            # every process stops with rank 0's error (none waits for the others forever)
            message = trainer.strategy.broadcast(None if failure is None else str(failure), src=0)
            if failure is not None:
                raise failure
            if message is not None:
                raise WriteError(f"process 0 could not merge the predictions: {message}")
            if not trainer.is_global_zero:
                return
        videos = self.files.finish()
        log.info(
            "predictions: %d samples written to %s%s",
            len(self.files.rows),
            self.files.out,
            f" ({len(videos)} videos)" if videos else "",
        )

    def _merge(self, pl_module: L.LightningModule, shares: list[list]) -> PredictionFiles:
        """Rank 0: move every process's files under ``output_dir``, in dataset order, named as by one process.

        The processes' folders are removed afterwards.

        Raises:
            WriteError: a process's files are not visible to process 0 (no shared file system).
        """
        files = self._files(pl_module, self.output_dir)
        samples = sorted((s for share in shares for s in share), key=lambda s: s[0])
        for rank, share in enumerate(shares):
            missing = [f for s in share for f in s[3] if not os.path.isfile(f)]
            if missing:
                raise WriteError(
                    f"the predictions of process {rank} are not visible to process 0 (e.g. {missing[0]})",
                    field="output_dir",
                    hint="write them to a file system every node shares",
                )
        for _, scene, token, written in samples:
            files.adopt(scene, token, [Path(f) for f in written])
        for rank in range(len(shares)):
            shutil.rmtree(self.output_dir / f".rank{rank}", ignore_errors=True)
        return files


def _gather(obj: Any, world_size: int) -> list[Any]:
    """``obj`` of every process, in rank order (a collective call)."""
    import torch.distributed as dist

    out: list[Any] = [None] * world_size
    dist.all_gather_object(out, obj)
    return out


def _class_names(module: L.LightningModule) -> tuple[str, ...]:
    names = getattr(module, "class_names", None)
    if not names:
        raise ValueError("BEVPredictionWriter: the model has no class_names")
    return tuple(names)


__all__ = ["BEVPredictionWriter"]

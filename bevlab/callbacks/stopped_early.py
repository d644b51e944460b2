"""``StoppedEarlyNotice``: say when training stopped before the steps it planned, and how to continue it.

What stops it: a ``max_time`` guard, early stopping, any callback that set ``trainer.should_stop``.
"""

from __future__ import annotations

import datetime
import math
import shlex
from collections.abc import Sequence

import lightning as L
from lightning.pytorch.callbacks import Callback, EarlyStopping, Timer


class StoppedEarlyNotice(Callback):
    """After ``fit``, say when fewer optimizer steps ran than the trainer planned.

    The plan is ``trainer.estimated_stepping_batches`` (``max_epochs`` x batches, or ``max_steps``). The
    notice, printed below the last IoU table, says what stopped training, ``N of M planned steps``, that the
    model is under-trained (the table is not what the configuration trains to), and how to continue from the
    last checkpoint. Rank 0 only; nothing under ``fast_dev_run``.

    Attributes:
        command: the ``bevlab`` arguments of this run (``["fit", "--config", ...]``), set by the ``bevlab``
            CLI; the notice then gives the command line that continues the run. None: the Python call.
    """

    def __init__(self) -> None:
        """Start with no command and no planned step count."""
        self.command: list[str] | None = None
        self._planned: float | None = None

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Record the number of optimizer steps the trainer plans."""
        self._planned = float(trainer.estimated_stepping_batches)

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Print the notice (rank 0, not under ``fast_dev_run``) when training stopped early."""
        if not trainer.is_global_zero or trainer.fast_dev_run:
            return
        if self._planned is None:  # stopped before training started (e.g. max_time at the fit's start)
            self._planned = float(trainer.estimated_stepping_batches)
        text = self.notice(trainer)
        if text:
            from rich.console import Console

            Console().print(text, style="yellow", highlight=False, soft_wrap=True)  # copy-pasteable

    @staticmethod
    def _stopped_epoch(trainer: L.Trainer, steps: int) -> int:
        """The 1-based epoch of the last step (the epoch counter has moved on after a mid-epoch stop)."""
        batches = trainer.num_training_batches
        if steps > 0 and isinstance(batches, int | float) and math.isfinite(batches) and batches > 0:
            per_epoch = max(1, int(batches) // max(1, trainer.accumulate_grad_batches))
            return math.ceil(steps / per_epoch)
        return trainer.current_epoch + 1

    def notice(self, trainer: L.Trainer) -> str | None:
        """The notice's text, None when training ran every planned step (or planned none)."""
        planned, steps = self._planned, trainer.global_step
        timer = next((c for c in trainer.callbacks if isinstance(c, Timer)), None)
        remaining = timer.time_remaining() if timer is not None else None
        timed_out = remaining is not None and remaining <= 0.0
        stopper = next(
            (c for c in trainer.callbacks if isinstance(c, EarlyStopping) and c.stopped_epoch), None
        )
        if planned is None or (steps >= planned and not timed_out):
            return None
        of = f"{steps} of {int(planned)} planned steps" if math.isfinite(planned) else f"{steps} steps"
        epochs = f"epoch {self._stopped_epoch(trainer, steps)}" + (
            f" of {trainer.max_epochs}" if trainer.max_epochs and trainer.max_epochs > 0 else ""
        )
        if timed_out:
            limit = datetime.timedelta(seconds=round(timer.time_elapsed() + remaining))
            why = f"the max_time guard ({limit}) stopped training"
        elif stopper is not None:
            why = f"EarlyStopping ({stopper.monitor} stopped improving) ended training"
        else:
            why = "training stopped early (a callback set trainer.should_stop)"
        lines = [f"{why} after {of} ({epochs})."]
        if stopper is not None and not timed_out:
            lines.append("The model is the early-stopped one, not the one of the full schedule.")
        else:
            lines.append(
                "The model is under-trained: the IoU above is not what this configuration trains to; do not "
                "report it as its result."
            )
        last = next((c.last_model_path for c in trainer.checkpoint_callbacks if c.last_model_path), "")
        if not last:
            lines.append(
                "No last.ckpt was saved (ModelCheckpoint with save_last: true keeps one to continue)."
            )
        elif self.command is not None:
            lines.append(f"Continue it: {continue_command(self.command, last, lift_max_time=timed_out)}")
        else:
            extra = " on a Trainer without max_time" if timed_out else ""
            lines.append(f"Continue it: trainer.fit(model, datamodule, ckpt_path={last!r}){extra}")
        return "\n".join(lines)


def continue_command(args: Sequence[str], checkpoint: str, lift_max_time: bool = False) -> str:
    """The ``bevlab <args>`` command line that continues a run from ``checkpoint``.

    Any ``--ckpt_path`` of ``args`` is replaced.

    Args:
        args: the run's ``bevlab`` arguments (``["fit", "--config", ...]``).
        checkpoint: the checkpoint to continue from.
        lift_max_time: remove the ``--trainer.max_time`` guard (the timer's elapsed time is in the
            checkpoint, so the same guard would stop the continued run at once).

    Returns:
        The shell-quoted command line.
    """
    kept: list[str] = []
    skip = False
    for arg in args:
        if skip:
            skip = False
            continue
        if arg == "--ckpt_path" or (lift_max_time and arg == "--trainer.max_time"):
            skip = True
            continue
        if arg.startswith("--ckpt_path=") or (lift_max_time and arg.startswith("--trainer.max_time=")):
            continue
        kept.append(arg)
    kept += ["--ckpt_path", str(checkpoint)]
    if lift_max_time:
        kept += ["--trainer.max_time", "null"]
    return shlex.join(["bevlab", *kept])


__all__ = ["StoppedEarlyNotice", "continue_command"]

"""Online inference: :class:`BEVStream` (one backbone pass per new frame) and checkpoint loading."""

from bevlab.inference.stream import BEVStream, StreamPrediction, resize_image

__all__ = ["BEVStream", "LoadedCheckpoint", "StreamPrediction", "load_checkpoint", "resize_image"]


def __getattr__(name: str):
    # the checkpoint helpers import the task (Lightning): only on first use
    if name in ("LoadedCheckpoint", "load_checkpoint"):
        from bevlab.inference import checkpoint

        return getattr(checkpoint, name)
    raise AttributeError(f"module 'bevlab.inference' has no attribute {name!r}")

"""bevlab plugin: :class:`AttentionAggregator`, a learned, symmetric attention over the frames of a clip.

Registered through the ``bevlab.plugins`` entry-point group (see ``pyproject.toml``): once installed, YAML
configs name it ``class_path: AttentionAggregator``.
"""

from bevlab_attention_aggregator.attention import AttentionAggregator

__all__ = ["AttentionAggregator"]
__version__ = "0.1.0"

"""bevlab plugin: :class:`TorchvisionFeaturesBackbone`, torchvision's MobileNet and EfficientNet encoders.

They run at output stride 8, as a :class:`bevlab.models.Backbone`.

Registered through the ``bevlab.plugins`` entry-point group (see ``pyproject.toml``): once installed, YAML
configs name it ``class_path: TorchvisionFeaturesBackbone``.
"""

from bevlab_torchvision_backbones.features import SUPPORTED, TorchvisionFeaturesBackbone

__all__ = ["SUPPORTED", "TorchvisionFeaturesBackbone"]
__version__ = "0.1.0"

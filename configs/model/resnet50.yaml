# The paper's "ResNet" backbone row: a plain ResNet-50 (layers 3-4 dilated to stay at stride 8), projected to the
# DeepLab widths so that the rest of the network is unchanged. Swapping the class restates all its init_args.
model:
  init_args:
    backbone:
      class_path: bevlab.models.ResNetBackbone
      init_args:
        name: resnet50
        stages: 4
        out_channels: 256
        skip_channels: 48
        weights: null  # e.g. ResNet50_Weights.IMAGENET1K_V2
        frozen_stages: 0
        freeze_bn: true

# The light CPU model: resnet18 up to layer2 (stride 8), narrow image branch and BEV decoder, with every
# component on (Img + BEV + Temp, masked max). Ablation overlays switch components off or on.
model:
  init_args:
    backbone:
      class_path: bevlab.models.ResNetBackbone
      init_args:
        name: resnet18
        stages: 2
        out_channels: 64
        skip_channels: null
        weights: null  # e.g. ResNet18_Weights.IMAGENET1K_V1 (downloads once) or a local state-dict file
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
      init_args:
        channels: 32
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
      init_args:
        channels: 64
        blocks: 2
        up_channels: 32
    margins: [12.0, 12.0, 12.0]

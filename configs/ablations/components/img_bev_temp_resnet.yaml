# Ablation row "Img+BEV+Temp, ResNet backbone" (paper Tab. 3, last row): the full method on a plain ResNet-50.
# An overlay: swapping the backbone class restates all its init_args (a class swap keeps only the init_args the
# new class accepts).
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
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
    post_mean: false
    supervise_warped_image: false

# The CPU stand-in of the paper's "ResNet" backbone row: a ResNet-50 trunk up to layer2 (stride 8, like the
# light resnet18 of the other CPU rows), projected to the light model's 64 feature / 64 skip channels so that the
# rest of the network is unchanged. Swapping the backbone restates all its init_args.
model:
  init_args:
    backbone:
      class_path: bevlab.models.ResNetBackbone
      init_args:
        name: resnet50
        stages: 2
        out_channels: 64
        skip_channels: 64
        weights: null
        frozen_stages: 0
        freeze_bn: false

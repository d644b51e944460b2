# The paper's model: DeepLabV3+ (ResNet-50, output stride 8, ASPP 256) backbone, image branch, masked-max temporal
# aggregation and the residual BEV decoder (256 channels at stride 8, 128 at stride 4).
model:
  init_args:
    backbone:
      class_path: bevlab.models.DeepLabV3PlusResNet50
      init_args:
        out_channels: 256
        skip_channels: 48
        atrous_rates: [12, 24, 36]
        # the paper starts from Cityscapes DeepLabV3+; torchvision offers COCO/VOC DeepLabV3 or ImageNet ResNet-50:
        # DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1 | ResNet50_Weights.IMAGENET1K_V2 | a local file
        weights: null
        freeze_bn: true
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
      init_args:
        channels: 128
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
      init_args:
        channels: 256
        blocks: 3
        up_channels: 128
    margins: [12.0, 12.0, 12.0]
